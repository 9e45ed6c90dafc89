"""The evaluation's plots, readable without the video, from an evaluate or sweep output folder.

From ``haru-sim evaluate`` (``summary.json``, see :mod:`haru_sim.evaluation.report`):

- ``metrics.png``: a panel per metric, a bar per agent at its mean with the 95 % bootstrap
  interval;
- ``differences.png``: each agent's paired difference from the baseline per metric, with its
  interval (a forest plot; a bar that does not cross zero is a reliable difference);
- ``per_dialogue.png`` (when ``results.jsonl`` is there): gaze correctness and inappropriate
  interventions per dialogue (seeds averaged), one line per agent, so a mean can be read
  against the spread behind it.

From ``haru-sim sweep`` (``tradeoff.csv``, ``latency.csv``): ``tradeoff.png`` and
``latency.png``, redrawn by :mod:`haru_sim.evaluation.sweep`'s own plotting functions; and
(``recall_curves.csv``, ``matched_recall.csv``) ``recall_curves.png``: each agent's threshold
family as inappropriate rate and pre-empted onsets per minute against mediation recall, with
the rates at matched recall and their 95 % intervals (:mod:`haru_sim.evaluation.matched`).
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError

#: Metrics drawn by default (METRICS of the report minus the bookkeeping ones).
PLOT_METRICS: tuple[str, ...] = (
    "gaze_correctness", "shift_latency_median_s", "shift_within_quick", "false_gaze_shifts_per_min",
    "interventions", "inappropriate_rate", "collisions", "appropriate", "mediation_recall",
    "intervention_latency_median_s", "missed_opportunities", "head_travel_per_min",
)
_PER_DIALOGUE = ("gaze_correctness", "inappropriate")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; no display
    import matplotlib.pyplot as plt

    return plt


def _colors(agents: list[str]) -> dict[str, Any]:
    cmap = _pyplot().get_cmap("tab10")
    return {a: cmap(i % 10) for i, a in enumerate(agents)}


def load_summary(path: str | Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """``(meta, rows)`` of a ``summary.json``."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
        return data.get("meta", {}), list(data["rows"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{p}: not an evaluation summary ({exc})") from exc


def plot_metrics(rows: list[dict[str, Any]], path: str | Path, *, title: str | None = None,
                 metrics: tuple[str, ...] = PLOT_METRICS) -> Path:
    """A bar per agent and metric at its mean, with the 95 % interval as an error bar."""
    plt = _pyplot()
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    present = [m for m in metrics if any(r["metric"] == m for r in rows)]
    cell = {(r["agent"], r["metric"]): r for r in rows}
    colors = _colors(agents)
    cols = 4
    nrows = max(1, -(-len(present) // cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.6 * nrows), squeeze=False)
    for ax, metric in zip(axes.flat, present, strict=False):
        for i, agent in enumerate(agents):
            r = cell.get((agent, metric))
            if r is None or r.get("mean") is None:
                ax.text(i, 0, "n/a", ha="center", va="bottom", fontsize=7)
                continue
            mean = r["mean"]
            err = None
            if r.get("low") is not None and r.get("high") is not None:
                err = [[mean - r["low"]], [r["high"] - mean]]
            ax.bar(i, mean, yerr=err, color=colors[agent], capsize=3)
        ax.set_xticks(range(len(agents)), agents, fontsize=7, rotation=20)
        ax.set_title(metric, fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(axis="y", alpha=0.3)
    for ax in list(axes.flat)[len(present):]:
        ax.axis("off")
    fig.suptitle(title or "Metrics per agent (mean, 95 % bootstrap interval)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_differences(rows: list[dict[str, Any]], path: str | Path, *, baseline: str = "reactive",
                     title: str | None = None, metrics: tuple[str, ...] = PLOT_METRICS) -> Path:
    """Each agent's paired difference from ``baseline`` per metric, with its interval."""
    plt = _pyplot()
    diffs = [r for r in rows if r.get("diff") is not None and r["metric"] in metrics]
    agents = list(dict.fromkeys(r["agent"] for r in diffs))
    present = [m for m in metrics if any(r["metric"] == m for r in diffs)]
    colors = _colors(list(dict.fromkeys(r["agent"] for r in rows)))
    cols = min(4, max(1, len(present)))
    nrows = max(1, -(-len(present) // cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, (0.9 + 0.4 * len(agents)) * nrows),
                             squeeze=False)
    for ax, metric in zip(axes.flat, present, strict=False):
        for i, agent in enumerate(agents):
            r = next((x for x in diffs if x["agent"] == agent and x["metric"] == metric), None)
            if r is None:
                continue
            lo = r["diff"] if r.get("diff_low") is None else r["diff_low"]
            hi = r["diff"] if r.get("diff_high") is None else r["diff_high"]
            ax.errorbar(r["diff"], i, xerr=[[r["diff"] - lo], [hi - r["diff"]]], fmt="o",
                        color=colors[agent], capsize=3)
        ax.axvline(0, color="grey", lw=0.8)
        ax.set_yticks(range(len(agents)), agents, fontsize=7)
        ax.set_ylim(-0.7, len(agents) - 0.3)
        ax.set_title(metric, fontsize=7)
        ax.tick_params(axis="x", labelsize=6)
    for ax in list(axes.flat)[len(present):]:
        ax.axis("off")
    if not present:
        axes[0, 0].text(0.5, 0.5, f"no paired differences against {baseline}", ha="center")
        axes[0, 0].axis("off")
    fig.suptitle(title or f"Paired difference from {baseline} (95 % bootstrap interval)",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_per_dialogue(records: list[dict[str, Any]], path: str | Path,
                      metrics: tuple[str, ...] = _PER_DIALOGUE) -> Path:
    """Per dialogue (seeds averaged) the value of each metric, one line per agent."""
    plt = _pyplot()
    agents = list(dict.fromkeys(r["agent"] for r in records))
    dialogues = sorted({r["dialogue_id"] for r in records})
    colors = _colors(agents)
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 3.4), squeeze=False)
    for ax, metric in zip(axes.flat, metrics, strict=True):
        for agent in agents:
            vals: dict[str, list[float]] = defaultdict(list)
            for r in records:
                v = r["scores"].get(metric)
                if r["agent"] == agent and v is not None:
                    vals[r["dialogue_id"]].append(float(v))
            y = [np.mean(vals[d]) if vals.get(d) else np.nan for d in dialogues]
            ax.plot(range(len(dialogues)), y, marker="o", label=agent, color=colors[agent])
        ax.set_xticks(range(len(dialogues)), dialogues, rotation=60, fontsize=6, ha="right")
        ax.set_title(metric, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def plot_recall_curves(points: list[dict[str, Any]], matched: list[dict[str, Any]],
                       path: str | Path, *, title: str | None = None) -> Path:
    """Two panels against mediation recall: the inappropriate rate and pre-empted onsets per
    minute of each agent's threshold family (a point per threshold, labelled), and at each
    matched recall a dashed line with every agent's value and interval."""
    plt = _pyplot()
    agents = list(dict.fromkeys(p["agent"] for p in points))
    colors = _colors(agents)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    for ax, rate, label in ((axes[0], "inappropriate_rate", "inappropriate / interventions"),
                            (axes[1], "pre_empted_per_min", "pre-empted onsets per minute")):
        for agent in agents:
            pts = sorted((p for p in points if p["agent"] == agent
                          and p.get("mediation_recall") is not None and p.get(rate) is not None),
                         key=lambda p: p["mediation_recall"])
            if not pts:
                continue
            x = [p["mediation_recall"] for p in pts]
            y = [p[rate] for p in pts]
            ax.plot(x, y, marker="o", color=colors[agent],
                    label=f"{agent} ({pts[0].get('param', '')})")
            for p, xi, yi in zip(pts, x, y, strict=True):
                ax.annotate(f"{p['threshold']:g}", (xi, yi), textcoords="offset points",
                            xytext=(3, 3), fontsize=6, color=colors[agent])
        for m in (r for r in matched if r["rate"] == rate and r.get("value") is not None):
            ax.axvline(m["recall"], color="grey", ls="--", lw=0.8)
            c = colors.get(m["agent"], "black")
            lo, hi = m.get("low"), m.get("high")
            err = None if lo is None or hi is None else [[m["value"] - lo], [hi - m["value"]]]
            ax.errorbar([m["recall"]], [m["value"]], yerr=err, fmt="s", color=c, capsize=4,
                        ms=5, alpha=0.8)
        ax.set_xlabel("mediation recall (covered / opportunities)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7)
    fig.suptitle(title or "Threshold families at matched recall (squares: 95 % cluster "
                          "bootstrap)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    _pyplot().close(fig)
    return p


def _read_csv(path: Path) -> list[dict[str, Any]]:
    def value(v: str) -> Any:
        if v == "":
            return None
        try:
            return float(v)
        except ValueError:
            return v

    with path.open(newline="") as fh:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    out = []
    for line in path.read_text().splitlines():
        if line.strip():
            out.append(json.loads(line))
    return out


def plot_results(results_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Every plot that the files in ``results_dir`` allow, written to ``out_dir`` (default: the
    results folder itself); the paths written."""
    src = Path(results_dir)
    if not src.is_dir():
        raise ConfigError(f"{src}: no such results folder")
    dst = Path(out_dir) if out_dir is not None else src
    written: list[Path] = []
    summary = src / "summary.json"
    if summary.is_file():
        from haru_sim.evaluation.report import title_of

        meta, rows = load_summary(summary)
        title = title_of(meta) if meta else None
        written.append(plot_metrics(rows, dst / "metrics.png", title=title))
        written.append(plot_differences(rows, dst / "differences.png",
                                        baseline=meta.get("baseline", "reactive")))
        results = src / "results.jsonl"
        if results.is_file():
            records = _read_jsonl(results)
            if records:
                written.append(plot_per_dialogue(records, dst / "per_dialogue.png"))
    from haru_sim.evaluation import sweep

    for name, plot in (("tradeoff", sweep.plot_tradeoff), ("latency", sweep.plot_latency)):
        table = src / f"{name}.csv"
        if table.is_file():
            rows = _read_csv(table)
            if rows:
                dst.mkdir(parents=True, exist_ok=True)
                written.append(plot(rows, dst / f"{name}.png"))
    curves, matched = src / "recall_curves.csv", src / "matched_recall.csv"
    if curves.is_file():
        points = _read_csv(curves)
        if points:
            written.append(plot_recall_curves(
                points, _read_csv(matched) if matched.is_file() else [],
                dst / "recall_curves.png"))
    if not written:
        raise ConfigError(f"{src}: found neither summary.json (haru-sim evaluate) nor "
                          "tradeoff.csv / latency.csv (haru-sim sweep)")
    return written
