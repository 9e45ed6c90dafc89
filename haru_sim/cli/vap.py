"""``haru-sim vap``: train MM-VAP, evaluate it on turn-taking events, cache its outputs.

* ``vap train --corpus DIR --out DIR [--config YAML] [--variant V] [--steps N] [--seed S]``
  (``--all-variants`` trains VA-only, audio-only and audio+face into ``OUT/<variant>``).
  Rerunning with the same ``--out`` resumes from the last checkpoint. ``--swb [ROOT]`` instead
  of ``--corpus`` trains on the Switchboard train split (voice activity only: the "va" variant).
* ``vap eval --corpus DIR --model M [M2 ...]``: the Markdown table (weighted F1, balanced
  accuracy, thresholds tuned on the validation split, sample counts) on the test split.
  ``--swb [ROOT]``: Switchboard has no test split here, so thresholds are tuned on the
  even-numbered validation calls and the table is scored on the odd-numbered ones.
* ``vap curve --run DIR [--swb-limit N]``: validation loss and S/H, S-pred, BC-pred of every
  snapshot of a training run on Switchboard val (the learning curve of a model's README).
* ``vap annotate --corpus DIR --model M --out DIR``: per-dialogue ``.npz`` outputs; dialogues
  already annotated are skipped.
* ``vap calibrate list | fit --target NAME | table``: calibrated perception
  (:mod:`haru_sim.vap.calibrated`), MM-VAP outputs of a target quality fitted on Switchboard.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from haru_sim.errors import ConfigError, RecordingError

# One dialogue at a time is a small batch: on a shared CPU one thread was 4x faster than two.
_THREADS_HELP = "torch CPU threads (default 1)"
_SWB_DEFAULT = object()  # "--swb" given without a folder: the default Switchboard root


class _LazySplit:
    """Sessions of a corpus read one at a time each time it is iterated (bounded memory)."""

    def __init__(self, corpus, ids: list[str]):
        self.corpus, self.ids = corpus, list(ids)

    def __len__(self) -> int:
        return len(self.ids)

    def __iter__(self):
        return (self.corpus[i] for i in self.ids)


def _swb(args: argparse.Namespace, split: str) -> list:
    from haru_sim.dialogue.switchboard import load_swb_split

    if args.swb_limit is not None and args.swb_limit < 1:
        raise ConfigError(f"--swb-limit must be >= 1, got {args.swb_limit}")

    root = None if args.swb is _SWB_DEFAULT else args.swb
    return list(load_swb_split(split, root, limit=args.swb_limit))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("vap", help="MM-VAP turn-taking model: train, evaluate, annotate")
    vsub = p.add_subparsers(dest="vap_command", required=True, metavar="ACTION")

    t = vsub.add_parser("train", help="train (or resume training) on a corpus's train split")
    src = t.add_mutually_exclusive_group(required=True)
    src.add_argument("--corpus", type=Path, help="corpus folder (manifest.json)")
    src.add_argument("--swb", type=Path, nargs="?", const=_SWB_DEFAULT,
                     help="Switchboard timing folder instead (default: the shipped haru_sim/data/swb)")
    t.add_argument("--swb-limit", type=int, default=None, help="use only the first N calls")
    t.add_argument("--out", type=Path, required=True, help="run folder (checkpoints, log, model)")
    t.add_argument("--config", type=Path, default=None, help="TrainConfig YAML")
    t.add_argument("--variant", choices=("audio_face", "audio", "va", "words_va"), default=None)
    t.add_argument("--all-variants", action="store_true",
                   help="train VA-only, audio-only and audio+face into OUT/<variant>")
    t.add_argument("--steps", type=int, default=None)
    t.add_argument("--seed", type=int, default=None)
    t.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    e = vsub.add_parser("eval", help="zero-shot event table; thresholds tuned on validation")
    src = e.add_mutually_exclusive_group(required=True)
    src.add_argument("--corpus", type=Path, help="corpus folder (manifest.json)")
    src.add_argument("--swb", type=Path, nargs="?", const=_SWB_DEFAULT,
                     help="Switchboard timing folder instead (default: the shipped haru_sim/data/swb)")
    e.add_argument("--swb-limit", type=int, default=None, help="use only the first N val calls")
    e.add_argument("--model", type=Path, nargs="+", action="extend", required=True,
                   help="model file(s) written by 'vap train'; one table row each")
    e.add_argument("--fixed-sh", action="store_true",
                   help="keep S/H at 0.5 as the original VAP did (default: tune every event)")
    e.add_argument("--json", type=Path, default=None, help="also write the table as JSON")
    e.add_argument("--threads", type=int, default=1, help=_THREADS_HELP)
    e.set_defaults(func=_eval)

    lc = vsub.add_parser("curve", help="learning curve of a run's snapshots on Switchboard val")
    lc.add_argument("--run", type=Path, required=True, help="run folder of 'vap train'")
    lc.add_argument("--swb", type=Path, nargs="?", const=_SWB_DEFAULT, default=_SWB_DEFAULT,
                    help="Switchboard timing folder (default: the shipped haru_sim/data/swb)")
    lc.add_argument("--swb-limit", type=int, default=40, help="first N val calls (default 40)")
    lc.add_argument("--json", type=Path, default=None, help="also write the curve as JSON")
    lc.add_argument("--threads", type=int, default=1, help=_THREADS_HELP)
    lc.set_defaults(func=_curve)

    a = vsub.add_parser("annotate", help="cache per-dialogue model outputs (.npz)")
    a.add_argument("--corpus", type=Path, required=True)
    a.add_argument("--model", type=Path, required=True)
    a.add_argument("--out", type=Path, required=True)
    a.add_argument("--split", default=None, help="only this split (default: every session)")
    a.add_argument("--vap-probs", action="store_true", help="also store the 256-state probs")
    a.add_argument("--overwrite", action="store_true", help="redo dialogues already written")
    a.add_argument("--threads", type=int, default=1, help=_THREADS_HELP)
    a.set_defaults(func=_annotate)

    c = vsub.add_parser("calibrate",
                        help="calibrated perception: fit MM-VAP outputs of a target quality",
                        description="Calibrated perception (haru_sim.vap.calibrated): "
                                    "`list`, `fit --target NAME|all|ladder`, `table`; "
                                    "`haru-sim vap calibrate fit --help` for each one's options.")
    c.add_argument("calibrate_args", nargs=argparse.REMAINDER, metavar="ACTION ...",
                   help="list | fit | table, and their options")
    c.set_defaults(func=_calibrate)


def _open_corpus(path: Path):
    from haru_sim.dialogue.corpus import Corpus

    if not path.is_dir():
        raise RecordingError(path, "corpus folder not found")
    return Corpus.open(path)


def _load(path: Path):
    from haru_sim.vap.model import load_model

    if path.is_dir():
        raise ConfigError(f"{path}: a folder, not a model file (pass the model.pt inside a run "
                          "folder)")
    if not path.is_file():
        raise ConfigError(f"{path}: model file not found")
    return load_model(path)[0]


def _out_dir(path: Path, option: str = "--out") -> Path:
    """``path`` as an output folder: an existing file there is an error, not a raw OSError."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {path}: exists and is not a folder")
    return path


def _train(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from haru_sim.vap.train import TrainConfig, train, train_variants

    if args.swb is not None:
        data = _swb(args, "train")
        if args.variant is None and args.config is None:
            args.variant = "va"  # Switchboard is voice activity only
    else:
        _open_corpus(args.corpus)  # fail on a bad corpus before building anything
        data = args.corpus
    overrides = {"variant": args.variant, "steps": args.steps, "seed": args.seed,
                 "threads": args.threads, "out_dir": str(_out_dir(args.out))}
    if args.config is not None and args.swb is None and not args.all_variants:
        from haru_sim.vap.backbones.feature_cache import (
            CACHED_TRAINER,
            recipe_trainer,
            train_recipe,
        )

        if recipe_trainer(args.config) == CACHED_TRAINER:  # frozen front-end: cached features
            overrides.pop("out_dir")
            overrides["progress"] = False if args.no_progress else None
            print(f"wrote {train_recipe(args.corpus, args.config, args.out, **overrides)}")
            return 0
    if args.config is not None:
        cfg = TrainConfig.from_yaml(args.config, **overrides)
    else:
        cfg = TrainConfig.from_dict({k: v for k, v in overrides.items() if v is not None})
    if args.no_progress:
        cfg = replace(cfg, progress=False)
    if args.all_variants:
        for variant, path in train_variants(cfg, data).items():
            print(f"{variant}: wrote {path}")
    else:
        print(f"wrote {train(cfg, data)}")
    return 0


def _set_threads(n: int | None) -> None:
    import torch

    if n is not None:
        if n < 1:
            raise ConfigError(f"--threads must be >= 1, got {n}")
        torch.set_num_threads(n)


def _eval(args: argparse.Namespace) -> int:
    from haru_sim.vap.evaluate import evaluate_models
    from haru_sim.vap.metrics import ORIGINAL_VAP_FIXED

    _set_threads(args.threads)
    if args.swb is not None:
        calls = _swb(args, "val")
        val, test = calls[0::2], calls[1::2]
        title = ("MM-VAP zero-shot events, Switchboard val (thresholds tuned on the even-numbered "
                 "calls, scored on the odd-numbered ones)")
        if not val or not test:
            raise ConfigError("Switchboard evaluation needs at least two val calls")
    else:
        corpus = _open_corpus(args.corpus)
        val = _LazySplit(corpus, corpus.splits.get("validation", []))
        test = _LazySplit(corpus, corpus.splits.get("test", []))
        title = f"MM-VAP zero-shot events, {args.corpus} (test split)"
        if not len(val) or not len(test):
            raise RecordingError(args.corpus / "manifest.json",
                                 "evaluation needs sessions in both the validation and test splits")
    models = [_load(m) for m in args.model]
    table = evaluate_models(models, val, test, title=title,
                            fixed_thresholds=ORIGINAL_VAP_FIXED if args.fixed_sh else None)
    print(table.to_markdown())
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(table.to_dict(), indent=1))
    return 0


def _curve(args: argparse.Namespace) -> int:
    from haru_sim.vap.evaluate import learning_curve

    _set_threads(args.threads)
    if not args.run.is_dir():
        raise ConfigError(f"--run {args.run}: no such run folder")
    calls = _swb(args, "val")
    points = learning_curve(args.run, calls[0::2], calls[1::2])
    if not points:
        raise ConfigError(f"--run {args.run}: no snapshots (model_step*.pt) or model.pt")
    events = ("S/H", "S-pred", "BC-pred")
    print(f"Learning curve of {args.run}: loss on the first {len(calls)} Switchboard val calls; "
          "events weighted F1 (balanced accuracy), tuned on the even-numbered calls, scored "
          "on the odd-numbered ones")
    print("| step | VAP loss | VA loss | " + " | ".join(events) + " |")
    print("|---|---|---|" + "---|" * len(events))
    for p in points:
        cells = [f"{p.events[e].f1_weighted:.3f} ({p.events[e].balanced_accuracy:.3f})"
                 if e in p.events else "-" for e in events]
        print(f"| {p.step} | {p.loss['vap']:.4f} | {p.loss['va']:.4f} | "
              + " | ".join(cells) + " |")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([{"step": p.step, "path": str(p.path), "loss": p.loss,
                                          "events": {k: vars(v) for k, v in p.events.items()}}
                                         for p in points], indent=1))
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from haru_sim.vap.calibrated import main

    return main(args.calibrate_args or ["--help"])


def _annotate(args: argparse.Namespace) -> int:
    from haru_sim.vap.evaluate import annotate

    _set_threads(args.threads)
    out = _out_dir(args.out)
    corpus = _open_corpus(args.corpus)
    model = _load(args.model)
    if args.split:
        key = "validation" if args.split == "val" else args.split
        if key not in corpus.splits:
            raise ConfigError(f"unknown split {args.split!r}; have {sorted(corpus.splits)}")
        dialogues = _LazySplit(corpus, corpus.splits[key])
    else:
        dialogues = _LazySplit(corpus, corpus.sessions)
    report = annotate(model, dialogues, out, include_vap=args.vap_probs,
                      overwrite=args.overwrite, progress=True)
    print(f"wrote {len(report.written)} annotation files to {args.out} "
          f"({len(report.skipped)} already there, skipped)")
    return 0
