"""What an episode depends on, named (:class:`EpisodeSpec`) and resolved once (:class:`ResolvedSpec`).

An :class:`EpisodeSpec` is what a user asks for: the agent (preset name or path, plus parameter
overrides), the environment preset and its overrides, the corpus, split, dialogue and seed.
:func:`resolve` reads the agent preset once and fixes everything the runner, the results key
and the video need: the policy's validated config, the preset's ``env:`` block, the
environment keywords, the hash of the policy's code and the key. A resolved spec is frozen
and picklable, so a process pool receives it as it is and parses nothing again.

Environment keywords are layered: the env preset <- ``env_overrides`` (the user's ``--set``)
<- the agent preset's own ``env:`` block (so the oracle always runs on ``perception="oracle"``)
<- the fixed spaces the runner needs.

A ready :class:`~haru_sim.policies.base.Policy` object (a trained model, a test's hand-made
policy) has no preset: :func:`resolve` with ``policy=`` names it by the spec's ``agent`` and
keys it by its class's code.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import sys
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.scoring import SCORING_VERSION
from haru_sim.policies.base import Policy, load_agent, policy_entry

# The runner talks to the env in these modes; nobody may override them.
FIXED_ENV: dict[str, str] = {"obs_mode": "dict", "action_mode": "multidiscrete"}
# Set by the spec itself (``preset``, ``dialogue_id``), never by an override.
_SPEC_ENV = ("preset", "dialogue_id")


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode as asked for: agent, dialogue, seed and the environment settings."""

    agent: str
    dialogue_id: str
    seed: int = 0
    preset: str = "default"
    corpus: str | None = None
    split: str = "test"
    env_overrides: dict[str, Any] = field(default_factory=dict)
    agent_params: dict[str, Any] = field(default_factory=dict)
    tag: str = ""  # a label for sweep points; "" in plain evaluations
    #: Where the window starts in the dialogue (seconds); None: drawn by the env from the
    #: seed (see haru_sim.evaluation.windows).
    start_s: float | None = None

    def resolve(self, policy: Policy | None = None) -> ResolvedSpec:
        return resolve(self, policy=policy)

    def key(self) -> str:
        """The results key (see :attr:`ResolvedSpec.key`); resolves the spec, so callers that
        need more than the key should hold the :class:`ResolvedSpec` instead."""
        return resolve(self).key


@dataclass(frozen=True)
class ResolvedAgent:
    """An agent preset read once: its registered policy, validated config and ``env:`` block."""

    name: str
    policy: str  # the registered policy name; "" for a ready policy object
    config: Any  # the policy's config dataclass; None for a ready policy object
    env: tuple[tuple[str, Any], ...]  # the preset's env block, as sorted items
    code_hash: str

    @property
    def env_block(self) -> dict[str, Any]:
        return dict(self.env)

    def build(self) -> Policy:
        """A fresh policy (each episode gets its own, with its own copy of the config)."""
        if not self.policy:
            raise ConfigError(f"agent {self.name!r} is a ready policy object; pass it as policy=")
        pol = policy_entry(self.policy).cls(copy.deepcopy(self.config))
        pol.name = self.name
        return pol


@dataclass(frozen=True)
class ResolvedSpec:
    """An :class:`EpisodeSpec` with its agent read and its environment keywords fixed."""

    spec: EpisodeSpec
    agent: ResolvedAgent
    env: tuple[tuple[str, Any], ...]  # the environment keywords, as sorted items
    key: str
    policy_seed: int

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The keywords of ``gymnasium.make(ENV_ID, ...)`` (a fresh dict)."""
        return copy.deepcopy(dict(self.env))

    @property
    def dialogue_id(self) -> str:
        return self.spec.dialogue_id

    @property
    def seed(self) -> int:
        return self.spec.seed

    @property
    def label(self) -> str:
        """Who ran on what, for messages: ``mmvap on tiny-0 (seed 0)``, ``... (seed 0, from
        60 s)`` when the spec fixes the window."""
        where = "" if self.spec.start_s is None else f", from {self.spec.start_s:g} s"
        return f"{self.agent.name} on {self.spec.dialogue_id} (seed {self.spec.seed}{where})"


def env_kwargs(spec: EpisodeSpec, agent_env: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The environment keywords of ``spec`` (see the module docstring for the layering)."""
    kw: dict[str, Any] = {"preset": spec.preset, "split": spec.split,
                          "dialogue_id": spec.dialogue_id}
    if spec.corpus is not None:
        kw["corpus"] = spec.corpus
    bad = sorted(set(spec.env_overrides) & {*_SPEC_ENV, *FIXED_ENV})
    if bad:
        raise ConfigError(f"environment override(s) {bad} are set by the evaluation itself")
    kw.update(spec.env_overrides)
    kw.update(agent_env or {})
    kw.update(FIXED_ENV)
    return kw


def policy_seed(spec: EpisodeSpec) -> int:
    """The policy's seed: the episode seed mixed with the dialogue id, so a random policy does
    not replay the same action sequence on every dialogue (which would correlate them)."""
    return int(np.random.SeedSequence([spec.seed, zlib.crc32(spec.dialogue_id.encode())])
               .generate_state(1)[0])


def class_code_hash(cls: type) -> str:
    """Hash of the source files of ``cls`` and its bases inside haru_sim: editing a policy's
    code changes the key of its episodes, so a resumed run redoes them."""
    return _code_hash(tuple(c.__module__ for c in cls.__mro__))


@functools.cache
def _code_hash(modules: tuple[str, ...]) -> str:
    h = hashlib.sha1()
    for name in modules:
        module = sys.modules.get(name)
        path = getattr(module, "__file__", None)
        if path and name.startswith("haru_sim."):
            h.update(Path(path).read_bytes())
    return h.hexdigest()[:12]


def _items(d: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted(copy.deepcopy(dict(d)).items()))


def resolve_agent(agent: str, params: Mapping[str, Any] | None = None) -> ResolvedAgent:
    """Read agent preset ``agent`` (name, path or bare policy) with ``params`` overrides."""
    preset = load_agent(agent).with_params(**dict(params or {}))
    config = preset.config()
    return ResolvedAgent(name=preset.name, policy=preset.policy, config=config,
                         env=_items(preset.env),
                         code_hash=class_code_hash(policy_entry(preset.policy).cls))


def ready_agent(policy: Policy, name: str) -> ResolvedAgent:
    """A ready policy object as an agent: no preset, no env block, keyed by its class's code."""
    return ResolvedAgent(name=getattr(policy, "name", None) or name, policy="", config=None,
                         env=(), code_hash=class_code_hash(type(policy)))


def resolve(spec: EpisodeSpec | ResolvedSpec, *, policy: Policy | None = None,
            agent: ResolvedAgent | None = None) -> ResolvedSpec:
    """``spec`` resolved (a resolved spec is returned as it is, unless ``policy`` is given).

    ``agent`` reuses an agent already read (see :class:`SpecResolver`)."""
    if isinstance(spec, ResolvedSpec):
        if policy is None:
            return spec
        spec = spec.spec
    if policy is not None:
        agent = ready_agent(policy, spec.agent)
    elif agent is None:
        agent = resolve_agent(spec.agent, spec.agent_params)
    kwargs = env_kwargs(spec, agent.env_block)
    return ResolvedSpec(spec=spec, agent=agent, env=_items(kwargs), key=_key(spec, agent),
                        policy_seed=policy_seed(spec))


def _key(spec: EpisodeSpec, agent: ResolvedAgent) -> str:
    """A stable identity: the agent's resolved parameters, the source of its policy class
    (and its bases) and the scores' definition (``SCORING_VERSION``) are part of it, so editing
    a preset, the policy's code or what a score means makes a resumed run redo those episodes
    instead of reusing stale ones. Changes to the environment's code are not: use a fresh
    output folder after those."""
    config = asdict(agent.config) if dataclasses.is_dataclass(agent.config) else None
    ident = {**asdict(spec), "agent_policy": agent.policy or agent.name, "agent_config": config,
             "agent_env": agent.env_block, "policy_code": agent.code_hash,
             "scoring_version": SCORING_VERSION}
    if spec.start_s is None:  # a drawn window: the key of the releases before start_s
        del ident["start_s"]
    blob = json.dumps(ident, sort_keys=True, default=str)
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


class SpecResolver:
    """Resolves many specs, reading each (agent, params) preset once."""

    def __init__(self) -> None:
        self._agents: dict[str, ResolvedAgent] = {}

    def agent(self, name: str, params: Mapping[str, Any] | None = None) -> ResolvedAgent:
        ident = json.dumps([name, dict(params or {})], sort_keys=True, default=str)
        if ident not in self._agents:
            self._agents[ident] = resolve_agent(name, params)
        return self._agents[ident]

    def __call__(self, spec: EpisodeSpec | ResolvedSpec) -> ResolvedSpec:
        if isinstance(spec, ResolvedSpec):
            return spec
        return resolve(spec, agent=self.agent(spec.agent, spec.agent_params))

    def all(self, specs: Iterable[EpisodeSpec | ResolvedSpec]) -> list[ResolvedSpec]:
        return [self(s) for s in specs]
