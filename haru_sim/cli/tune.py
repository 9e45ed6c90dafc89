"""``haru-sim tune``: grid-search an agent's documented parameters on the validation split.

``tune --agent reactive --preset default --split validation [--corpus C] [--seeds 0,1,2]
[--objective TEXT] [--constraint METRIC>=X ...] [--space NAME=V1,V2 ...] [--out DIR]
[--write PATH] [--workers N] [--set key=value ...]``: every combination of the search space
(the policy's documented grid, :data:`haru_sim.evaluation.tune.GRIDS`, or the ``--space``
options, which then are the whole space) is evaluated on every dialogue of the split with
every seed; the tuned agent preset (with its provenance) is written to ``--write`` (default
``--out/<agent>_tuned.yaml``), the trials to ``--out/trials.csv`` / ``trials.jsonl`` as they
finish. Rerunning with the same ``--out`` skips finished episodes.

``--split test`` (or ``--corpus swb:test``) is refused: the test split is for the final
``haru-sim evaluate``. Objectives: ``gaze_correctness``, ``"0.7*gaze_correctness -
0.3*inappropriate_rate"``, ``"min inappropriate_rate" --constraint mediation_recall>=0.6``
(see :mod:`haru_sim.evaluation.tune`).
"""

from __future__ import annotations

import argparse
import shlex
import sys

from haru_sim.cli.evaluate import (
    _f,
    _ints,
    add_window_options,
    one_agent,
    parse_sets,
    positive_int,
)
from haru_sim.errors import ConfigError


def parse_space(items: list[str] | None) -> dict[str, list]:
    """``NAME=V1,V2,...`` options (values parsed as YAML: ``0.2``, ``null``, ``true``)."""
    import yaml

    space: dict[str, list] = {}
    for item in items or []:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise ConfigError(f"--space expects NAME=V1,V2,..., got {item!r}", field="--space")
        if name in space:
            raise ConfigError(f"--space names {name!r} twice", field="--space")
        try:
            space[name] = [yaml.safe_load(v) for v in values.split(",") if v.strip()]
        except yaml.YAMLError as exc:
            raise ConfigError(f"--space {item!r}: a value is not valid YAML ({exc})",
                              field="--space") from exc
    return space


def register(subparsers) -> None:
    t = subparsers.add_parser("tune", help="tune an agent's parameters on the validation split")
    t.add_argument("--agent", required=True, help="agent preset (agents/<name>.yaml) or YAML path")
    t.add_argument("--preset", default="default", help="environment preset (envs/<name>.yaml)")
    t.add_argument("--corpus", default=None,
                   help="corpus folder, or swb:val / swb:train (default: the preset's)")
    t.add_argument("--split", default="validation",
                   help="validation (default) or train; test is refused")
    t.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    t.add_argument("--objective", default="gaze_correctness",
                   help="a metric, or a weighted sum such as "
                        "'0.7*gaze_correctness - 0.3*inappropriate_rate'; prefix min/max to "
                        "choose the direction (default gaze_correctness)")
    t.add_argument("--constraint", dest="constraints", action="append", default=[],
                   metavar="METRIC>=X", help="a constraint on a metric (repeatable), e.g. "
                                             "mediation_recall>=0.6")
    t.add_argument("--space", dest="space", action="append", default=[],
                   metavar="NAME=V1,V2", help="search values of one parameter (repeatable; "
                                              "given, these are the whole space)")
    t.add_argument("--out", default=None, help="output folder (default out/tune/<agent>)")
    t.add_argument("--write", default=None,
                   help="where to write the tuned preset (default <out>/<agent>_tuned.yaml)")
    t.add_argument("--workers", type=positive_int, default=1,
                   help="worker processes (spawn; default 1)")
    t.add_argument("--engine", default="local", choices=("local", "ray"),
                   help="local process pool (default) or Ray tasks")
    t.add_argument("--max-dialogues", type=positive_int, default=None,
                   help="only the first N dialogues of the split")
    add_window_options(t)
    t.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE", default=[],
                   help="environment parameter override (repeatable)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_tune)


def _tune(args: argparse.Namespace) -> int:
    from haru_sim.evaluation.tune import check_split, parse_objective, tune

    check_split(args.split, args.corpus)  # before anything is read
    agent = one_agent(args.agent, "--agent")
    objective = parse_objective(args.objective, args.constraints)
    out = args.out or f"out/tune/{agent.replace('/', '_')}"
    command = shlex.join(["haru-sim", *sys.argv[1:]]) if sys.argv[1:] else None
    result = tune(agent, preset=args.preset, corpus=args.corpus, split=args.split,
                  seeds=_ints(args.seeds), out_dir=out, objective=objective,
                  space=parse_space(args.space) or None, write=args.write,
                  workers=args.workers, overrides=parse_sets(args.sets),
                  max_dialogues=args.max_dialogues, progress=not args.no_progress,
                  engine=args.engine, command=command, windows=args.windows,
                  max_windows=args.max_windows)
    for t in result.trials:
        params = " ".join(f"{k}={v}" for k, v in t.params.items())
        metrics = " ".join(f"{k}={_f(v)}" + (f" ({t.counts[k][0]:g}/{t.counts[k][1]:g})"
                                              if k in t.counts else "")
                           for k, v in t.metrics.items())
        print(f"trial {t.index:>3} {params}: objective={_f(t.value)} ({metrics})")
    if result.best is None:
        print(f"no feasible trial ({objective.describe()}); no preset written")
        return 1
    print(f"best: trial {result.best.index} {result.best.params} objective={result.best.value:.4f}")
    print("wrote " + ", ".join(str(p) for p in result.paths.values()))
    return 0
