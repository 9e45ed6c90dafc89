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

from haru_sim.cli.evaluate import _f, _ints, add_run_options, one_agent, run_kwargs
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
    t.add_argument("--write", default=None,
                   help="where to write the tuned preset (default <out>/<agent>_tuned.yaml)")
    add_run_options(t, out_default=None, split="validation",
                    split_help="validation (default) or train; test is refused",
                    out_help="output folder (default out/tune/<agent>)")
    t.set_defaults(func=_tune)


def _tune(args: argparse.Namespace) -> int:
    from haru_sim.evaluation.tune import check_split, parse_objective, tune

    check_split(args.split, args.corpus)  # before anything is read
    agent = one_agent(args.agent, "--agent")
    objective = parse_objective(args.objective, args.constraints)
    out = args.out or f"out/tune/{agent.replace('/', '_')}"
    command = shlex.join(["haru-sim", *sys.argv[1:]]) if sys.argv[1:] else None
    result = tune(agent, seeds=_ints(args.seeds), out_dir=out, objective=objective,
                  space=parse_space(args.space) or None, write=args.write, command=command,
                  **run_kwargs(args))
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
    for name, side in result.provenance["best_at_grid_edge"].items():
        print(f"note: {name}={result.best.params[name]} is the {side} value searched"
              + ("" if "physical" in side else "; widen --space to see past it"))
    print("wrote " + ", ".join(str(p) for p in result.paths.values()))
    return 0
