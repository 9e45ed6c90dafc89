"""The scripted policies act exactly as recorded on a fixed, seeded stream of observations.

The stream (:func:`observation_stream`) is built from piecewise-constant conversation states
(one person speaking, both, silence, robot speaking), with noisy model outputs, face dropout,
noise and latency, so that every rule of the reactive, MM-VAP, oracle and random policies
fires. ``data/scripted_actions.npz`` holds the actions recorded from it; any change in a
policy's behaviour (or in how it reads the observation) shows up here. After an intended change
of behaviour, re-record with::

    .venv/bin/python tests/policies/test_actions_unchanged.py --write
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from haru_sim.mediation.contract import OBS_COLUMNS, SPEAKERS, as_obs_dict

DATA = Path(__file__).resolve().parent / "data" / "scripted_actions.npz"
DT = 0.05
STEPS = 6000  # 300 s at 20 Hz

#: (case name, preset or policy name, parameter overrides, observation mode, info carries time)
CASES: tuple[tuple[str, str, dict, str, bool], ...] = (
    ("reactive", "reactive", {}, "dict", True),
    ("reactive_flat_no_time", "reactive", {"hangover_s": 0.1}, "flat", False),
    ("mmvap", "mmvap", {}, "dict", True),
    ("mmvap_flat", "mmvap", {}, "flat", True),
    ("mmvap_fallback", "mmvap", {"fallback_silence_s": 2.5, "dominance_acquisition_ratio": 1.5,
                                 "gaze_on_addressee_while_prompting": False}, "dict", True),
    ("mmvap_no_time", "mmvap", {"degradation_tau_s": 0.0, "ignore_zero_snr": False}, "flat",
     False),
    ("oracle", "oracle", {}, "dict", True),
    ("random", "random", {"p_intervene": 0.02}, "flat", True),
)


def observation_stream(seed: int = 4, steps: int = STEPS) -> list[np.ndarray]:
    """Flat observations in the contract's column order, deterministic given ``seed``."""
    rng = np.random.default_rng(seed)
    # p_silence joined the contract later: its own generator leaves every other value as it was
    # (so the policies that do not read it act as recorded before).
    silence_rng = np.random.default_rng(seed + 1)
    out: list[np.ndarray] = []
    silence = 0.0
    acq = np.array([0.0, 0.0])
    since = 60.0
    while len(out) < steps:
        n = int(rng.integers(4, 80))
        state = rng.choice(["A", "B", "both", "silence", "silence"])
        robot_speaking = float(state == "silence" and rng.random() < 0.2)
        pred = int(rng.integers(0, 2))  # whom the model expects next
        conf = float(rng.uniform(0.5, 0.85 if state == "silence" else 1.0))
        share_a = float(rng.uniform(0.1, 0.9))  # the last minute's speaking share of A
        bc = rng.random() < 0.2
        faces = rng.random(2) < 0.85
        snr_db = rng.choice([0.0, 5.0, 15.0, 30.0, 60.0], size=2)
        latency = float(rng.choice([0.0, 0.1, 0.3, 0.8]))
        gaze_on = rng.integers(0, 2, size=2) * (rng.random() < 0.7)
        if state != "silence":
            acq[{"A": 0, "B": 1, "both": int(rng.integers(0, 2))}[state]] += 1
        for _ in range(n):
            active = {"A": (1, 0), "B": (0, 1), "both": (1, 1), "silence": (0, 0)}[state]
            va = np.clip(np.array(active, float) * 0.8 + 0.1 + rng.normal(0, 0.08, 2), 0, 1)
            silence = 0.0 if any(active) else min(silence + DT, 10.0)
            p_future = np.array([conf, 1 - conf])[[pred, 1 - pred]]
            p_future = np.clip(p_future + rng.normal(0, 0.05, 2), 0, 1)
            p_future /= p_future.sum()
            p_now = np.clip(0.5 + (va - 0.5) * 0.6 + rng.normal(0, 0.05, 2), 0, 1)
            p_now /= p_now.sum()
            p_bc = np.clip(np.array([0.6, 0.1])[[pred, 1 - pred]] * bc + rng.uniform(0, 0.1, 2),
                           0, 1)
            since = 0.0 if robot_speaking and since > 5 else min(since + DT, 60.0)
            a_share = float(np.clip(share_a + rng.normal(0, 0.01), 0, 1))
            share = (a_share, 1 - a_share)
            minutes = max(len(out) * DT / 60.0, 1 / 60)
            rates = np.minimum(acq / minutes, 60.0)
            faces_now = faces & (rng.random(2) < 0.95)
            joints = rng.uniform(-1, 1, 4)
            target = np.eye(3)[int(rng.integers(0, 3))]
            # Silences the model is less sure someone ends look quieter (some below 0.5).
            p_silence = (2.0 * (0.85 - conf) + 0.2 if state == "silence" else 0.05)
            p_silence = float(np.clip(p_silence + silence_rng.normal(0, 0.1), 0, 1))
            values = {"current_mutual_silence_s": silence, "overlaps_per_min": rng.uniform(0, 3),
                      "p_silence": p_silence,
                      "seconds_since_last_intervention": since, "robot_speaking": robot_speaking,
                      "perception_latency_s": latency, "base_yaw": joints[0],
                      "neck_tilt": joints[1], "pupil_horizontal": joints[2],
                      "pupil_vertical": joints[3], "gaze_target_A": target[0],
                      "gaze_target_B": target[1], "gaze_target_group": target[2]}
            for s, who in enumerate(SPEAKERS):
                values |= {f"va_prob_{who}": va[s], f"p_now_{who}": p_now[s],
                           f"p_future_{who}": p_future[s], f"p_bc_{who}": p_bc[s],
                           f"speaking_share_{who}": share[s],
                           f"floor_acquisitions_per_min_{who}": rates[s],
                           f"face_visible_{who}": float(faces_now[s]),
                           f"audio_snr_{who}_db_60": snr_db[s] / 60.0,
                           f"gaze_on_{who}": float(gaze_on[s])}
            out.append(np.array([values[c] for c in OBS_COLUMNS], np.float32))
    return out[:steps]


def record(case: tuple[str, str, dict, str, bool]) -> np.ndarray:
    from haru_sim.policies import make_policy

    _, agent, overrides, mode, with_time = case
    policy = make_policy(agent, **overrides)
    policy.reset(3)
    acts = []
    for i, flat in enumerate(observation_stream()):
        obs = as_obs_dict(flat) if mode == "dict" else flat
        info = {"time": i * DT} if with_time else {}
        acts.append(np.asarray(policy.act(obs, info), np.int64))
    return np.array(acts)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_actions_match_the_recording(case):
    expected = np.load(DATA)[case[0]]
    got = record(case)
    mismatch = np.flatnonzero((got != expected).any(axis=1))
    assert not len(mismatch), (f"{case[0]}: {len(mismatch)} steps differ, first at step "
                               f"{mismatch[:5].tolist()}: {got[mismatch[:5]].tolist()} vs "
                               f"{expected[mismatch[:5]].tolist()}")


def test_the_stream_exercises_the_rules():
    """A recording that never gazes or intervenes would compare nothing."""
    data = np.load(DATA)
    for name in ("reactive", "mmvap", "mmvap_fallback", "oracle", "random"):
        acts = data[name]
        assert set(np.unique(acts[:, 0])) == {0, 1, 2}, name
        assert {1, 2} <= set(np.unique(acts[:, 1])), name
    assert (data["mmvap"] != data["reactive"]).any()
    assert (data["mmvap_fallback"] != data["mmvap"]).any()


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit(__doc__)
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **{c[0]: record(c) for c in CASES})
    print(f"wrote {DATA}")
