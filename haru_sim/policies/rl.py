"""Reinforcement-learning baselines with Stable-Baselines3, and the learned policy as an agent.

Training (:func:`train_rl`) follows rl-baselines3-zoo: hyperparameters per algorithm in
``agents/rl/<algo>.yml``, keyed by the environment id::

    haru_sim/Mediation-v0:
      n_envs: 2
      n_timesteps: 200000
      policy: MlpPolicy
      env_kwargs: {action_mode: discrete, physics: kinematic, motor_rate_hz: 20}
      learning_rate: 3.0e-4     # every other key is a keyword of the SB3 algorithm
      ...

The training environments are ``SubprocVecEnv`` (``spawn``; a ``DummyVecEnv`` for one env),
each ``Monitor``-ed with the episode scores as info keywords (:class:`EpisodeScoresInfo` lifts
them from ``info["episode_scores"]`` to top-level keys on the last step). ``out_dir`` gets::

    checkpoints/rl_model_<steps>_steps.zip   periodic (and the DQN replay buffer)
    eval/evaluations.npz, best/best_model.zip EvalCallback on the validation split
    monitor/run<start>_env<rank>.monitor.csv per-episode reward, length and scores
    logs/run<start>/progress.csv             SB3 logger (and TensorBoard events when installed)
    model.zip, config.json                   the final model and everything it was trained with

A killed run resumes when called again with the same ``out_dir``: the newest checkpoint is
loaded with the new environments and training continues with ``reset_num_timesteps=False`` up
to the target number of steps. VecNormalize is not used (the observations are already scaled to
about [-1, 1], except a few clipped counters), so a checkpoint zip is the whole state.

The learned policy (:class:`LearnedPolicy`, registered as ``"rl"``) wraps a saved model for the
evaluation: the runner hands it the Dict observation, which it flattens in the Box order the
model was trained on, and it maps a ``Discrete(9)`` action back to ``[gaze, intervention]``
(index = gaze * 3 + intervention, the environment's own rule). An agent preset names it::

    policy: rl
    params: {path: agents/rl/ppo_default/model.zip, algo: ppo}
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import re
import time
import warnings
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.paths import AGENTS_DIR, REPO_ROOT
from haru_sim.policies.base import OBS_LAYOUT, as_obs_dict, register_policy

ENV_ID = "haru_sim/Mediation-v0"
ALGOS = ("ppo", "a2c", "dqn")
HYPERPARAMS_DIR = AGENTS_DIR / "rl"

# Scalar episode scores logged by Monitor (NaN where the episode had nothing to measure).
SCORE_KEYS: tuple[str, ...] = (
    "gaze_correctness", "shift_latency_median_s", "false_gaze_shifts_per_min", "interventions",
    "inappropriate_rate", "appropriate", "mediation_recall",
)
# Keys of a zoo entry that are not keywords of the algorithm.
_ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "env_kwargs", "policy_kwargs")
# The learner needs these spaces; the evaluation's Dict/multidiscrete is mapped by LearnedPolicy.
_TRAIN_SPACES = {"obs_mode": "box"}
CHECKPOINT_PREFIX = "rl_model"
_FLOAT_RE = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")
_CKPT_RE = re.compile(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")


def _algo_class(algo: str):
    from stable_baselines3 import A2C, DQN, PPO

    classes = {"ppo": PPO, "a2c": A2C, "dqn": DQN}
    if algo not in classes:
        raise ConfigError(f"unknown algorithm {algo!r}; valid: {list(ALGOS)}")
    return classes[algo]


# --- hyperparameters ------------------------------------------------------------------------

def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID
                     ) -> dict[str, Any]:
    """The zoo entry of ``env_id`` in ``agents/rl/<algo>.yml`` (or ``path``), as a new dict."""
    import yaml

    _algo_class(algo)  # validates the name
    p = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not p.is_file():
        raise ConfigError(f"{p}: hyperparameter file not found")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({exc})") from exc
    if env_id not in data or not isinstance(data[env_id], dict):
        raise ConfigError(f"{p}: no entry for {env_id!r}; found {sorted(data)}")
    hp = dict(data[env_id])
    hp.setdefault("policy", "MlpPolicy")
    hp["env_kwargs"] = dict(hp.get("env_kwargs") or {})
    return hp


def apply_overrides(hp: dict[str, Any], overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """``hp`` with ``overrides``: ``env.KEY`` or any EnvConfig field (``physics``, ``corpus``,
    ...) goes to ``env_kwargs``; anything else (``learning_rate``, ``n_steps``, ``n_envs``,
    ``policy_kwargs``) replaces the hyperparameter."""
    from haru_sim.env.config import EnvConfig

    env_fields = {f.name for f in dataclasses.fields(EnvConfig)} | {"preset"}
    out = {**hp, "env_kwargs": dict(hp.get("env_kwargs") or {})}
    for key, value in (overrides or {}).items():
        if isinstance(value, str) and _FLOAT_RE.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 reads "1e-4" (no dot) as a string
        if key.startswith("env."):
            out["env_kwargs"][key[4:]] = value
        elif key in env_fields:
            out["env_kwargs"][key] = value
        else:
            out[key] = value
    return out


# --- environments ---------------------------------------------------------------------------

class EpisodeScoresInfo(gym.Wrapper):
    """Copies the scalar ``SCORE_KEYS`` of the last step's ``info["episode_scores"]`` to
    top-level info keys (Monitor's ``info_keywords`` reads only those), and drops the
    ``timeline`` object so subprocesses do not pickle it back every episode."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        scores = info.get("episode_scores")
        if scores is not None:
            info = dict(info)
            info.pop("timeline", None)
            for k in SCORE_KEYS:
                v = scores.get(k)
                info[k] = float("nan") if v is None else float(v)
        return obs, reward, terminated, truncated, info


def make_env_fn(env_kwargs: Mapping[str, Any], rank: int, seed: int,
                monitor_file: str | None = None) -> Callable[[], gym.Env]:
    """A picklable factory of one Monitor-ed training env (built inside the subprocess)."""
    kwargs = {**env_kwargs, **_TRAIN_SPACES}

    def _init() -> gym.Env:
        import torch

        import haru_sim  # noqa: F401  (registers the env id in a spawned process)

        torch.set_num_threads(1)  # one core per env process; MM-VAP live mode would thread
        from stable_baselines3.common.monitor import Monitor

        env = gym.make(ENV_ID, **kwargs)
        env = EpisodeScoresInfo(env)
        env = Monitor(env, filename=monitor_file, info_keywords=SCORE_KEYS)
        env.action_space.seed(seed + rank)
        return env

    return _init


def make_vec_env(env_kwargs: Mapping[str, Any], n_envs: int, seed: int,
                 monitor_dir: Path | None = None, tag: str = "run"):
    """``n_envs`` training envs: SubprocVecEnv (spawn), or DummyVecEnv for one. Seeded: env
    ``i`` resets first with ``seed + i``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = []
    for rank in range(n_envs):
        mon = None
        if monitor_dir is not None:
            monitor_dir.mkdir(parents=True, exist_ok=True)
            mon = str(monitor_dir / f"{tag}_env{rank}")
        fns.append(make_env_fn(env_kwargs, rank, seed, mon))
    venv = DummyVecEnv(fns) if n_envs == 1 else SubprocVecEnv(fns, start_method="spawn")
    venv.seed(seed)
    return venv


# --- checkpoints ----------------------------------------------------------------------------

def checkpoints(out_dir: str | Path) -> list[tuple[Path, int]]:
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
    found = checkpoints(out_dir)
    return found[0] if found else None


def _replay_buffer_of(ckpt: Path, steps: int) -> Path:
    # CheckpointCallback's name for the replay buffer saved with a checkpoint.
    return ckpt.parent / f"{CHECKPOINT_PREFIX}_replay_buffer_{steps}_steps.pkl"


@dataclass
class TrainResult:
    """What :func:`train_rl` did: the final model, its step count and where it started."""

    model_path: Path
    num_timesteps: int
    resumed_from: int  # 0 when it started fresh
    wall_s: float
    config: dict[str, Any] = field(default_factory=dict)


def _tensorboard_available() -> bool:
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        return False
    return True


def train_rl(algo: str = "ppo", preset: str = "default", timesteps: int | None = None,
             seed: int = 0, out_dir: str | Path = "runs/rl/ppo_default", n_envs: int | None = None,
             overrides: Mapping[str, Any] | None = None, resume: bool = True, *,
             hyperparams_path: str | Path | None = None, checkpoint_freq: int = 25_000,
             eval_freq: int = 25_000, n_eval_episodes: int = 4, eval_split: str = "validation",
             verbose: int = 0, callbacks: Sequence[Any] = ()) -> TrainResult:
    """Train ``algo`` on ``preset`` for ``timesteps`` env steps (default: the zoo entry's
    ``n_timesteps``) with ``seed``; write everything under ``out_dir`` (see the module doc).

    ``checkpoint_freq`` and ``eval_freq`` count total env steps (over all envs); 0 turns the
    callback off. ``callbacks`` are extra SB3 callbacks (tests use one to simulate a kill).
    With ``resume`` a previous run in ``out_dir`` continues from its newest checkpoint (or is
    returned as it is when its final model already has ``timesteps``); its config must match.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed

    torch.set_num_threads(1)  # small MLPs: threads only contend with the env processes
    cls = _algo_class(algo)
    hp = apply_overrides(load_hyperparams(algo, hyperparams_path), overrides)
    if n_envs is not None:
        hp["n_envs"] = n_envs
    n_envs = int(hp.pop("n_envs", 1))
    target = int(timesteps if timesteps is not None else hp.pop("n_timesteps", 100_000))
    hp.pop("n_timesteps", None)
    if n_envs < 1 or target < 1:
        raise ConfigError(f"need n_envs >= 1 and timesteps >= 1, got {n_envs}, {target}")
    env_kwargs = {"preset": preset, **hp.pop("env_kwargs")}
    policy = hp.pop("policy")
    policy_kwargs = hp.pop("policy_kwargs", None)
    if isinstance(policy_kwargs, str):  # zoo writes them as a Python expression
        raise ConfigError("policy_kwargs must be a YAML mapping (e.g. {net_arch: [64, 64]})")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = {"algo": algo, "seed": seed, "n_envs": n_envs, "policy": policy,
              "policy_kwargs": policy_kwargs, "hyperparams": hp, "env_kwargs": env_kwargs,
              "env_id": ENV_ID}
    config_path = out / "config.json"
    final = out / "model.zip"
    if config_path.is_file() and resume:
        old = json.loads(config_path.read_text())
        old_cmp = {k: v for k, v in old.items() if k not in ("timesteps",)}
        if old_cmp != json.loads(json.dumps(config, default=str)):
            raise ConfigError(f"{out}: holds a run with a different configuration; use another "
                              f"--out or resume=False (--no-resume) to start over")
    config_path.write_text(json.dumps({**config, "timesteps": target}, indent=2, default=str))

    if resume and final.is_file():
        done = _algo_class(algo).load(final, device="cpu").num_timesteps
        if done >= target:
            return TrainResult(final, done, done, 0.0, config)

    set_random_seed(seed)
    t0 = time.perf_counter()
    # A kill while a checkpoint was being written leaves a truncated zip: fall back to the
    # newest one that is whole.
    ckpt = next((c for c in checkpoints(out) if zipfile.is_zipfile(c[0])), None) if resume else None
    start = ckpt[1] if ckpt else 0
    tag = f"run{start}"
    venv = make_vec_env(env_kwargs, n_envs, seed + start, out / "monitor", tag)
    # The eval env: the same settings on the validation split, seeded apart from training.
    eval_kwargs = {**env_kwargs, "split": eval_split}
    eval_env = None
    try:
        if ckpt is not None:
            model = cls.load(ckpt[0], env=venv, device="cpu")
            rb = _replay_buffer_of(*ckpt)
            if algo == "dqn" and rb.is_file():
                model.load_replay_buffer(rb)
            # The vec env was freshly seeded above (seed + start), so a resumed run is
            # reproducible given the same checkpoint, though not bit-identical to an unkilled one.
            if verbose:
                print(f"resuming {ckpt[0]} at {ckpt[1]} steps")
        else:
            model = cls(policy, venv, seed=seed, device="cpu", verbose=verbose,
                        policy_kwargs=policy_kwargs, **hp)
        formats = ["csv"] + (["stdout"] if verbose else [])
        if _tensorboard_available():
            formats.append("tensorboard")
        model.set_logger(configure(str(out / "logs" / tag), formats))

        cbs: list[Any] = []
        if checkpoint_freq > 0:
            cbs.append(CheckpointCallback(
                save_freq=max(checkpoint_freq // n_envs, 1), save_path=str(out / "checkpoints"),
                name_prefix=CHECKPOINT_PREFIX, save_replay_buffer=(algo == "dqn")))
        if eval_freq > 0:
            from stable_baselines3.common.vec_env import DummyVecEnv

            eval_env = DummyVecEnv([make_env_fn(eval_kwargs, 0, seed + 10_000)])
            eval_env.seed(seed + 10_000)
            cbs.append(EvalCallback(
                eval_env, n_eval_episodes=n_eval_episodes, eval_freq=max(eval_freq // n_envs, 1),
                log_path=str(out / "eval"), best_model_save_path=str(out / "best"),
                deterministic=True, verbose=verbose))
        cbs.extend(callbacks)
        remaining = target - model.num_timesteps
        if remaining > 0:
            with warnings.catch_warnings():
                # Subprocess training envs, an in-process eval env: intended.
                warnings.filterwarnings("ignore", message="Training and eval env are not")
                model.learn(remaining, callback=CallbackList(cbs), reset_num_timesteps=False,
                            progress_bar=False)
        model.save(final)
        if checkpoint_freq > 0:
            # The final state as a checkpoint too, so a later, longer target resumes from it.
            last = out / "checkpoints" / f"{CHECKPOINT_PREFIX}_{model.num_timesteps}_steps.zip"
            if not last.is_file():
                model.save(last)
                if algo == "dqn":
                    model.save_replay_buffer(_replay_buffer_of(last, model.num_timesteps))
    finally:
        venv.close()
        if eval_env is not None:
            eval_env.close()
    return TrainResult(final, int(model.num_timesteps), start, time.perf_counter() - t0, config)


def train_seeds(algo: str, seeds: Sequence[int], out_dir: str | Path, *, engine: Any = "local",
                workers: int = 1, **kwargs: Any) -> list[TrainResult]:
    """:func:`train_rl` once per seed in ``out_dir/seed_<s>``, on ``engine`` ("local" or
    "ray"; see :mod:`haru_sim.evaluation.engine`); results in seed order."""
    from haru_sim.evaluation.engine import get_engine

    jobs = [{"algo": algo, "seed": int(s), "out_dir": str(Path(out_dir) / f"seed_{s}"), **kwargs}
            for s in seeds]
    results = list(get_engine(engine).imap_unordered(_train_job, jobs, workers))
    return sorted(results, key=lambda r: r.config["seed"])


def _train_job(kwargs: dict[str, Any]) -> TrainResult:
    return train_rl(**kwargs)


# --- the learned policy ---------------------------------------------------------------------

def _resolve(path: str | Path) -> Path:
    """``path`` as given, else relative to the repository (presets name repo paths)."""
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
    repository), ``algo`` (ppo, a2c, dqn), ``deterministic`` predictions."""

    path: str = ""
    algo: str = "ppo"
    deterministic: bool = True
    # The model file's hash, filled in here (not a parameter): it enters the evaluation's
    # episode key, so retraining a model at the same path re-runs its episodes.
    model_hash: str = field(default="", init=False)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ConfigError(f"algo must be one of {list(ALGOS)}, got {self.algo!r}")
        p = _resolve(self.path) if self.path else None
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
    return _algo_class(algo).load(path, device="cpu", custom_objects=custom)


class LearnedPolicy:
    """The :class:`~haru_sim.policies.base.Policy` of a trained SB3 model."""

    name = "rl"

    def __init__(self, config: LearnedConfig | None = None):
        self.config = config or LearnedConfig()
        if not self.config.path:
            raise ConfigError("the rl policy needs params.path (a model .zip from haru-sim rl train)")
        path = _resolve(self.config.path)
        if not path.is_file():
            raise ConfigError(f"{path}: model not found (train one with `haru-sim rl train`)")
        self.model = _load_model(self.config.algo, str(path), self.config.model_hash)
        space = self.model.observation_space
        if not isinstance(space, gym.spaces.Box) or space.shape != (_OBS_SIZE,):
            raise ConfigError(f"{path}: the model observes {space}; the rl policy needs the flat "
                              f"Box of {_OBS_SIZE} (obs_mode box)")
        act = self.model.action_space
        if isinstance(act, gym.spaces.Discrete) and act.n == 9:
            self._discrete = True
        elif isinstance(act, gym.spaces.MultiDiscrete) and list(act.nvec) == [3, 3]:
            self._discrete = False
        else:
            raise ConfigError(f"{path}: action space {act} is neither Discrete(9) nor "
                              f"MultiDiscrete([3, 3])")

    def reset(self, seed: int | None = None) -> None:
        # Deterministic predictions need no seed; a stochastic one draws from torch's RNG.
        if seed is not None and not self.config.deterministic:
            import torch

            torch.manual_seed(seed)

    def act(self, obs: Mapping[str, Any] | np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        parts = as_obs_dict(obs)
        flat = np.concatenate([parts[k] for k, _ in OBS_LAYOUT]).astype(np.float32)
        a, _ = self.model.predict(flat, deterministic=self.config.deterministic)
        if self._discrete:
            i = int(np.asarray(a).reshape(()))
            return np.array([i // 3, i % 3], dtype=np.int64)  # index = gaze * 3 + intervention
        return np.asarray(a, dtype=np.int64).reshape(2)


_OBS_SIZE = sum(len(names) for _, names in OBS_LAYOUT)

register_policy("rl", LearnedPolicy, LearnedConfig)


def write_agent_preset(model_path: str | Path, algo: str, out_path: str | Path,
                       description: str | None = None) -> Path:
    """An agent preset YAML for a trained model (what ``rl eval`` hands to ``evaluate``)."""
    import yaml

    p = Path(out_path)
    p.parent.mkdir(parents=True, exist_ok=True)
    data = {"description": description or f"{algo.upper()} policy from {model_path}",
            "policy": "rl", "params": {"path": str(Path(model_path).resolve()), "algo": algo}}
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


# --- reporting ------------------------------------------------------------------------------

def seed_summary(rows: Sequence[Any], learned: Sequence[str], others: Sequence[str],
                 label: str = "learned") -> str:
    """A Markdown table: per metric the ``others`` agents' means and the mean +- standard
    deviation (ddof 1) over the ``learned`` agents (one per training seed) of their means.
    ``rows`` are :class:`~haru_sim.evaluation.report.MetricRow`."""
    from haru_sim.evaluation.report import METRICS

    by = {(r.agent, r.metric): r.mean for r in rows}

    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.3f}"

    head = ["metric", *others, f"{label} mean ± sd (n={len(learned)} seeds)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in METRICS:
        vals = [by.get((a, m)) for a in learned]
        vals = [v for v in vals if v is not None]
        if vals:
            sd = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
            cell = f"{float(np.mean(vals)):.3f} ± {sd:.3f}"
        else:
            cell = "-"
        lines.append("| " + " | ".join([m, *(fmt(by.get((a, m))) for a in others), cell]) + " |")
    return "\n".join(lines)


def read_monitor(run_dir: str | Path) -> dict[str, np.ndarray]:
    """A run's Monitor episodes, all envs and resumed segments pooled in step order:
    ``steps`` (the approximate total env step at the episode's end), ``r``, ``l`` and the
    score columns."""
    import csv

    run = Path(run_dir)
    cfg = run / "config.json"
    n_envs = int(json.loads(cfg.read_text()).get("n_envs", 1)) if cfg.is_file() else 1
    rows: list[dict[str, float]] = []
    for f in sorted((run / "monitor").glob("*.monitor.csv")):
        m = re.match(r"run(\d+)_", f.name)
        steps = int(m.group(1)) if m else 0
        with f.open() as fh:
            fh.readline()  # the JSON header line
            for rec in csv.DictReader(fh):
                # This env's episodes spread over all envs: start + n_envs * its own steps.
                steps += n_envs * int(rec["l"])
                rows.append({k: float(v) if v not in ("", None) else float("nan")
                             for k, v in rec.items()} | {"steps": float(steps)})
    rows.sort(key=lambda r: r["steps"])
    keys = rows[0].keys() if rows else ("steps", "r", "l")
    return {k: np.array([r.get(k, float("nan")) for r in rows]) for k in keys}


def _rolling(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` values, NaNs (nothing measured) skipped."""
    out = np.full(len(x), np.nan)
    for i in range(len(x)):
        part = x[max(0, i - window + 1):i + 1]
        part = part[np.isfinite(part)]
        if len(part):
            out[i] = part.mean()
    return out


def plot_training_curve(run_dir: str | Path, out_png: str | Path | None = None,
                        window: int = 10) -> Path:
    """A PNG of a run's training curve: the episode return (rolling mean over ``window``
    episodes) and gaze correctness from the Monitor files, with the EvalCallback's validation
    return when there is one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run_dir)
    mon = read_monitor(run)
    if not len(mon["steps"]):
        raise ConfigError(f"{run}: no monitor files with finished episodes")
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
    ax[0].plot(mon["steps"], _rolling(mon["r"], window), label=f"train (mean of {window})")
    ev = run / "eval" / "evaluations.npz"
    if ev.is_file():
        data = np.load(ev)
        ax[0].plot(data["timesteps"], data["results"].mean(axis=1), "o-", label="validation")
    ax[0].set(xlabel="env steps", ylabel="episode return", title="return")
    ax[0].legend()
    if "gaze_correctness" in mon:
        ax[1].plot(mon["steps"], _rolling(mon["gaze_correctness"], window))
    ax[1].set(xlabel="env steps", ylabel="gaze correctness", title="gaze correctness (train)")
    fig.tight_layout()
    out = Path(out_png) if out_png is not None else run / "training_curve.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
