"""RL benchmark: PPO training throughput and ``evaluate`` wall time per execution engine.

    .venv/bin/python benchmarks/bench_rl.py [--timesteps 4096] [--vector-envs 8,32]
        [--dialogues 4] [--seeds 3] [--skip-evaluate]

Prints, measured in this one run on this machine:
- PPO training throughput (env steps per second, the learn loop only: the spawn start-up of the
  subprocess envs is timed apart) with 1 env (SB3 DummyVecEnv) and 2 envs (SB3
  SubprocVecEnv, spawn), ``agents/rl/ppo.yml`` with its fast env settings (kinematic physics,
  20 Hz motors) and its reward, one decision per control step and no frame stack (so a
  learner step is an env step and every variant runs the same network on the same input);
- the same PPO through ``rl train --vec-env vector`` (``haru_sim.training.vec_env``: N
  episodes stepped at once in one process, with the training wrappers) for each
  ``--vector-envs`` N, the rollout kept at 512 steps (``n_steps`` 512 / N per env);
- what exact resume costs: writing one checkpoint (model, RNG states, each env's episode so far)
  and restoring one in a fresh vec env (replaying the episode in progress), 1 env;
- ``evaluate`` wall time for reactive + mmvap on the first ``--dialogues`` test dialogues with
  ``--seeds`` seeds (the preset's 60 s windows, kinematic physics, 20 Hz motors), in this
  process and in a 2-process local pool, then the same episodes as Ray tasks
  (``--engine ray``) when Ray is installed (``pip install 'haru-sim[ray]'``), else "skipped".

Uses the preset's corpus (the default: corpora/synth60 with precomputed annotations). Torch runs
on one thread per process. Shared machines are noisy: compare figures within one run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch

#: Every variant trains the same learner: one decision per control step, no frame stack,
#: 512-step rollouts, 30 s episodes.
SAME_LEARNER = {"n_steps": 512, "episode_seconds": 30.0, "frame_stack": 1, "action_repeat": 1}


def _timer_callback(marks: dict[str, float]):
    from stable_baselines3.common.callbacks import BaseCallback

    class Timer(BaseCallback):
        def _on_training_start(self) -> None:
            marks["start"] = time.perf_counter()
            marks["start_steps"] = self.model.num_timesteps

        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            marks["end"] = time.perf_counter()
            marks["end_steps"] = self.model.num_timesteps

    return Timer()


def bench_ppo(preset: str, timesteps: int, n_envs: int, tmp: Path) -> tuple[float, float]:
    """(env steps per second in learn, total seconds including env start-up)."""
    from haru_sim.training import train_rl

    marks: dict[str, float] = {}
    t0 = time.perf_counter()
    # n_steps 512 per env: several PPO updates even in a short run.
    train_rl("ppo", preset=preset, timesteps=timesteps, seed=0, out_dir=tmp / f"ppo{n_envs}",
             n_envs=n_envs, overrides=SAME_LEARNER, resume=False, checkpoint_freq=0,
             eval_freq=0, callbacks=[_timer_callback(marks)])
    total = time.perf_counter() - t0
    steps = marks["end_steps"] - marks["start_steps"]
    return steps / (marks["end"] - marks["start"]), total


def bench_vector(preset: str, timesteps: int, n_envs: int, tmp: Path) -> tuple[float, float]:
    """(env steps per second in learn, total seconds) of the same PPO through ``rl train
    --vec-env vector`` (:class:`haru_sim.training.vec_env.TrainingVecEnv`: ``n_envs``
    episodes stepped at once in one process, with the training wrappers)."""
    from haru_sim.training import train_rl

    # n_steps per env: keep the rollout (n_steps * n_envs) as in the 1-env case
    n_steps = max(SAME_LEARNER["n_steps"] // n_envs, 16)
    overrides = {**SAME_LEARNER, "n_steps": n_steps, "batch_size": min(64, n_steps * n_envs)}
    marks: dict[str, float] = {}
    t0 = time.perf_counter()
    train_rl("ppo", preset=preset, timesteps=timesteps, seed=0, out_dir=tmp / f"vec{n_envs}",
             n_envs=n_envs, overrides=overrides, resume=False, checkpoint_freq=0,
             eval_freq=0, callbacks=[_timer_callback(marks)], vec_env="vector")
    steps = marks["end_steps"] - marks["start_steps"]
    return steps / (marks["end"] - marks["start"]), time.perf_counter() - t0


def bench_resume(preset: str, timesteps: int, tmp: Path) -> tuple[float, float, int]:
    """(seconds to write a checkpoint, seconds to restore it, steps replayed) after a 1-env
    PPO run of ``timesteps`` steps."""
    from haru_sim.policies.learned import algo_class
    from haru_sim.training import make_vec_env, resumable_checkpoint, save_checkpoint, train_rl
    from haru_sim.training.checkpoints import restore_training_state

    out = tmp / "resume"
    r = train_rl("ppo", preset=preset, timesteps=timesteps, seed=0, out_dir=out, n_envs=1,
                 overrides={"n_steps": 512}, resume=False, checkpoint_freq=0, eval_freq=0)
    ckpt, _ = resumable_checkpoint(out)
    venv = make_vec_env(r.config["env_kwargs"], 1, 0, frame_stack=r.config["frame_stack"],
                        action_repeat=r.config["action_repeat"])
    try:
        model = algo_class("ppo").load(ckpt, env=venv, device="cpu")
        t0 = time.perf_counter()
        restore_training_state(model, ckpt)
        restore_s = time.perf_counter() - t0
        replayed = len(venv.env_method("resume_state")[0]["actions"])
        t0 = time.perf_counter()
        save_checkpoint(model, tmp / "resave")
        save_s = time.perf_counter() - t0
    finally:
        venv.close()
    return save_s, restore_s, replayed


def bench_evaluate(preset: str, episodes: int, seeds: int, tmp: Path) -> None:
    from haru_sim.evaluation.engine import get_engine, ray_available
    from haru_sim.evaluation.evaluate import build_specs, evaluate
    from haru_sim.evaluation.runner import dialogue_ids, run_episode

    overrides = {"physics": "kinematic", "motor_rate_hz": 20}
    dialogues = dialogue_ids(preset, split="test")[:episodes]
    agents = ["reactive", "mmvap"]
    n = len(agents) * len(dialogues) * seeds
    for workers in (1, 2):
        t0 = time.perf_counter()
        evaluate(agents, preset=preset, seeds=range(seeds), out_dir=tmp / f"ev{workers}",
                 workers=workers, overrides=overrides, dialogues=dialogues, progress=False,
                 n_boot=200)
        print(f"evaluate local, workers={workers}: {n} episodes in "
              f"{time.perf_counter() - t0:.2f} s")
    specs = build_specs(agents, dialogues, range(seeds), preset=preset, overrides=overrides)
    t0 = time.perf_counter()
    list(get_engine("local").imap_unordered(run_episode, specs, workers=2))
    print(f"engine local (spawn pool), workers=2: {n} episodes in {time.perf_counter() - t0:.2f} s")
    if ray_available():
        eng = get_engine("ray")
        t0 = time.perf_counter()
        list(eng.imap_unordered(run_episode, specs, workers=2))
        print(f"engine ray, 2 in flight: {n} episodes in {time.perf_counter() - t0:.2f} s "
              f"(includes ray.init)")
    else:
        print("engine ray: skipped (ray not installed; pip install 'haru-sim[ray]')")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=4096)
    ap.add_argument("--vector-envs", default="8,32",
                    help="episodes at once in the vectorised env (comma-separated)")
    ap.add_argument("--skip-evaluate", action="store_true", help="only the training figures")
    ap.add_argument("--dialogues", type=int, default=4, help="test dialogues for evaluate")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per dialogue for evaluate")
    ap.add_argument("--preset", default="default")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"cpus={os.cpu_count()} load average={os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for n_envs in (1, 2):
            sps, total = bench_ppo(args.preset, args.timesteps, n_envs, tmp)
            kind = "DummyVecEnv" if n_envs == 1 else "SubprocVecEnv"
            print(f"PPO n_envs={n_envs} ({kind}): {sps:.0f} env steps/s in learn "
                  f"({args.timesteps} steps, {total:.1f} s with start-up)")
        for n in [int(x) for x in args.vector_envs.split(",") if x.strip()]:
            got = bench_vector(args.preset, args.timesteps, n, tmp)
            print(f"PPO vectorised env, {n} episodes at once: {got[0]:.0f} env steps/s in "
                  f"learn ({args.timesteps} steps, {got[1]:.1f} s with start-up)")
        save_s, restore_s, replayed = bench_resume(args.preset, args.timesteps, tmp)
        print(f"checkpoint write {1000 * save_s:.0f} ms; restore {1000 * restore_s:.0f} ms "
              f"(replaying {replayed} steps of the episode in progress)")
        if not args.skip_evaluate:
            bench_evaluate(args.preset, args.dialogues, args.seeds, tmp)


if __name__ == "__main__":
    main()
