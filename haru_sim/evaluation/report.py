"""Tables of an evaluation: per agent every metric with its 95 % interval and the paired
difference from the baseline (the reactive silence baseline by default).

Input: episode records (``runner.run_episode`` output: ``agent``, ``dialogue_id``, ``seed``,
``scores``). Per-dialogue values first (seeds averaged; ratio metrics pooled), then the
bootstrap over dialogues (:mod:`haru_sim.evaluation.bootstrap`).

Metrics are :data:`haru_sim.mediation.scoring.METRICS` (their names, in table order, are
:data:`METRICS` here); the ratio ones are pooled over episodes as ``sum(numerator) /
sum(denominator)`` with the numerator and denominator the table names; the rest are means of
per-dialogue means.

**Headroom** (:func:`headroom`, ``headroom.md`` / ``headroom.csv``): each agent's share of the
gap between the baseline (the tuned reactive one) and a bound (the ceiling policy) per
metric, ``(agent - baseline) / (bound - baseline)`` with its cluster interval: 1 is as good as
the bound, 0 no better than the baseline. Read a share with the gap beside it: where the bound
is barely better than the baseline the share is noise.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.evaluation.bootstrap import (
    DEFAULT_BOOT,
    Estimate,
    bootstrap_mean,
    bootstrap_ratio,
    headroom_ratio_share,
    headroom_share,
    paired_difference,
    paired_ratio_difference,
)
from haru_sim.mediation.scoring import METRIC_NAMES
from haru_sim.mediation.scoring import METRICS as METRIC_SPECS
from haru_sim.mediation.scoring import metric as metric_spec

#: Every metric of EpisodeScores that goes in the tables, in table order (scoring.METRICS).
METRICS: tuple[str, ...] = METRIC_NAMES


@dataclass
class MetricRow:
    agent: str
    metric: str
    n: int
    mean: float | None
    low: float | None
    high: float | None
    diff: float | None = None
    diff_low: float | None = None
    diff_high: float | None = None
    n_paired: int = 0
    #: ratio metrics: the pooled numerator and denominator (sums over every episode)
    numerator: float | None = None
    denominator: float | None = None


def per_dialogue(records: Iterable[dict], agent: str, metric: str) -> dict[str, Any]:
    """dialogue id -> value (seeds averaged) or (num, den) (seeds summed) for ratio metrics."""
    by_dlg: dict[str, list] = defaultdict(list)
    for r in records:
        if r["agent"] == agent:
            by_dlg[r["dialogue_id"]].append(r["scores"])
    out: dict[str, Any] = {}
    spec = metric_spec(metric)
    for d, scores in by_dlg.items():
        if spec.kind == "ratio":
            # Records written before a metric existed (e.g. the closed-loop ones) lack it.
            parts = np.array([spec.parts(s) for s in scores if spec.denominator in s],
                             dtype=np.float64).reshape(-1, 2)
            if len(parts):
                out[d] = (float(parts[:, 0].sum()), float(parts[:, 1].sum()))
        else:
            vals = [s.get(metric) for s in scores if s.get(metric) is not None]
            out[d] = float(np.mean(vals)) if vals else None
    return out


def summarize(records: Sequence[dict], agents: Sequence[str] | None = None,
              baseline: str = "reactive", metrics: Sequence[str] = METRICS,
              n_boot: int = DEFAULT_BOOT, seed: int = 0) -> list[MetricRow]:
    agents = list(agents) if agents is not None else sorted({r["agent"] for r in records})
    rows = []
    for agent in agents:
        for metric in metrics:
            vals = per_dialogue(records, agent, metric)
            ratio = metric_spec(metric).kind == "ratio"
            if ratio:
                pairs = list(vals.values())
                est = bootstrap_ratio([p[0] for p in pairs], [p[1] for p in pairs],
                                      n_boot=n_boot, seed=seed)
            else:
                est = bootstrap_mean(list(vals.values()), n_boot=n_boot, seed=seed)
            lo, hi = metric_spec(metric).bounds
            row = MetricRow(agent, metric, est.n, est.value, _clip(est.low, lo, hi),
                            _clip(est.high, lo, hi))
            if ratio:
                row.numerator = float(sum(p[0] for p in vals.values()))
                row.denominator = float(sum(p[1] for p in vals.values()))
            if agent != baseline and any(r["agent"] == baseline for r in records):
                base = per_dialogue(records, baseline, metric)
                diff: Estimate = (paired_ratio_difference(vals, base, n_boot=n_boot, seed=seed)
                                  if ratio else paired_difference(vals, base, n_boot=n_boot, seed=seed))
                row.diff, row.diff_low, row.diff_high, row.n_paired = (diff.value, diff.low,
                                                                       diff.high, diff.n)
            rows.append(row)
    return rows


#: Metrics the headroom table reports (those a policy is judged on).
HEADROOM_METRICS: tuple[str, ...] = (
    "gaze_correctness", "shift_within_quick", "false_gaze_shifts_per_min", "inappropriate_rate",
    "mediation_recall", "pre_empted_onsets", "answer_rate", "balance_change",
)


@dataclass
class HeadroomRow:
    """One agent's share of the baseline-to-bound headroom on one metric."""

    agent: str
    metric: str
    n: int
    share: float | None
    low: float | None
    high: float | None
    baseline: float | None  # the baseline's value
    bound: float | None  # the bound's value
    #: False where the bound is not shown better than the baseline (paired interval clear of
    #: zero): no headroom, no share
    bound_better: bool = True


def headroom(records: Sequence[dict], agents: Sequence[str], baseline: str, bound: str,
             metrics: Sequence[str] = HEADROOM_METRICS, n_boot: int = DEFAULT_BOOT,
             seed: int = 0) -> list[HeadroomRow]:
    """Each agent's (other than ``baseline`` and ``bound``) share of the headroom per metric."""
    rows = []
    for metric in metrics:
        ratio = metric_spec(metric).kind == "ratio"
        base, top = per_dialogue(records, baseline, metric), per_dialogue(records, bound, metric)
        base_v = _value(base, ratio)
        top_v = _value(top, ratio)
        better = _bound_shown_better(metric, ratio, base, top, n_boot=n_boot, seed=seed)
        for agent in agents:
            if agent in (baseline, bound):
                continue
            if not better:  # a "bound" not shown above the baseline leaves no headroom
                rows.append(HeadroomRow(agent, metric, 0, None, None, None, base_v, top_v,
                                        bound_better=False))
                continue
            vals = per_dialogue(records, agent, metric)
            est = (headroom_ratio_share(vals, base, top, n_boot=n_boot, seed=seed) if ratio
                   else headroom_share(vals, base, top, n_boot=n_boot, seed=seed))
            rows.append(HeadroomRow(agent, metric, est.n, est.value, est.low, est.high,
                                    base_v, top_v))
    return rows


def _bound_shown_better(metric: str, ratio: bool, base: dict[str, Any], top: dict[str, Any], *,
                        n_boot: int, seed: int) -> bool:
    """Whether the bound beats the baseline on ``metric`` with its paired 95 % interval clear
    of zero. A "bound" only as good as the baseline within noise (e.g. the ceiling's
    interventions closed loop, where the people's answers re-time the conversation) would make
    every share a ratio of noise, so it gets none."""
    up = metric_spec(metric).higher_is_better
    if up is None:
        return False
    diff = (paired_ratio_difference(top, base, n_boot=n_boot, seed=seed) if ratio
            else paired_difference(top, base, n_boot=n_boot, seed=seed))
    if diff.value is None or diff.low is None or diff.high is None:
        return False
    return diff.low > 0 if up else diff.high < 0


def _value(vals: dict[str, Any], ratio: bool) -> float | None:
    """The pooled ratio or the mean over dialogues of per-dialogue values."""
    if ratio:
        den = sum(v[1] for v in vals.values())
        return sum(v[0] for v in vals.values()) / den if den > 0 else None
    v = [x for x in vals.values() if x is not None]
    return float(np.mean(v)) if v else None


def headroom_markdown(rows: Sequence[HeadroomRow], baseline: str, bound: str,
                      title: str | None = None) -> str:
    """A row per metric: the baseline's and the bound's values, then each agent's share."""
    agents = list(dict.fromkeys(r.agent for r in rows))
    metrics = list(dict.fromkeys(r.metric for r in rows))
    cell = {(r.agent, r.metric): r for r in rows}
    header = ["metric", baseline, bound, *agents]
    lines = [f"## {title}", ""] if title else []
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for m in metrics:
        first = next(r for r in rows if r.metric == m)
        cells = [m, _fmt(first.baseline), _fmt(first.bound)]
        for a in agents:
            r = cell.get((a, m))
            cells.append("-" if r is None else (_ci(r.share, r.low, r.high) if r.bound_better
                                                else f"{bound} not shown better"))
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Share of the {baseline}-to-{bound} headroom, (agent - {baseline}) / "
              f"({bound} - {baseline}), per metric (1: as good as {bound}; 0: no better than "
              f"{baseline}; negative: worse), with 95 % cluster bootstrap intervals over "
              f"dialogues; ratios pooled. Where {bound} is not shown better than {baseline} "
              "(their paired 95 % interval includes zero) there is no headroom and no share."]
    return "\n".join(lines) + "\n"


def write_headroom(rows: Sequence[HeadroomRow], out_dir: str | Path, baseline: str,
                   bound: str, title: str | None = None) -> dict[str, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "headroom.md"
    md.write_text(headroom_markdown(rows, baseline, bound, title))
    path = out / "headroom.csv"
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(HeadroomRow.__dataclass_fields__))
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in asdict(r).items()})
    return {"headroom_markdown": md, "headroom_csv": path}


def _clip(v: float | None, lo: float, hi: float) -> float | None:
    """An interval end within the values the metric can take."""
    return None if v is None else min(max(v, lo), hi)


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _no_negative_zero(x: float) -> float:
    """``x`` rounded to the printed 3 digits, with -0.0 made 0.0 (an agent equal to the
    baseline printed "-0.000 [0.000, -0.000]")."""
    return round(x, 3) + 0.0


def _ci(value: float | None, low: float | None, high: float | None, signed: bool = False) -> str:
    if value is None:
        return "-"
    value = _no_negative_zero(value)
    v = f"{value:+.3f}" if signed else f"{value:.3f}"
    if low is None or high is None:
        return v
    return f"{v} [{_no_negative_zero(low):.3f}, {_no_negative_zero(high):.3f}]"


def _counts(r: MetricRow) -> str:
    """`` (11/27)``: a ratio's pooled numerator and denominator ("" for other metrics)."""
    if r.numerator is None or r.denominator is None:
        return ""
    return f" ({r.numerator:g}/{r.denominator:g})"


def to_markdown(rows: Sequence[MetricRow], baseline: str = "reactive", title: str | None = None) -> str:
    """One table: a row per metric, per agent "mean [95 % CI]" and, for agents other than the
    baseline, "difference vs baseline [95 % CI]"."""
    agents = list(dict.fromkeys(r.agent for r in rows))
    metrics = list(dict.fromkeys(r.metric for r in rows))
    cell = {(r.agent, r.metric): r for r in rows}
    has_base = baseline in agents
    header = ["metric"]
    for a in agents:
        header.append(a)
        if has_base and a != baseline:
            header.append(f"{a} - {baseline}")
    lines = []
    if title:
        lines += [f"## {title}", ""]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for m in metrics:
        cells = [m]
        for a in agents:
            r = cell.get((a, m))
            cells.append("-" if r is None else _ci(r.mean, r.low, r.high) + _counts(r))
            if has_base and a != baseline:
                cells.append("-" if r is None else _ci(r.diff, r.diff_low, r.diff_high, signed=True))
        lines.append("| " + " | ".join(cells) + " |")
    n = max((r.n for r in rows if r.metric == metrics[0]), default=0) if metrics else 0
    ratios = [f"{m.name} = {m.numerator} / {m.denominator}" for m in METRIC_SPECS
              if m.kind == "ratio" and m.name in metrics]
    lines += ["", f"Means over dialogues (n = {n}) with 95 % cluster BCa bootstrap intervals "
              "(haru_sim/evaluation/bootstrap.py; none with fewer than 3; ends clipped to the "
              "values a metric can take; a ratio's pooled numerator/denominator in "
              "parentheses); "
              f"differences are paired per dialogue against {baseline}."]
    if ratios:
        lines[-1] += f" Ratios ({'; '.join(ratios)}) are pooled over episodes."
    return "\n".join(lines) + "\n"


def write_csv(rows: Sequence[MetricRow], path: str | Path) -> Path:
    p = Path(path)
    names = list(MetricRow.__dataclass_fields__)
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in asdict(r).items()})
    return p


def write_json(rows: Sequence[MetricRow], path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    p = Path(path)
    p.write_text(json.dumps({"meta": meta or {}, "rows": [asdict(r) for r in rows]}, indent=1,
                            default=str))
    return p


def write_markdown(rows: Sequence[MetricRow], path: str | Path, baseline: str = "reactive",
                   title: str | None = None) -> Path:
    p = Path(path)
    p.write_text(to_markdown(rows, baseline, title))
    return p


def title_of(meta: dict[str, Any]) -> str:
    """A one-line heading from an evaluation's meta (preset, corpus, split, seeds, overrides)."""
    corpus = meta.get("corpus") or "the preset's corpus"
    parts = [f"preset {meta.get('preset', '?')}", f"{corpus} ({meta.get('split', '?')} split)"]
    if meta.get("response"):  # the people respond to the robot (closed loop) or not
        modes = meta["response"] if isinstance(meta["response"], list) else [meta["response"]]
        parts.append(" + ".join(m.replace("_", " ") for m in modes))
    if meta.get("dialogues") is not None:
        parts.append(f"{meta['dialogues']} dialogues")
    if meta.get("windows"):
        parts.append(f"{meta['windows']} windows")
    if meta.get("episodes_per_agent"):
        parts.append(f"{meta['episodes_per_agent']} episodes per agent")
    if meta.get("seeds"):
        parts.append("seeds " + ",".join(str(s) for s in meta["seeds"]))
    if meta.get("overrides"):
        parts.append(", ".join(f"{k}={v}" for k, v in meta["overrides"].items()))
    return "; ".join(parts)


def write_tables(rows: Sequence[MetricRow], out_dir: str | Path, baseline: str = "reactive",
                 meta: dict[str, Any] | None = None, stem: str = "summary") -> dict[str, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    title = title_of(meta) if meta else None
    return {"markdown": write_markdown(rows, out / f"{stem}.md", baseline, title),
            "csv": write_csv(rows, out / f"{stem}.csv"),
            "json": write_json(rows, out / f"{stem}.json", meta)}
