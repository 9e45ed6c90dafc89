"""The vectorised environment as a Stable-Baselines3 ``VecEnv``: PPO on N episodes stepped at
once in NumPy (:class:`~haru_sim.env.vector.MediationVectorEnv`) instead of N processes::

    from stable_baselines3 import PPO
    from haru_sim.training.vec_env import make_sb3_vec_env

    venv = make_sb3_vec_env(64, preset="default", seed=0)
    PPO("MlpPolicy", venv).learn(100_000)

SB3 resets a finished sub-environment within the step that ended it and hands the ended
episode's last observation over as ``info["terminal_observation"]``; that is Gymnasium's
same-step autoreset, so :class:`SB3VecEnv` wraps a vector env in
``AutoresetMode.SAME_STEP``. Each finished sub-environment's info also carries
``TimeLimit.truncated`` (the episodes truncate at the end of the window, so PPO bootstraps
there) and the single env's final info (``episode_scores``, ``timeline``, the clock map).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from haru_sim.errors import ConfigError


class SB3VecEnv(VecEnv):
    """A Gymnasium ``VectorEnv`` in same-step autoreset mode as an SB3 ``VecEnv``.

    Attribute and method calls (``get_attr``, ``set_attr``, ``env_method``) go to the vector
    env itself, whose state every sub-environment shares: each index gets the same answer.
    """

    def __init__(self, venv: VectorEnv):
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ConfigError(f"SB3VecEnv needs a vector env in AutoresetMode.SAME_STEP (SB3 "
                              f"resets within the ending step), got {mode!r}; e.g. "
                              "MediationVectorEnv(n, autoreset_mode='same_step')")
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # -- the VecEnv API --------------------------------------------------------------------------
    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and self._options[0] else None
        obs, infos = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = [_env_info(infos, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        dones = np.logical_or(terminated, truncated)
        out: list[dict[str, Any]] = []
        final = infos.get("final_info", {})
        for i in range(self.num_envs):
            if dones[i]:
                info = _env_info(final, i)
                info["terminal_observation"] = infos["final_obs"][i]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                self.reset_infos[i] = {k: v for k, v in _env_info(infos, i).items()
                                       if k not in ("final_obs", "final_info")}
            else:
                info = _env_info(infos, i)
            out.append(info)
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices) if isinstance(indices, Iterable) else [indices]


def _env_info(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Sub-environment ``i``'s info out of Gymnasium's batched infos (``key`` arrays with
    ``_key`` masks, nested dicts likewise)."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        if isinstance(value, dict):
            out[key] = _env_info(value, i)
        else:
            item = value[i]
            out[key] = item.item() if isinstance(item, np.generic) else item
    return out


def make_sb3_vec_env(num_envs: int, *, seed: int | None = None, monitor: bool = True,
                     **env_kwargs: Any) -> VecEnv:
    """``num_envs`` episodes of ``haru_sim/Mediation-v0`` stepped at once, as an SB3 VecEnv
    (``env_kwargs``: the environment's arguments, e.g. ``preset``, ``response``), wrapped in
    ``VecMonitor`` (episode returns and lengths in ``info["episode"]``) unless ``monitor`` is
    False; ``seed`` seeds sub-environment ``i`` with ``seed + i`` at the first reset."""
    from haru_sim.env.vector import MediationVectorEnv

    venv: VecEnv = SB3VecEnv(MediationVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP,
                                                **env_kwargs))
    if seed is not None:
        venv.seed(seed)
    return VecMonitor(venv) if monitor else venv
