"""How well an MM-VAP model's ``p_silence`` tells "a 1 s prompt fits" in the mutual silences of
Switchboard validation calls, and how high it is there (the question behind the mediator's
``quiet_min_p_silence``: a model whose ``p_silence`` never rises in silences never lets it prompt).

The metric is ``benchmarks/p_silence_validation.py``'s, on the model's own frame grid: every
frame at least 0.6 s into a mutual silence (the mediator's shortest prompting silence), after
the call's first speech, with an onset somewhere after it; safe = nobody starts within the next
1.0 s. AUC is the Mann-Whitney statistic (SciPy) of ``p_silence`` for safe against unsafe
frames. The outputs come from the offline pass (``haru_sim.vap.evaluate.model_outputs``), which
equals the streaming one.

    .venv/bin/python benchmarks/p_silence_swb.py --model assets/mmvap/swb_va/model.pt --limit 120
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from scipy.stats import mannwhitneyu

from haru_sim.dialogue.switchboard import load_swb_split
from haru_sim.vap.evaluate import model_outputs
from haru_sim.vap.model import load_model
from haru_sim.vap.probabilities import p_silence


def auc(safe: np.ndarray, score: np.ndarray) -> float:
    return float(mannwhitneyu(score[safe], score[~safe]).statistic / (safe.sum() * (~safe).sum()))


def silent_frames(va: np.ndarray, frame_hz: float, min_silence_s: float = 0.6,
                  prompt_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(mask, safe)``: the frames scored and whether nobody starts within ``prompt_s``."""
    anyone = (va >= 0.5).any(axis=1)
    n = len(anyone)
    idx = np.arange(n)
    # Frames since the last speech frame (run of silence, counting this frame).
    last_speech = np.maximum.accumulate(np.where(anyone, idx, -1))
    run = np.where(anyone, 0, idx - last_speech)
    # Frames until the next speech frame (inf when none follows).
    nxt = np.where(anyone, idx, n)
    nxt = np.minimum.accumulate(nxt[::-1])[::-1]
    next_onset = np.where(nxt < n, nxt - idx, np.inf).astype(np.float64)
    mask = (~anyone) & (run / frame_hz >= min_silence_s) & np.isfinite(next_onset)
    speech = np.flatnonzero(anyone)
    if len(speech):
        mask &= idx > speech[0]
    return mask, next_onset / frame_hz > prompt_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, nargs="+", required=True)
    ap.add_argument("--limit", type=int, default=None, help="first N val calls (default: all)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    calls = list(load_swb_split("val", limit=args.limit))
    results = {}
    for path in args.model:
        model = load_model(path)[0]
        hz = model.config.frame_hz
        safe, score = [], []
        for d in calls:
            mask, ok = silent_frames(d.va_frames(hz), hz)
            probs = torch.from_numpy(model_outputs(model, d)["vap_probs"])
            safe.append(ok[mask])
            score.append(p_silence(probs).numpy()[mask])
        y, s = np.concatenate(safe), np.concatenate(score)
        row = {"calls": len(calls), "frame_hz": hz, "frames": int(len(y)), "safe": int(y.sum()),
               "auc": auc(y, s), "median_safe": float(np.median(s[y])),
               "median_unsafe": float(np.median(s[~y])), "mean": float(s.mean()),
               "share_above_0.5": float((s > 0.5).mean()),
               "quantiles_10_50_90": [float(q) for q in np.quantile(s, [0.1, 0.5, 0.9])]}
        results[str(path)] = row
        print(f"{path}: {len(calls)} val calls at {hz} Hz, {row['frames']} frames >= 0.6 s into "
              f"a silence, {row['safe']} safe ({y.mean():.3f})")
        print(f"  AUC p_silence {row['auc']:.3f}; p_silence median {row['median_safe']:.3f} on "
              f"safe frames, {row['median_unsafe']:.3f} on unsafe; 10/50/90 % quantiles "
              + " / ".join(f"{q:.3f}" for q in row["quantiles_10_50_90"])
              + f"; above 0.5 on {row['share_above_0.5']:.3f} of the frames")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
