"""The one episode runner and the spec resolved once: stepping, a ready policy, on_step, keys."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.evaluation import spec as spec_module
from haru_sim.evaluation.evaluate import run_specs
from haru_sim.evaluation.runner import EpisodeRunner, Step, run_episode
from haru_sim.evaluation.spec import EpisodeSpec, ResolvedSpec, SpecResolver, resolve


class LookAtB:
    """A policy with no preset: always looks at B and never intervenes."""

    name = "look_b"

    def __init__(self):
        self.resets: list[int | None] = []

    def reset(self, seed=None) -> None:
        self.resets.append(seed)

    def act(self, obs, info):
        return np.array([1, 0])


def _spec(corpus3, agent="reactive", **kw) -> EpisodeSpec:
    return EpisodeSpec(agent=agent, dialogue_id=corpus3["ids"][0], corpus=corpus3["root"],
                       split="train", env_overrides=dict(corpus3["overrides"]), **kw)


def test_stepping_by_hand_gives_the_record_of_run_episode(corpus3):
    spec = _spec(corpus3, agent="mmvap", seed=2)
    record = run_episode(spec)
    with EpisodeRunner(spec) as runner:
        steps = []
        while not runner.done:
            steps.append(runner.step())
        by_hand = runner.result()
    assert record["steps"] == by_hand["steps"] == len(steps) == 100  # 5 s at 20 Hz
    assert by_hand["scores"] == record["scores"]
    assert by_hand["key"] == record["key"] == spec.key()
    assert [s.index for s in steps] == list(range(100))
    assert steps[-1].done and not any(s.done for s in steps[:-1])
    assert "episode_scores" in steps[-1].info
    with pytest.raises(RuntimeError, match="has ended"):
        runner.step()


def test_on_step_sees_what_the_policy_saw_and_did(corpus3):
    seen: list[Step] = []
    record = run_episode(_spec(corpus3), on_step=seen.append)
    assert len(seen) == record["steps"]
    first = seen[0]
    assert set(first.observation) == {"vap", "interaction", "quality", "robot"}
    assert first.action.shape == (2,) and first.info["time"] == pytest.approx(0.05)
    assert sum(s.reward for s in seen) == pytest.approx(sum(
        sum(s.info["reward_terms"].values()) for s in seen))


def test_a_ready_policy_runs_without_a_preset(corpus3):
    policy = LookAtB()
    spec = _spec(corpus3, agent="look_b", seed=1)
    record = run_episode(spec, policy=policy)
    assert record["agent"] == "look_b" and record["steps"] == 100
    assert policy.resets == [resolve(spec, policy=policy).policy_seed]
    # Looking at B all along: correct exactly where B holds the floor.
    assert 0.0 <= record["scores"]["gaze_correctness"] < 1.0
    assert record["scores"]["interventions"] == 0
    # Its key is its own (the policy class's code), not a preset's.
    assert record["key"] != _spec(corpus3, agent="reactive", seed=1).key()


def test_resolved_spec_is_frozen_picklable_and_keeps_the_layering(corpus3, tmp_path):
    oracle = resolve(_spec(corpus3, agent="oracle"))
    assert oracle.env_kwargs["perception"] == "oracle"  # the agent preset's env block wins
    assert oracle.env_kwargs["obs_mode"] == "dict"  # the runner's fixed spaces win over all
    again = pickle.loads(pickle.dumps(oracle))
    assert again == oracle and again.key == oracle.key
    with pytest.raises(AttributeError):
        oracle.key = "x"  # frozen
    oracle.env_kwargs["perception"] = "live"  # a copy: the resolved spec is unchanged
    assert oracle.env_kwargs["perception"] == "oracle"
    assert resolve(oracle) is oracle
    with pytest.raises(ConfigError, match="set by the evaluation itself"):
        resolve(EpisodeSpec(agent="reactive", dialogue_id="x", env_overrides={"obs_mode": "box"}))


def test_agent_params_and_code_enter_the_key(corpus3):
    base = resolve(_spec(corpus3))
    assert base.key == _spec(corpus3).key()  # stable
    assert resolve(_spec(corpus3, agent_params={"hangover_s": 0.1})).key != base.key
    assert resolve(_spec(corpus3, seed=4)).key != base.key
    assert base.agent.code_hash and base.agent.config.hangover_s == pytest.approx(0.3)


def test_a_resume_reruns_episodes_an_older_scoring_version_scored(corpus3, tmp_path,
                                                                   monkeypatch):
    """The scores' definition is part of the key: records of an older SCORING_VERSION are
    stale, so a resumed run redoes them instead of mixing them into the table."""
    from haru_sim.mediation import scoring

    specs = [_spec(corpus3, seed=s) for s in (0, 1)]
    ran: list[str] = []

    def fake(resolved: ResolvedSpec) -> dict:
        ran.append(resolved.key)
        return {"key": resolved.key, "agent": resolved.agent.name, "scores": {},
                "scoring_version": spec_module.SCORING_VERSION}

    path = tmp_path / "r.jsonl"
    first = run_specs(specs, path, progress=False, episode_fn=fake)
    assert len(ran) == 2 and all(r["scoring_version"] == scoring.SCORING_VERSION for r in first)
    run_specs(specs, path, progress=False, episode_fn=fake)
    assert len(ran) == 2  # same definition: every record reused
    monkeypatch.setattr(spec_module, "SCORING_VERSION", scoring.SCORING_VERSION + 1)
    again = run_specs(specs, path, progress=False, episode_fn=fake)
    assert len(ran) == 4 and set(ran[2:]).isdisjoint(ran[:2])  # re-run under new keys
    assert all(r["scoring_version"] == scoring.SCORING_VERSION + 1 for r in again)


def test_the_record_names_its_scoring_version(corpus3):
    from haru_sim.mediation.scoring import SCORING_VERSION

    record = run_episode(_spec(corpus3))
    assert record["scoring_version"] == SCORING_VERSION


def test_an_agent_preset_is_read_once_per_run(corpus3, tmp_path, monkeypatch):
    calls: list[str] = []
    real = spec_module.load_agent

    def counting(name, *a, **kw):
        calls.append(str(name))
        return real(name, *a, **kw)

    monkeypatch.setattr(spec_module, "load_agent", counting)
    specs = [EpisodeSpec(agent=a, dialogue_id=d, seed=s, corpus=corpus3["root"], split="train",
                         env_overrides=dict(corpus3["overrides"]))
             for a in ("reactive", "mmvap") for d in corpus3["ids"] for s in (0, 1)]
    seen: list[ResolvedSpec] = []

    def fake(resolved: ResolvedSpec) -> dict:
        seen.append(resolved)
        return {"key": resolved.key, "agent": resolved.agent.name, "scores": {}}

    run_specs(specs, tmp_path / "r.jsonl", progress=False, episode_fn=fake)
    assert sorted(calls) == ["mmvap", "reactive"]  # 12 episodes, two presets read
    assert len(seen) == 12 and all(isinstance(s, ResolvedSpec) for s in seen)
    resolver = SpecResolver()
    assert resolver(specs[0]).agent is resolver(specs[1]).agent


def test_unknown_agent_is_a_config_error(corpus3):
    with pytest.raises(ConfigError, match="unknown agent 'nobody'"):
        run_episode(_spec(corpus3, agent="nobody"))
