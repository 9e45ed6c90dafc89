"""perception='calibrated': MM-VAP outputs of a fitted quality, simulated from the true future."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.dialogue.model import Dialogue, DialogueMeta
from haru_sim.env import HaruMediationEnv
from haru_sim.env.perception import CalibratedPerception, Episode, OraclePerception
from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import VAP_BLOCK, flat_slice

VAP = flat_slice("vap")


def _hand_dialogue() -> Dialogue:
    # A speaks 0-5 s, silence 5-8 s, B speaks 8-10 s.
    return Dialogue(DialogueMeta(id="hand"), 12.0,
                    (np.array([[0.0, 5.0]]), np.array([[8.0, 10.0]])))


def test_quality_one_reads_the_true_future_like_the_oracle():
    d, ep = _hand_dialogue(), Episode(_hand_dialogue(), 4.0, 5.0)
    cal, oracle = CalibratedPerception("quality_1.0"), OraclePerception()
    cal.reset(ep, np.random.default_rng(0))
    oracle.reset(Episode(d, 4.0, 5.0), np.random.default_rng(0))
    va = VAP_BLOCK.slice("va_prob")
    np.testing.assert_allclose(cal.rows[:, va], oracle.rows[:, va], atol=1e-6)
    for stem in ("p_now", "p_future"):
        s = VAP_BLOCK.slice(stem)
        np.testing.assert_allclose(cal.rows[:, s], oracle.rows[:, s], atol=1e-5)


def test_chance_quality_is_uninformative_and_rows_are_seeded():
    ep = Episode(_hand_dialogue(), 0.0, 10.0)
    p = CalibratedPerception("quality_0.0")
    p.reset(ep, np.random.default_rng(1))
    one = p.rows.copy()
    p.reset(ep, np.random.default_rng(1))
    np.testing.assert_array_equal(one, p.rows)
    fut = one[:, VAP_BLOCK.slice("p_future")]
    assert abs(float(fut[:250, 0].mean()) - 0.5) < 0.1  # A speaking: chance says nothing


def test_the_env_runs_calibrated_perception_in_both_modes(tiny_corpus, tiny_annotations):
    base = {"corpus": str(tiny_corpus.root), "annotations": str(tiny_annotations),
            "episode_seconds": 4.0, "dialogue_id": "tiny-0", "perception": "calibrated",
            "calibration": "noxi_talknet"}
    for response in ("open_loop", "closed_loop"):
        env = HaruMediationEnv(**base, response=response)
        obs, _ = env.reset(seed=3)
        trace = [obs[VAP]]
        for _ in range(20):
            obs, *_ = env.step(env.action_space.sample())
            trace.append(obs[VAP])
        env.reset(seed=3)
        again = [env.task.flat_observation()[VAP]]
        np.testing.assert_array_equal(trace[0], again[0])
        assert np.all((np.array(trace) >= 0) & (np.array(trace) <= 1))


def test_calibrated_needs_a_known_point():
    with pytest.raises(ConfigError, match="needs calibration"):
        HaruMediationEnv(perception="calibrated")
    with pytest.raises(ConfigError, match="no calibrated point 'nope'"):
        CalibratedPerception("nope")


def test_the_ladder_is_reachable_from_the_env_config(tiny_corpus, tiny_annotations):
    """``calibration: ladder:<q>`` runs the ladder at any quality; ladder:1 is quality_1.0."""
    ep = Episode(_hand_dialogue(), 2.0, 6.0)
    one, shipped = CalibratedPerception("ladder:1"), CalibratedPerception("quality_1.0")
    one.reset(ep, np.random.default_rng(4))
    shipped.reset(ep, np.random.default_rng(4))
    np.testing.assert_array_equal(one.rows, shipped.rows)
    mid = CalibratedPerception("ladder:0.65")
    mid.reset(ep, np.random.default_rng(4))
    assert not np.array_equal(mid.rows, one.rows)
    env = HaruMediationEnv(corpus=str(tiny_corpus.root), annotations=str(tiny_annotations),
                           episode_seconds=4.0, dialogue_id="tiny-0", perception="calibrated",
                           calibration="ladder:0.65")
    obs, _ = env.reset(seed=0)
    assert np.all((obs[VAP] >= 0) & (obs[VAP] <= 1))
    with pytest.raises(ConfigError, match="ladder:2.*must be a number in"):
        HaruMediationEnv(corpus=str(tiny_corpus.root), annotations=str(tiny_annotations),
                         episode_seconds=4.0, dialogue_id="tiny-0", perception="calibrated",
                         calibration="ladder:2")
