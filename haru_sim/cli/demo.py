"""``haru-sim demo``: the main job on the shipped defaults.

For now: the robot's gaze sweep A -> B -> A, written as a video, with the measured gaze-shift
times printed. (The mediation comparison against the reactive baseline replaces it once the
environment lands.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from haru_sim.cli.robot import add_sweep_arguments, run_sweep


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job on the shipped defaults")
    add_sweep_arguments(p)
    p.set_defaults(func=_demo, out=Path("out/demo/gaze_sweep.mp4"))


def _demo(args: argparse.Namespace) -> int:
    print("haru-sim demo: the robot looks at A, then B, then A; gaze-shift times measured:")
    run_sweep(args)
    return 0
