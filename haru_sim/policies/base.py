"""Scripted mediation policies: the protocol, the observation layout and the agent registry.

A policy maps the environment's observation (the Dict variant, or the flat Box, which
:func:`as_obs_dict` splits by the contract's layout) to a ``MultiDiscrete([3, 3])`` action
``(gaze target, intervention)``: gaze 0 = A, 1 = B, 2 = group; intervention 0 = none,
1 = address A, 2 = address B.

Agent presets live in ``agents/<name>.yaml`` (rl-baselines3-zoo style: one file per agent)::

    policy: reactive          # registered policy class
    params:                   # fields of that policy's config dataclass
      hangover_s: 0.3
    env:                      # environment overrides this agent needs (e.g. perception)
      perception: oracle

:func:`make_policy` builds a policy from a preset name, a preset path or a bare policy name,
with keyword overrides of ``params``. Unknown names or parameters raise
:class:`~haru_sim.errors.ConfigError` listing the valid ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.paths import AGENTS_DIR

# Gaze targets and interventions of the multidiscrete action.
GAZE_A, GAZE_B, GAZE_GROUP = 0, 1, 2
NO_INTERVENTION = 0

# The observation contract (box mode = these parts concatenated in this order).
OBS_LAYOUT: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("vap", ("va_prob_A", "va_prob_B", "p_now_A", "p_now_B", "p_future_A", "p_future_B",
             "p_bc_A", "p_bc_B")),
    ("interaction", ("speaking_share_A", "speaking_share_B", "floor_acquisitions_per_min_A",
                     "floor_acquisitions_per_min_B", "current_mutual_silence_s",
                     "overlaps_per_min", "seconds_since_last_intervention", "robot_speaking")),
    ("quality", ("face_visible_A", "face_visible_B", "audio_snr_A_db_60", "audio_snr_B_db_60",
                 "perception_latency_s")),
    ("robot", ("gaze_on_A", "gaze_on_B", "base_yaw", "neck_tilt", "pupil_horizontal",
               "pupil_vertical", "gaze_target_A", "gaze_target_B", "gaze_target_group")),
)
OBS_SIZE = sum(len(names) for _, names in OBS_LAYOUT)


def as_obs_dict(obs: Mapping[str, Any] | np.ndarray) -> dict[str, np.ndarray]:
    """The observation as the contract's dict of float arrays (a flat Box is split)."""
    if isinstance(obs, Mapping):
        missing = [k for k, _ in OBS_LAYOUT if k not in obs]
        if missing:
            raise ConfigError(f"observation lacks {missing}; expected keys {[k for k, _ in OBS_LAYOUT]}")
        out = {}
        for key, names in OBS_LAYOUT:
            v = np.asarray(obs[key], dtype=np.float64).reshape(-1)
            if len(v) != len(names):
                raise ConfigError(f"observation {key!r} has {len(v)} values, expected {len(names)}")
            out[key] = v
        return out
    flat = np.asarray(obs, dtype=np.float64).reshape(-1)
    if len(flat) != OBS_SIZE:
        raise ConfigError(f"flat observation has {len(flat)} values, expected {OBS_SIZE}")
    out, i = {}, 0
    for key, names in OBS_LAYOUT:
        out[key] = flat[i:i + len(names)]
        i += len(names)
    return out


def action(gaze: int, intervention: int = NO_INTERVENTION) -> np.ndarray:
    """The multidiscrete action ``[gaze, intervention]``."""
    return np.array([gaze, intervention], dtype=np.int64)


@runtime_checkable
class Policy(Protocol):
    """What the evaluation runs: reset once per episode, then one action per control step."""

    name: str

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, obs: Mapping[str, Any] | np.ndarray, info: Mapping[str, Any]) -> np.ndarray: ...


class Clock:
    """Episode time for a policy: ``info["time"]`` when the env gives it, else ``dt_s`` per
    call (the reset info may carry no time, and hand-made tests may pass none)."""

    def __init__(self, dt_s: float):
        self.dt_s = dt_s
        self.t: float | None = None

    def reset(self) -> None:
        self.t = None

    def tick(self, info: Mapping[str, Any]) -> float:
        t = info.get("time") if info else None
        if t is not None:
            self.t = float(t)
        else:
            self.t = 0.0 if self.t is None else self.t + self.dt_s
        return self.t


# --- the registry -------------------------------------------------------------------------

@dataclass(frozen=True)
class PolicyEntry:
    cls: type
    config_cls: type


_REGISTRY: dict[str, PolicyEntry] = {}


def register_policy(name: str, cls: type, config_cls: type) -> None:
    _REGISTRY[name] = PolicyEntry(cls, config_cls)


def _ensure_registered() -> None:
    # The policy modules register themselves on import; import them here so the registry
    # is complete however this module was reached.
    from haru_sim.policies import mediator, oracle, random_policy, reactive, rl  # noqa: F401


def policy_names() -> list[str]:
    _ensure_registered()
    return sorted(_REGISTRY)


def preset_names(agents_dir: str | Path | None = None) -> list[str]:
    d = Path(agents_dir) if agents_dir is not None else AGENTS_DIR
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


@dataclass
class AgentPreset:
    """An agent: a registered policy, its parameters, and the env overrides it needs."""

    name: str
    policy: str
    params: dict[str, Any] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    def with_params(self, **overrides: Any) -> AgentPreset:
        return dataclasses.replace(self, params={**self.params, **overrides})

    def config(self):
        """The policy's config dataclass (validated)."""
        _ensure_registered()
        return build_config(self.policy, self.params, where=self.path or self.name)

    def build(self) -> Policy:
        entry = _REGISTRY[self.policy]
        pol = entry.cls(self.config())
        pol.name = self.name
        return pol


def build_config(policy: str, params: Mapping[str, Any], where: Any = None):
    _ensure_registered()
    if policy not in _REGISTRY:
        raise ConfigError(f"unknown policy {policy!r}; registered: {sorted(_REGISTRY)}")
    config_cls = _REGISTRY[policy].config_cls
    valid = [f.name for f in dataclasses.fields(config_cls)]
    unknown = sorted(set(params) - set(valid))
    prefix = f"{where}: " if where is not None else ""
    if unknown:
        raise ConfigError(f"{prefix}unknown parameter(s) {unknown} for policy {policy!r}; "
                          f"valid: {valid}")
    try:
        return config_cls(**params)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise ConfigError(f"{prefix}{exc}") from exc
        raise ConfigError(f"{prefix}bad parameters for {policy!r} ({exc})") from exc


def load_agent(name_or_path: str | Path, agents_dir: str | Path | None = None) -> AgentPreset:
    """An agent preset by name (``agents/<name>.yaml``), by YAML path, or a bare registered
    policy name with its default parameters."""
    import yaml

    _ensure_registered()
    text = str(name_or_path)
    d = Path(agents_dir) if agents_dir is not None else AGENTS_DIR
    path = Path(text)
    if path.suffix in (".yaml", ".yml") or path.is_file():
        if not path.is_file():
            raise ConfigError(f"{path}: agent preset not found")
    elif (d / f"{text}.yaml").is_file():
        path = d / f"{text}.yaml"
    elif text in _REGISTRY:
        return AgentPreset(name=text, policy=text)
    else:
        raise ConfigError(f"unknown agent {text!r}; presets: {preset_names(d)}, "
                          f"policies: {sorted(_REGISTRY)}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping with 'policy', 'params', 'env'")
    unknown = sorted(set(data) - {"policy", "params", "env", "description"})
    if unknown:
        raise ConfigError(f"{path}: unknown keys {unknown}; valid: ['description', 'env', 'params', 'policy']")
    policy = data.get("policy", path.stem)
    if policy not in _REGISTRY:
        raise ConfigError(f"{path}: unknown policy {policy!r}; registered: {sorted(_REGISTRY)}")
    params, env = data.get("params") or {}, data.get("env") or {}
    if not isinstance(params, dict) or not isinstance(env, dict):
        raise ConfigError(f"{path}: 'params' and 'env' must be mappings")
    preset = AgentPreset(name=path.stem, policy=policy, params=dict(params), env=dict(env), path=path)
    preset.config()  # validate now, naming the file
    return preset


def make_policy(name_or_path: str | Path, agents_dir: str | Path | None = None,
                **overrides: Any) -> Policy:
    """A ready policy from a preset name or path (or a bare policy name), with ``overrides``
    of its parameters."""
    return load_agent(name_or_path, agents_dir).with_params(**overrides).build()
