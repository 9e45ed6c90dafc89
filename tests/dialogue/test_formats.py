"""Round trips for every recording format: build a fixture, load it, same segments within a frame."""

from __future__ import annotations

import json
import sys
import types
import warnings

import numpy as np
import pytest
import soundfile as sf
from scipy.signal import resample_poly

from haru_sim.dialogue.audio import ResampledWarning, StereoWavAudio
from haru_sim.dialogue.formats import (
    load_eaf,
    load_noxi,
    load_rttm,
    load_stereo_wav,
    load_textgrid,
    load_two_mono_wavs,
    parse_textgrid,
    read_vad_list,
    write_eaf,
    write_rttm,
    write_textgrid,
    write_vad_list,
)
from haru_sim.dialogue.io import load
from haru_sim.dialogue.model import VA_FRAME_RATE, Dialogue, DialogueMeta
from haru_sim.errors import RecordingError

SR = 16_000
FRAME = 1 / VA_FRAME_RATE
DUR = 20.0


def make_va(seed: int = 0, duration: float = DUR) -> tuple[np.ndarray, np.ndarray]:
    """Random, valid per-speaker segments with arbitrary (non-frame-aligned) times."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(2):
        t, segs = rng.uniform(0, 1), []
        while True:
            s, e = t + rng.uniform(0.1, 1.5), 0.0
            e = s + rng.uniform(0.2, 2.0)
            if e > duration - 0.5:
                break
            segs.append((s, e))
            t = e
        out.append(np.array(segs))
    return out[0], out[1]


def audio_for(va, duration=DUR, sr=SR, seed=1) -> np.ndarray:
    """(n, 2) float32: low noise, louder noise where each speaker speaks."""
    rng = np.random.default_rng(seed)
    n = int(round(duration * sr))
    x = (rng.standard_normal((n, 2)) * 0.01).astype(np.float32)
    for k, seg in enumerate(va):
        for s, e in seg:
            x[int(s * sr):int(e * sr), k] += (rng.standard_normal(int(e * sr) - int(s * sr)) * 0.2).astype(np.float32)
    return np.clip(x, -1, 1)


def assert_same_segments(a, b, tol=FRAME):
    for sa, sb in zip(a, b, strict=True):
        sa, sb = np.asarray(sa).reshape(-1, 2), np.asarray(sb).reshape(-1, 2)
        assert sa.shape == sb.shape, (sa, sb)
        assert np.abs(sa - sb).max(initial=0) <= tol


def assert_same_frames(d1: Dialogue, d2: Dialogue):
    f1, f2 = d1.va_frames(), d2.va_frames()
    n = min(len(f1), len(f2))
    assert abs(len(f1) - len(f2)) <= 1
    np.testing.assert_array_equal(f1[:n], f2[:n])


@pytest.fixture
def va():
    return make_va()


def test_vad_list_round_trip(tmp_path, va):
    p = write_vad_list(tmp_path / "x.json", va)
    assert json.loads(p.read_text())[0][0] == [round(va[0][0, 0], 4), round(va[0][0, 1], 4)]
    assert_same_segments(read_vad_list(p), va)


def test_stereo_wav_with_vad_list(tmp_path, va):
    x = audio_for(va)
    sf.write(tmp_path / "call.wav", x, SR, subtype="PCM_16")
    write_vad_list(tmp_path / "call.json", va)
    for d in (load(tmp_path / "call.wav"), load_stereo_wav(tmp_path / "call.wav", tmp_path / "call.json")):
        assert d.id == "call" and d.meta.extra["va_source"] == "vad_list"
        assert d.duration == pytest.approx(DUR)
        assert_same_segments(d.va, va)
        y = d.audio.read(2.0, 3.5)
        assert y.shape == (2, int(1.5 * SR)) and y.dtype == np.float32
        np.testing.assert_allclose(y, x[2 * SR:int(3.5 * SR)].T, atol=1 / 32768 + 1e-6)


def test_two_mono_wavs_with_vad_list(tmp_path, va):
    x = audio_for(va)
    sf.write(tmp_path / "a.wav", x[:, 0], SR, subtype="PCM_16")
    sf.write(tmp_path / "b.wav", x[:, 1], SR, subtype="PCM_16")
    write_vad_list(tmp_path / "va.json", va)
    d = load_two_mono_wavs(tmp_path / "a.wav", tmp_path / "b.wav", tmp_path / "va.json", id="s1")
    assert d.id == "s1"
    assert_same_segments(d.va, va)
    np.testing.assert_allclose(d.audio.read(5, 6), x[5 * SR:6 * SR].T, atol=1 / 32768 + 1e-6)


def test_mono_wav_with_rttm_is_split_by_masking(tmp_path, va):
    mix = audio_for(va).sum(axis=1) / 2
    sf.write(tmp_path / "mix.wav", mix, SR, subtype="FLOAT")
    write_rttm(tmp_path / "mix.rttm", va, file_id="mix", labels=("spk0", "spk1"))
    d = load(tmp_path / "mix.wav")
    assert d.meta.roles == ("spk0", "spk1") and d.meta.extra["format"] == "rttm"
    assert_same_segments(d.va, va, tol=2e-3)
    y = d.audio.read()
    for k in range(2):
        inside = np.zeros(len(mix), bool)
        for s, e in d.va[k]:
            inside[int(round(s * SR)):int(round(e * SR))] = True
        np.testing.assert_array_equal(y[k][~inside], 0)
        np.testing.assert_allclose(y[k][inside], mix[inside], atol=1e-7)
    # A window of the masked source is the same stretch of the whole.
    np.testing.assert_array_equal(d.audio.read(3.3, 7.1), y[:, int(3.3 * SR):int(3.3 * SR) + int(round(3.8 * SR))])


def test_rttm_alone_and_any_line_order(tmp_path, va):
    p = write_rttm(tmp_path / "r.rttm", va)
    lines = p.read_text().splitlines()
    p.write_text(";; comment\n" + "\n".join(reversed(lines)) + "\n")
    d = load(p)
    assert d.audio is None and d.meta.roles == ("A", "B")
    assert_same_segments(d.va, va, tol=2e-3)


@pytest.mark.parametrize("short", [False, True])
def test_textgrid_round_trip(tmp_path, va, short):
    texts = ([f'w"{i}' for i in range(len(va[0]))], [f"v{i}" for i in range(len(va[1]))])
    p = write_textgrid(tmp_path / "t.TextGrid", va, DUR, names=("left", "right"), texts=texts, short=short)
    d = load_textgrid(p)
    assert d.meta.roles == ("left", "right") and d.duration == DUR
    assert_same_segments(d.va, va, tol=1e-9)
    assert [w.text for w in d.words[0]] == texts[0]


def test_textgrid_praat_long_format_utf16_with_point_tier(tmp_path):
    text = '''File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0
xmax = 4.5
tiers? <exists>
size = 3
item []:
    item [1]:
        class = "IntervalTier"
        name = "mother"
        xmin = 0
        xmax = 4.5
        intervals: size = 4
        intervals [1]:
            xmin = 0
            xmax = 0.5
            text = ""
        intervals [2]:
            xmin = 0.5
            xmax = 1.25
            text = "say ""hi"""
        intervals [3]:
            xmin = 1.25
            xmax = 2
            text = "again"
        intervals [4]:
            xmin = 2
            xmax = 4.5
            text = "   "
    item [2]:
        class = "TextTier"
        name = "events"
        xmin = 0
        xmax = 4.5
        points: size = 1
        points [1]:
            number = 1.5
            mark = "door"
    item [3]:
        class = "IntervalTier"
        name = "child"
        xmin = 0
        xmax = 4.5
        intervals: size = 2
        intervals [1]:
            xmin = 0
            xmax = 3
            text = ""
        intervals [2]:
            xmin = 3
            xmax = 4.5
            text = "yes"
'''
    p = tmp_path / "praat.TextGrid"
    p.write_bytes(text.encode("utf-16"))
    tg = parse_textgrid(p)
    assert [t.kind for t in tg.tiers] == ["IntervalTier", "TextTier", "IntervalTier"]
    d = load(p)
    assert d.meta.roles == ("mother", "child")
    assert_same_segments(d.va, ([[0.5, 2.0]], [[3.0, 4.5]]), tol=1e-9)
    assert [w.text for w in d.words[0]] == ['say "hi"', "again"]


def test_eaf_round_trip_and_dependent_tiers(tmp_path, va):
    p = write_eaf(tmp_path / "e.eaf", va, names=("P1", "P2"))
    d = load_eaf(p)
    assert d.meta.roles == ("P1", "P2")
    assert_same_segments(d.va, va, tol=1e-3)
    # A dependent tier (PARENT_REF) is not a speaker tier.
    xml = p.read_text().replace(
        "    <LINGUISTIC_TYPE",
        '    <TIER LINGUISTIC_TYPE_REF="default-lt" PARENT_REF="P1" TIER_ID="P1-gloss"/>\n    <LINGUISTIC_TYPE',
    )
    p.write_text(xml)
    assert_same_segments(load(p).va, va, tol=1e-3)


def test_noxi_folder_with_transcripts(tmp_path, va):
    x = audio_for(va)
    sf.write(tmp_path / "expert.close.wav", x[:, 0], SR, subtype="PCM_16")
    sf.write(tmp_path / "novice.close.wav", x[:, 1], SR, subtype="PCM_16")
    for role, seg in zip(("expert", "novice"), va, strict=True):
        rows = ["start;end;transcript;confidence"] + [f"{s:.4f};{e:.4f};utterance {i};1.0" for i, (s, e) in enumerate(seg)]
        (tmp_path / f"{role}.audio.transcript.annotation.csv").write_text("\n".join(rows) + "\n")
    d = load(tmp_path)
    assert d.meta.roles == ("expert", "novice") and d.meta.extra["va_source"] == "transcript"
    assert d.faces == (None, None)
    assert_same_segments(d.va, va, tol=1e-4)
    assert d.words[1][0].text == "utterance 0"
    assert load_noxi(tmp_path, faces=False).duration == pytest.approx(DUR)


def test_same_session_through_every_format_gives_the_same_frames(tmp_path, va):
    va = tuple(np.round(s, 3) for s in va)  # the precision every format here can hold
    x = audio_for(va)
    sf.write(tmp_path / "st.wav", x, SR, subtype="PCM_16")
    write_vad_list(tmp_path / "st.json", va)
    ref = load(tmp_path / "st.wav")
    others = [
        load_textgrid(write_textgrid(tmp_path / "s.TextGrid", va, DUR), tmp_path / "st.wav"),
        load_eaf(write_eaf(tmp_path / "s.eaf", va), tmp_path / "st.wav"),
        load_rttm(write_rttm(tmp_path / "s.rttm", va), tmp_path / "st.wav"),
        load_textgrid(write_textgrid(tmp_path / "s2.TextGrid", va, DUR, short=True)),
    ]
    for d in others:
        assert_same_frames(ref, d)


def test_window_read_of_a_long_file_returns_the_right_samples(tmp_path):
    n = 90 * SR
    ramp = np.stack([np.arange(n) % 30000, -(np.arange(n) % 30000)], axis=1).astype(np.int16)
    sf.write(tmp_path / "long.wav", ramp, SR, subtype="PCM_16")
    a = StereoWavAudio(tmp_path / "long.wav")
    y = a.read(41.25, 62.5)
    want = ramp[int(41.25 * SR):int(62.5 * SR)].T.astype(np.float32) / 32768
    np.testing.assert_array_equal(y, want)
    assert a.read(89.5, 95.0).shape == (2, int(5.5 * SR))  # past the end reads zeros
    np.testing.assert_array_equal(a.read(89.5, 95.0)[:, SR // 2:], 0)
    d = load_stereo_wav(tmp_path / "long.wav", write_vad_list(tmp_path / "v.json", ([[1, 2]], [[3, 4]])))
    w = d.window(40.0, 70.0)
    np.testing.assert_array_equal(w.audio.read(1.25, 22.5), want)


def test_resampled_window_matches_whole_file_resampling(tmp_path):
    rng = np.random.default_rng(3)
    x = (rng.standard_normal((44_100 * 6, 2)) * 0.1).astype(np.float32)
    sf.write(tmp_path / "cd.wav", x, 44_100, subtype="FLOAT")
    with pytest.warns(ResampledWarning, match="cd.wav"):
        a = StereoWavAudio(tmp_path / "cd.wav")
    whole = resample_poly(x.astype(np.float64), 160, 441, axis=0).T
    y = a.read(2.0, 3.0)
    np.testing.assert_allclose(y, whole[:, 2 * SR:3 * SR], atol=1e-5)
    assert a.read().shape == (2, 6 * SR)


def test_load_dispatches_session_folder_to_corpus(tmp_path, monkeypatch):
    (tmp_path / "meta.json").write_text("{}")
    called = {}

    def read_session(path, **kw):
        called["path"] = path
        return Dialogue(meta=DialogueMeta(id="own"), duration=1.0, va=([], []))

    monkeypatch.setitem(sys.modules, "haru_sim.dialogue.corpus", types.SimpleNamespace(read_session=read_session))
    assert load(tmp_path).id == "own" and called["path"] == tmp_path


def test_unknown_format_lists_the_supported_ones(tmp_path):
    p = tmp_path / "notes.xyz"
    p.write_text("hello")
    with pytest.raises(RecordingError, match="notes.xyz.*supported formats.*TextGrid"):
        load(p)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="supported formats"):
        load(tmp_path / "empty")


def test_stereo_wav_without_annotation_uses_silero(tmp_path):
    sf.write(tmp_path / "quiet.wav", np.zeros((SR * 2, 2), np.float32), SR, subtype="PCM_16")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = load(tmp_path / "quiet.wav")
    assert d.meta.extra["va_source"] == "silero"
    assert len(d.va[0]) == 0 and len(d.va[1]) == 0


def test_noxi_folder_with_videos_gets_face_streams(tmp_path):
    import cv2

    va = ([[0.2, 1.0]], [[1.5, 2.5]])
    x = audio_for(va, duration=3.0)
    sf.write(tmp_path / "expert.close.wav", x[:, 0], SR, subtype="PCM_16")
    sf.write(tmp_path / "novice.close.wav", x[:, 1], SR, subtype="PCM_16")
    for role in ("expert", "novice"):
        vw = cv2.VideoWriter(str(tmp_path / f"{role}.video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 5, (160, 120))
        for _ in range(15):  # 3 s at 5 fps, nobody in view
            vw.write(np.full((120, 160, 3), 128, np.uint8))
        vw.release()
        (tmp_path / f"{role}.audio.transcript.annotation.csv").write_text(
            "\n".join(f"{s};{e};hello" for s, e in va[role == "novice"]) + "\n")
    d = load(tmp_path, face_size=32, face_cache=tmp_path / "cache")
    for f in d.faces:
        assert f.fps == 25 and f.frames.shape == (75, 32, 32, 3) and not f.present.any()
    w = d.window(1.0, 2.0)
    assert w.faces[0].frames.shape[0] == 25


def test_textgrid_without_the_exists_line(tmp_path, va):
    p = write_textgrid(tmp_path / "x.TextGrid", va, DUR)
    p.write_text(p.read_text().replace("tiers? <exists> \n", ""))
    assert_same_segments(load(p).va, va, tol=1e-9)


def test_annotation_beside_a_wav_with_glob_characters_in_its_name(tmp_path, va):
    sf.write(tmp_path / "take[1].wav", audio_for(va), SR, subtype="PCM_16")
    write_eaf(tmp_path / "take[1].eaf", va)
    assert load(tmp_path / "take[1].wav").meta.extra["format"] == "eaf"
    write_vad_list(tmp_path / "take[1].json", va)
    with pytest.raises(RecordingError, match="several annotations share this stem"):
        load(tmp_path / "take[1].wav")


def test_loaded_recording_round_trips_through_the_session_format(tmp_path, va):
    corpus = pytest.importorskip("haru_sim.dialogue.corpus", reason="the session format is not built yet")
    x = audio_for(va)
    sf.write(tmp_path / "st.wav", x, SR, subtype="PCM_16")
    write_vad_list(tmp_path / "st.json", va)
    d = load(tmp_path / "st.wav")
    back = load(corpus.write_session(d, tmp_path / "session"))
    assert_same_frames(d, back)
    np.testing.assert_allclose(back.audio.read(1, 2), d.audio.read(1, 2), atol=1e-4)
