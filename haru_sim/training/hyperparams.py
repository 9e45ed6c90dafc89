"""Hyperparameters in rl-baselines3-zoo's format: ``agents/rl/<algo>.yml``, one entry per env id::

    haru_sim/Mediation-v0:
      n_envs: 2
      n_timesteps: 200000
      policy: MlpPolicy
      policy_kwargs: {net_arch: [64, 64]}
      env_kwargs: {physics: kinematic, motor_rate_hz: 20}
      frame_stack: 4            # optional: the last 4 observations (as the zoo's key)
      action_repeat: 4          # optional: a decision every 4 control steps (frame skip)
      intervention_prior: 0.98  # optional: start with P(no intervention) = 0.98
      imitation: {teacher: mmvap_tuned}  # optional: clone a scripted agent first
                                         # (haru_sim.training.imitation)
      learning_rate: 3.0e-4     # every other key is a keyword of the SB3 algorithm
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ENV_ID
from haru_sim.paths import AGENTS_DIR
from haru_sim.policies.learned import algo_class

HYPERPARAMS_DIR = AGENTS_DIR / "rl"
#: Keys of a zoo entry that are not keywords of the algorithm.
ZOO_KEYS: tuple[str, ...] = ("n_envs", "n_timesteps", "policy", "env_kwargs", "policy_kwargs",
                             "frame_stack", "action_repeat", "intervention_prior", "imitation")
# YAML 1.1 reads "1e-4" (no dot) as a string: such values are taken as floats.
_FLOAT_RE = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID
                     ) -> dict[str, Any]:
    """The zoo entry of ``env_id`` in ``agents/rl/<algo>.yml`` (or ``path``), as a new dict."""
    import yaml

    algo_class(algo)  # validates the name
    p = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not p.is_file():
        raise ConfigError(f"{p}: hyperparameter file not found", source=p)
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({exc})", source=p) from exc
    if not isinstance(data, dict) or not isinstance(data.get(env_id), dict):
        found = sorted(map(str, data)) if isinstance(data, dict) else type(data).__name__
        raise ConfigError(f"{p}: no entry for {env_id!r}; found {found}", source=p)
    hp = dict(data[env_id])
    hp.setdefault("policy", "MlpPolicy")
    env_kwargs = hp.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"{p}: env_kwargs must be a mapping of EnvConfig fields", source=p,
                          field="env_kwargs")
    hp["env_kwargs"] = dict(env_kwargs)
    return hp


def check_algo_kwargs(algo: str, hp: Mapping[str, Any], source: str | Path | None = None) -> None:
    """ConfigError listing the valid names when ``hp`` (a zoo entry without its zoo keys) has
    a key that is not a keyword of the SB3 class of ``algo``."""
    import inspect

    params = inspect.signature(algo_class(algo).__init__).parameters
    # train_rl sets these itself.
    own = ("self", "env", "policy", "policy_kwargs", "seed", "device", "verbose")
    valid = sorted(k for k in params if k not in own and not k.startswith("_")
                   and params[k].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD)
    unknown = sorted(set(hp) - set(valid) - set(ZOO_KEYS))
    if unknown:
        prefix = f"{source}: " if source is not None else ""
        raise ConfigError(f"{prefix}unknown {algo.upper()} hyperparameter(s) {unknown} (an env "
                          f"field goes as env.KEY); valid: {', '.join(valid)}",
                          source=source, field=unknown[0])


def apply_overrides(hp: Mapping[str, Any], overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """``hp`` with ``overrides``: ``env.KEY`` or any EnvConfig field (``physics``, ``corpus``,
    ...) goes to ``env_kwargs``; ``imitation.KEY`` to the imitation mapping; anything else
    (``learning_rate``, ``n_steps``, ``n_envs``, ``policy_kwargs``) replaces the
    hyperparameter."""
    from haru_sim.env.config import EnvConfig

    env_fields = {f.name for f in dataclasses.fields(EnvConfig)} | {"preset"}
    out = {**hp, "env_kwargs": dict(hp.get("env_kwargs") or {})}
    for key, value in (overrides or {}).items():
        if isinstance(value, str) and _FLOAT_RE.fullmatch(value.strip()):
            value = float(value)
        if key.startswith("env."):
            out["env_kwargs"][key[4:]] = value
        elif key.startswith("imitation."):  # one field of the imitation mapping
            out["imitation"] = {**dict(out.get("imitation") or {}), key[10:]: value}
        elif key in env_fields:
            out["env_kwargs"][key] = value
        else:
            out[key] = value
    return out
