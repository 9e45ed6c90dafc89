"""The episode loop, written once: a policy on one dialogue window, step by step.

:class:`EpisodeRunner` builds ``haru_sim/Mediation-v0`` (``gymnasium.make``) with the
keywords of a :class:`~haru_sim.evaluation.spec.ResolvedSpec` (the Dict observation and the
multidiscrete action), resets it with the spec's seed and the policy with the spec's policy
seed, and advances one control step per :meth:`~EpisodeRunner.step`, so a video can draw
frames between steps. :func:`run_episode` runs one to the end and returns the JSON-ready
record the evaluation writes, whose ``"scores"`` is the last step's ``info["episode_scores"]``::

    record = run_episode(EpisodeSpec(agent="mmvap", dialogue_id="synth-0003"))
    record = run_episode(spec, policy=my_policy)            # a ready Policy, no preset
    record = run_episode(spec, on_step=lambda s: print(s.index, s.action))

    with EpisodeRunner(spec) as runner:                     # one step at a time
        while not runner.done:
            step = runner.step()

Evaluate, sweep, the videos and RL evaluation all run episodes through this module.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.evaluation.spec import (
    EpisodeSpec,
    ResolvedSpec,
    policy_seed,
    resolve,
)
from haru_sim.mediation.contract import ENV_ID
from haru_sim.mediation.scoring import SCORING_VERSION
from haru_sim.policies.base import Policy

__all__ = ["EpisodeRunner", "EpisodeSpec", "ResolvedSpec", "Step", "dialogue_ids", "make_env",
           "policy_seed", "run_episode"]


@dataclass(frozen=True)
class Step:
    """One control step: what the policy saw, what it did, and what the env answered."""

    index: int  # 0-based control step
    observation: Mapping[str, np.ndarray]  # the observation the policy acted on
    action: np.ndarray  # (gaze target, intervention)
    reward: float
    info: Mapping[str, Any]  # the env's info after the step
    done: bool  # the window has ended (info holds episode_scores)


OnStep = Callable[[Step], None]


def make_env(spec: EpisodeSpec | ResolvedSpec, render_mode: str | None = None):
    """The episode's environment, through Gymnasium's registry."""
    import gymnasium as gym

    import haru_sim.env  # noqa: F401  (registers ENV_ID)

    kwargs = resolve(spec).env_kwargs
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    return gym.make(ENV_ID, disable_env_checker=True, **kwargs)


class EpisodeRunner:
    """One policy on one dialogue window, stepped one control step at a time.

    ``spec`` is an :class:`EpisodeSpec` (resolved here) or a :class:`ResolvedSpec`; ``policy``
    a ready :class:`~haru_sim.policies.base.Policy` that replaces the spec's agent (it runs
    with the environment as the spec gives it, without a preset's ``env:`` block).
    ``start_s`` fixes the window start in the recording (None: the spec's ``start_s``; if
    that is None too, drawn by the env from the seed).
    """

    def __init__(self, spec: EpisodeSpec | ResolvedSpec, *, policy: Policy | None = None,
                 start_s: float | None = None):
        self.spec = resolve(spec, policy=policy)
        self.policy = policy if policy is not None else self.spec.agent.build()
        self.name = self.spec.agent.name
        self.env = make_env(self.spec)
        self._t0 = time.perf_counter()
        if start_s is None:
            start_s = self.spec.spec.start_s
        try:
            options = {} if start_s is None else {"start_s": float(start_s)}
            self.obs, self.info = self.env.reset(seed=self.spec.seed, options=options)
            self.policy.reset(self.spec.policy_seed)
        except BaseException:
            self.env.close()
            raise
        self.steps = 0
        self.final_info: Mapping[str, Any] | None = None

    # -- the loop ----------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.final_info is not None

    def step(self) -> Step:
        """The policy acts on the current observation; the environment advances one step."""
        if self.done:
            raise RuntimeError(f"{self.spec.label}: the episode has ended")
        seen = self.obs
        action = np.asarray(self.policy.act(seen, self.info)).reshape(-1)
        self.obs, reward, terminated, truncated, self.info = self.env.step(action)
        step = Step(self.steps, seen, action, float(reward), self.info, terminated or truncated)
        self.steps += 1
        if step.done:
            self.final_info = self.info
        return step

    def run(self, on_step: OnStep | None = None) -> dict[str, Any]:
        """Step to the end of the window; the record (see :meth:`result`)."""
        while not self.done:
            s = self.step()
            if on_step is not None:
                on_step(s)
        return self.result()

    # -- what it gives -----------------------------------------------------------------------
    @property
    def episode(self):
        """The environment's current episode (``dialogue``, ``start_s``, ``duration_s``)."""
        return self.env.unwrapped.episode

    @property
    def control_hz(self) -> float:
        return float(self.env.metadata["render_fps"])  # one rendered frame per control step

    def scores(self) -> dict[str, Any]:
        """The episode's scores (the last step's ``info["episode_scores"]``)."""
        if not self.done:
            raise RuntimeError(f"{self.spec.label}: the episode has not ended")
        scores = self.final_info.get("episode_scores")
        if scores is None:
            raise ConfigError(f"the environment gave no episode_scores at the end of "
                              f"{self.spec.dialogue_id}")
        return _jsonable(scores)

    def result(self) -> dict[str, Any]:
        """The JSON-ready record the evaluation writes for this episode."""
        spec = self.spec.spec
        return {"key": self.spec.key, "agent": self.name, "dialogue_id": spec.dialogue_id,
                "seed": spec.seed, "start_s": self.episode.start_s, "tag": spec.tag,
                "agent_params": spec.agent_params,
                "env_overrides": spec.env_overrides, "steps": self.steps,
                # closed_loop (the people respond to the robot) or open_loop
                "response": self.env.unwrapped.config.response,
                "wall_s": round(time.perf_counter() - self._t0, 3),
                # the scores' definition they were computed by (also part of the key)
                "scoring_version": SCORING_VERSION, "scores": self.scores()}

    def close(self) -> None:
        self.env.close()

    def __enter__(self) -> EpisodeRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_episode(spec: EpisodeSpec | ResolvedSpec, *, policy: Policy | None = None,
                on_step: OnStep | None = None) -> dict[str, Any]:
    """Run ``spec`` (with ``policy`` instead of its agent, when given) to the end of its
    window; the JSON-ready record with the scores. ``on_step`` sees every :class:`Step`."""
    with EpisodeRunner(spec, policy=policy) as runner:
        return runner.run(on_step)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "item") and callable(x.item):  # numpy scalars
        return x.item()
    return x


def dialogue_ids(preset: str = "default", corpus: str | None = None, split: str = "test",
                 env_overrides: dict[str, Any] | None = None) -> list[str]:
    """The dialogue ids an evaluation runs over: those the environment would draw from (the
    corpus split, or the Switchboard calls for ``swb:val`` / ``swb:train``)."""
    import gymnasium as gym

    import haru_sim.env  # noqa: F401  (registers ENV_ID)

    kw: dict[str, Any] = {**(env_overrides or {}), "split": split}
    if corpus is not None:
        kw["corpus"] = corpus
    env = gym.make(ENV_ID, disable_env_checker=True, preset=preset, **kw)
    try:
        return list(env.unwrapped.dialogue_ids)
    finally:
        env.close()

