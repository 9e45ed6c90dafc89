"""The synthetic generator: determinism, planted events consistent with voice activity, cues."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from haru_sim.dialogue.synth import CueConfig, SynthConfig, TimingConfig, sample_timeline
from haru_sim.dialogue.synth.cues import final_f0_ratio, shape_intonation
from haru_sim.dialogue.synth.generator import synthesize_dialogue
from haru_sim.dialogue.synth.speech import VOICE_A, VOICE_B, synthesize
from haru_sim.errors import ConfigError

SMALL = SynthConfig(dialogue_minutes=0.75)


@pytest.fixture(scope="module")
def dialogue():
    return synthesize_dialogue(SMALL, seed=3, id="t3")


def test_same_seed_same_bytes_and_annotations(dialogue):
    again = synthesize_dialogue(SMALL, seed=3, id="t3")
    assert np.array_equal(dialogue.audio.samples, again.audio.samples)
    assert all(np.array_equal(a, b) for a, b in zip(dialogue.va, again.va, strict=False))
    assert dialogue.events == again.events and dialogue.words == again.words
    for ca, cb in zip(dialogue.cues, again.cues, strict=False):
        assert all(np.array_equal(ca[k].values, cb[k].values) for k in ca)


def test_other_seed_differs(dialogue):
    other = synthesize_dialogue(SMALL, seed=4, id="t4")
    assert not np.array_equal(dialogue.va[0][:5], other.va[0][:5])


def test_audio_and_tracks_shapes(dialogue):
    a = dialogue.audio.samples
    assert a.shape == (2, int(round(0.75 * 60 * 16000))) and np.isfinite(a).all()
    for cues in dialogue.cues:
        assert set(cues) == {"mouth_open", "head_pose", "gaze_at_partner"}
        assert cues["head_pose"].columns == ("yaw", "pitch", "roll")
        assert all(c.rate == 25 and len(c.values) == int(0.75 * 60 * 25) for c in cues.values())


def test_voice_activity_has_speech_energy(dialogue):
    a = dialogue.audio.samples
    for k in (0, 1):
        for s, e in dialogue.va[k][:10]:
            seg = a[k, int(s * 16000):int(e * 16000)]
            assert np.sqrt(np.mean(seg**2)) > 0.01


def _onsets(seg):
    return seg[:, 0]


def test_events_consistent_with_voice_activity(dialogue):
    va = dialogue.va
    kinds = {e.kind for e in dialogue.events}
    assert {"shift", "backchannel"} <= kinds
    for e in dialogue.events:
        if e.kind == "shift":
            k = "AB".index(e.speaker)
            on = _onsets(va[k])
            # The next speaker starts speaking at one edge of the transition region, the previous
            # one stops at the other.
            assert np.min(np.abs(on - e.end)) < 1e-6 or np.min(np.abs(on - e.start)) < 1e-6
            ends = va[1 - k][:, 1]
            assert np.min(np.abs(ends - e.start)) < 1e-6 or np.min(np.abs(ends - e.end)) < 1e-6
        elif e.kind == "hold":
            k = "AB".index(e.speaker)
            assert np.min(np.abs(va[k][:, 1] - e.start)) < 1e-6
            assert np.min(np.abs(va[k][:, 0] - e.end)) < 1e-6
            other = va[1 - k]
            assert not np.any((other[:, 0] < e.end) & (other[:, 1] > e.start) & (other[:, 1] - other[:, 0] > 1.0))
        elif e.kind == "backchannel":
            k = "AB".index(e.speaker)
            assert np.min(np.abs(va[k][:, 0] - e.start)) < 1e-6 and e.end - e.start <= 1.0
        elif e.kind == "long_silence":
            for seg in va:
                assert not np.any((seg[:, 0] < e.end - 1e-6) & (seg[:, 1] > e.start + 1e-6))


def test_timing_interruptions_and_dominance():
    rng = np.random.default_rng(0)
    tl = sample_timeline(replace(TimingConfig(), interruption_p=0.3), 600.0, rng)
    inter = [e for e in tl.events if e.kind == "interruption"]
    assert len(inter) > 10
    va = tl.va()
    for e in inter:
        k = "AB".index(e.speaker)
        assert np.min(np.abs(va[k][:, 0] - e.start)) < 1e-6  # interrupter starts at the event
        assert np.min(np.abs(va[1 - k][:, 1] - e.end)) < 1e-6  # the other is cut at its end
    share = []
    for d in (0.5, 0.8):
        tl = sample_timeline(replace(TimingConfig(), dominance=d), 1200.0, np.random.default_rng(1))
        a, b = tl.va()
        share.append(np.sum(a[:, 1] - a[:, 0]) / (np.sum(a[:, 1] - a[:, 0]) + np.sum(b[:, 1] - b[:, 0])))
    assert 0.4 < share[0] < 0.6 and share[1] > share[0] + 0.1


def test_timing_presets():
    """The mediation-rich timing is the one every corpus made before the Switchboard fit has
    (corpora/synth60, the demo's): all its fields, literally, so that those corpora keep their
    meaning when the defaults move."""
    from dataclasses import asdict

    from haru_sim.cli.corpus import TIMING_PRESETS as CLI_PRESETS
    from haru_sim.dialogue.synth.timing import TIMING_PRESETS, timing_preset

    assert CLI_PRESETS == TIMING_PRESETS
    assert timing_preset("switchboard") == TimingConfig()
    assert asdict(timing_preset("mediation_rich")) == {
        "offset_loc": 0.06, "offset_scale": 0.2, "offset_wide_p": 0.69, "offset_wide_loc": -0.41,
        "offset_wide_scale": 0.81, "pause_shape": 1.16, "pause_scale": 0.375, "ipu_mu": -0.1,
        "ipu_sigma": 0.85, "later_ipu_mu": -0.7, "later_ipu_sigma": 0.9, "ipu_min": 0.25,
        "ipu_max": 8.0, "first_ipu_min": 1.05, "ipus_per_turn": 1.7,
        "backchannels_per_hour": 300.0, "bc_mu": -0.89, "bc_sigma": 0.4, "bc_max": 0.9,
        "interruption_p": 0.05, "interruption_overlap": (0.2, 0.6), "long_silence_p": 0.01,
        "long_silence_range": (2.5, 6.0), "question_p": 0.15, "dominance": 0.5,
        "start_silence": 0.5}
    with pytest.raises(ConfigError, match="mediation_rich"):
        timing_preset("fast")


def test_scaled_cues():
    from haru_sim.dialogue.synth.cues import SCALED_CUES, scaled_cues

    assert scaled_cues(1.0) == CueConfig()
    weak = scaled_cues(0.25)
    assert (weak.intonation, weak.inhalation, weak.mouth, weak.gaze, weak.nod) == (
        0.25, 0.125, 0.25, 0.25, 0.25)
    assert weak.tail_s == CueConfig().tail_s  # shapes are not strengths
    assert all(getattr(scaled_cues(0.0), k) == 0.0 for k in SCALED_CUES)
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ConfigError, match="cue strength"):
            scaled_cues(bad)


def test_bad_knobs_are_config_errors():
    with pytest.raises(ConfigError):
        SynthConfig(cues=CueConfig(gaze=1.5)).validate()
    with pytest.raises(ConfigError):
        TimingConfig(dominance=1.2).validate()


@pytest.mark.parametrize("voice", [VOICE_A, VOICE_B])
def test_intonation_cue_changes_final_f0(voice):
    text = "I think we should go to the market tomorrow morning,"
    u = synthesize(text, voice)
    ratios = {}
    for inton in ("falling", "continuing", "rising"):
        r0 = final_f0_ratio(shape_intonation(u.samples, inton, 0.0))
        r1 = final_f0_ratio(shape_intonation(u.samples, inton, 1.0))
        ratios[inton] = (r0, r1)
    fall0, fall1 = ratios["falling"]
    rise0, rise1 = ratios["rising"]
    assert fall1 < fall0 - 0.15 and rise1 > rise0 + 0.2
    # At strength 0 the three kinds are processed the same way: no cue.
    assert abs(ratios["falling"][0] - ratios["rising"][0]) < 0.02


def test_two_voices_differ_in_pitch():
    import pyworld as pw

    text = "we talked about the weather last week"
    f = []
    for v in (VOICE_A, VOICE_B):
        x = synthesize(text, v).samples.astype(np.float64)
        f0, _ = pw.dio(x, 16000, f0_floor=60.0, f0_ceil=500.0)
        f.append(np.median(f0[f0 > 0]))
    assert f[1] > 1.5 * f[0]


def test_nods_and_preturn_mouth(dialogue):
    bcs = [e for e in dialogue.events if e.kind == "backchannel"]
    assert bcs
    for e in bcs[:3]:
        pitch = dialogue.cues["AB".index(e.speaker)]["head_pose"].values[:, 1]
        i = int(e.start * 25)
        assert pitch[i:i + 15].max() > 0.05  # a nod


def test_gaze_and_mouth_before_shifts(dialogue):
    shifts = [e for e in dialogue.events if e.kind == "shift"]
    interrupted = {round(e.end, 6) for e in dialogue.events if e.kind == "interruption"}
    gaze_hits, mouth = [], []
    for e in shifts:
        nxt = "AB".index(e.speaker)
        prev = 1 - nxt
        va_next = dialogue.va[nxt]
        onset = e.end if np.min(np.abs(va_next[:, 0] - e.end)) < 1e-6 else e.start
        prev_end = e.start if onset == e.end else e.end
        if round(prev_end, 6) in interrupted:
            continue
        g = dialogue.cues[prev]["gaze_at_partner"].values[:, 0]
        gaze_hits.append(g[int((prev_end - 0.4) * 25):int(prev_end * 25)].min() == 1.0)
        m = dialogue.cues[nxt]["mouth_open"].values[:, 0]
        mouth.append(m[int(onset * 25) - 2])
    assert np.mean(gaze_hits) > 0.9  # gaze strength 1: the speaker looks up before yielding
    assert np.mean(mouth) > 0.15  # pre-turn mouth opening


def test_inhalation_before_taking_the_turn():
    levels = {}
    for strength in (0.0, 1.0):
        cfg = SynthConfig(dialogue_minutes=0.5, cues=CueConfig(inhalation=strength))
        d = synthesize_dialogue(cfg, seed=5, id="inh")
        a = d.audio.samples
        out = []
        for e in d.events:
            if e.kind != "shift" or e.end - e.start < 0.05:
                continue
            k = "AB".index(e.speaker)
            if np.min(np.abs(d.va[k][:, 0] - e.end)) > 1e-6:
                continue  # an overlap: the onset is e.start
            own = d.va[k]
            lo, hi = e.end - 0.65, e.end - 0.1
            if lo < 0 or np.any((own[:, 0] < hi + 0.05) & (own[:, 1] > lo - 0.05)):
                continue
            seg = a[k, int(lo * 16000):int(hi * 16000)]
            out.append(20 * np.log10(np.sqrt(np.mean(seg**2)) + 1e-12))
        levels[strength] = np.median(out)
    assert levels[0.0] < -60 and levels[1.0] > levels[0.0] + 15
