"""``haru-sim demo``: the main job on the shipped defaults.

Does predictive floor estimation give the robot better gaze and fewer inappropriate
interventions than waiting for silence? The demo answers it on held-out synthetic
conversations, each step skipped when its output is already there (so a rerun is quick and a
killed run resumes):

1. synthesise the evaluation corpus's test split into ``corpora/synth_demo`` (``corpus synth
   --only-splits test``, seed 1, 42 minutes split half validation / half test; the shipped
   model was trained on seed 0, so nothing here was seen) at the matched difficulty: the
   mediation-rich timing (many floor transfers and long silences, events for a mediator) and
   the cue strength :data:`DEMO_CUE_STRENGTH`, at which the shipped model's held-out event
   scores are near the seed paper's real-data ones (full-strength cues make the corpus too
   easy). Only the 7 test sessions are written, the same ones the whole corpus has; the
   validation half, on which the shipped ``agents/*_tuned.yaml`` were tuned, is written by
   ``corpus synth`` again without ``--only-splits``;
2. render the test sessions' face crops (``corpus faces --split test``, two worker processes,
   from the face render table, which the first run on a machine renders into the user cache);
3. run the shipped audio+face MM-VAP over them (what ``vap annotate --split test`` writes: the
   same function, one torch thread per process, the sessions shared by two processes);
4. score the agents of :data:`DEFAULT_AGENTS` on the test split (``evaluate``: 7 dialogues x
   3 disjoint 60 s windows x 3 seeds, two worker processes; an episode with precomputed
   perception reads its session without decompressing the face crops), and print the table
   with differences paired against the tuned reactive baseline.

Each step prints its wall time and its CPU time (user + system, of this process and of the
worker processes it started): on a busy machine the CPU time is the fair measure, and on an
idle two-core machine the wall time is about half of it (every step runs in two processes;
the serial parts, imports and the tables, take a few seconds). Measured on a fresh clone with
an empty user cache (six agents, 378 episodes; on the earlier full-strength corpus, whose size
and timing the matched one keeps, so only the cues differ): CPU 27 s synthesis, 27 s faces (18 s of it
the one-off face render table), 23 s MM-VAP outputs, 167 s evaluation, 243 s in all, so
about 2 min 10 s on an idle two-core machine.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from haru_sim.paths import MMVAP_AUDIO_FACE, REPO_ROOT, in_checkout

DEFAULT_MODEL = MMVAP_AUDIO_FACE
#: The demo corpus's difficulty: the cue strength at which the shipped audio+face model's
#: held-out S/H F1 is nearest the seed paper's real-data 0.85 (docs/figures/cue_strength.py
#: finds it; docs/figures/cue_strength_events.md), and the mediation-rich timing, whose short
#: turns and long silences give a mediator something to do in a 60 s window (the
#: Switchboard-like default timing has about 3 long silences an hour).
DEMO_CUE_STRENGTH = 0.3
DEMO_TIMING = "mediation_rich"
#: The agents the table compares (names in agents/ or paths to YAML specs); the differences
#: are paired against ``--baseline`` (evaluate's default: reactive_tuned, when evaluated).
DEFAULT_AGENTS = ("reactive_tuned,last_speaker_tuned,mmvap_tuned,mmvap_blank_tuned,oracle,"
                  "ceiling")


def _work_root() -> Path:
    """Where the corpus and the results go by default: the checkout when running from one,
    else the current folder (an installed package's own folder may be read-only)."""
    return REPO_ROOT if in_checkout() else Path.cwd()


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job on the shipped defaults: predictive "
                                    "mediation vs. the reactive silence baseline")
    p.add_argument("--corpus", type=Path, default=_work_root() / "corpora" / "synth_demo",
                   help="evaluation corpus folder, made if missing (default: %(default)s)")
    p.add_argument("--cue-strength", type=float, default=DEMO_CUE_STRENGTH,
                   help="cue strength of the corpus it makes (default %(default)s: the matched "
                        "difficulty, docs/figures/cue_strength_events.md)")
    p.add_argument("--timing", default=DEMO_TIMING,
                   help="named timing of the corpus it makes (default %(default)s)")
    p.add_argument("--minutes", type=float, default=42.0, help="minutes of dialogue to make")
    p.add_argument("--corpus-seed", type=int, default=1, help="seed of the evaluation corpus")
    p.add_argument("--model", type=Path, default=DEFAULT_MODEL,
                   help="MM-VAP model file (default: the shipped audio+face model)")
    p.add_argument("--agents", default=DEFAULT_AGENTS,
                   help="comma-separated agents (names in agents/ or YAML files; default "
                        f"{DEFAULT_AGENTS})")
    p.add_argument("--baseline", default=None,
                   help="one of --agents, which the differences are paired against "
                        "(default: reactive)")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=_work_root() / "out" / "demo",
                   help="results folder (default: %(default)s)")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    import time

    from haru_sim.cli import main

    corpus, annotations = args.corpus, args.corpus / "annotations"
    steps: list[tuple[str, object]] = []
    if not (corpus / "manifest.json").exists():
        steps.append(("synthesise", ["corpus", "synth", "--out", str(corpus),
                                                "--minutes", str(args.minutes), "--seed",
                                                str(args.corpus_seed), "--splits", "0,0.5,0.5",
                                                "--timing", args.timing, "--cue-strength",
                                                f"{args.cue_strength:g}",
                                                "--only-splits", "test"]))
    steps += [
        ("faces", ["corpus", "faces", str(corpus), "--split", "test"]),
        (f"MM-VAP outputs of the test split (as `vap annotate --model {args.model} --split test`)",
         lambda: _annotate(corpus, args.model, annotations, args.workers)),
        ("evaluate", ["evaluate", "--agents", args.agents, "--preset", "default",
                               "--corpus", str(corpus), "--split", "test", "--seeds", args.seeds,
                               "--workers", str(args.workers), "--set",
                               f"annotations={annotations}", "--out", str(args.out)]
                     + ([] if args.baseline is None else ["--baseline", args.baseline])),
    ]
    print("haru-sim demo: predictive mediation (MM-VAP) vs. the reactive silence baseline, "
          f"on the held-out synthetic corpus {corpus}")
    start, cpu_start = time.perf_counter(), cpu_seconds()
    for i, (title, step) in enumerate(steps, 1):
        shown = f"haru-sim {' '.join(step)}" if isinstance(step, list) else title
        print(f"\n[{i}/{len(steps)}] {shown}", flush=True)
        t, cpu = time.perf_counter(), cpu_seconds()
        code = main(step) if isinstance(step, list) else step()
        print(f"[{i}/{len(steps)}] done in {time.perf_counter() - t:.0f} s "
              f"(CPU {cpu_seconds() - cpu:.0f} s)", flush=True)
        if code:
            return code
    print(f"\nharu-sim demo: {time.perf_counter() - start:.0f} s in all "
          f"(CPU {cpu_seconds() - cpu_start:.0f} s)")
    return 0


def cpu_seconds() -> float:
    """CPU time (user + system) so far of this process and of the processes it started: those
    it has waited for, and on Linux those still running (a multiprocessing forkserver, with the
    workers it has waited for), read from ``/proc``."""
    import os
    import resource

    total = sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))
    me, tick = os.getpid(), os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:  # after the command name: state, ppid, ..., utime, stime, cutime, cstime
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == me:
                total += sum(int(x) for x in fields[11:15]) / tick
        except (OSError, IndexError, ValueError):  # gone meanwhile, or not Linux's format
            continue
    return total


def _test_sessions(corpus: Path) -> list[str]:
    from haru_sim.dialogue.corpus import Corpus

    return list(Corpus.open(corpus).splits.get("test", []))


def _annotate(corpus: Path, model: Path, out: Path, workers: int) -> int:
    from haru_sim.env.builtin_data import annotate_sessions
    from haru_sim.vap.evaluate import annotation_path, stale_annotation

    # Missing files, and files written before the contract's last VAP column (re-annotated).
    todo = [s for s in _test_sessions(corpus) if stale_annotation(annotation_path(out, s))]
    if not todo:
        print(f"{out}: every test session is annotated")
        return 0
    written = annotate_sessions(corpus, model, out, todo, workers=workers)
    print(f"wrote {written} annotation files to {out}")
    return 0
