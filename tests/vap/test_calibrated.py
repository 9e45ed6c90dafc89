"""Calibrated perception (haru_sim.vap.calibrated): the noise model, its fit and its files.

Voice activity is made here: a seeded two-speaker dialogue of turns with shifts, holds and
backchannels, a few minutes long, so every test runs in well under a second or two.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from haru_sim.errors import ConfigError
from haru_sim.vap import calibrated as C
from haru_sim.vap.codebook import labels_from_va
from haru_sim.vap.events import extract_events
from haru_sim.vap.zero_shot import concat_scores, frame_scores, zero_shot_scores

FR = 50


def synthetic_va(seed: int, seconds: float = 240.0) -> np.ndarray:
    """Turns of 1.5-6 s, a 0.3-0.9 s gap after each; half the gaps hand the floor over (shift),
    half are pauses of the same speaker (hold); the listener backchannels (0.3 s) in some turns."""
    rng = np.random.default_rng(seed)
    n = int(seconds * FR)
    va = np.zeros((n, 2), dtype=np.float32)
    t, speaker = int(1.0 * FR), 0
    while t < n - 8 * FR:
        length = int(rng.uniform(1.5, 6.0) * FR)
        va[t : t + length, speaker] = 1
        if length > 4 * FR and rng.random() < 0.6:  # a backchannel in the middle of a long turn
            on = t + int(rng.uniform(1.5, length / FR - 2.2) * FR)
            va[on : on + int(0.3 * FR), 1 - speaker] = 1
        t += length + int(rng.uniform(0.3, 0.9) * FR)
        if rng.random() < 0.5:
            speaker = 1 - speaker
    return va


@pytest.fixture(scope="module")
def calls() -> C.CallSet:
    return C.CallSet.build([synthetic_va(s) for s in range(6)], np.random.default_rng(0))


def pooled(calls: C.CallSet, model: C.NoiseModel) -> dict[str, float]:
    return C.cross_fit_scores(calls, model, "balanced_accuracy")


def test_deterministic_given_seed():
    va = synthetic_va(0, 60)
    a = C.calibrated_outputs(va, C.ladder(0.5), np.random.default_rng(3))
    b = C.calibrated_outputs(va, C.ladder(0.5), np.random.default_rng(3))
    c = C.calibrated_outputs(va, C.ladder(0.5), np.random.default_rng(4))
    for key in ("va_probs", "vap_probs"):
        np.testing.assert_array_equal(a[key], b[key])
        assert a[key].dtype == np.float32
    assert not np.array_equal(a["vap_probs"], c["vap_probs"])
    assert a["vap_probs"].shape == (len(va), 256) and a["va_probs"].shape == (len(va), 2)
    np.testing.assert_allclose(a["vap_probs"].sum(1), 1.0, atol=1e-5)


def test_quality_one_is_the_oracle():
    va = synthetic_va(1, 90)
    out = C.calibrated_outputs(va, C.ladder(1.0), np.random.default_rng(0))
    labels = labels_from_va(va)
    ok = labels >= 0
    oracle = np.zeros((len(va), 256), dtype=np.float32)
    oracle[np.flatnonzero(ok), labels[ok]] = 1.0
    np.testing.assert_array_equal(out["vap_probs"][ok], oracle[ok])
    np.testing.assert_array_equal(out["va_probs"], va)
    # ... and so the oracle's zero-shot event scores, region by region.
    events = extract_events(va)
    ours = zero_shot_scores(torch.from_numpy(out["vap_probs"]), events)
    ref = zero_shot_scores(torch.from_numpy(oracle), events)
    for name in ("S/H", "S-pred", "BC-pred"):
        assert len(ref[name]) > 0
        np.testing.assert_allclose(ours[name].scores, ref[name].scores, atol=1e-6)


def test_fast_scores_equal_the_256_state_path(calls):
    model = C.ladder(0.6)
    va, draw = calls.va[0], calls.draws[0]
    probs = C.bin_probabilities(va, model, draw)
    fast = C.frame_scores_from_bins(probs)
    ref = frame_scores(torch.from_numpy(C.states_from_bins(probs)))
    for key in ("p_now", "p_future", "p_bc", "p_silence"):
        np.testing.assert_allclose(fast[key], ref[key], atol=1e-6)
    # The pooled region scores match the project's zero-shot code too.
    per_frame = {k: v for k, v in ref.items()}
    want = concat_scores([zero_shot_scores(per_frame, calls.events[0])])
    got = calls.per_call_scores(model)[0]
    for name in C.FIT_EVENTS:
        np.testing.assert_allclose(got[name].scores, want[name].scores, atol=1e-6)


def test_quality_zero_is_chance(calls):
    scores = pooled(calls, C.ladder(0.0))
    for name in ("S/H", "S-pred", "BC-pred"):
        assert abs(scores[name] - 0.5) < 0.03, (name, scores)


def test_scores_rise_with_quality(calls):
    qualities = [0.0, 0.3, 0.5, 0.7, 0.9, 1.0]
    table = [C.cross_fit_scores(calls, C.ladder(q), "f1_weighted", ["S/H", "S-pred"]) for q in qualities]
    for name in ("S/H", "S-pred"):
        values = [row[name] for row in table]
        assert all(b >= a - 0.02 for a, b in zip(values, values[1:], strict=False)), (name, values)
        assert values[-1] - values[0] > 0.4, (name, values)


def test_no_lead_time_no_shift_prediction(calls):
    blind = C.NoiseModel(lead_time=0.0, noise_sd=1.0)
    seeing = C.NoiseModel(lead_time=2.0, noise_sd=1.0)
    assert abs(pooled(calls, blind)["S-pred"] - 0.5) < 0.08
    assert pooled(calls, seeing)["S-pred"] > 0.9


def test_lead_time_reads_no_further_than_the_lead():
    va = synthetic_va(2, 60)
    model = C.NoiseModel(lead_time=0.5, noise_sd=2.0, blur_time=0.1, call_sd=0.5, confusion=0.1)
    t = 1500
    changed = va.copy()
    changed[t + 1 + 25 :] = 1 - changed[t + 1 + 25 :]  # rewrite everything beyond t + lead
    for seed in range(6):  # calls of better and worse quality draws (z of both signs)
        draw = C.NoiseDraw.draw(len(va), np.random.default_rng(seed))
        a = C.bin_probabilities(va, model, draw)
        b = C.bin_probabilities(changed, model, draw)
        np.testing.assert_array_equal(a[: t + 1], b[: t + 1])
        assert not np.array_equal(a[t + 1 :], b[t + 1 :])


def test_point_json_round_trip(tmp_path):
    target = C.get_target("noxi_talknet")
    point = C.CalibratedPoint(name="x", model=C.ladder(0.4), quality=0.4, target=target.scores,
                              source=target.source, achieved_val={"S/H": 0.9}, thresholds={"S/H": 0.5})
    path = point.save(tmp_path / "x.json")
    back = C.CalibratedPoint.load(path)
    assert back == point
    assert C.load_point("x", tmp_path) == point
    data = json.loads(path.read_text())
    data["model"]["bogus"] = 1
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="bogus"):
        C.CalibratedPoint.load(path)


def test_shipped_points_load_and_name_their_source():
    names = sorted(p.stem for p in C.CALIBRATED_DIR.glob("*.json"))
    assert set(C.target_names()) <= set(names)
    assert {f"quality_{q:.1f}" for q in C.LADDER_QUALITIES} <= set(names)
    for name in names:
        point = C.load_point(name)
        assert point.source
        assert set(point.achieved_val) >= {"S/H", "S-pred"}
        assert set(point.balanced_accuracy_val) >= {"S/H", "S-pred"}
    # The stored ladder ends where the noise model says: chance at 0, the oracle at 1 (S/H all but perfect).
    assert all(abs(v - 0.5) < 0.01 for v in C.load_point("quality_0.0").balanced_accuracy_val.values())
    assert C.load_point("quality_1.0").achieved_val["S/H"] > 0.999
    for name in C.target_names():
        point = C.load_point(name)
        assert "paper" in point.source and point.target == C.get_target(name).scores


def test_unknown_target_lists_the_valid_ones():
    with pytest.raises(ConfigError) as err:
        C.get_target("no_such_backbone")
    for name in C.target_names():
        assert name in str(err.value)
    with pytest.raises(ConfigError, match="noxi_talknet"):
        C.main(["fit", "--target", "no_such_backbone"])
    with pytest.raises(ConfigError, match="present"):
        C.load_point("no_such_point")


def test_bad_knobs_are_config_errors():
    with pytest.raises(ConfigError, match="confusion"):
        C.NoiseModel(confusion=0.7)
    with pytest.raises(ConfigError, match="lead_time"):
        C.NoiseModel(lead_time=-1)
    with pytest.raises(ConfigError, match="quality"):
        C.ladder(1.5)


def test_fit_hits_a_target_on_its_calls(calls):
    target = C.Target("t", {"S/H": 0.8, "S-pred": 0.75}, source="test")
    res = C.fit(target, calls, iters=7, rounds=1)
    for name, want in target.scores.items():
        assert abs(res.achieved[name] - want) < 0.05, (name, res.achieved)


def test_table_command_prints_targets(capsys, tmp_path):
    target = C.get_target("noxij_talknet")
    C.CalibratedPoint(name="noxij_talknet", model=C.ladder(0.6), quality=0.6, target=target.scores,
                      source=target.source, achieved_val={"S/H": 0.851, "S-pred": 0.88}).save(
        tmp_path / "noxij_talknet.json")
    assert C.main(["table", "--dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "noxij_talknet" in out and "0.850" in out and "0.851" in out and "0.010" in out


def test_the_haru_sim_command_runs_calibrate(capsys):
    from haru_sim.cli import main

    assert main(["vap", "calibrate", "list"]) == 0
    out = capsys.readouterr().out
    assert "noxi_talknet" in out and "ladder" in out
    assert main(["vap", "calibrate", "fit", "--target", "nope"]) != 0
    assert "unknown calibration target 'nope'" in capsys.readouterr().err


# ---- the ladder at any quality: calibration "ladder:<q>" ------------------------------------
def test_ladder_text_resolves_to_the_ladder_at_that_quality():
    point = C.resolve_calibration("ladder:0.65")
    assert point.name == "ladder:0.65" and point.quality == 0.65
    assert point.model == C.ladder(0.65)
    assert C.resolve_calibration("ladder:1").model == C.NoiseModel.perfect()
    assert C.parse_ladder("noxi_talknet") is None  # a point's name is no ladder text
    assert C.resolve_calibration("noxi_talknet").name == "noxi_talknet"


@pytest.mark.parametrize("bad", ["ladder:1.5", "ladder:-0.1", "ladder:abc", "ladder:", "ladder:nan"])
def test_bad_ladder_values_are_config_errors_naming_the_option(bad):
    with pytest.raises(ConfigError, match=r"calibration .*ladder's quality must be a number in \[0, 1\]"):
        C.resolve_calibration(bad)
