"""``haru-sim evaluate`` and ``haru-sim sweep``: compare agents with the reactive baseline.

* ``evaluate --agents reactive,mmvap,oracle --preset default --corpus DIR [--split test]
  [--seeds 0,1,2] [--out DIR] [--workers N] [--set key=value ...]``: every agent on every
  dialogue of the split with every seed; the table (per agent every metric with a 95 %
  bootstrap interval and the paired difference from reactive) is printed and written as
  Markdown, CSV and JSON under ``--out``. Results are written per episode as they finish;
  rerunning with the same ``--out`` skips finished episodes.
* ``sweep --preset P --corpus DIR --out DIR``: the threshold trade-off curve and the
  perception-latency curves (PNG and CSV).

``--set key=value`` overrides an environment parameter (values parsed as YAML: ``0.2``,
``null``, ``true``); ``--corpus swb:val`` runs the Switchboard real-timing track.

Bad input stops before any episode runs, with one line naming the option: a number option that
is not a number or out of range is an argparse usage error (exit status 2); an unknown agent,
a baseline that is not evaluated or bad seeds a :class:`~haru_sim.errors.ConfigError` (exit
status 2). An episode that fails while running (a bad session file) is named with its error
after the others have finished; their results stay in ``--out``.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from haru_sim.errors import ConfigError


def parse_sets(items: list[str] | None) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects key=value, got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {item!r}: value is not valid YAML ({exc})") from exc
    return out


def _ints(text: str, option: str = "--seeds") -> list[int]:
    """Comma-separated distinct non-negative integers (seeds)."""
    items = [x.strip() for x in text.split(",")]
    if not any(items):
        raise ConfigError(f"{option} expects comma-separated non-negative integers, got "
                          f"{text!r}", field=option)
    try:
        values = [int(x) for x in items if x]
    except ValueError:
        raise ConfigError(f"{option} expects comma-separated non-negative integers, got "
                          f"{text!r}", field=option) from None
    if any(v < 0 for v in values):
        raise ConfigError(f"{option} expects non-negative integers, got {text!r}", field=option)
    dup = sorted({v for v in values if values.count(v) > 1})
    if dup:
        raise ConfigError(f"{option} names {dup} more than once, got {text!r}", field=option)
    return values


def _floats(text: str | None, option: str) -> list[float] | None:
    """Comma-separated finite non-negative numbers (sweep values), None when not given; an
    empty text gives an empty list (``--latencies ""``: no latency curve)."""
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"{option} expects comma-separated numbers, got {text!r}",
                          field=option) from None
    if any(not math.isfinite(v) or v < 0 for v in values):
        raise ConfigError(f"{option} expects comma-separated finite non-negative numbers, got "
                          f"{text!r}", field=option)
    return values


def _bounded(text: str, kind: type, *, positive: bool) -> float | int:
    """``text`` as a finite ``kind`` (int or float) above 0 (``positive``) or at least 0, else
    an argparse error (argparse names the option)."""
    what = ("a positive " if positive else "a non-negative ") + (
        "integer" if kind is int else "number")
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expects {what}, got {text!r}") from None
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise argparse.ArgumentTypeError(f"expects {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer of at least 1 (a count)."""
    return _bounded(text, int, positive=True)


def nonnegative_int(text: str) -> int:
    """argparse type: an integer of at least 0 (a seed)."""
    return _bounded(text, int, positive=False)


def positive_float(text: str) -> float:
    """argparse type: a finite number above 0 (fps, a time span)."""
    return _bounded(text, float, positive=True)


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number of at least 0 (seconds into a recording)."""
    return _bounded(text, float, positive=False)


def agent_names(text: str, option: str) -> list[str]:
    """The agents of a comma-separated option, each checked (read once, an unknown one named)."""
    from haru_sim.evaluation.spec import resolve_agent

    agents = [a.strip() for a in text.split(",") if a.strip()]
    if not agents:
        raise ConfigError(f"{option} names no agent, got {text!r}", field=option)
    for a in agents:
        try:
            resolve_agent(a)
        except ConfigError as exc:
            raise ConfigError(f"{option}: {exc}", field=option) from exc
    return agents


def add_window_options(p: argparse.ArgumentParser) -> None:
    """``--windows`` and ``--max-windows`` (see haru_sim.evaluation.windows)."""
    p.add_argument("--windows", default="disjoint", choices=("disjoint", "drawn"),
                   help="disjoint (default): each dialogue tiled into windows that do not "
                        "overlap, every seed on each; drawn: the env draws each seed's window "
                        "(may overlap; the earlier releases' episodes)")
    p.add_argument("--max-windows", type=positive_int, default=None,
                   help="only the first N disjoint windows of each dialogue")


def add_run_options(p: argparse.ArgumentParser, *, out_default: str | None,
                    split: str = "test", split_help: str | None = None,
                    out_help: str | None = None) -> None:
    """The options of every command that runs episodes over a split (evaluate, sweep, tune):
    where (``--preset``, ``--corpus``, ``--split``, the windows), how (``--workers``,
    ``--engine``, ``--set``), ``--out`` and ``--no-progress``; :func:`run_kwargs` reads them."""
    p.add_argument("--preset", default="default", help="environment preset (envs/<name>.yaml)")
    p.add_argument("--corpus", default=None,
                   help="corpus folder, or swb:val / swb:train (default: the preset's)")
    p.add_argument("--split", default=split,
                   help=split_help or f"train, validation or test (default {split})")
    p.add_argument("--out", default=out_default,
                   help=out_help or f"output folder (default {out_default})")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="worker processes (spawn; default 1)")
    p.add_argument("--engine", default="local", choices=("local", "ray"),
                   help="local process pool (default) or Ray tasks (pip install 'haru-sim[ray]')")
    p.add_argument("--max-dialogues", type=positive_int, default=None,
                   help="only the first N dialogues (a positive integer)")
    add_window_options(p)
    p.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE", default=[],
                   help="environment parameter override (repeatable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _common(p: argparse.ArgumentParser, out_default: str, split: str = "test") -> None:
    """:func:`add_run_options` under its former name (``haru_sim.cli.rl`` uses it)."""
    add_run_options(p, out_default=out_default, split=split)


def run_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The keywords of :func:`add_run_options`' options that evaluate, sweep and tune take
    alike (``--out`` apart: each command has its own default)."""
    return {"preset": args.preset, "corpus": args.corpus, "split": args.split,
            "workers": args.workers, "overrides": parse_sets(args.sets),
            "max_dialogues": args.max_dialogues, "progress": not args.no_progress,
            "engine": args.engine, "windows": args.windows, "max_windows": args.max_windows}


def register(subparsers) -> None:
    e = subparsers.add_parser("evaluate", help="score agents against the reactive baseline")
    e.add_argument("--agents", default="reactive,mmvap,oracle",
                   help="comma-separated agent presets (agents/<name>.yaml) or YAML paths")
    e.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    e.add_argument("--baseline", default=None,
                   help="one of --agents, which the differences are paired against "
                        "(default: reactive_tuned, else reactive, when evaluated)")
    e.add_argument("--bound", default=None,
                   help="one of --agents: the upper bound whose headroom over the baseline "
                        "each agent's share is of (default: ceiling when evaluated)")
    add_run_options(e, out_default="out/evaluate")
    e.set_defaults(func=_evaluate)

    s = subparsers.add_parser("sweep", help="threshold trade-off and perception-latency curves")
    s.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    s.add_argument("--reactive", default="reactive", help="reactive baseline agent")
    s.add_argument("--mediator", default="mmvap", help="predictive agent")
    s.add_argument("--reactive-thresholds", default=None,
                   help="silence_threshold_s values (default 0.5,1,1.5,2,2.5,3,4)")
    s.add_argument("--mediator-param", default="silence_s",
                   choices=("silence_s", "quiet_max_p_now", "quiet_min_p_silence"),
                   help="which mediator threshold the trade-off sweeps (default silence_s)")
    s.add_argument("--mediator-thresholds", default=None,
                   help="its values (default silence_s 0.25,...,3; quiet_max_p_now 0.55,...,1)")
    s.add_argument("--latencies", default=None, help="perception latencies in s (default 0..1)")
    s.add_argument("--family", dest="families", action="append", default=[],
                   metavar="AGENT:PARAM=V1,V2",
                   help="another agent's threshold family on the trade-off (repeatable), e.g. "
                        "last_speaker:silence_threshold_s=1,1.5,2")
    s.add_argument("--matched-recall", default=None,
                   help="recalls to compare the families at (default: the top of the range "
                        "they share)")
    # Curves choose operating points: they are drawn on validation; only the final table reads test.
    add_run_options(s, out_default="out/sweep", split="validation")
    s.set_defaults(func=_sweep)


def one_agent(text: str, option: str) -> str:
    agents = agent_names(text, option)
    if len(agents) != 1:
        raise ConfigError(f"{option} takes one agent, got {text!r}", field=option)
    return agents[0]


def _evaluate(args: argparse.Namespace) -> int:
    from haru_sim.evaluation.evaluate import evaluate

    agents = agent_names(args.agents, "--agents")
    seeds = _ints(args.seeds)
    if args.baseline is not None:
        from haru_sim.evaluation.spec import resolve_agent

        names = [resolve_agent(a).name for a in agents]
        if args.baseline not in names:
            raise ConfigError(f"--baseline {args.baseline!r} is not one of the evaluated agents "
                              f"{names} (--agents)", field="--baseline")
    result = evaluate(agents, seeds=seeds, out_dir=args.out, baseline=args.baseline,
                      bound=args.bound, **run_kwargs(args))
    print(result.markdown())
    print("wrote " + ", ".join(str(p) for p in result.paths.values()))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from haru_sim.evaluation import sweep as sw

    reactive, mediator = one_agent(args.reactive, "--reactive"), one_agent(args.mediator,
                                                                             "--mediator")
    reactive_thresholds = _floats(args.reactive_thresholds, "--reactive-thresholds")
    latencies = _floats(args.latencies, "--latencies")
    result = sw.sweep(
        seeds=_ints(args.seeds), out_dir=args.out, reactive=reactive, mediator=mediator,
        reactive_thresholds=reactive_thresholds or sw.REACTIVE_THRESHOLDS,
        mediator_thresholds=_floats(args.mediator_thresholds, "--mediator-thresholds"),
        mediator_param=args.mediator_param,
        latencies=latencies if latencies is not None else sw.LATENCIES,
        families=args.families, matched_recalls=_floats(args.matched_recall, "--matched-recall"),
        **run_kwargs(args))
    for row in result.tradeoff:
        print(f"{row['agent']:>10} {row['param']}={row['threshold']:<5g} "
              f"latency={_f(row['intervention_latency_s'])} inappropriate={_f(row['inappropriate_rate'])} "
              f"recall={_f(row['mediation_recall'])} (n_iv={row['interventions']})")
    for row in result.latency:
        print(f"{row['agent']:>10} latency={row['perception_latency_s']:<5g} "
              f"gaze_correctness={_f(row['gaze_correctness'])} "
              f"shift_latency={_f(row['shift_latency_median_s'])}")
    if result.points:
        from dataclasses import asdict

        from haru_sim.video.plots import plot_recall_curves

        result.paths["recall_curves_png"] = plot_recall_curves(
            [p.row() for p in result.points], [asdict(m) for m in result.matched],
            args.out + "/recall_curves.png")
        for p in result.points:
            print(f"{p.agent:>14} {p.param}={p.threshold:<5g} recall={_f(p.recall)} "
                  f"({p.covered_opportunities:g}/{p.opportunities:g}) inappropriate="
                  f"{_f(p.rate('inappropriate_rate'))} ({p.inappropriate:g}/{p.interventions:g})"
                  f" pre_empted/min={_f(p.rate('pre_empted_per_min'))}")
    if result.matched:
        from haru_sim.evaluation.matched import matched_markdown

        print(matched_markdown(result.matched))
    print("wrote " + ", ".join(str(p) for p in result.paths.values()))
    return 0


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"
