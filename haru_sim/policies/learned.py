"""A trained Stable-Baselines3 model as an agent (registered as ``"rl"``).

:class:`LearnedPolicy` loads a model ``.zip`` written by ``haru-sim rl train`` (see
:mod:`haru_sim.training`) and acts. The model observes the observation columns it was trained
on, **by name**: ``haru-sim rl train`` records the column list (and the number of stacked
frames) in the model file (:func:`record_observation_layout`), and the policy picks those
columns out of today's observation with the contract's
:func:`~haru_sim.mediation.contract.flat_index`, so a model keeps working when the contract
gains columns. A model saved before the list was recorded observed :data:`LEGACY_OBS_COLUMNS`.
A column the model needs and the contract no longer has is a
:class:`~haru_sim.errors.ConfigError` naming it.

The evaluation hands the policy the Dict (or flat) observation; a model trained with
``action_repeat`` k decides every k-th step and holds that action in between; with
``frame_stack`` k > 1 the policy keeps the last k selected observations (of its decisions) (the first one repeated at an episode's start,
as Gymnasium's ``FrameStackObservation`` pads); a recurrent model (``ppo_lstm``, sb3-contrib's
``RecurrentPPO``) carries its LSTM state through the episode. A ``Discrete(9)`` action is mapped
back to ``[gaze, intervention]`` with :func:`~haru_sim.mediation.contract.decode_discrete`. An
agent preset names it::

    policy: rl
    params: {path: agents/rl/ppo_mediation/seed_0/model.zip, algo: ppo}
"""

from __future__ import annotations

import functools
import hashlib
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import (
    ACTION_NVEC,
    OBS_COLUMNS,
    action,
    as_obs_dict,
    decode_discrete,
    flat_index,
    flatten_obs,
)
from haru_sim.paths import REPO_ROOT

#: The algorithms a model may come from (rl-baselines3-zoo's names; ``ppo_lstm`` is
#: sb3-contrib's RecurrentPPO).
ALGOS: tuple[str, ...] = ("ppo", "a2c", "dqn", "ppo_lstm")
#: Algorithms whose policy carries a recurrent state through an episode.
RECURRENT_ALGOS: tuple[str, ...] = ("ppo_lstm",)
_N_DISCRETE = ACTION_NVEC[0] * ACTION_NVEC[1]

#: The observation columns of a model saved before models recorded their own: the flat 30-column
#: Box of the contract at that time (a frozen record of that layout, not the contract's).
LEGACY_OBS_COLUMNS: tuple[str, ...] = (
    "va_prob_A", "va_prob_B", "p_now_A", "p_now_B", "p_future_A", "p_future_B", "p_bc_A",
    "p_bc_B", "speaking_share_A", "speaking_share_B", "floor_acquisitions_per_min_A",
    "floor_acquisitions_per_min_B", "current_mutual_silence_s", "overlaps_per_min",
    "seconds_since_last_intervention", "robot_speaking", "face_visible_A", "face_visible_B",
    "audio_snr_A_db_60", "audio_snr_B_db_60", "perception_latency_s", "gaze_on_A", "gaze_on_B",
    "base_yaw", "neck_tilt", "pupil_horizontal", "pupil_vertical", "gaze_target_A",
    "gaze_target_B", "gaze_target_group")
#: Model attributes (saved in the model zip's data by SB3) holding the observation layout.
OBS_COLUMNS_ATTR = "obs_columns"
FRAME_STACK_ATTR = "frame_stack"
ACTION_REPEAT_ATTR = "action_repeat"


def algo_class(algo: str) -> type:
    """The SB3 (or sb3-contrib) class of ``algo`` (``ppo``, ``a2c``, ``dqn``, ``ppo_lstm``)."""
    if algo not in ALGOS:
        raise ConfigError(f"unknown algorithm {algo!r}; valid: {list(ALGOS)}", field="algo")
    if algo == "ppo_lstm":
        try:
            from sb3_contrib import RecurrentPPO
        except ImportError as exc:
            raise ConfigError("algo ppo_lstm needs sb3-contrib (pip install sb3-contrib)",
                              field="algo") from exc
        return RecurrentPPO
    from stable_baselines3 import A2C, DQN, PPO

    return {"ppo": PPO, "a2c": A2C, "dqn": DQN}[algo]


def algo_name(model: Any) -> str:
    """The :data:`ALGOS` name of an SB3 model object."""
    names = {"PPO": "ppo", "A2C": "a2c", "DQN": "dqn", "RecurrentPPO": "ppo_lstm"}
    cls = type(model).__name__
    if cls not in names:
        raise ConfigError(f"unsupported model class {cls}; valid algorithms: {list(ALGOS)}")
    return names[cls]


def record_observation_layout(model: Any, columns: Sequence[str] = OBS_COLUMNS,
                              frame_stack: int = 1, action_repeat: int = 1) -> None:
    """Store the observation columns ``model`` sees (by name), its stacked frames and how many
    control steps it holds each decision on the model, so that ``model.save`` writes them into
    the zip (SB3 saves plain attributes)."""
    setattr(model, OBS_COLUMNS_ATTR, [str(c) for c in columns])
    setattr(model, FRAME_STACK_ATTR, int(frame_stack))
    setattr(model, ACTION_REPEAT_ATTR, int(action_repeat))


def observation_layout(model: Any) -> tuple[tuple[str, ...], int]:
    """``(columns, frame_stack)`` a model observes: what it recorded, else the legacy layout."""
    columns = getattr(model, OBS_COLUMNS_ATTR, None)
    stack = int(getattr(model, FRAME_STACK_ATTR, 1) or 1)
    return (tuple(columns) if columns else LEGACY_OBS_COLUMNS), stack


def column_indices(columns: Sequence[str], where: Any) -> np.ndarray:
    """The flat-observation positions of ``columns`` in today's contract; a ConfigError names
    the columns the contract lacks."""
    missing = [c for c in columns if c not in OBS_COLUMNS]
    if missing:
        raise ConfigError(f"{where}: the model observes column(s) {missing} that today's "
                          f"observation contract does not have (columns: "
                          f"{', '.join(OBS_COLUMNS)}); retrain it", source=where)
    return np.array([flat_index(c) for c in columns], dtype=np.int64)


def resolve_model_path(path: str | Path) -> Path:
    """``path`` as given, else relative to the repository (presets name repository paths)."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p
    return REPO_ROOT / p


@functools.lru_cache(maxsize=32)
def _file_hash(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:12]


@dataclass
class LearnedConfig:
    """A saved SB3 model: ``path`` (a ``.zip``; relative paths also resolve against the
    repository), ``algo`` (ppo, a2c, dqn, ppo_lstm), ``deterministic`` predictions."""

    path: str = ""
    algo: str = "ppo"
    deterministic: bool = True
    # The model file's hash, filled in here (not a parameter): it enters the evaluation's
    # episode key, so retraining a model at the same path re-runs its episodes.
    model_hash: str = field(default="", init=False)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ConfigError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}",
                              field="algo")
        p = resolve_model_path(self.path) if self.path else None
        if p is not None and p.is_file():
            st = p.stat()
            self.model_hash = _file_hash(str(p), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=8)
def _load_model(algo: str, path: str, model_hash: str):
    # Cached per process: the runner builds a fresh policy for every episode.
    import torch

    torch.set_num_threads(1)
    # As the zoo's enjoy script: schedules are not needed to predict (and may not unpickle).
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0,
              "exploration_schedule": lambda _: 0.0}
    cls = algo_class(algo)
    try:
        return cls.load(path, device="cpu", custom_objects=custom)
    except (ValueError, KeyError, RuntimeError, OSError, EOFError) as exc:
        raise ConfigError(f"{path}: not a loadable {algo.upper()} model ({exc})",
                          source=path) from exc


class LearnedPolicy:
    """The :class:`~haru_sim.policies.base.Policy` of a trained SB3 model."""

    name = "rl"

    def __init__(self, config: LearnedConfig | None = None):
        self.config = config or LearnedConfig()
        if not self.config.path:
            raise ConfigError("the rl policy needs params.path (a model .zip from haru-sim rl "
                              "train)", field="path")
        path = resolve_model_path(self.config.path)
        if not path.is_file():
            raise ConfigError(f"{path}: model not found (train one with `haru-sim rl train`)",
                              source=path)
        self._bind(_load_model(self.config.algo, str(path), self.config.model_hash), path)

    @classmethod
    def of_model(cls, model: Any, name: str = "rl", deterministic: bool = True) -> LearnedPolicy:
        """The policy of an SB3 model in memory (the learner, evaluated while it trains)."""
        algo = algo_name(model)
        self = cls.__new__(cls)
        self.config = LearnedConfig(algo=algo, deterministic=deterministic)
        self.name = name
        self._bind(model, f"the {algo.upper()} model")
        return self

    def _bind(self, model: Any, where: Any) -> None:
        self.columns, self.frame_stack = observation_layout(model)
        self.action_repeat = int(getattr(model, ACTION_REPEAT_ATTR, 1) or 1)
        self._indices = column_indices(self.columns, where)
        n = len(self.columns)
        shape = (n,) if self.frame_stack == 1 else (self.frame_stack, n)
        space = model.observation_space
        if not isinstance(space, gym.spaces.Box) or space.shape != shape:
            raise ConfigError(f"{where}: the model observes {space}; its recorded layout is "
                              f"{self.frame_stack} frame(s) of {n} columns, a Box of shape "
                              f"{shape} (obs_mode box)", source=where)
        act = model.action_space
        if isinstance(act, gym.spaces.Discrete) and act.n == _N_DISCRETE:
            self._discrete = True
        elif isinstance(act, gym.spaces.MultiDiscrete) and tuple(act.nvec) == ACTION_NVEC:
            self._discrete = False
        else:
            raise ConfigError(f"{where}: action space {act} is neither Discrete({_N_DISCRETE}) "
                              f"nor MultiDiscrete({list(ACTION_NVEC)})", source=where)
        self._recurrent = self.config.algo in RECURRENT_ALGOS
        self.model = model
        self._start_episode()

    def _start_episode(self) -> None:
        self._frames: deque[np.ndarray] = deque(maxlen=self.frame_stack)
        self._state: Any = None
        self._episode_start = np.ones((1,), dtype=bool)
        self._held: np.ndarray | None = None  # the decision being held (action_repeat)
        self._held_for = 0

    def reset(self, seed: int | None = None) -> None:
        self._start_episode()
        # Deterministic predictions need no seed; a stochastic one draws from torch's RNG.
        if seed is not None and not self.config.deterministic:
            import torch

            torch.manual_seed(seed)

    def observe(self, obs: Mapping[str, Any] | np.ndarray) -> np.ndarray:
        """What the model sees of ``obs`` (its columns by name; its stack of frames), updating
        the frame history."""
        selected = flatten_obs(as_obs_dict(obs))[self._indices]
        if self.frame_stack == 1:
            return selected
        if not self._frames:  # an episode's first observation fills the stack
            self._frames.extend([selected] * self.frame_stack)
        else:
            self._frames.append(selected)
        return np.stack(self._frames)

    def act(self, obs: Mapping[str, Any] | np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        if self._held is not None and self._held_for < self.action_repeat:
            self._held_for += 1  # as in training: one decision per action_repeat steps
            return self._held.copy()
        self._held = self._decide(obs)
        self._held_for = 1
        return self._held.copy()

    def _decide(self, obs: Mapping[str, Any] | np.ndarray) -> np.ndarray:
        seen = self.observe(obs)
        if self._recurrent:
            a, self._state = self.model.predict(seen, state=self._state,
                                                episode_start=self._episode_start,
                                                deterministic=self.config.deterministic)
            self._episode_start = np.zeros((1,), dtype=bool)
        else:
            a, _ = self.model.predict(seen, deterministic=self.config.deterministic)
        if self._discrete:
            return action(*decode_discrete(int(np.asarray(a).reshape(()))))
        return np.asarray(a, dtype=np.int64).reshape(2)
