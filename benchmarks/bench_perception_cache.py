"""Cost of ``perception: va_only`` with a model on Switchboard: the model pass and the stepping.

The evaluation builds a fresh environment for every episode, so without a cache every episode
re-ran the VA-only MM-VAP over the whole call. Since the per-dialogue outputs are cached (in
process and on disk, :mod:`haru_sim.env.perception`), only a dialogue's first episode pays for
it. This runs ``--episodes`` episodes of the ``switchboard`` preset, each in a new environment
(as ``haru-sim evaluate`` does), on the same call and seed, and prints per episode the CPU and
wall seconds of ``reset`` (where the model runs) and of the steps (a fixed policy: gaze at the
group, no prompt), plus whether the model ran.

    .venv/bin/python benchmarks/bench_perception_cache.py                # cold cache folder
    .venv/bin/python benchmarks/bench_perception_cache.py --keep-cache   # the user cache

The cold run points ``HARU_SIM_CACHE`` at a new temporary folder, so episode 1 always runs the
model; ``--no-disk`` leaves only the in-process cache (episode 1 of a second process would run
the model again).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--dialogue", default=None, help="a Switchboard val call (default: the first)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep-cache", action="store_true", help="use the user cache folder")
    ap.add_argument("--no-disk", action="store_true", help="in-process cache only")
    args = ap.parse_args()
    if not args.keep_cache:
        os.environ["HARU_SIM_CACHE"] = tempfile.mkdtemp(prefix="haru-sim-bench-cache-")
    if args.no_disk:
        os.environ["HARU_SIM_PERCEPTION_CACHE"] = "memory"

    import numpy as np
    import torch

    import haru_sim.vap.evaluate as vap_evaluate
    from haru_sim.env import HaruMediationEnv

    torch.set_num_threads(1)
    calls = {"n": 0}
    real = vap_evaluate.model_outputs

    def counted(*a, **kw):
        calls["n"] += 1
        return real(*a, **kw)

    vap_evaluate.model_outputs = counted
    print(f"preset switchboard, perception va_only, 1 torch thread, cache "
          f"{os.environ.get('HARU_SIM_CACHE', 'user cache')}"
          f"{' (in process only)' if args.no_disk else ''}")
    for k in range(args.episodes):
        before = calls["n"]
        wall, cpu = time.perf_counter(), time.process_time()
        env = HaruMediationEnv(preset="switchboard", dialogue_id=args.dialogue)
        env.reset(seed=args.seed)
        reset_wall, reset_cpu = time.perf_counter() - wall, time.process_time() - cpu
        wall, cpu = time.perf_counter(), time.process_time()
        steps, done = 0, False
        while not done:
            _, _, terminated, truncated, _ = env.step(np.array([2, 0]))
            steps += 1
            done = terminated or truncated
        step_wall, step_cpu = time.perf_counter() - wall, time.process_time() - cpu
        print(f"episode {k + 1} ({env.episode.dialogue.id}, {steps} steps): reset "
              f"{reset_cpu:.2f} s CPU ({reset_wall:.2f} s wall), steps {step_cpu:.2f} s CPU "
              f"({step_wall:.2f} s wall); model ran: {calls['n'] > before}")
        env.close()


if __name__ == "__main__":
    main()
