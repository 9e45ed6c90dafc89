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

import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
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


class TrainingVecEnv(VecEnv):
    """``n_envs`` training episodes in one :class:`~haru_sim.env.vector.MediationVectorEnv`,
    with the per-env training wrappers of :mod:`haru_sim.training.envs` done on the batch:

    - **episode seeds**: episode k of sub-environment r is reset with the seed
      :func:`~haru_sim.training.envs.episode_seed` gives ``(seed, r, k)``, as
      ``ReplayableEpisodes`` does (the vector env's own autoreset draws the next episode from
      the sub-environment's generator; that draw is replaced by a reset with the episode's seed
      at the end of the decision);
    - **action repeat** k: each decision is held for k control steps, the rewards summed; a
      sub-environment whose episode ends within the decision stops counting there (its later
      control steps, in an episode that the reset replaces, are discarded), as ``ActionRepeat``
      stops at the end;
    - **frame stack** k: the last k observations, shape ``(k, n)``, the first one repeated at
      reset (``FrameStackObservation(padding_type="reset")``), the ended episode's stack as
      ``terminal_observation``;
    - **scores and Monitor**: an ending decision's info carries the episode scores (every
      metric of the scoring table), ``env_steps`` (decisions so far) and SB3's ``episode``
      entry, and one row per episode goes to ``monitor_dir/<tag>_env<r>.monitor.csv``, the
      format of ``Monitor`` with the score keywords (:mod:`haru_sim.training.monitor` reads both).

    With the same seed and ``physics: kinematic`` (the vector env runs kinematic motors only)
    the learner sees what it sees on the ``DummyVecEnv`` / ``SubprocVecEnv`` of
    :func:`~haru_sim.training.envs.make_vec_env` to floating-point rounding (observations within
    1e-6). Infos of decisions that end no episode are empty (the learner reads none).
    A checkpoint keeps each sub-environment's episode index and actions so far;
    :meth:`restore_all` rebuilds them all mid-episode by replaying them in lockstep.
    """

    def __init__(self, env_kwargs: Mapping[str, Any], n_envs: int, seed: int,
                 monitor_dir: Path | None = None, tag: str = "run", frame_stack: int = 1,
                 action_repeat: int = 1):
        from gymnasium.vector.utils import batch_space

        from haru_sim.env.vector import MediationVectorEnv
        from haru_sim.training.envs import TRAIN_SPACES

        kwargs = {**env_kwargs, **TRAIN_SPACES}
        preset = kwargs.pop("preset", "default")
        if kwargs.get("physics") != "kinematic":
            raise ConfigError(f"the vector env runs kinematic motors only; train with "
                              f"physics=kinematic (got {kwargs.get('physics', 'the preset')!r}) "
                              f"or use --vec-env subproc", field="physics")
        for name, value in (("frame_stack", frame_stack), ("action_repeat", action_repeat)):
            if int(value) < 1:
                raise ConfigError(f"{name} must be >= 1, got {value}", field=name)
        self.venv = MediationVectorEnv(int(n_envs), preset=preset,
                                       autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
        self.run_seed, self.frame_stack = int(seed), int(frame_stack)
        self.action_repeat = int(action_repeat)
        single = self.venv.single_observation_space
        space = single if self.frame_stack == 1 else batch_space(single, self.frame_stack)
        self.render_mode = None
        super().__init__(int(n_envs), space, self.venv.single_action_space)
        n = self.num_envs
        self._frames = np.zeros((n, self.frame_stack, *single.shape), np.float32)
        self._episode = np.full(n, -1, np.int64)
        self._env_steps = np.zeros(n, np.int64)
        self._logged: list[list[np.ndarray]] = [[] for _ in range(n)]
        self._return = np.zeros(n)
        self._length = np.zeros(n, np.int64)
        self._actions: np.ndarray | None = None
        self._replaying = False
        self._t0 = time.time()
        self._writers = self._monitor_writers(monitor_dir, tag)

    def _monitor_writers(self, monitor_dir: Path | None, tag: str) -> list[Any]:
        if monitor_dir is None:
            return []
        from stable_baselines3.common.monitor import ResultsWriter

        from haru_sim.mediation.contract import ENV_ID
        from haru_sim.training.envs import MONITOR_KEYS

        monitor_dir.mkdir(parents=True, exist_ok=True)
        return [ResultsWriter(str(monitor_dir / f"{tag}_env{r}"),
                              header={"t_start": self._t0, "env_id": ENV_ID},
                              extra_keys=MONITOR_KEYS) for r in range(self.num_envs)]

    # -- episodes --------------------------------------------------------------------------------
    def _episode_seeds(self) -> list[int]:
        from haru_sim.training.envs import episode_seed

        return [episode_seed(self.run_seed, r, int(e)) for r, e in enumerate(self._episode)]

    def _start(self, mask: np.ndarray) -> None:
        """The next episode of every sub-environment in ``mask``, seeded as the module says."""
        self._episode[mask] += 1
        obs, _ = self.venv.reset(seed=self._episode_seeds(), options={"reset_mask": mask})
        for i in np.flatnonzero(mask):
            self._frames[i] = obs[i]
            self._logged[i] = []
            self._return[i], self._length[i] = 0.0, 0

    def _stacked(self, i: int) -> np.ndarray:
        return self._frames[i].copy() if self.frame_stack > 1 else self._frames[i, 0].copy()

    def _push(self, i: int, obs: np.ndarray) -> None:
        self._frames[i] = np.roll(self._frames[i], -1, axis=0)
        self._frames[i, -1] = obs

    # -- the VecEnv API --------------------------------------------------------------------------
    def reset(self):
        self._start(np.ones(self.num_envs, bool))
        return np.stack([self._stacked(i) for i in range(self.num_envs)])

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs,
                                                                    *self.action_space.shape)

    def step_wait(self):
        from haru_sim.mediation.scoring import METRIC_NAMES
        from haru_sim.training.envs import ENV_STEPS_KEY

        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        actions, self._actions = self._actions, None
        n = self.num_envs
        for i in range(n):
            self._logged[i].append(actions[i].copy())
        total, done = np.zeros(n), np.zeros(n, bool)
        final_obs: dict[int, np.ndarray] = {}
        final_info: dict[int, dict[str, Any]] = {}
        truncated_at_end = np.zeros(n, bool)
        obs = None
        for _ in range(self.action_repeat):
            obs, rewards, terminated, truncated, infos = self.venv.step(actions)
            total += np.where(done, 0.0, rewards)
            ended = (terminated | truncated) & ~done
            for i in np.flatnonzero(ended):
                final_obs[int(i)] = np.asarray(infos["final_obs"][i])
                final_info[int(i)] = _env_info(infos["final_info"], int(i))
                truncated_at_end[i] = bool(truncated[i] and not terminated[i])
            done |= ended
            if done.all():
                break
        self._env_steps += 1
        self._return += total
        self._length += 1
        out: list[dict[str, Any]] = []
        for i in range(n):
            if not done[i]:
                self._push(i, obs[i])
                out.append({})
                continue
            self._push(i, final_obs[i])
            scores = final_info[i].get("episode_scores") or {}
            info: dict[str, Any] = {k: float("nan") if scores.get(k) is None else
                                    float(scores[k]) for k in METRIC_NAMES}
            info[ENV_STEPS_KEY] = int(self._env_steps[i])
            episode = {"r": round(float(self._return[i]), 6), "l": int(self._length[i]),
                       "t": round(time.time() - self._t0, 6)}
            if self._writers and not self._replaying:
                self._writers[i].write_row({**episode, **info})
            info["episode"] = episode
            info["terminal_observation"] = self._stacked(i)
            info["TimeLimit.truncated"] = bool(truncated_at_end[i])
            out.append(info)
        if done.any():
            self._start(done)
        stacked = np.stack([self._stacked(i) for i in range(n)])
        return stacked, total.astype(np.float32), done, out

    def close(self) -> None:
        self.venv.close()
        for w in self._writers:
            w.close()

    # -- resume ----------------------------------------------------------------------------------
    def resume_state(self) -> list[dict[str, Any]]:
        """Per sub-environment what a checkpoint keeps (as ``ReplayableEpisodes``)."""
        return [{"episode": int(self._episode[i]),
                 "actions": [a.tolist() for a in self._logged[i]],
                 "env_steps": int(self._env_steps[i])} for i in range(self.num_envs)]

    def restore_all(self, states: Sequence[Mapping[str, Any]]) -> np.ndarray:
        """Every sub-environment back in its saved episode with its saved actions replayed,
        in lockstep: sub-environment i is reset (with its episode's seed) ``T - len_i`` steps
        into a replay of ``T`` steps (``T`` its longest log), so all logs end together; the
        steps before its reset are discarded. Returns the learner's observation."""
        n = self.num_envs
        if len(states) != n:
            raise ConfigError(f"the checkpoint has {len(states)} envs, this vector env {n}")
        logs = [[np.asarray(a, dtype=np.int64) for a in s["actions"]] for s in states]
        lengths = np.array([len(a) for a in logs])
        longest = int(lengths.max(initial=0))
        begin = longest - lengths
        saved = np.array([int(s["episode"]) for s in states], np.int64)
        idle = np.zeros((n, *self.action_space.shape), np.int64)
        self._replaying = True  # no Monitor rows for the replayed (or discarded) steps
        try:
            for t in range(longest + 1):
                starting = (begin == t) | (t == 0)  # every env needs an episode to step
                self._episode[starting] = saved[starting] - 1
                self._start(starting)
                if t == longest:
                    break
                acts = idle.copy()
                for i in np.flatnonzero(begin <= t):
                    acts[i] = logs[i][t - begin[i]]
                self.step_async(acts)
                _, _, dones, _ = self.step_wait()
                if dones[begin <= t].any():
                    import warnings

                    warnings.warn("a replayed episode ended early (the environment is not "
                                  "deterministic given its seed and actions); the resumed run "
                                  "is not exact", RuntimeWarning, stacklevel=2)
        finally:
            self._replaying = False
        for i, s in enumerate(states):
            self._env_steps[i] = int(s["env_steps"])
        return np.stack([self._stacked(i) for i in range(n)])

    # -- attributes ------------------------------------------------------------------------------
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        if method_name == "resume_state":  # one state per sub-environment
            states = self.resume_state()
            return [states[i] for i in self._indices(indices)]
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)
