"""How well ``p_silence`` tells "a 1 s prompt fits" in the mutual silences of a corpus's
validation split, beside the mediator's older ``p_now`` / ``p_future`` bounds (the figures
behind ``quiet_min_p_silence`` in agents/mmvap.yaml).

Frames: every 50 Hz frame at least 0.6 s into a mutual silence (the mediator's shortest
prompting silence), after the first speech, with an onset somewhere after it. Safe: nobody
starts within the next 1.0 s (the prompt's length). Scores from the annotation files that
``haru-sim vap annotate`` writes. AUC is the Mann-Whitney statistic (SciPy).

    .venv/bin/python benchmarks/p_silence_validation.py --corpus corpora/synth_eval
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from haru_sim.dialogue.corpus import Corpus
from haru_sim.mediation.contract import ANNOTATION_KEYS
from haru_sim.vap.evaluate import annotation_path

FRAME_HZ = 50.0


def auc(safe: np.ndarray, score: np.ndarray) -> float:
    return float(mannwhitneyu(score[safe], score[~safe]).statistic / (safe.sum() * (~safe).sum()))


def silent_frames(va: np.ndarray, min_silence_s: float = 0.6, prompt_s: float = 1.0):
    """``(mask, safe)``: the frames scored and whether nobody starts within ``prompt_s``."""
    anyone = (va >= 0.5).any(axis=1)
    n = len(anyone)
    run = np.zeros(n)
    for t in range(1, n):
        run[t] = 0 if anyone[t] else run[t - 1] + 1
    run[0] = 0 if anyone[0] else 1
    next_onset = np.full(n, np.inf)
    upcoming = np.inf
    for t in range(n - 1, -1, -1):
        upcoming = t if anyone[t] else upcoming
        next_onset[t] = upcoming - t
    speech = np.flatnonzero(anyone)
    mask = (~anyone) & (run / FRAME_HZ >= min_silence_s) & np.isfinite(next_onset)
    if len(speech):
        mask &= np.arange(n) > speech[0]
    return mask, next_onset / FRAME_HZ > prompt_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--annotations", type=Path, default=None, help="default: CORPUS/annotations")
    ap.add_argument("--split", default="validation")
    args = ap.parse_args()
    corpus = Corpus.open(args.corpus)
    ann = args.annotations or args.corpus / "annotations"
    safe, scores = [], {"p_silence": [], "p_now": [], "p_future": []}
    for did in corpus.splits[args.split]:
        mask, ok = silent_frames(corpus[did].va_frames(FRAME_HZ))
        with np.load(annotation_path(ann, did)) as z:
            assert all(k in z.files for k in ANNOTATION_KEYS), f"{did}: re-annotate"
            safe.append(ok[mask])
            scores["p_silence"].append(z["p_silence"][mask])
            for stem in ("p_now", "p_future"):
                scores[stem].append(z[stem][mask].max(axis=1))
    y = np.concatenate(safe)
    s, p_now, p_future = (np.concatenate(scores[k]) for k in ("p_silence", "p_now", "p_future"))
    print(f"{args.corpus} {args.split}: {len(corpus.splits[args.split])} sessions, {len(y)} "
          f"frames >= 0.6 s into a silence, {y.sum()} safe ({y.mean():.3f})")
    for name, score in (("p_silence", s), ("-max p_now", -p_now), ("-max p_future", -p_future)):
        print(f"  AUC {name:14s} {auc(y, score):.3f}")

    def keeps(rule: np.ndarray, label: str) -> None:
        print(f"  {label:48s} keeps {rule[y].sum():5d}/{y.sum()} safe ({rule[y].mean():.3f}), "
              f"{rule[~y].sum():5d}/{(~y).sum()} unsafe ({rule[~y].mean():.3f})")

    for th in (0.3, 0.4, 0.5, 0.6, 0.7):
        keeps(s >= th, f"p_silence >= {th}")
    old = (p_now <= 0.6) & (p_future <= 0.9)
    keeps(old, "max p_now <= 0.6 and max p_future <= 0.9")
    keeps(old & (s >= 0.5), "... and p_silence >= 0.5 (agents/mmvap.yaml)")


if __name__ == "__main__":
    main()
