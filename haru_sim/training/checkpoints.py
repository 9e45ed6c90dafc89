"""Checkpoints taken after the update, and everything needed to resume from one exactly.

A checkpoint is ``checkpoints/rl_model_<steps>_steps.zip`` (the SB3 model: weights, optimizer,
step count) with ``rl_model_<steps>_steps.resume.pkl`` beside it (the RNG states of Python,
NumPy, torch and the action space, the learner's last observation and episode starts, and each
training env's
episode index, actions so far and step count; DQN adds its replay buffer
``rl_model_replay_buffer_<steps>_steps.pkl``).

:class:`CheckpointAfterUpdate` writes one at the start of a rollout (for PPO and A2C that is
right after the previous rollout's update; for DQN after its gradient steps), never in the
middle of a rollout whose update has not happened: a run killed at any point resumes from the
newest checkpoint and reaches the same weights as a run that was never killed. Files are
written under a temporary name and renamed, the resume state first, so a kill while writing
leaves the previous checkpoint as the newest.
"""

from __future__ import annotations

import os
import pickle
import random
import re
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

CHECKPOINT_PREFIX = "rl_model"
_CKPT_RE = re.compile(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")


def list_checkpoints(out_dir: str | Path) -> list[tuple[Path, int]]:
    """The checkpoints in ``out_dir/checkpoints`` with their step counts, newest first."""
    d = Path(out_dir) / "checkpoints"
    found = []
    for p in d.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip") if d.is_dir() else []:
        m = _CKPT_RE.search(p.name)
        if m:
            found.append((p, int(m.group(1))))
    return sorted(found, key=lambda x: -x[1])


def latest_checkpoint(out_dir: str | Path) -> tuple[Path, int] | None:
    """The checkpoint with the most steps in ``out_dir/checkpoints`` and its step count."""
    found = list_checkpoints(out_dir)
    return found[0] if found else None


def resumable_checkpoint(out_dir: str | Path) -> tuple[Path, int] | None:
    """The newest checkpoint that is whole: its zip opens and its resume state exists."""
    for path, steps in list_checkpoints(out_dir):
        if zipfile.is_zipfile(path) and resume_state_path(path).is_file():
            return path, steps
    return None


def resume_state_path(ckpt: Path) -> Path:
    return ckpt.with_name(ckpt.name[:-len(".zip")] + ".resume.pkl")


def replay_buffer_path(ckpt: Path, steps: int) -> Path:
    """CheckpointCallback's name for the replay buffer saved with a checkpoint."""
    return ckpt.parent / f"{CHECKPOINT_PREFIX}_replay_buffer_{steps}_steps.pkl"


def _rng_states() -> dict[str, Any]:
    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(),
            "torch": torch.get_rng_state().numpy()}


def set_rng_states(states: dict[str, Any]) -> None:
    """Restore the RNG states a checkpoint saved (the last thing before ``learn``: building
    envs or callbacks in this process may draw from them)."""
    import torch

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    torch.set_rng_state(torch.from_numpy(np.asarray(states["torch"], dtype=np.uint8)))


def _atomic(path: Path, write) -> None:
    """``write(tmp)`` then rename to ``path`` (the temporary name keeps the suffix: SB3 adds
    one to a name without it)."""
    tmp = path.with_name(f"{path.name[:-len(path.suffix)]}.tmp{path.suffix}")
    write(tmp)
    os.replace(tmp, path)


def save_checkpoint(model: Any, out_dir: str | Path) -> Path:
    """Write the checkpoint of ``model`` at its current step (see the module doc)."""
    d = Path(out_dir) / "checkpoints"
    d.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    path = d / f"{CHECKPOINT_PREFIX}_{steps}_steps.zip"
    last_starts = getattr(model, "_last_episode_starts", None)
    # Loading reseeds the action space (DQN explores with it): its generator state is kept.
    state = {"num_timesteps": steps, "rng": _rng_states(),
             "action_space_rng": model.action_space.np_random.bit_generator.state,
             "last_obs": None if model._last_obs is None else np.array(model._last_obs),
             "last_episode_starts": None if last_starts is None else np.array(last_starts),
             "envs": model.get_env().env_method("resume_state"),
             # RecurrentPPO: the LSTM states the next rollout starts from.
             "lstm_states": getattr(model, "_last_lstm_states", None)}
    _atomic(resume_state_path(path), lambda p: p.write_bytes(pickle.dumps(state)))
    if getattr(model, "replay_buffer", None) is not None:
        _atomic(replay_buffer_path(path, steps), model.save_replay_buffer)
    _atomic(path, model.save)
    return path


def restore_training_state(model: Any, ckpt: Path) -> dict[str, Any]:
    """Put ``model`` (just loaded from ``ckpt`` with fresh envs) back where the checkpoint
    was taken: the envs mid-episode, the learner's last observation, DQN's replay buffer.
    Returns the saved RNG states, for :func:`set_rng_states` right before ``learn``."""
    state = pickle.loads(resume_state_path(ckpt).read_bytes())
    venv = model.get_env()
    if len(state["envs"]) != venv.num_envs:
        from haru_sim.errors import ConfigError

        raise ConfigError(f"{ckpt}: taken with {len(state['envs'])} envs, resumed with "
                          f"{venv.num_envs}", source=ckpt)
    if hasattr(venv, "restore_all"):  # the vectorised env replays its episodes in lockstep
        last_obs = venv.restore_all(state["envs"])
    else:
        last_obs = np.stack([venv.env_method("restore", s, indices=[i])[0]
                             for i, s in enumerate(state["envs"])])
    if state["last_obs"] is not None and not np.array_equal(last_obs, state["last_obs"]):
        warnings.warn(f"{ckpt}: the replayed envs do not reach the saved observation (the "
                      f"environment is not deterministic given its seed and actions); the "
                      f"resumed run goes on from where the replay ended and is not exact",
                      RuntimeWarning, stacklevel=2)
    model._last_obs = last_obs
    if state["last_episode_starts"] is not None:
        model._last_episode_starts = state["last_episode_starts"]
    if state.get("lstm_states") is not None:
        model._last_lstm_states = state["lstm_states"]
    replay = replay_buffer_path(ckpt, state["num_timesteps"])
    if getattr(model, "replay_buffer", None) is not None and replay.is_file():
        model.load_replay_buffer(replay)
    model.action_space.np_random.bit_generator.state = state["action_space_rng"]
    return state["rng"]


def make_checkpoint_callback(out_dir: str | Path, every: int, start: int):
    """A callback writing a checkpoint at the first rollout start at least ``every`` env
    steps after the previous one (``start``: the step the run began at)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CheckpointAfterUpdate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.last_saved = start

        def _on_rollout_start(self) -> None:
            if self.model.num_timesteps - self.last_saved >= every:
                save_checkpoint(self.model, out_dir)
                self.last_saved = self.model.num_timesteps

        def _on_step(self) -> bool:
            return True

    return CheckpointAfterUpdate()
