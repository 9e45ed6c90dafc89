"""``haru-sim corpus synth``, ``corpus faces``, ``corpus fit-timing`` and ``corpus stats``."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

from haru_sim.errors import ConfigError

#: The named timings of ``corpus synth --timing`` (haru_sim.dialogue.synth.timing.TIMING_PRESETS;
#: repeated here so that building the parser imports no numpy; a test keeps them equal).
TIMING_PRESETS = ("switchboard", "mediation_rich")

# Timing and cue knobs exposed on the command line: (option, dataclass field, help).
_TIMING_KNOBS = [
    ("--dominance", "dominance", "A's share of turn material, 0.5 = balanced"),
    ("--backchannels-per-hour", "backchannels_per_hour", "planted backchannel rate"),
    ("--interruption-p", "interruption_p", "share of floor transfers that are interruptions"),
    ("--long-silence-p", "long_silence_p", "share of floor transfers after a long mutual silence"),
    ("--question-p", "question_p", "share of turn ends that are questions"),
    ("--ipus-per-turn", "ipus_per_turn", "mean inter-pausal units per turn"),
]
_CUE_KNOBS = [
    ("--intonation", "intonation", "strength of turn-final / continuing / question F0 shaping"),
    ("--inhalation", "inhalation", "probability of an audible breath before taking the turn"),
    ("--mouth", "mouth", "strength of pre-turn mouth opening"),
    ("--gaze", "gaze", "probability of speaker gaze to the listener near the turn end"),
    ("--nod", "nod", "probability of a nod with a backchannel"),
]


def register(subparsers) -> None:
    p = subparsers.add_parser("corpus", help="synthesise a corpus or print its statistics")
    sub = p.add_subparsers(dest="corpus_command", required=True, metavar="ACTION")
    s = sub.add_parser("synth", help="write a grounded synthetic corpus (espeak-ng speech)")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--minutes", type=float, required=True, help="total minutes of dialogue")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--dialogue-minutes", type=float, default=3.0, help="length of each session")
    s.add_argument("--workers", type=int, default=None, help="processes (default: up to 2)")
    s.add_argument("--splits", default="0.8,0.1,0.1",
                   help="train,validation,test fractions of the sessions (default 0.8,0.1,0.1)")
    s.add_argument("--only-splits", default=None,
                   help="comma-separated splits to synthesise (e.g. test): the same sessions as "
                        "the whole corpus has in them; the manifest names the ones left out")
    s.add_argument("--timing", default="switchboard", choices=TIMING_PRESETS,
                   help="named timing the knobs below start from: switchboard (the default, "
                        "fitted to Switchboard train by `corpus fit-timing`) or mediation_rich "
                        "(short turns, many long silences: the timing of the corpora made "
                        "before the fit, synth60 and the demo's; default %(default)s)")
    s.add_argument("--cue-strength", type=float, default=None,
                   help="scale every cue knob of the defaults by this factor in [0, 1] "
                        "(intonation, mouth, gaze, nod = S; inhalation = 0.5 S); the cue "
                        "options below override single knobs")
    for opt, _, h in _TIMING_KNOBS + _CUE_KNOBS:
        s.add_argument(opt, type=float, default=None, help=h)
    s.add_argument("--faces", action="store_true",
                   help="also render 25 fps face crops of both people (see `corpus faces`)")
    s.add_argument("--face-size", type=int, default=64, help="face crop side in pixels")
    s.set_defaults(func=_synth)
    f = sub.add_parser("faces", help="render 25 fps face crops from the cue tracks (resumable)")
    f.add_argument("dir", help="corpus folder (with manifest.json)")
    f.add_argument("--size", type=int, default=64, help="face crop side in pixels (default 64)")
    f.add_argument("--force", action="store_true", help="re-render sessions that have faces")
    f.add_argument("--exact", action="store_true",
                   help="draw every crop directly instead of from the render table (about 20x "
                        "slower; the table's pixel error is in haru_sim/robot/face_table.py)")
    f.add_argument("--split", default=None, help="only this split (train, validation, test)")
    f.set_defaults(func=_faces)
    ft = sub.add_parser("fit-timing",
                        help="fit the synthetic timing's turn length and long-silence rate to "
                             "Switchboard train and print the fitted TimingConfig values")
    ft.add_argument("--swb", default=None,
                    help="Switchboard train.jsonl.gz (default: the shipped haru_sim/data/swb)")
    ft.add_argument("--hours", type=float, default=5.0,
                    help="hours of timing-only dialogue per candidate (default 5)")
    ft.add_argument("--seed", type=int, default=0, help="seed of the candidates' samples")
    ft.add_argument("--max-evals", type=int, default=100,
                    help="Nelder-Mead evaluations (default 100)")
    ft.add_argument("--json", type=Path, default=None, help="also write the fit as JSON")
    ft.set_defaults(func=_fit_timing)
    t = sub.add_parser("stats", help="turn-taking statistics beside Switchboard and published figures")
    t.add_argument("dir", help="corpus folder (with manifest.json)")
    t.add_argument("--swb", default=None, help="Switchboard train.jsonl.gz (default: the shipped haru_sim/data/swb)")
    t.add_argument("--swb-val", default=None,
                   help="Switchboard val.jsonl.gz for the SWDA backchannel column (default: next to --swb)")
    t.add_argument("--no-swb", action="store_true", help="skip the Switchboard comparison")
    t.set_defaults(func=_stats)


def _synth(args: argparse.Namespace) -> int:
    from haru_sim.dialogue.synth import CueConfig, SynthConfig, synthesize_corpus
    from haru_sim.dialogue.synth.cues import scaled_cues
    from haru_sim.dialogue.synth.timing import timing_preset

    timing = replace(timing_preset(args.timing),
                     **{f: getattr(args, o[2:].replace("-", "_")) for o, f, _ in _TIMING_KNOBS
                        if getattr(args, o[2:].replace("-", "_")) is not None})
    base_cues = CueConfig() if args.cue_strength is None else scaled_cues(args.cue_strength)
    cues = replace(base_cues, **{f: getattr(args, o[2:].replace("-", "_"))
                                 for o, f, _ in _CUE_KNOBS
                                 if getattr(args, o[2:].replace("-", "_")) is not None})
    cfg = SynthConfig(timing=timing, cues=cues, dialogue_minutes=args.dialogue_minutes)
    fractions = _fractions(args.splits)
    cfg.validate()
    if not (math.isfinite(args.minutes) and 0 < args.minutes <= 100_000):
        raise ConfigError(f"--minutes must be a number in (0, 100000], got {args.minutes}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    _check_face_size(args.face_size, "--face-size")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise ConfigError(f"--out {args.out}: exists and is not a folder")
    from haru_sim.dialogue.corpus import make_splits

    n = max(1, int(round(args.minutes / cfg.dialogue_minutes)))
    try:  # before minutes of synthesis, naming the options the user can change
        make_splits([str(i) for i in range(n)], args.seed, fractions)
    except ConfigError as exc:
        raise ConfigError(f"--splits {args.splits} (--minutes {args.minutes:g} in sessions of "
                          f"--dialogue-minutes {args.dialogue_minutes:g}): {exc}") from None
    only = None if args.only_splits is None else [k.strip() for k in args.only_splits.split(",")]
    if only is not None and (not only or not set(only) <= {"train", "validation", "val", "test"}):
        raise ConfigError(f"--only-splits must be comma-separated split names (train, "
                          f"validation, test), got {args.only_splits!r}")
    corpus = synthesize_corpus(args.out, args.minutes, seed=args.seed, config=cfg,
                               workers=args.workers, fractions=fractions, only_splits=only)
    print(f"wrote {len(corpus)} sessions to {corpus.root} "
          f"(train {len(corpus.splits['train'])}, validation {len(corpus.splits['validation'])}, "
          f"test {len(corpus.splits['test'])})")
    if args.faces:
        render_corpus_faces(corpus.root, size=args.face_size)
    return 0


def _fractions(text: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(x) for x in text.split(","))
    except ValueError:
        parts = ()
    if (len(parts) != 3 or not all(math.isfinite(x) and x >= 0 for x in parts)
            or abs(sum(parts) - 1.0) > 1e-6):
        raise ConfigError(f"--splits must be three non-negative fractions summing to 1, got {text!r}")
    return parts  # type: ignore[return-value]


def render_corpus_faces(root, *, size: int = 64, force: bool = False, split: str | None = None,
                        exact: bool = False) -> int:
    """Render the face streams of every session of a corpus that has none yet; returns how
    many sessions were rendered. Sessions are written one by one, so a killed run resumes."""
    from tqdm import tqdm

    from haru_sim.dialogue.corpus import Corpus
    from haru_sim.robot.faces import render_session_faces

    corpus = Corpus.open(root)
    sessions = corpus.sessions
    if split is not None:
        key = "validation" if split == "val" else split
        if key not in corpus.splits:
            raise ConfigError(f"unknown split {split!r}; {root} has {sorted(corpus.splits)}")
        sessions = corpus.splits[key]
        if not sessions and key in corpus.info.get("omitted", {}):
            raise ConfigError(omitted_split_message(corpus, key))
    todo = [s for s in sessions
            if force or not all((Path(root) / s / f"faces_{k}.npz").exists() for k in "AB")]
    if not todo:
        print(f"{root}: every session already has face streams")
        return 0
    with tqdm(total=len(todo), desc="face crops", unit="session") as bar:  # two processes
        render_session_faces([Path(root) / s for s in todo], size=size, exact=exact,
                             progress=lambda: bar.update(1))
    print(f"rendered face streams ({size}x{size}, 25 fps) for {len(todo)} sessions in {root}")
    return len(todo)


def omitted_split_message(corpus, split: str) -> str:
    """Why ``split`` of a corpus written with ``--only-splits`` is empty, and the command that
    writes it (the sessions already there are written again, the same bytes)."""
    info = corpus.info
    recipe = info.get("recipe") if isinstance(info.get("recipe"), dict) else {}
    minutes = f"{recipe['minutes']:g}" if isinstance(recipe.get("minutes"), (int, float)) else "M"
    fractions = ",".join(f"{f:g}" for f in recipe.get("fractions", ())) or "TRAIN,VAL,TEST"
    return (f"{corpus.root}: the {split} split was left out when this corpus was synthesised "
            f"(--only-splits); write the whole corpus with `haru-sim corpus synth --out "
            f"{corpus.root} --minutes {minutes} --seed {info.get('seed', 0)} --splits "
            f"{fractions}` (and the same timing and cue options, if any were given)")


def _check_face_size(size: int, option: str) -> None:
    if not 8 <= size <= 512:
        raise ConfigError(f"{option} must be in [8, 512] pixels, got {size}")


def _faces(args: argparse.Namespace) -> int:
    _check_face_size(args.size, "--size")
    render_corpus_faces(args.dir, size=args.size, force=args.force, split=args.split,
                        exact=args.exact)
    return 0


def _stats(args: argparse.Namespace) -> int:
    from haru_sim.dialogue.corpus import Corpus
    from haru_sim.dialogue.stats import (
        DEFAULT_SWB,
        dialogue_sample,
        format_table,
        switchboard_sample,
    )

    corpus = Corpus.open(args.dir)
    sample = dialogue_sample(corpus)
    ref = val = None
    if not args.no_swb:
        train = Path(args.swb) if args.swb else DEFAULT_SWB
        if train.exists() or args.swb:
            ref = switchboard_sample(train)  # a missing explicit path is a RecordingError
            val_path = Path(args.swb_val) if args.swb_val else train.with_name("val.jsonl.gz")
            if val_path.exists() or args.swb_val:
                val = switchboard_sample(val_path)
        else:
            print(f"(Switchboard not found at {train}: showing the corpus alone)")
    print(format_table(sample, ref, val))
    return 0


def _fit_timing(args: argparse.Namespace) -> int:
    import json

    from haru_sim.dialogue.stats import DEFAULT_SWB, switchboard_sample
    from haru_sim.dialogue.synth.fit import fit_as_dict, fit_timing, format_fit

    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    ref = switchboard_sample(Path(args.swb) if args.swb else DEFAULT_SWB)
    print(f"Switchboard train: {ref.dialogues} calls, {ref.hours:.1f} h; fitting "
          f"({args.max_evals} evaluations at most)", flush=True)
    def progress(i: int, loss: float) -> None:
        if i % 20 == 0:
            print(f"  candidate {i}: loss {loss:.4f}", flush=True)

    fit = fit_timing(ref, hours=args.hours, seed=args.seed, max_evals=args.max_evals,
                     progress=progress)
    print(format_fit(fit))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(fit_as_dict(fit), indent=1) + "\n")
    return 0
