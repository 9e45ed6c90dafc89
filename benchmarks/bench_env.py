"""Environment benchmark: steps per second of haru_sim/Mediation-v0 next to Reacher-v5.

    .venv/bin/python benchmarks/bench_env.py [--seconds 3] [--live-seconds 10] [--skip-live]

Prints, measured in this one run on this machine, without rendering:
- environment steps per second with precomputed perception (and oracle), for the default motor
  loop (MuJoCo servos, 100 Hz motor ticks, 10 ms physics steps), the same servos at the MJCF's
  2 ms step (the reference the default is checked against, and the default before), and the
  speed options (20 Hz motor ticks; the kinematic motor model), random actions drawn
  beforehand, resets included (60 s episodes);
- each of those open loop (the recording replayed as it was) and closed loop (the people
  respond to the robot, the default), and the ratio closed / open (target: at least 0.8);
- the same for Gymnasium's Reacher-v5 in the same run, and the ratio (target for the default
  mode: at least 0.5);
- the vectorised env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``,
  kinematic motors) at N = 1, 8 and 64, open and closed loop, at 100 and 20 Hz motor ticks:
  environment steps per second summed over the N sub-environments, and the ratio to
  Reacher-v5's single env (target at N = 64: at least 10);
- the two targets side by side, from the same measurements: the single env in the default
  mode over Reacher-v5 (target 0.5) and the vector env at N = 64 over Reacher-v5's single env
  (target 10), open and closed loop;
- the real-time factor of the live-model mode (seconds of compute per second of dialogue) with
  a default-size, untrained audio+face MMVAPConfig model (timing only), on one torch thread,
  open and closed loop.

The corpus is built here (a 3-minute hand-made dialogue with audio, 64 px faces and cue tracks;
annotation files with the keys ``haru_sim.vap.evaluate.annotate`` writes), so the benchmark
needs nothing on disk. Shared machines are noisy: compare figures within one run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import haru_sim.env  # noqa: F401  (registers the env and its vector entry point)
from haru_sim.dialogue.corpus import Corpus, write_session
from haru_sim.dialogue.model import (
    AUDIO_RATE,
    CueTrack,
    Dialogue,
    DialogueMeta,
    FaceStream,
    InMemoryAudio,
)
from haru_sim.env import HaruMediationEnv
from haru_sim.env.perception import Episode, OraclePerception
from haru_sim.mediation.contract import ANNOTATION_RATE_KEY, annotation_arrays

DURATION = 180.0


def make_dialogue(did: str, seed: int) -> Dialogue:
    rng = np.random.default_rng(seed)
    va: list[list[list[float]]] = [[], []]
    t, spk = 0.5, 0
    while t < DURATION - 3:
        end = min(t + rng.uniform(1.0, 6.0), DURATION - 1)
        va[spk].append([t, end])
        t = end + float(rng.choice([0.2, 0.6, 3.0], p=[0.5, 0.35, 0.15]))
        spk = 1 - spk if rng.random() < 0.7 else spk
    n = int(DURATION * AUDIO_RATE)
    audio = (1e-3 * rng.standard_normal((2, n))).astype(np.float32)
    for k in (0, 1):
        for s, e in va[k]:
            audio[k, int(s * AUDIO_RATE):int(e * AUDIO_RATE)] *= 100
    nf = int(DURATION * 25)
    cues = tuple({"mouth_open": CueTrack("mouth_open", 25.0, rng.random((nf, 1)), ("open",)),
                  "head_pose": CueTrack("head_pose", 25.0, 0.05 * rng.standard_normal((nf, 3)),
                                        ("yaw", "pitch", "roll"))} for _ in range(2))
    faces = tuple(FaceStream(25.0, rng.integers(0, 255, (nf, 64, 64), dtype=np.uint8),
                             np.ones(nf, bool)) for _ in range(2))
    return Dialogue(DialogueMeta(id=did), DURATION, (np.array(va[0]), np.array(va[1])),
                    audio=InMemoryAudio(audio), cues=cues, faces=faces)  # type: ignore[arg-type]


def make_corpus(root: Path) -> tuple[Path, Path]:
    ids = []
    ann = root / "annotations"
    ann.mkdir(parents=True)
    for i in range(3):
        d = make_dialogue(f"bench-{i}", i)
        write_session(d, root / d.id)
        ids.append(d.id)
        p = OraclePerception()
        p.reset(Episode(d, 0.0, d.duration), np.random.default_rng(0))
        arrays = annotation_arrays(p.rows)
        np.savez(ann / f"{d.id}.npz", **arrays, **{ANNOTATION_RATE_KEY: np.float64(50.0)})
    Corpus.create(root, ids, fractions=(1.0, 0.0, 0.0))
    return root, ann


def steps_per_second(env: gym.Env, seconds: float, seed: int = 0) -> tuple[float, float]:
    """``(steps per wall-clock second, steps per CPU second of this process)``; the second is
    less sensitive to other jobs on a shared machine."""
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(4096)]
    env.reset(seed=seed)
    for a in actions[:50]:  # warm-up
        env.step(a)
    env.reset(seed=seed + 1)
    n, start, cpu, episode = 0, time.perf_counter(), time.process_time(), 1
    while (elapsed := time.perf_counter() - start) < seconds:
        _, _, terminated, truncated, _ = env.step(actions[n % len(actions)])
        n += 1
        if terminated or truncated:
            episode += 1
            env.reset(seed=seed + episode)
    return n / elapsed, n / max(time.process_time() - cpu, 1e-9)


def vector_steps_per_second(envs, seconds: float, seed: int = 0) -> tuple[float, float]:
    """``steps_per_second`` of a vector env: sub-environment steps (N per call), its own
    next-step autoreset inside."""
    envs.action_space.seed(seed)
    actions = [envs.action_space.sample() for _ in range(256)]
    envs.reset(seed=seed)
    for a in actions[:20]:  # warm-up
        envs.step(a)
    n, start, cpu = 0, time.perf_counter(), time.process_time()
    while (elapsed := time.perf_counter() - start) < seconds:
        envs.step(actions[n % len(actions)])
        n += 1
    n *= envs.num_envs
    return n / elapsed, n / max(time.process_time() - cpu, 1e-9)


def make_reacher() -> gym.Env:
    """Gymnasium's Reacher-v5. Its module imports ``imageio`` for rendering only; where that
    package is absent (it is not a haru-sim dependency) an empty stand-in lets it load, since
    nothing here renders."""
    import importlib.util
    import sys
    import types

    if importlib.util.find_spec("imageio") is None:
        sys.modules.setdefault("imageio", types.ModuleType("imageio"))
    return gym.make("Reacher-v5")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    parser.add_argument("--live-seconds", type=float, default=10.0,
                        help="seconds of dialogue for the live-model real-time factor")
    parser.add_argument("--skip-live", action="store_true", help="leave out the live model")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        corpus, ann = make_corpus(Path(tmp))
        common = dict(corpus=str(corpus), annotations=str(ann), episode_seconds=60.0)
        variants = [
            ("precomputed, MuJoCo servos, 100 Hz motor (default)", dict()),
            ("precomputed, MuJoCo servos at the MJCF's 2 ms step (reference), 100 Hz motor",
             dict(physics_timestep_s=0.002)),
            ("precomputed, MuJoCo servos, 20 Hz motor", dict(motor_rate_hz=20.0)),
            ("precomputed, kinematic motors, 100 Hz motor", dict(physics="kinematic")),
            ("precomputed, kinematic motors, 20 Hz motor",
             dict(physics="kinematic", motor_rate_hz=20.0)),
            ("oracle, MuJoCo servos, 100 Hz motor", dict(perception="oracle")),
            ("oracle, kinematic motors, 20 Hz motor",
             dict(perception="oracle", physics="kinematic", motor_rate_hz=20.0)),
        ]
        reacher = make_reacher()
        first = steps_per_second(reacher, args.seconds)
        rows = []
        for name, kw in variants:
            for response in ("open_loop", "closed_loop"):
                env = HaruMediationEnv(**common, **kw, response=response)
                rows.append((f"{name}, {response.replace('_', ' ')}",
                             steps_per_second(env, args.seconds)))
        vector_rows = []
        for n_envs in (1, 8, 64):
            for motor_hz in (100.0, 20.0):
                for response in ("open_loop", "closed_loop"):
                    envs = gym.make_vec("haru_sim/Mediation-v0", num_envs=n_envs,
                                        vectorization_mode="vector_entry_point", **common,
                                        motor_rate_hz=motor_hz, response=response)
                    vector_rows.append((n_envs, motor_hz, response,
                                        vector_steps_per_second(envs, args.seconds)))
                    envs.close()
        last = steps_per_second(reacher, args.seconds)  # before and after: the load drifts
        reacher_wall, reacher_cpu = 0.5 * (first[0] + last[0]), 0.5 * (first[1] + last[1])

        print("## Steps per second (no rendering, resets included, random actions)")
        print("| environment | steps/s (wall) | steps/s (CPU time) | x Reacher-v5 (wall) | "
              "x Reacher-v5 (CPU time) | x real time (wall) | closed / open (CPU time) |")
        print("|---|---|---|---|---|---|---|")
        print(f"| Reacher-v5 (gymnasium, same run) | {reacher_wall:,.0f} | {reacher_cpu:,.0f} "
              "| 1.00 | 1.00 | | |")
        for i, (name, (wall, cpu)) in enumerate(rows):
            ratio = f"{cpu / rows[i - 1][1][1]:.2f}" if i % 2 else ""
            print(f"| Mediation-v0, {name} | {wall:,.0f} | {cpu:,.0f} | "
                  f"{wall / reacher_wall:.2f} | {cpu / reacher_cpu:.2f} | {wall / 20:,.0f} | "
                  f"{ratio} |")

        print("\n## Vectorised env (gym.make_vec, vector_entry_point; kinematic motors), "
              "precomputed perception")
        print("| N | motor ticks | response | steps/s (wall, all N) | steps/s (CPU time) | "
              "x Reacher-v5 single env (wall) | x Reacher-v5 (CPU time) |")
        print("|---|---|---|---|---|---|---|")
        for n_envs, motor_hz, response, (wall, cpu) in vector_rows:
            print(f"| {n_envs} | {motor_hz:.0f} Hz | {response.replace('_', ' ')} | {wall:,.0f} | "
                  f"{cpu:,.0f} | {wall / reacher_wall:.2f} | {cpu / reacher_cpu:.2f} |")

        print("\n## Targets (CPU-time ratios of this run; wall-clock ratios in the tables above)")
        print("| figure | x Reacher-v5 (CPU time) | x Reacher-v5 (wall) | target |")
        print("|---|---|---|---|")
        for i, response in enumerate(("open loop", "closed loop")):
            wall, cpu = rows[i][1]
            print(f"| single env, default mode (MuJoCo servos, 100 Hz motor), {response} / "
                  f"Reacher-v5 | {cpu / reacher_cpu:.2f} | {wall / reacher_wall:.2f} | 0.5 |")
        for n_envs, motor_hz, response, (wall, cpu) in vector_rows:
            if n_envs == 64 and motor_hz == 100.0:
                print(f"| vector env N = 64 (100 Hz motor), {response.replace('_', ' ')} / "
                      f"Reacher-v5 single env | {cpu / reacher_cpu:.2f} | "
                      f"{wall / reacher_wall:.2f} | 10 |")

        if args.skip_live:
            return
        import torch

        from haru_sim.vap.model import MMVAP, MMVAPConfig

        torch.manual_seed(0)
        model = MMVAP(MMVAPConfig())  # default size, untrained: timing only
        params = sum(p.numel() for p in model.parameters()) / 1e6
        print(f"\n## Live model (default MMVAPConfig, {params:.2f} M parameters, untrained, "
              "1 torch thread; the robot speaks up every 5 s)")
        print("| figure | open loop | closed loop |")
        print("|---|---|---|")
        figures = []
        for response in ("open_loop", "closed_loop"):
            env = HaruMediationEnv(corpus=str(corpus), perception="live", model=model,
                                   episode_seconds=args.live_seconds, torch_threads=1,
                                   response=response)
            env.reset(seed=0)
            start, n, truncated = time.perf_counter(), 0, False
            while not truncated:
                _, _, _, truncated, _ = env.step(np.array([n // 20 % 2, 2 if n % 100 == 50
                                                           else 0]))
                n += 1
            figures.append((time.perf_counter() - start, n))
        (e0, n0), (e1, n1) = figures
        print(f"| real-time factor (compute s / dialogue s) | {e0 / args.live_seconds:.2f} | "
              f"{e1 / args.live_seconds:.2f} |")
        print(f"| env steps/s | {n0 / e0:,.0f} | {n1 / e1:,.0f} |")
        print(f"| per 20 ms model frame | {e0 / (args.live_seconds * 50) * 1e3:.2f} ms | "
              f"{e1 / (args.live_seconds * 50) * 1e3:.2f} ms |")

if __name__ == "__main__":
    main()
