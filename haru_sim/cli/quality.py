"""``haru-sim quality``: the perception-quality curve and the latency map on real timing.

``quality [--qualities 0,0.4,...] [--backbones NAMES] [--latencies 0.25,0.5,...]
[--map-qualities ...] [--dialogues N] [--map-dialogues N] [--tune-dialogues N]
[--open-loop-qualities ...] [--out DIR] [--figures DIR] [--workers N]``: the mediator (tuned on
training calls at every calibrated quality, presets cached in ``agents/quality/``) against
the tuned reactive baseline behind calibrated perception from chance to the oracle, every
mediation metric with its paired difference and cluster interval
(:mod:`haru_sim.evaluation.quality`). Rerunning with the same ``--out`` resumes: finished
episodes, tuned presets and measured event scores are reused.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from haru_sim.cli.evaluate import _floats, _ints, parse_sets, positive_int


def _names(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    return tuple(n.strip() for n in text.split(",") if n.strip())


def register(subparsers) -> None:
    from haru_sim.evaluation.quality import QualityConfig

    d = QualityConfig()
    q = subparsers.add_parser(
        "quality", help="the perception-quality curve and latency map (calibrated perception)",
        description="Mediator vs the tuned reactive baseline behind calibrated perception of "
                    "every quality from chance to the oracle, and over quality x latency.")
    q.add_argument("--preset", default=d.preset, help=f"environment preset (default {d.preset})")
    q.add_argument("--corpus", default=d.corpus, help=f"reported corpus (default {d.corpus})")
    q.add_argument("--split", default=d.split, help=f"reported split (default {d.split})")
    q.add_argument("--seeds", default=",".join(map(str, d.seeds)), help="comma-separated seeds")
    q.add_argument("--dialogues", type=positive_int, default=d.dialogues,
                   help=f"the first N calls of the split (default {d.dialogues})")
    q.add_argument("--max-windows", type=positive_int, default=d.max_windows,
                   help=f"windows per call (default {d.max_windows})")
    q.add_argument("--qualities", default=None,
                   help="ladder values in [0, 1] (default " + ",".join(f"{x:g}" for x in d.qualities) + ")")
    q.add_argument("--backbones", default=None,
                   help="shipped calibrated points evaluated like the ladder (default "
                        + ",".join(d.backbones) + "; '' for none)")
    q.add_argument("--marked-backbones", default=None,
                   help="shipped points only placed on the quality axis (default all five)")
    q.add_argument("--no-markers", action="store_true",
                   help="leave out the VA-only model, the oracle and the ceiling")
    q.add_argument("--open-loop-qualities", default=None,
                   help="ladder values also run open loop (default none)")
    q.add_argument("--latencies", default=None,
                   help="latencies > 0 of the map, seconds (default "
                        + ",".join(f"{x:g}" for x in d.latencies) + "; '' for no map)")
    q.add_argument("--map-qualities", default=None,
                   help="ladder values of the map (default "
                        + ",".join(f"{x:g}" for x in d.map_qualities) + ")")
    q.add_argument("--map-dialogues", type=positive_int, default=d.map_dialogues,
                   help=f"the first N of the curve's calls for the map (default {d.map_dialogues})")
    q.add_argument("--mediator", default=d.mediator, help=f"base mediator preset (default {d.mediator})")
    q.add_argument("--baseline", default=d.baseline, help=f"baseline preset (default {d.baseline})")
    q.add_argument("--tune-preset", default=d.tune_preset)
    q.add_argument("--tune-corpus", default=d.tune_corpus,
                   help=f"corpus the presets are tuned on (default {d.tune_corpus})")
    q.add_argument("--tune-split", default=d.tune_split,
                   help=f"split they are tuned on (default {d.tune_split}; test is refused)")
    q.add_argument("--tune-dialogues", type=positive_int, default=d.tune_dialogues,
                   help=f"tuning calls, one window each (default {d.tune_dialogues})")
    q.add_argument("--event-train-calls", type=positive_int, default=d.event_train_calls,
                   help="training calls the event thresholds of the quality axis are tuned on")
    q.add_argument("--no-baseline-retune", action="store_true",
                   help="keep the baseline preset at every latency (default: re-tune it)")
    q.add_argument("--agents-dir", default=d.agents_dir,
                   help=f"where the tuned presets are cached (default {d.agents_dir})")
    q.add_argument("--out", default="out/quality", help="results folder (resumes)")
    q.add_argument("--figures", default=None,
                   help="where quality_curve.* / quality_latency.* go (default --out)")
    q.add_argument("--workers", type=positive_int, default=1, help="worker processes")
    q.add_argument("--n-boot", type=positive_int, default=d.n_boot, help="bootstrap resamples")
    q.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE", default=[],
                   help="environment parameter override (repeatable)")
    q.add_argument("--no-progress", action="store_true", help="no progress bars")
    q.set_defaults(func=_quality)


def _values(text: str | None, option: str, default: tuple[float, ...]) -> tuple[float, ...]:
    values = _floats(text, option)
    return default if values is None else tuple(values)


def config_from_args(args: argparse.Namespace):
    from haru_sim.evaluation.quality import QualityConfig

    d = QualityConfig()
    return QualityConfig(
        preset=args.preset, corpus=args.corpus, split=args.split,
        seeds=tuple(_ints(args.seeds)), dialogues=args.dialogues, max_windows=args.max_windows,
        overrides=parse_sets(args.sets),
        qualities=_values(args.qualities, "--qualities", d.qualities),
        backbones=_names(args.backbones) if args.backbones is not None else d.backbones,
        marked_backbones=(_names(args.marked_backbones) if args.marked_backbones is not None
                          else d.marked_backbones),
        markers=not args.no_markers,
        open_loop_qualities=_values(args.open_loop_qualities, "--open-loop-qualities", ()),
        latencies=_values(args.latencies, "--latencies", d.latencies),
        map_qualities=_values(args.map_qualities, "--map-qualities", d.map_qualities),
        map_dialogues=args.map_dialogues, mediator=args.mediator, baseline=args.baseline,
        tune_preset=args.tune_preset,
        tune_corpus=args.tune_corpus, tune_split=args.tune_split,
        tune_dialogues=args.tune_dialogues, event_train_calls=args.event_train_calls,
        retune_baseline_per_latency=not args.no_baseline_retune, agents_dir=args.agents_dir,
        n_boot=args.n_boot).check()


def _quality(args: argparse.Namespace) -> int:
    from haru_sim.evaluation.quality import KEY_METRICS, answer, answer_sentence, run_quality

    cfg = config_from_args(args)  # every option checked before anything runs
    command = shlex.join(["haru-sim", *sys.argv[1:]]) if sys.argv[1:] else None
    if command is not None and not command.startswith("haru-sim quality"):
        command = None  # called from Python, not the command line

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    result = run_quality(cfg, args.out, figures=args.figures, workers=args.workers,
                         progress=not args.no_progress, command=command, log=log)
    for m in KEY_METRICS:
        print(answer_sentence(answer(result.curve, m)))
    print("wrote " + ", ".join(str(p) for p in result.paths.values()))
    return 0
