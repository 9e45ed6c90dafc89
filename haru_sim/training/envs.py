"""Training environments: Monitor-ed ``haru_sim/Mediation-v0`` envs in a vec env.

Each training env is, from the outside in::

    ReplayableEpisodes   seeds episode k of env rank r with (seed, r, k); logs the episode's
                         actions so a resumed run rebuilds the env mid-episode by replaying them
    Monitor              one CSV row per episode: return, length (decisions), the score keywords
    FrameStackObservation  (``frame_stack`` k > 1) the last k flat observations, shape (k, n),
                         the first one repeated at reset (Gymnasium's wrapper; inside the
                         replay, so a resumed env rebuilds its stack too)
    EpisodeScoresInfo    the episode scores (and the env's step count, in decisions: the
                         learner's steps) as top-level info keys
    ActionRepeat         (``action_repeat`` k > 1) each decision held for k control steps,
                         their rewards summed: a decision every k / 20 s
    HaruMediationEnv     obs_mode "box" (the learner's flat Box)

Seeding every episode from ``(seed, rank, episode index)`` rather than from a generator that
carries on makes an episode independent of the process that runs it: that, the action log and
the saved RNG states make a resumed run continue exactly as the unkilled one would have.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from haru_sim.mediation.contract import ENV_ID
from haru_sim.mediation.scoring import METRIC_NAMES

#: The learner needs these spaces; the evaluation's Dict/multidiscrete is mapped by LearnedPolicy.
TRAIN_SPACES: dict[str, Any] = {"obs_mode": "box"}
#: Monitor's extra column: the env's own step count when the episode ended.
ENV_STEPS_KEY = "env_steps"


#: The episode scores Monitor logs: every metric of the scoring table (NaN where the episode
#: had nothing to measure).
SCORE_KEYS: tuple[str, ...] = METRIC_NAMES
#: Monitor's info keywords, in column order (``env_steps`` last).
MONITOR_KEYS: tuple[str, ...] = (*SCORE_KEYS, ENV_STEPS_KEY)


class ActionRepeat(gym.Wrapper):
    """Holds each action for ``repeat`` env steps (stopping at the episode's end) and returns
    the summed reward with the last step's observation and info (the zoo's frame skip)."""

    def __init__(self, env: gym.Env, repeat: int):
        super().__init__(env)
        if repeat < 1:
            from haru_sim.errors import ConfigError

            raise ConfigError(f"action_repeat must be >= 1, got {repeat}", field="action_repeat")
        self.repeat = int(repeat)

    def step(self, action):
        total = 0.0
        for _ in range(self.repeat):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, info


#: Reset info keys a learner does not get (the env's look-ahead for reference policies).
PRIVILEGED_INFO_KEYS: tuple[str, ...] = ("lookahead",)


class EpisodeScoresInfo(gym.Wrapper):
    """Copies the scalar ``SCORE_KEYS`` of the last step's ``info["episode_scores"]`` to
    top-level info keys (Monitor's ``info_keywords`` reads only those) with the env's step
    count, and drops the ``timeline`` object so subprocesses do not pickle it back (and the
    reset info's privileged ``lookahead``)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.env_steps = 0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        # The reference policies' privileged look-ahead: not for a learner, and a closure
        # that a subprocess could not pickle back.
        return obs, {k: v for k, v in info.items() if k not in PRIVILEGED_INFO_KEYS}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.env_steps += 1
        scores = info.get("episode_scores")
        if scores is not None:
            info = dict(info)
            info.pop("timeline", None)
            for k in SCORE_KEYS:
                v = scores.get(k)
                info[k] = float("nan") if v is None else float(v)
            info[ENV_STEPS_KEY] = self.env_steps
        return obs, reward, terminated, truncated, info


def episode_seed(seed: int, rank: int, episode: int) -> int:
    """The reset seed of episode ``episode`` of env ``rank`` in a run seeded ``seed``."""
    return int(np.random.SeedSequence([seed, rank, episode]).generate_state(1)[0])


class ReplayableEpisodes(gym.Wrapper):
    """Seeds each episode from ``(seed, rank, episode index)`` (ignoring the vec env's seed)
    and logs its actions: :meth:`resume_state` is what a checkpoint keeps of this env,
    :meth:`restore` rebuilds it in a fresh process (reset with the same seed, the same actions
    replayed) and returns the observation the learner was about to act on."""

    def __init__(self, env: gym.Env, seed: int, rank: int):
        super().__init__(env)
        self.run_seed, self.rank = int(seed), int(rank)
        self.episode = -1
        self.actions: list[Any] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.episode += 1
        self.actions = []
        return self.env.reset(seed=episode_seed(self.run_seed, self.rank, self.episode),
                              options=options)

    def step(self, action):
        self.actions.append(np.array(action, copy=True))
        return self.env.step(action)

    def _scores_info(self) -> EpisodeScoresInfo | None:
        env = self.env
        while isinstance(env, gym.Wrapper):
            if isinstance(env, EpisodeScoresInfo):
                return env
            env = env.env
        return None

    def resume_state(self) -> dict[str, Any]:
        scores = self._scores_info()
        return {"episode": self.episode, "actions": [a.tolist() for a in self.actions],
                "env_steps": scores.env_steps if scores is not None else 0}

    def restore(self, state: Mapping[str, Any]) -> np.ndarray:
        self.episode = int(state["episode"]) - 1
        obs, _ = self.reset()
        actions = list(state["actions"])
        scores = self._scores_info()
        for a in actions:
            obs, _, terminated, truncated, _ = self.step(np.asarray(a))
            if terminated or truncated:  # the logged episode was still running
                warnings.warn(f"env {self.rank}: the replayed episode {self.episode} ended "
                              f"early (the environment is not deterministic given its seed "
                              f"and actions); the resumed run goes on from a new episode and "
                              f"is not exact", RuntimeWarning, stacklevel=2)
                obs, _ = self.reset()
                break
        if scores is not None:  # the replay stepped it; the count is the saved one
            scores.env_steps = int(state["env_steps"])
        return obs


def make_env_fn(env_kwargs: Mapping[str, Any], rank: int, seed: int,
                monitor_file: str | None = None, frame_stack: int = 1,
                action_repeat: int = 1) -> Callable[[], gym.Env]:
    """A picklable factory of one training env (built inside the subprocess)."""
    kwargs = {**env_kwargs, **TRAIN_SPACES}

    def _init() -> gym.Env:
        import torch

        import haru_sim  # noqa: F401  (registers the env id in a spawned process)

        torch.set_num_threads(1)  # one core per env process; MM-VAP live mode would thread
        from stable_baselines3.common.monitor import Monitor

        env = gym.make(ENV_ID, **kwargs)
        if action_repeat > 1:
            env = ActionRepeat(env, action_repeat)
        env = EpisodeScoresInfo(env)  # counts decisions: the learner's steps
        if frame_stack > 1:
            from gymnasium.wrappers import FrameStackObservation

            env = FrameStackObservation(env, frame_stack, padding_type="reset")
        env = Monitor(env, filename=monitor_file, info_keywords=MONITOR_KEYS)
        env = ReplayableEpisodes(env, seed, rank)
        env.action_space.seed(seed + rank)
        return env

    return _init


def make_vec_env(env_kwargs: Mapping[str, Any], n_envs: int, seed: int,
                 monitor_dir: Path | None = None, tag: str = "run", frame_stack: int = 1,
                 action_repeat: int = 1):
    """``n_envs`` training envs: SubprocVecEnv (spawn), or DummyVecEnv for one; Monitor files
    ``monitor_dir/<tag>_env<rank>.monitor.csv``; ``frame_stack`` observations per env, each
    decision held ``action_repeat`` steps."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = []
    for rank in range(n_envs):
        mon = None
        if monitor_dir is not None:
            monitor_dir.mkdir(parents=True, exist_ok=True)
            mon = str(monitor_dir / f"{tag}_env{rank}")
        fns.append(make_env_fn(env_kwargs, rank, seed, mon, frame_stack, action_repeat))
    if n_envs == 1:
        return DummyVecEnv(fns)
    try:
        return SubprocVecEnv(fns, start_method="spawn")
    except (EOFError, ConnectionError) as exc:
        # An env that cannot be built dies in its process, and the pipe says only that: build
        # one here to raise what it raised (a ConfigError naming the file or option).
        make_env_fn(env_kwargs, 0, seed)().close()
        raise RuntimeError("the training env processes exited while starting") from exc
