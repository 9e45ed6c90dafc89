"""Run one policy on one dialogue and return its scores.

An :class:`EpisodeSpec` names everything an episode depends on: the agent (preset name or
path, plus parameter overrides), the environment preset and its overrides, the corpus, split,
dialogue and seed. :func:`run_episode` builds the environment with the Dict observation and
the multidiscrete action, resets it with the seed and the policy with :func:`policy_seed`, steps to the end of the
window and returns a JSON-ready record whose ``"scores"`` is the last step's
``info["episode_scores"]``.

Environment overrides are layered: the env preset <- ``env_overrides`` (the user's
``--set``) <- the agent preset's own ``env:`` block (so the oracle always runs on
``perception="oracle"``) <- the fixed spaces this runner needs.
"""

from __future__ import annotations

import functools
import hashlib
import json
import sys
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.policies.base import load_agent

# The runner talks to the env in these modes; nobody may override them.
_FIXED_ENV = {"obs_mode": "dict", "action_mode": "multidiscrete"}


@dataclass(frozen=True)
class EpisodeSpec:
    agent: str
    dialogue_id: str
    seed: int = 0
    preset: str = "default"
    corpus: str | None = None
    split: str = "test"
    env_overrides: dict[str, Any] = field(default_factory=dict)
    agent_params: dict[str, Any] = field(default_factory=dict)
    tag: str = ""  # a label for sweep points; "" in plain evaluations

    def env_kwargs(self, agent_env: dict[str, Any] | None = None) -> dict[str, Any]:
        kw: dict[str, Any] = {"preset": self.preset, "split": self.split,
                              "dialogue_id": self.dialogue_id}
        if self.corpus is not None:
            kw["corpus"] = self.corpus
        bad = sorted(set(self.env_overrides) & {"preset", "dialogue_id", *_FIXED_ENV})
        if bad:
            raise ConfigError(f"environment override(s) {bad} are set by the evaluation itself")
        kw.update(self.env_overrides)
        kw.update(agent_env or {})
        kw.update(_FIXED_ENV)
        return kw

    def key(self) -> str:
        """A stable identity: the agent's resolved parameters and the source of its policy
        class (and its bases) are part of it, so editing a preset or the policy's code makes a
        resumed run redo that agent's episodes instead of reusing stale ones. Changes to the
        environment's code are not: use a fresh output folder after those."""
        agent = load_agent(self.agent).with_params(**self.agent_params)
        ident = {**asdict(self), "agent_policy": agent.policy,
                 "agent_config": asdict(agent.config()), "agent_env": agent.env,
                 "policy_code": _policy_code_hash(agent.policy)}
        blob = json.dumps(ident, sort_keys=True, default=str)
        return hashlib.sha1(blob.encode()).hexdigest()[:16]


@functools.cache
def _policy_code_hash(policy: str) -> str:
    from haru_sim.policies.base import _REGISTRY

    h = hashlib.sha1()
    for cls in _REGISTRY[policy].cls.__mro__:
        module = sys.modules.get(cls.__module__)
        path = getattr(module, "__file__", None)
        if path and cls.__module__.startswith("haru_sim."):
            h.update(Path(path).read_bytes())
    return h.hexdigest()[:12]


def make_env(spec: EpisodeSpec, agent_env: dict[str, Any] | None = None):
    from haru_sim.env import HaruMediationEnv

    return HaruMediationEnv(**spec.env_kwargs(agent_env))


def policy_seed(spec: EpisodeSpec) -> int:
    """The policy's seed: the episode seed mixed with the dialogue id, so a random policy does
    not replay the same action sequence on every dialogue (which would correlate them)."""
    return int(np.random.SeedSequence([spec.seed, zlib.crc32(spec.dialogue_id.encode())])
               .generate_state(1)[0])


def run_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """Run ``spec`` to the end of its window; a JSON-ready record with the scores."""
    agent = load_agent(spec.agent).with_params(**spec.agent_params)
    policy = agent.build()
    env = make_env(spec, agent.env)
    t0 = time.perf_counter()
    try:
        obs, info = env.reset(seed=spec.seed)
        policy.reset(policy_seed(spec))
        steps = 0
        while True:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
            steps += 1
            if terminated or truncated:
                break
    finally:
        env.close()
    scores = info.get("episode_scores")
    if scores is None:
        raise ConfigError(f"the environment gave no episode_scores at the end of {spec.dialogue_id}")
    return {"key": spec.key(), "agent": agent.name, "dialogue_id": spec.dialogue_id,
            "seed": spec.seed, "tag": spec.tag, "agent_params": spec.agent_params,
            "env_overrides": spec.env_overrides, "steps": steps,
            "wall_s": round(time.perf_counter() - t0, 3), "scores": _jsonable(scores)}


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
    from haru_sim.env import HaruMediationEnv

    kw: dict[str, Any] = {**(env_overrides or {}), "split": split}
    if corpus is not None:
        kw["corpus"] = corpus
    env = HaruMediationEnv(preset=preset, **kw)
    try:
        return list(env.dialogue_ids)
    finally:
        env.close()
