"""``train_rl``: one Stable-Baselines3 run on ``haru_sim/Mediation-v0``, resumable exactly.

``out_dir`` gets::

    checkpoints/rl_model_<steps>_steps.zip   after an update, every checkpoint_freq env steps,
              (+ .resume.pkl, DQN: replay)   and at the end (see haru_sim.training.checkpoints)
    eval/evaluations.npz, scores.jsonl       validation through the episode runner (see
    best/best_model.zip                      haru_sim.training.validation)
    monitor/run<start>_env<rank>.monitor.csv per-episode return, length, scores, env step
    logs/run<start>/progress.csv             SB3 logger (and TensorBoard events when installed)
    model.zip, config.json                   the final model and everything it was trained with

A killed run resumes when called again with the same ``out_dir`` (and configuration): the
newest whole checkpoint is loaded, its envs are rebuilt mid-episode and its RNG states
restored, and training continues with ``reset_num_timesteps=False`` to the target: the weights
are those of a run that was never killed. VecNormalize is not used (the observations are
already scaled to about [-1, 1], except a few clipped counters).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ENV_ID, OBS_COLUMNS
from haru_sim.policies.learned import algo_class, record_observation_layout
from haru_sim.training.checkpoints import (
    CHECKPOINT_PREFIX,
    make_checkpoint_callback,
    restore_training_state,
    resumable_checkpoint,
    save_checkpoint,
    set_rng_states,
)
from haru_sim.training.envs import TRAIN_SPACES, make_vec_env
from haru_sim.training.hyperparams import apply_overrides, check_algo_kwargs, load_hyperparams
from haru_sim.training.priors import apply_intervention_prior
from haru_sim.training.validation import make_validation_callback, validation_specs

#: The eval env's seed offset from the run's seed (its episodes differ from training's).
EVAL_SEED_OFFSET = 10_000
#: Where the training episodes run: one process per env (SB3), or the vectorised env.
VEC_ENVS: tuple[str, ...] = ("subproc", "vector")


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
             eval_overrides: Mapping[str, Any] | None = None, verbose: int = 0,
             callbacks: Sequence[Any] = (), vec_env: str = "subproc") -> TrainResult:
    """Train ``algo`` on ``preset`` for ``timesteps`` env steps (default: the zoo entry's
    ``n_timesteps``) with ``seed``; write everything under ``out_dir`` (see the module doc).

    ``timesteps``, ``checkpoint_freq`` and ``eval_freq`` count the learner's steps over all envs
    (with ``action_repeat`` k each is k env steps; the Monitor files count env steps); 0 turns them
    off (a final checkpoint is still written, so a longer target can extend the run).
    ``eval_overrides``: env settings of the validation episodes on top of the training ones
    (``{"corpus": ..., "annotations": ...}``: validate on another corpus's ``eval_split``).
    ``vec_env``: ``"subproc"`` (one process per env, SB3's ``SubprocVecEnv``; a
    ``DummyVecEnv`` for one) or ``"vector"`` (the ``n_envs`` episodes stepped at once in one
    process, :class:`~haru_sim.training.vec_env.TrainingVecEnv`; kinematic physics only).
    ``callbacks`` are extra SB3 callbacks (tests use one to simulate a kill). With ``resume`` a
    previous run in ``out_dir`` continues from its newest checkpoint (or is returned as it is
    when its final model already has ``timesteps``); its configuration must match.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed

    torch.set_num_threads(1)  # small MLPs: threads only contend with the env processes
    cls = algo_class(algo)
    hp = apply_overrides(load_hyperparams(algo, hyperparams_path), overrides)
    if n_envs is not None:
        hp["n_envs"] = n_envs
    n_envs = int(hp.pop("n_envs", 1))
    frame_stack = int(hp.pop("frame_stack", 1) or 1)
    action_repeat = int(hp.pop("action_repeat", 1) or 1)
    prior = hp.pop("intervention_prior", None)
    imitation = hp.pop("imitation", None)
    if imitation is not None:
        from haru_sim.training.imitation import imitation_config

        imitation = imitation_config(imitation)
        if algo not in ("ppo", "a2c"):
            raise ConfigError(f"imitation (behaviour cloning) needs ppo or a2c, not {algo}",
                              field="imitation")
    target = int(timesteps if timesteps is not None else hp.pop("n_timesteps", 100_000))
    hp.pop("n_timesteps", None)
    if vec_env not in VEC_ENVS:
        raise ConfigError(f"vec_env must be one of {list(VEC_ENVS)}, got {vec_env!r}",
                          field="vec_env")
    if n_envs < 1 or target < 1:
        raise ConfigError(f"need n_envs >= 1 and timesteps >= 1, got {n_envs}, {target}")
    for name, value in (("frame_stack", frame_stack), ("action_repeat", action_repeat)):
        if value < 1:
            raise ConfigError(f"{name} must be >= 1, got {value}", field=name)
    for name, value in (("checkpoint_freq", checkpoint_freq), ("eval_freq", eval_freq)):
        if value < 0:
            raise ConfigError(f"{name} must be >= 0 (0: off), got {value}", field=name)
    env_kwargs = {"preset": preset, **hp.pop("env_kwargs")}
    policy = hp.pop("policy")
    policy_kwargs = hp.pop("policy_kwargs", None)
    if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
        # The zoo writes them as a Python expression, which is not read here.
        raise ConfigError("policy_kwargs must be a YAML mapping (e.g. {net_arch: [64, 64]})",
                          field="policy_kwargs")
    check_algo_kwargs(algo, hp, source=hyperparams_path or f"agents/rl/{algo}.yml (or --set)")

    # The env settings are checked here, naming the option, rather than in the env processes.
    from haru_sim.env.config import load_config

    env_settings = {k: v for k, v in env_kwargs.items() if k != "preset"}
    load_config(preset, **env_settings, **TRAIN_SPACES)
    if eval_freq > 0:
        eval_kwargs = {**env_kwargs, **dict(eval_overrides or {})}
        load_config(preset, **{**{k: v for k, v in eval_kwargs.items() if k != "preset"},
                               "split": eval_split}, **TRAIN_SPACES)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = {"algo": algo, "seed": seed, "n_envs": n_envs, "frame_stack": frame_stack,
              "action_repeat": action_repeat, "intervention_prior": prior,
              **({} if imitation is None else {"imitation": asdict(imitation)}),
              **({} if vec_env == "subproc" else {"vec_env": vec_env}),
              "obs_columns": list(OBS_COLUMNS), "policy": policy,
              "policy_kwargs": policy_kwargs, "hyperparams": hp, "env_kwargs": env_kwargs,
              "env_id": ENV_ID, "eval": {"split": eval_split, "episodes": n_eval_episodes,
                                          "overrides": dict(eval_overrides or {})}}
    config_path = out / "config.json"
    final = out / "model.zip"
    if config_path.is_file() and resume:
        old = json.loads(config_path.read_text())
        old_cmp = {k: v for k, v in old.items() if k not in ("timesteps",)}
        if old_cmp != json.loads(json.dumps(config, default=str)):
            raise ConfigError(f"{out}: holds a run with a different configuration; use another "
                              f"--out or resume=False (--no-resume) to start over", source=out)
    config_path.write_text(json.dumps({**config, "timesteps": target}, indent=2, default=str))

    if not resume:
        _clear_previous_run(out)
    ckpt = resumable_checkpoint(out) if resume else None
    if ckpt is not None and ckpt[1] >= target and final.is_file():
        return TrainResult(final, ckpt[1], ckpt[1], 0.0, config)

    set_random_seed(seed)
    t0 = time.perf_counter()
    start = ckpt[1] if ckpt else 0
    tag = f"run{start}"
    if vec_env == "vector":
        from haru_sim.training.vec_env import TrainingVecEnv

        venv = TrainingVecEnv(env_kwargs, n_envs, seed, out / "monitor", tag,
                              frame_stack=frame_stack, action_repeat=action_repeat)
    else:
        venv = make_vec_env(env_kwargs, n_envs, seed, out / "monitor", tag,
                            frame_stack=frame_stack, action_repeat=action_repeat)
    rng_states = None
    try:
        if ckpt is not None:
            model = cls.load(ckpt[0], env=venv, device="cpu")
            rng_states = restore_training_state(model, ckpt[0])
            if verbose:
                print(f"resuming {ckpt[0]} at {ckpt[1]} steps")
        else:
            model = cls(policy, venv, seed=seed, device="cpu", verbose=verbose,
                        policy_kwargs=policy_kwargs, **hp)
            # The columns by name (and the stack) go into every saved zip: a model keeps
            # loading when the contract gains columns (haru_sim.policies.learned).
            record_observation_layout(model, OBS_COLUMNS, frame_stack, action_repeat)
            if prior is not None:  # interventions are rare (haru_sim.training.priors)
                apply_intervention_prior(model, float(prior))
            if imitation is not None:  # start from a clone of a scripted agent
                from haru_sim.training.imitation import warm_start

                warm_start(model, imitation, out / "imitation", env_kwargs, seed,
                           float(hp.get("gamma", 0.99)), frame_stack, action_repeat, verbose)
        formats = ["csv"] + (["stdout"] if verbose else [])
        if _tensorboard_available():
            formats.append("tensorboard")
        model.set_logger(configure(str(out / "logs" / tag), formats))

        cbs: list[Any] = []
        if checkpoint_freq > 0:
            cbs.append(make_checkpoint_callback(out, checkpoint_freq, start))
        if eval_freq > 0:
            # The same settings on the validation split, seeded apart from training.
            specs = validation_specs(eval_kwargs, eval_split, n_eval_episodes,
                                     seed + EVAL_SEED_OFFSET)
            cbs.append(make_validation_callback(out, specs, eval_freq, start, verbose,
                                                at_start=imitation is not None))
        cbs.extend(callbacks)
        if rng_states is not None:
            set_rng_states(rng_states)
        remaining = target - model.num_timesteps
        if remaining > 0:
            model.learn(remaining, callback=CallbackList(cbs), reset_num_timesteps=False,
                        progress_bar=False)
        # The final state as a checkpoint too, so a later, longer target resumes from it.
        save_checkpoint(model, out)
        model.save(final)
    finally:
        venv.close()
    return TrainResult(final, int(model.num_timesteps), start, time.perf_counter() - t0, config)


def _clear_previous_run(out: Path) -> None:
    """Starting over: a previous run's checkpoints and Monitor files would be taken for this
    run's (a later resume, the training curve)."""
    for pattern in (f"checkpoints/{CHECKPOINT_PREFIX}_*", "monitor/*.monitor.csv",
                    "imitation/*"):
        for p in out.glob(pattern):
            p.unlink()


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
