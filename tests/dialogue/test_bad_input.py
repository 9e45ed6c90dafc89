"""Bad input: each case gets a RecordingError that names the file and the problem."""

from __future__ import annotations

import json

import numpy as np
import pytest
import soundfile as sf

from haru_sim.dialogue.audio import ResampledWarning
from haru_sim.dialogue.faces import extract_faces
from haru_sim.dialogue.formats import (
    load_noxi,
    load_rttm,
    load_stereo_wav,
    load_textgrid,
    load_two_mono_wavs,
    read_rttm,
    read_vad_list,
    write_textgrid,
    write_vad_list,
)
from haru_sim.dialogue.io import load
from haru_sim.errors import RecordingError

SR = 16_000
VA = ([[0.5, 1.0], [2.0, 2.5]], [[1.2, 1.8]])


def wav(path, seconds=3.0, channels=2, sr=SR, subtype="PCM_16", fill=None):
    x = np.random.default_rng(0).standard_normal((int(seconds * sr), channels)).astype(np.float32) * 0.1
    if fill is not None:
        x[:] = fill
    sf.write(path, x if channels > 1 else x[:, 0], sr, subtype=subtype)
    return path


def raises(path, *patterns):
    """Context: a RecordingError whose message names ``path`` and every pattern."""
    class _Ctx:
        def __enter__(self):
            self.cm = pytest.raises(RecordingError)
            self.info = self.cm.__enter__()
            return self.info

        def __exit__(self, *exc):
            out = self.cm.__exit__(*exc)
            msg = str(self.info.value)
            assert str(path) in msg, msg
            for p in patterns:
                assert p in msg, msg
            return out
    return _Ctx()


def test_unreadable_wav(tmp_path):
    p = tmp_path / "junk.wav"
    p.write_bytes(b"this is not audio at all" * 10)
    with raises(p, "unreadable"):
        load_stereo_wav(p, write_vad_list(tmp_path / "v.json", VA))


def test_truncated_wav(tmp_path):
    p = wav(tmp_path / "cut.wav")
    b = p.read_bytes()
    p.write_bytes(b[: len(b) // 2])
    with raises(p, "truncated"):
        load(p)


def test_missing_wav(tmp_path):
    with raises(tmp_path / "nope.wav", "not found"):
        load_stereo_wav(tmp_path / "nope.wav")


def test_wrong_sample_rate_is_resampled_with_a_note(tmp_path):
    p = wav(tmp_path / "tel.wav", seconds=2.0, sr=8000)
    write_vad_list(tmp_path / "tel.json", VA)
    with pytest.warns(ResampledWarning, match=r"tel\.wav.*8000 Hz.*16000"):
        d = load(p)
    assert d.audio.sample_rate == SR and d.audio.read().shape == (2, 2 * SR)


@pytest.mark.parametrize("channels", [1, 3])
def test_wrong_channel_count_for_stereo(tmp_path, channels):
    p = wav(tmp_path / "c.wav", channels=channels)
    with raises(p, "wrong channel count", f"found {channels}"):
        load_stereo_wav(p, write_vad_list(tmp_path / "v.json", VA))


def test_wrong_channel_count_for_mono(tmp_path):
    a, b = wav(tmp_path / "a.wav", channels=1), wav(tmp_path / "b.wav", channels=2)
    with raises(b, "wrong channel count", "mono"):
        load_two_mono_wavs(a, b, write_vad_list(tmp_path / "v.json", VA))


def test_mono_wav_alone_cannot_be_split(tmp_path):
    p = wav(tmp_path / "mix.wav", channels=1)
    with raises(p, "mono WAV needs"):
        load(p)


def test_annotation_longer_than_audio(tmp_path):
    p = wav(tmp_path / "s.wav", seconds=3.0)
    v = write_vad_list(tmp_path / "s.json", ([[0.5, 1.0], [2.0, 6.5]], []))
    with raises(v, "lengths disagree", "6.500", "3.000"):
        load(p)
    # Within 1 s past the end: clipped to the audio.
    write_vad_list(v, ([[0.5, 1.0], [2.0, 3.6]], []))
    assert load(p).va[0][-1, 1] == pytest.approx(3.0)
    tg = write_textgrid(tmp_path / "t.TextGrid", ([[1, 9]], [[2, 3]]), 10.0)
    with raises(tg, "lengths disagree"):
        load_textgrid(tg, p)


def test_two_mono_files_of_different_lengths(tmp_path):
    a, b = wav(tmp_path / "a.wav", 3.0, 1), wav(tmp_path / "b.wav", 5.0, 1)
    with raises(b, "lengths disagree"):
        load_two_mono_wavs(a, b, write_vad_list(tmp_path / "v.json", VA))


@pytest.mark.parametrize(
    "segs, problem",
    [
        (([[-0.5, 1.0]], []), "negative"),
        (([[2.0, 2.5], [0.5, 1.0]], []), "out of order"),
        (([[0.5, 1.5], [1.0, 2.0]], []), "overlap"),
        (([[1.0, 1.0]], []), "ends at or before its start"),
        (([[1.0, float("nan")]], []), "not a finite number"),
    ],
)
def test_bad_segments_in_vad_list(tmp_path, segs, problem):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(segs).replace("NaN", "NaN"))
    with raises(p, problem, "speaker A"):
        read_vad_list(p)


def test_vad_list_with_three_speakers(tmp_path):
    p = tmp_path / "three.json"
    p.write_text(json.dumps([[[0, 1]], [[1, 2]], [[2, 3]]]))
    with raises(p, "exactly two speakers", "found 3"):
        read_vad_list(p)


def test_unreadable_json(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text("[[[0, 1]")
    with raises(p, "unreadable vad_list"):
        read_vad_list(p)


def test_nan_audio(tmp_path):
    p = wav(tmp_path / "nan.wav", subtype="FLOAT")
    x, _ = sf.read(p, dtype="float32")
    x[SR + 5, 1] = np.nan
    sf.write(p, x, SR, subtype="FLOAT")
    v = write_vad_list(tmp_path / "nan.json", VA)
    with raises(p, "NaN", "1.000 s", "channel 1"):
        load_stereo_wav(p, v)
    d = load_stereo_wav(p, v, scan=False)  # found on the read that meets it
    d.audio.read(0, 0.5)
    with raises(p, "NaN"):
        d.audio.read(0.5, 1.5)


def test_rttm_with_no_speech(tmp_path):
    p = tmp_path / "empty.rttm"
    p.write_text(";; nothing here\nSPKR-INFO rec 1 <NA> <NA> <NA> unknown spk0 <NA> <NA>\n")
    with raises(p, "no speech"):
        read_rttm(p)


def test_rttm_bad_lines(tmp_path):
    p = tmp_path / "bad.rttm"
    p.write_text("SPEAKER rec 1 1.0 -0.5 <NA> <NA> s1 <NA> <NA>\n")
    with raises(p, "line 1", "duration"):
        read_rttm(p)
    p.write_text("SPEAKER rec 1 -1.0 0.5 <NA> <NA> s1 <NA> <NA>\n")
    with raises(p, "negative", "speaker s1"):
        read_rttm(p)
    p.write_text("SPEAKER rec 1 1.0 1.0 <NA> <NA> s1 <NA> <NA>\nSPEAKER rec 1 1.5 1.0 <NA> <NA> s1 <NA> <NA>\n")
    with raises(p, "overlap"):
        read_rttm(p)
    p.write_text("SPEAKER r1 1 1.0 1.0 <NA> <NA> s1 <NA> <NA>\nSPEAKER r2 1 1.5 1.0 <NA> <NA> s1 <NA> <NA>\n")
    with raises(p, "several recordings"):
        read_rttm(p)
    assert read_rttm(p, file_id="r2").labels == ("s1", "(silent)")


def test_rttm_with_three_speakers_keeps_the_two_most_active(tmp_path):
    p = tmp_path / "three.rttm"
    p.write_text(
        "SPEAKER r 1 0.0 5.0 <NA> <NA> zed <NA> <NA>\n"
        "SPEAKER r 1 5.0 0.5 <NA> <NA> amy <NA> <NA>\n"
        "SPEAKER r 1 6.0 3.0 <NA> <NA> bob <NA> <NA>\n"
    )
    with pytest.warns(UserWarning, match=r"three\.rttm.*3 speakers.*amy \(0\.5 s\)"):
        d = load_rttm(p)
    assert d.meta.roles == ("bob", "zed")


def test_textgrid_with_three_tiers_needs_a_choice(tmp_path):
    tg = write_textgrid(tmp_path / "t.TextGrid", VA, 3.0)
    text = tg.read_text().replace("size = 2 ", "size = 3 ")
    text += text[text.index('    item [2]:'):].replace("item [2]", "item [3]").replace('"B"', '"C"')
    tg.write_text(text)
    with raises(tg, "3 interval tiers", "'C'", "tiers="):
        load(tg)
    assert load(tg, tiers=("A", "C")).meta.roles == ("A", "C")
    with raises(tg, "not found"):
        load(tg, tiers=("A", "Z"))


def test_textgrid_out_of_order_and_garbage(tmp_path):
    tg = write_textgrid(tmp_path / "t.TextGrid", VA, 3.0)
    text = tg.read_text()
    tg.write_text(text.replace("xmin = 2.0 ", "xmin = 0.1 ", 1))
    with raises(tg, "speaker A", "out of order"):
        load(tg)
    tg.write_text("hello world")
    with raises(tg, "TextGrid"):
        load(tg)


def test_eaf_errors(tmp_path):
    p = tmp_path / "x.eaf"
    p.write_text("<ANNOTATION_DOCUMENT><TIME_ORDER>")
    with raises(p, "unreadable EAF"):
        load(p)
    p.write_text(
        '<ANNOTATION_DOCUMENT><TIME_ORDER><TIME_SLOT TIME_SLOT_ID="t1" TIME_VALUE="100"/>'
        '<TIME_SLOT TIME_SLOT_ID="t2"/></TIME_ORDER>'
        '<TIER TIER_ID="A"><ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="a1" TIME_SLOT_REF1="t1" '
        'TIME_SLOT_REF2="t2"><ANNOTATION_VALUE>hi</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION></TIER>'
        '<TIER TIER_ID="B"/></ANNOTATION_DOCUMENT>'
    )
    with raises(p, "tier A", "unaligned"):
        load(p)


def test_missing_video(tmp_path):
    with raises(tmp_path / "expert.video.mp4", "video file not found"):
        extract_faces(tmp_path / "expert.video.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\x00" * 1000)
    with raises(junk, "unreadable video"):
        extract_faces(junk)


def test_noxi_problems(tmp_path):
    wav(tmp_path / "expert.close.wav", channels=1)
    with raises(tmp_path, "supported formats"):  # not a NoXi folder without the novice audio
        load(tmp_path)
    wav(tmp_path / "novice.close.wav", channels=1)
    with raises(tmp_path / "expert.video.mp4", "video file not found"):
        load_noxi(tmp_path, faces=True, va="silero")
    (tmp_path / "expert.audio.transcript.annotation.csv").write_text("0.5;1.0;hello\n")
    with raises(tmp_path, "transcript only for ['expert']"):
        load(tmp_path)
    (tmp_path / "novice.audio.transcript.annotation.csv").write_text("1.5;1.0;oops\n")
    with raises(tmp_path / "novice.audio.transcript.annotation.csv", "ends at or before"):
        load(tmp_path)
    (tmp_path / "novice.audio.transcript.annotation.csv").write_text("1.5;2.0;ok\nnot;a;row\n")
    with raises(tmp_path / "novice.audio.transcript.annotation.csv", "line 2"):
        load(tmp_path)
