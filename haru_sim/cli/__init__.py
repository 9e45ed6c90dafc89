"""The ``haru-sim`` command line. Each subcommand group lives in its own module with a
``register(subparsers)`` function; add new groups to ``_GROUPS``."""

from __future__ import annotations

import argparse
import importlib
import sys

from haru_sim.errors import HaruSimError

# Module names under haru_sim.cli, each with register(subparsers).
_GROUPS = ("demo", "robot", "corpus", "vap", "evaluate", "tune", "quality", "video", "rl")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="haru-sim",
        description="A simulated embodied mediator: a MuJoCo Haru-like robot head between two people.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _GROUPS:
        importlib.import_module(f"haru_sim.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except HaruSimError as exc:
        # Expected, user-facing failures (bad input, missing file): one clear line, no traceback.
        print(f"haru-sim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
