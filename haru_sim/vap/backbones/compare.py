"""Compare MM-VAP models on turn-taking events, with paired bootstrap intervals of the
differences from a baseline.

The table is ``haru-sim vap eval``'s (``haru_sim.vap.evaluate``: every threshold tuned on the
validation split, weighted F1 and balanced accuracy on the test split, sample counts), computed
once per model; on top of it, for each model against ``--baseline`` and each event, the
difference of weighted F1 and of balanced accuracy with a 95 % percentile interval from a paired
bootstrap over the test events (the same events for every model, resampled with replacement
``--resamples`` times; each model keeps its validation-tuned threshold). The interval covers the
sampling of test events only, not the tuning of the thresholds, and treats events as
independent though events of one session are not: read it as a lower bound on the uncertainty.

    python -m haru_sim.vap.backbones.compare --corpus corpora/w_weak \\
        --model log-mel=runs/w_logmel/model.pt "Whisper=runs/w_whisper_lora/model.pt" \\
        --baseline log-mel --json out/compare.json
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from haru_sim.errors import ConfigError

__all__ = ["Difference", "paired_differences", "difference_table", "main"]


@dataclass(frozen=True)
class Difference:
    """``model - baseline`` on one event: point value and 95 % bootstrap interval."""

    f1_weighted: float
    f1_low: float
    f1_high: float
    balanced_accuracy: float
    ba_low: float
    ba_high: float
    n: int


def _metrics(labels: np.ndarray, pred: np.ndarray) -> tuple[float, float]:
    from haru_sim.vap.metrics import balanced_accuracy, weighted_f1

    return weighted_f1(labels, pred), balanced_accuracy(labels, pred)


def paired_differences(test: Mapping[str, Mapping[str, object]],
                       thresholds: Mapping[str, Mapping[str, float]], baseline: str,
                       resamples: int = 2000, seed: int = 0
                       ) -> dict[str, dict[str, Difference]]:
    """``test[model][event]``: ``EventScores`` (scores, labels); ``thresholds[model][event]``:
    the validation-tuned threshold. Returns ``{model: {event: Difference}}`` for every model
    but the baseline. The events' labels must be the same for every model (same test split)."""
    if baseline not in test:
        raise ConfigError(f"--baseline {baseline!r} is not one of the models {sorted(test)}")
    rng = np.random.default_rng(seed)
    out: dict[str, dict[str, Difference]] = {}
    for model in test:
        if model == baseline:
            continue
        out[model] = {}
        for event, base_scores in test[baseline].items():
            if event not in test[model] or event not in thresholds[model] \
                    or event not in thresholds[baseline]:
                continue
            y = np.asarray(base_scores.labels).astype(np.int64)
            other = test[model][event]
            if not np.array_equal(y, np.asarray(other.labels).astype(np.int64)):
                raise ConfigError(f"event {event}: {model} and {baseline} were scored on "
                                  "different test samples")
            if len(y) == 0:
                continue
            pa = (np.asarray(other.scores) >= thresholds[model][event]).astype(np.int64)
            pb = (np.asarray(base_scores.scores) >= thresholds[baseline][event]).astype(np.int64)
            fa, ba = _metrics(y, pa)
            fb, bb = _metrics(y, pb)
            df, dba = [], []
            for _ in range(resamples):
                i = rng.integers(len(y), size=len(y))
                ma, mb = _metrics(y[i], pa[i]), _metrics(y[i], pb[i])
                df.append(ma[0] - mb[0])
                dba.append(ma[1] - mb[1])
            lo_f, hi_f = np.percentile(df, [2.5, 97.5])
            lo_b, hi_b = np.percentile(dba, [2.5, 97.5])
            out[model][event] = Difference(fa - fb, float(lo_f), float(hi_f), ba - bb,
                                           float(lo_b), float(hi_b), len(y))
    return out


def difference_table(diffs: Mapping[str, Mapping[str, Difference]], baseline: str,
                     events: tuple[str, ...]) -> str:
    """Markdown: one row per model, ``dF1 [low, high]`` and ``dBA [low, high]`` per event."""
    lines = []
    for metric, key in (("weighted F1", "f1"), ("balanced accuracy", "ba")):
        lines += [f"**Difference from {baseline}, {metric} (test), 95 % paired bootstrap "
                  "interval over test events**", "",
                  "| model | " + " | ".join(events) + " |", "|---|" + "---|" * len(events)]
        for model, per in diffs.items():
            cells = []
            for e in events:
                d = per.get(e)
                if d is None:
                    cells.append("-")
                elif key == "f1":
                    cells.append(f"{d.f1_weighted:+.3f} [{d.f1_low:+.3f}, {d.f1_high:+.3f}]")
                else:
                    cells.append(f"{d.balanced_accuracy:+.3f} [{d.ba_low:+.3f}, "
                                 f"{d.ba_high:+.3f}]")
            lines.append(f"| {model} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _named_models(specs: list[str]) -> dict[str, Path]:
    out = {}
    for s in specs:
        name, sep, path = s.partition("=")
        if not sep or not name or not path:
            raise ConfigError(f"--model {s!r}: write NAME=PATH")
        if name in out:
            raise ConfigError(f"--model: the name {name!r} is given twice")
        out[name] = Path(path)
    return out


def main(argv: list[str] | None = None) -> int:
    import torch

    from haru_sim.dialogue.corpus import Corpus
    from haru_sim.errors import RecordingError
    from haru_sim.vap.evaluate import split_scores
    from haru_sim.vap.metrics import EVENT_NAMES, EventTable, evaluate_events
    from haru_sim.vap.model import load_model

    p = argparse.ArgumentParser(prog="python -m haru_sim.vap.backbones.compare",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--corpus", type=Path, required=True, help="corpus with validation and test")
    p.add_argument("--model", nargs="+", action="extend", required=True,
                   help="NAME=PATH of a model file (one table row each)")
    p.add_argument("--baseline", required=True, help="the NAME the others are compared with")
    p.add_argument("--resamples", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    named = _named_models(args.model)
    if args.baseline not in named:
        raise ConfigError(f"--baseline {args.baseline!r} is not one of {sorted(named)}")
    if not args.corpus.is_dir():
        raise RecordingError(args.corpus, "corpus folder not found")
    corpus = Corpus.open(args.corpus)
    val_ids = corpus.splits.get("validation", [])
    test_ids = corpus.splits.get("test", [])
    if not val_ids or not test_ids:
        raise RecordingError(args.corpus / "manifest.json",
                             "evaluation needs sessions in both the validation and test splits")
    table = EventTable(title=f"MM-VAP zero-shot events, {args.corpus} (test split)")
    tests, thresholds = {}, {}
    for name, path in named.items():
        if not path.is_file():
            raise ConfigError(f"--model {name}={path}: model file not found")
        model = load_model(path)[0]
        val = split_scores(model, (corpus[i] for i in val_ids))
        test = split_scores(model, (corpus[i] for i in test_ids))
        results = evaluate_events(val, test)
        table.add(name, results)
        tests[name] = test
        thresholds[name] = {e: r.threshold for e, r in results.items()}
        print(f"{name}: scored", flush=True)
    diffs = paired_differences(tests, thresholds, args.baseline, args.resamples, args.seed)
    print(table.to_markdown())
    print(difference_table(diffs, args.baseline, EVENT_NAMES))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(
            {"table": table.to_dict(), "baseline": args.baseline,
             "models": {k: str(v) for k, v in named.items()},
             "differences": {m: {e: vars(d) for e, d in per.items()}
                             for m, per in diffs.items()},
             "resamples": args.resamples, "seed": args.seed}, indent=1))
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except ConfigError as err:
        raise SystemExit(f"error: {err}") from None
