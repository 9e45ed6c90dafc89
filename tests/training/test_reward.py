"""The reward design (haru_sim/env/reward.py): the defaults are the old reward, the baseline
makes any static gaze worth nothing, the shift term pays moving onto the next speaker in time
(once per transfer), the functions take arrays, and the env prices its steps with them."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.env.config import EnvConfig
from haru_sim.env.reward import (
    EpisodeReward,
    GazeReference,
    RewardWeights,
    false_shift_reward,
    gaze_reward,
    head_motion_reward,
    shift_reward,
    verdict_reward,
)
from haru_sim.mediation.contract import REWARD_TERMS
from haru_sim.mediation.scoring import APPROPRIATE, INAPPROPRIATE, NEITHER, GroundTruth, Verdict

RATE = 20.0


def _truth() -> GroundTruth:
    """A speaks 0-3 s, B 3.5-6 s, A 6.5-9 s, B 9.5-12 s (three floor transfers)."""
    va = np.zeros((int(12 * RATE), 2), np.float32)
    for who, (a, b) in [(0, (0, 3)), (1, (3.5, 6)), (0, (6.5, 9)), (1, (9.5, 12))]:
        va[int(a * RATE):int(b * RATE), who] = 1
    return GroundTruth(va, RATE)


def _run(reward: EpisodeReward, gaze: list[int]) -> np.ndarray:
    out = []
    for k, g in enumerate(gaze):
        terms = dict.fromkeys(REWARD_TERMS, 0.0)
        reward.step(terms, k, g, 0.0)
        out.append(terms["gaze"])
    return np.array(out)


def test_defaults_are_the_old_reward():
    cfg = EnvConfig()
    w = RewardWeights.of(cfg)
    assert (w.gaze_baseline, w.gaze_shift) == (0.0, 0.0)
    truth = _truth()
    r = EpisodeReward.of_config(cfg, truth, truth.n)
    follow = [0 if truth.expected[k, 0] else 1 for k in range(truth.n)]
    gaze = _run(r, follow)
    assert set(gaze.tolist()) <= {0.0, 0.05}  # 0.05 a step at 20 Hz, as before
    np.testing.assert_array_equal(gaze == 0.05, truth.expected[np.arange(truth.n), follow])
    assert verdict_reward(Verdict(INAPPROPRIATE, "collision", 3), w) == ("inappropriate", -1.0)
    assert verdict_reward(Verdict(APPROPRIATE, "addressed_quieter", 3, 0, True), w) == \
        ("appropriate", 1.0)
    assert verdict_reward(Verdict(APPROPRIATE, "addressed_quieter", 3, 0, False), w) is None
    assert verdict_reward(Verdict(NEITHER, "no_opportunity", 3), w) is None
    assert head_motion_reward(2.0, w) == pytest.approx(-0.02)


def test_the_baseline_leaves_nothing_to_farm_by_staying_still():
    truth = _truth()
    w = RewardWeights(gaze_baseline=1.0)
    for still in (0, 1, -1):
        total = _run(EpisodeReward(w, truth, truth.n, 1 / RATE), [still] * truth.n).sum()
        assert total == pytest.approx(0.0, abs=1e-9)
    follow = [int(np.argmax(truth.expected[k])) for k in range(truth.n)]
    assert _run(EpisodeReward(w, truth, truth.n, 1 / RATE), follow).sum() > 3.0


def test_the_shift_term_pays_moving_onto_the_next_speaker_once():
    truth = _truth()
    ref = GazeReference.of_truth(truth)
    onsets = [k for k in range(1, truth.n) if ref.shift_index[k] != ref.shift_index[k - 1]
              and ref.shift_index[k] >= 0]
    assert len(onsets) == 3  # three transfers, each with its timing window
    w = RewardWeights(gaze=0.0, gaze_shift=0.5)
    # Staying on A all along: never an arrival, never paid.
    assert _run(EpisodeReward(w, truth, truth.n, 1 / RATE), [0] * truth.n).sum() == 0.0
    # Moving onto B in the first transfer's window, away and back: paid once.
    k = onsets[0] + 2
    gaze = [0] * k + [1, 0, 1] + [1] * (truth.n - k - 3)
    paid = _run(EpisodeReward(w, truth, truth.n, 1 / RATE), gaze)
    assert paid.sum() == pytest.approx(0.5) and paid[k] == 0.5
    # Arriving too late (1 s after B's onset at 3.5 s) is not paid.
    late = int(4.5 * RATE)
    gaze = [0] * late + [1] * (truth.n - late)
    assert ref.shift_index[late] == -1
    assert _run(EpisodeReward(w, truth, truth.n, 1 / RATE), gaze)[:int(6 * RATE)].sum() == 0.0


def test_the_functions_take_arrays():
    w = RewardWeights(gaze=2.0, gaze_baseline=0.5, gaze_shift=0.3)
    looked = np.array([-1, 0, 1, 1])
    expected = np.array([[1, 0], [1, 0], [1, 0], [0, 1]], bool)
    baseline = np.tile([0.6, 0.4], (4, 1))
    batch = gaze_reward(looked, expected, baseline, w, 0.05)
    one = [float(gaze_reward(g, e, b, w, 0.05)) for g, e, b in zip(looked, expected, baseline,
                                                                   strict=True)]
    np.testing.assert_allclose(batch, one)
    np.testing.assert_allclose(batch, [0.0, 2 * 0.05 * 0.7, -2 * 0.05 * 0.2, 2 * 0.05 * 0.8])
    np.testing.assert_allclose(shift_reward(np.array([-1, 0, 1]), np.array([0, 0, 0]), w),
                               [0.0, 0.3, 0.0])
    np.testing.assert_allclose(head_motion_reward(np.array([1.0, 0.5]), w), [-0.01, -0.005])
    # The env's per-step (scalar) path prices a step as the array function does.
    truth = _truth()
    r = EpisodeReward(RewardWeights(gaze=2.0, gaze_baseline=0.5), truth, truth.n, 0.05)
    gaze = np.tile([0, 1, -1, 1], truth.n // 4)
    np.testing.assert_allclose(_run(r, list(gaze)), gaze_reward(
        gaze, truth.expected, np.tile(r.ref.baseline, (truth.n, 1)), r.weights, 0.05))


@pytest.mark.parametrize("response", ["open_loop", "closed_loop"])
def test_env_prices_steps_with_the_designed_reward(corpus, response):
    import gymnasium as gym

    import haru_sim  # noqa: F401

    kw = dict(corpus=str(corpus), perception="oracle", episode_seconds=10.0, physics="kinematic",
              motor_rate_hz=20.0, response=response, reward_gaze_baseline=1.0,
              reward_gaze_shift=0.5)
    env = gym.make("haru_sim/Mediation-v0", **kw)
    env.reset(seed=0)
    task = env.unwrapped.task
    total, truncated, shifts = 0.0, False, 0
    while not truncated:  # a static gaze on A, never speaking
        _, reward, _, truncated, info = env.step(np.array([0, 0]))
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        total += info["reward_terms"]["gaze"]
        shifts += info["reward_terms"]["gaze"] > 0.3
    assert task.reward.weights.gaze_baseline == 1.0
    # The gaze reaches A at most once (the move from the home target); the rest is the
    # baseline-relative credit of a still gaze: about nothing.
    assert shifts <= 1 and abs(total - 0.5 * shifts) < 0.1 * task.n * task.dt


def test_the_false_shift_term_prices_what_the_scorer_counts():
    from haru_sim.mediation.scoring import EpisodeTimeline, score_episode

    truth = _truth()
    w = RewardWeights(gaze=0.0, false_shift=-0.5)
    rng = np.random.default_rng(3)
    gaze = [int(g) for g in rng.choice([-1, 0, 1], truth.n, p=[0.1, 0.45, 0.45])]
    paid = _run(EpisodeReward(w, truth, truth.n, 1 / RATE), gaze)
    scores = score_episode(EpisodeTimeline(va=truth.va, gaze=np.array(gaze, np.int8),
                                           interventions=[], frame_rate=RATE), truth=truth)
    expected = -0.5 * scores.false_gaze_shifts_per_min * truth.n / RATE / 60
    assert paid.sum() == pytest.approx(expected) and paid.sum() < -1.0  # jitter costs
    # following the floor holder makes no false shift
    follow = [int(h) if h >= 0 else 0 for h in truth.holder]
    assert _run(EpisodeReward(w, truth, truth.n, 1 / RATE), follow).sum() == 0.0
    np.testing.assert_allclose(
        false_shift_reward(np.array([-1, 0, 1]), np.array([[1, 1], [1, 0], [1, 0]], bool), w),
        [0.0, -0.5, 0.0])
