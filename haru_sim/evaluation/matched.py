"""Agents compared at matched recall, along their threshold families (the sweep's curves).

One operating point says little: an agent that prompts less is wrong less often. Each agent's
*family* (its prompting threshold swept on the validation split) traces a curve of pooled
mediation recall (covered / opportunities) against the pooled inappropriate rate
(inappropriate / interventions) and, closed loop, against pre-empted onsets per minute (people
who had to wait for the robot). :func:`matched_recall` reads each curve at the same recall,
linearly between the two thresholds whose recalls bracket it (the points sorted by recall; a
recall outside a curve's range has no value), with a 95 % interval from a percentile cluster
bootstrap over dialogues: each resample draws dialogues with replacement, recomputes every
point of every curve from the drawn dialogues' counts and reads the curves again, so the
interval carries the uncertainty of the recall axis as well as of the rate. Differences
between agents at the same recall are resampled jointly (the same dialogues for both).

The default matched recall is the highest recall every curve reaches (the top of their shared
range): the point where the agents are compared doing as much mediation as each can.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from haru_sim.evaluation.bootstrap import DEFAULT_BOOT, DEFAULT_CONFIDENCE

#: The rates read at matched recall: name -> (numerator field, denominator field, scale).
RATES: dict[str, tuple[str, str, float]] = {
    "inappropriate_rate": ("inappropriate", "interventions", 1.0),
    "pre_empted_per_min": ("pre_empted_onsets", "duration_s", 60.0),
}
_FIELDS = ("covered_opportunities", "opportunities", "inappropriate", "interventions",
           "pre_empted_onsets", "duration_s")


@dataclass
class CurvePoint:
    """One threshold of one agent's family, pooled over every episode (with its counts)."""

    agent: str
    param: str
    threshold: float
    episodes: int
    covered_opportunities: float
    opportunities: float
    inappropriate: float
    interventions: float
    pre_empted_onsets: float
    duration_s: float

    @property
    def recall(self) -> float | None:
        return self.covered_opportunities / self.opportunities if self.opportunities else None

    def rate(self, name: str) -> float | None:
        num, den, scale = RATES[name]
        d = getattr(self, den)
        return scale * getattr(self, num) / d if d else None

    def row(self) -> dict[str, Any]:
        return {**asdict(self), "mediation_recall": self.recall,
                **{name: self.rate(name) for name in RATES}}


@dataclass
class MatchedRow:
    """An agent's rate at a recall, with its interval (and, for agents after the first, the
    difference from the first agent at the same recall)."""

    agent: str
    rate: str
    recall: float
    value: float | None
    low: float | None
    high: float | None
    versus: str | None = None
    diff: float | None = None
    diff_low: float | None = None
    diff_high: float | None = None
    boot_defined: float = 0.0  # share of resamples in which the curve reached the recall


#: agent -> [(threshold, that threshold's episode records)]
Families = Mapping[str, Sequence[tuple[float, Sequence[dict]]]]


def _counts(records: Sequence[dict], dialogues: Sequence[str]) -> np.ndarray:
    """``(n_dialogues, n_fields)`` the :data:`_FIELDS` summed per dialogue."""
    index = {d: i for i, d in enumerate(dialogues)}
    out = np.zeros((len(dialogues), len(_FIELDS)))
    for r in records:
        s = r["scores"]
        out[index[r["dialogue_id"]]] += [float(s.get(f) or 0.0) for f in _FIELDS]
    return out


def curve_points(families: Families, params: Mapping[str, str]) -> list[CurvePoint]:
    """Every family's points, pooled over all episodes."""
    pts = []
    for agent, family in families.items():
        for threshold, records in family:
            total = np.sum([[float(r["scores"].get(f) or 0.0) for f in _FIELDS]
                            for r in records], axis=0) if records else np.zeros(len(_FIELDS))
            pts.append(CurvePoint(agent, params.get(agent, ""), float(threshold), len(records),
                                  *map(float, total)))
    return pts


def _read_at(recall: np.ndarray, rate: np.ndarray, target: float) -> np.ndarray:
    """``(B,)`` each resample's curve (``(B, T)`` points) read at ``target`` recall."""
    out = np.full(recall.shape[0], np.nan)
    for b in range(recall.shape[0]):
        ok = np.isfinite(recall[b]) & np.isfinite(rate[b])
        x, y = recall[b, ok], rate[b, ok]
        if len(x) == 0 or not x.min() - 1e-12 <= target <= x.max() + 1e-12:
            continue
        order = np.lexsort((y, x))
        x, y = x[order], y[order]
        # Equal recalls: the lowest rate (the better threshold) stands for them.
        keep = np.concatenate([[True], np.diff(x) > 1e-12])
        out[b] = float(np.interp(target, x[keep], y[keep]))
    return out


def _curves(counts: np.ndarray, weights: np.ndarray, rate: str) -> tuple[np.ndarray, np.ndarray]:
    """``(B, T)`` recall and rate of a family's ``(T, D, F)`` counts under ``(B, D)`` weights."""
    tot = np.einsum("bd,tdf->btf", weights, counts)
    num, den, scale = RATES[rate]
    f = {name: i for i, name in enumerate(_FIELDS)}
    with np.errstate(invalid="ignore", divide="ignore"):
        rec = tot[..., f["covered_opportunities"]] / tot[..., f["opportunities"]]
        val = scale * tot[..., f[num]] / tot[..., f[den]]
    return rec, val


def matched_recall(families: Families, *, targets: Sequence[float] | None = None,
                   rates: Sequence[str] = tuple(RATES), n_boot: int = DEFAULT_BOOT,
                   confidence: float = DEFAULT_CONFIDENCE, seed: int = 0
                   ) -> tuple[list[MatchedRow], list[float]]:
    """Each agent's rates at the ``targets`` recalls (default: the top of the recall range
    all families share); returns the rows and the targets used."""
    agents = list(families)
    dialogues = sorted({r["dialogue_id"] for fam in families.values() for _, recs in fam
                        for r in recs})
    counts = {a: np.stack([_counts(recs, dialogues) for _, recs in families[a]])
              for a in agents}
    ones = np.ones((1, len(dialogues)))
    if targets is None:
        tops = []
        for a in agents:
            rec, _ = _curves(counts[a], ones, "inappropriate_rate")
            finite = rec[0][np.isfinite(rec[0])]
            tops.append(float(finite.max()) if len(finite) else np.nan)
        top = min(tops) if tops and np.isfinite(tops).all() else None
        targets = [] if top is None or top <= 0 else [round(top, 6)]
    rng = np.random.default_rng(seed)
    idx = rng.integers(len(dialogues), size=(int(n_boot), len(dialogues)))
    weights = np.zeros((int(n_boot), len(dialogues)))
    np.add.at(weights, (np.arange(int(n_boot))[:, None], idx), 1.0)
    alpha = (1.0 - confidence) / 2.0
    rows: list[MatchedRow] = []
    for rate in rates:
        for target in targets:
            point = {a: float(_read_at(*_curves(counts[a], ones, rate), target)[0])
                     for a in agents}
            boot = {a: _read_at(*_curves(counts[a], weights, rate), target) for a in agents}
            first = agents[0]
            for a in agents:
                b = boot[a]
                ok = np.isfinite(b)
                lo, hi = _quantiles(b[ok], alpha)
                row = MatchedRow(a, rate, float(target), _num(point[a]), lo, hi,
                                 boot_defined=float(ok.mean()))
                if a != first:
                    d = b - boot[first]
                    dlo, dhi = _quantiles(d[np.isfinite(d)], alpha)
                    row.versus = first
                    row.diff = (None if not np.isfinite(point[a] - point[first])
                                else point[a] - point[first])
                    row.diff_low, row.diff_high = dlo, dhi
                rows.append(row)
    return rows, [float(t) for t in targets]


def _num(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _quantiles(x: np.ndarray, alpha: float) -> tuple[float | None, float | None]:
    if len(x) < 2:
        return None, None
    lo, hi = np.quantile(x, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def matched_markdown(rows: Sequence[MatchedRow], title: str | None = None) -> str:
    lines = [f"## {title}", ""] if title else []
    lines += ["| rate | recall | agent | value [95 % CI] | difference [95 % CI] | resamples "
              "reaching the recall |", "|---|---|---|---|---|---|"]
    for r in rows:
        v = "-" if r.value is None else (f"{r.value:.3f}" + (
            "" if r.low is None else f" [{r.low:.3f}, {r.high:.3f}]"))
        d = "-" if r.diff is None else (f"{r.diff:+.3f} vs {r.versus}" + (
            "" if r.diff_low is None else f" [{r.diff_low:.3f}, {r.diff_high:.3f}]"))
        lines.append(f"| {r.rate} | {r.recall:.3f} | {r.agent} | {v} | {d} | "
                     f"{r.boot_defined:.0%} |")
    lines += ["", "Each agent's threshold family read at the same mediation recall (linear "
              "between the bracketing thresholds); 95 % percentile cluster bootstrap over "
              "dialogues, the curves recomputed per resample (haru_sim/evaluation/matched.py)."]
    return "\n".join(lines) + "\n"
