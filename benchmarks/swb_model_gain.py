"""Paired, call-level bootstrap of the difference between two MM-VAP models on Switchboard val
(e.g. what the words add: ``swb_words_va`` against its VA-only twin ``swb_va_20hz``).

The protocol of ``haru-sim vap eval --swb``: the first ``--limit`` val calls, every threshold
tuned on the even-numbered calls, weighted F1 on the odd-numbered ones. The thresholds stay
fixed and the scoring calls are resampled with replacement (the same resample for both models,
so the interval is paired); both models must share a frame rate, so they score the same events.

    .venv/bin/python benchmarks/swb_model_gain.py --base runs/swb_va_20hz/model.pt \
        --model assets/mmvap/swb_words_va/model.pt --limit 120
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from haru_sim.dialogue.switchboard import load_swb_split
from haru_sim.vap.evaluate import model_outputs
from haru_sim.vap.events import EventConfig, extract_events
from haru_sim.vap.metrics import tune_threshold, weighted_f1
from haru_sim.vap.model import load_model
from haru_sim.vap.zero_shot import concat_scores, zero_shot_scores

EVENTS = ("S/H", "S-pred", "BC-pred")


def per_call_scores(model, calls):
    hz = model.config.frame_hz
    cfg = EventConfig(frame_rate=hz)
    return [zero_shot_scores(torch.from_numpy(model_outputs(model, d)["vap_probs"]),
                             extract_events(d.va_frames(hz), cfg)) for d in calls]


def resampled_f1(per_call, threshold: float, event: str, idx) -> float:
    """Weighted F1 at ``threshold`` over the calls ``idx`` (repeats allowed)."""
    s = np.concatenate([per_call[i][event].scores for i in idx])
    y = np.concatenate([per_call[i][event].labels for i in idx])
    return weighted_f1(y, (s >= threshold).astype(np.int64))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, required=True)
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--limit", type=int, default=120)
    ap.add_argument("--resamples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    calls = list(load_swb_split("val", limit=args.limit))
    val, test = calls[0::2], calls[1::2]
    models = [load_model(p)[0] for p in (args.base, args.model)]
    if models[0].config.frame_hz != models[1].config.frame_hz:
        raise SystemExit("the two models must share a frame rate (they then score the same events)")
    tuned, per_test = [], []
    for m in models:
        v = concat_scores(per_call_scores(m, val))
        tuned.append({e: tune_threshold(v[e].scores, v[e].labels) for e in EVENTS})
        per_test.append(per_call_scores(m, test))
    rng = np.random.default_rng(args.seed)
    draws = rng.integers(0, len(test), size=(args.resamples, len(test)))
    out = {}
    for e in EVENTS:
        full = list(range(len(test)))
        base = resampled_f1(per_test[0], tuned[0][e], e, full)
        new = resampled_f1(per_test[1], tuned[1][e], e, full)
        diffs = np.array([resampled_f1(per_test[1], tuned[1][e], e, idx)
                          - resampled_f1(per_test[0], tuned[0][e], e, idx) for idx in draws])
        lo, hi = np.quantile(diffs, [0.025, 0.975])
        n = sum(len(per_test[0][i][e]) for i in full)
        out[e] = {"base": base, "model": new, "diff": new - base, "ci95": [float(lo), float(hi)],
                  "samples": n, "scoring_calls": len(test)}
        print(f"{e:7s} base {base:.3f}  model {new:.3f}  diff {new - base:+.3f} "
              f"[{lo:+.3f}, {hi:+.3f}]  ({n} samples, {len(test)} scoring calls, "
              f"{args.resamples} resamples)")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
