"""The two curves of the comparison (see docs/scoring.md), PNG + CSV each.

1. **Threshold trade-off**: the reactive baseline's ``silence_threshold_s`` and the mediator's
   intervention threshold are swept. For the mediator that is ``silence_s`` by default (with
   ``dominance_silence_s`` kept at the preset's ratio to it), or, with
   ``mediator_param="quiet_max_p_now"``, the bound on ``max(p_now)`` under which nobody
   counts as about to speak (with a real model this bound, not the silence, is what gates most
   prompts); each point is the median intervention latency (of the episodes'
   medians, appropriate interventions only) against the pooled inappropriate rate (all
   interventions), with the pooled mediation recall in the CSV. Both agents on one plot:
   lower-left is better. ``tradeoff.png`` / ``tradeoff.csv``.
2. **Perception latency**: gaze correctness (mean over episodes) and the median shift gaze
   latency (median of the episodes' medians) for both agents at ``perception_latency_s`` from
   0 to 1 s (the CSV adds the pooled share of shifts within 300 ms). ``latency.png`` /
   ``latency.csv``. Read the median with the share: a shift whose gaze never arrives before the
   next transfer has no latency and drops out of the median, and a gaze that lags a whole turn
   sits on the *next* speaker in alternating talk and scores as "anticipation", so at large
   latencies the reactive median can fall for the wrong reason.

Episodes go through :func:`haru_sim.evaluation.evaluate.run_specs` into ``sweep_results.jsonl``,
so a killed sweep resumes too.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.evaluation.engine import Engine
from haru_sim.evaluation.evaluate import (
    EpisodeFn,
    build_specs,
    check_seeds,
    run_specs,
    select_dialogues,
)
from haru_sim.evaluation.matched import (
    CurvePoint,
    MatchedRow,
    curve_points,
    matched_markdown,
    matched_recall,
)
from haru_sim.evaluation.runner import run_episode
from haru_sim.evaluation.spec import SpecResolver
from haru_sim.evaluation.windows import plan_windows
from haru_sim.mediation.scoring import metric as metric_spec

REACTIVE_THRESHOLDS: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)
MEDIATOR_THRESHOLDS: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
#: Grids for the other mediator parameter that gates prompts: the "nobody will speak" bound.
QUIET_THRESHOLDS: tuple[float, ...] = (0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 1.0)
#: ... and for the model's own "nobody speaks in the next 1.2 s" probability (a lower bound).
P_SILENCE_THRESHOLDS: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
MEDIATOR_PARAMS = ("silence_s", "quiet_max_p_now", "quiet_min_p_silence")
LATENCIES: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)
RESULTS = "sweep_results.jsonl"


@dataclass
class SweepResult:
    tradeoff: list[dict[str, Any]]
    latency: list[dict[str, Any]]
    paths: dict[str, Path] = field(default_factory=dict)
    points: list[CurvePoint] = field(default_factory=list)  # the recall curves
    matched: list[MatchedRow] = field(default_factory=list)  # rates at matched recall
    matched_recalls: list[float] = field(default_factory=list)


def _median(values: Sequence[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def _mean(values: Sequence[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def tradeoff_point(records: Sequence[dict]) -> dict[str, Any]:
    s = [r["scores"] for r in records]
    n_iv = sum(x["interventions"] for x in s)
    opps = sum(x["opportunities"] for x in s)
    return {"episodes": len(s), "interventions": n_iv,
            "inappropriate_rate": sum(x["inappropriate"] for x in s) / n_iv if n_iv else None,
            "intervention_latency_s": _median([x["intervention_latency_median_s"] for x in s]),
            "mediation_recall": (sum(x["opportunities"] - x["missed_opportunities"] for x in s)
                                 / opps if opps else None)}


def latency_point(records: Sequence[dict]) -> dict[str, Any]:
    s = [r["scores"] for r in records]
    quick, moved = pooled(s, "shift_within_quick")
    return {"episodes": len(s), "gaze_correctness": _mean([x["gaze_correctness"] for x in s]),
            "shift_latency_median_s": _median([x["shift_latency_median_s"] for x in s]),
            "shift_within_quick": quick / moved if moved else None,
            "quick_shifts": quick, "moved_shifts": moved,
            "unmoved_shifts": sum(x.get("unmoved_shifts", 0) for x in s)}


def pooled(scores: Sequence[dict], name: str) -> tuple[float, float]:
    """A ratio metric's numerator and denominator summed over episodes' scores."""
    spec = metric_spec(name)
    parts = [spec.parts(x) for x in scores if spec.denominator in x]
    return float(sum(p[0] for p in parts)), float(sum(p[1] for p in parts))


def _mediator_params(agent: str, param: str, threshold: float,
                     resolver: SpecResolver | None = None) -> dict[str, float]:
    cfg = (resolver or SpecResolver()).agent(agent).config
    if param not in MEDIATOR_PARAMS:
        raise ConfigError(f"mediator sweep parameter {param!r}; valid: {list(MEDIATOR_PARAMS)}")
    if not hasattr(cfg, param):
        raise ConfigError(f"agent {agent!r} has no {param} to sweep")
    if param in ("quiet_max_p_now", "quiet_min_p_silence"):
        return {param: threshold}
    ratio = cfg.dominance_silence_s / cfg.silence_s if cfg.silence_s > 0 else 0.5
    return {"silence_s": threshold, "dominance_silence_s": threshold * ratio}


def sweep(preset: str = "default", corpus: str | None = None, split: str = "test",
          seeds: Sequence[int] = (0,), out_dir: str | Path = "out/sweep", *, workers: int = 1,
          overrides: dict[str, Any] | None = None, reactive: str = "reactive",
          mediator: str = "mmvap", reactive_thresholds: Sequence[float] = REACTIVE_THRESHOLDS,
          mediator_thresholds: Sequence[float] | None = None, mediator_param: str = "silence_s",
          latencies: Sequence[float] = LATENCIES, max_dialogues: int | None = None,
          progress: bool = True, episode_fn: EpisodeFn = run_episode,
          dialogues: Sequence[str] | None = None, engine: str | Engine | None = None,
          windows: str = "disjoint", max_windows: int | None = None,
          families: Sequence[str | tuple[str, str, Sequence[float]]] = (),
          matched_recalls: Sequence[float] | None = None, n_boot: int = 2000) -> SweepResult:
    """The curves (module doc) on ``split`` (validation from the CLI). ``families``: more
    agents' threshold families for the trade-off, ``"AGENT:PARAM=V1,V2"`` or ``(agent,
    param, values)``; the rates at matched recall (:mod:`haru_sim.evaluation.matched`) are
    read at ``matched_recalls`` (default: the top of the recall range all families share)."""
    overrides = dict(overrides or {})
    if "perception_latency_s" in overrides and latencies:
        raise ConfigError("perception_latency_s is swept; do not --set it")
    seeds = check_seeds(seeds)
    if mediator_thresholds is None:
        mediator_thresholds = {"quiet_max_p_now": QUIET_THRESHOLDS,
                               "quiet_min_p_silence": P_SILENCE_THRESHOLDS}.get(
                                   mediator_param, MEDIATOR_THRESHOLDS)
    families = [parse_family(f) if isinstance(f, str) else tuple(f) for f in families]
    for _, _, values in families:
        _check_values("families", values)
    _check_values("reactive_thresholds", reactive_thresholds)
    _check_values("mediator_thresholds", mediator_thresholds)
    _check_values("latencies", latencies)
    resolver = SpecResolver()
    # unknown agents (and parameters) fail here, before any episode
    names = {a: resolver.agent(a).name for a in (reactive, mediator, *(f[0] for f in families))}
    for agent, param, values in families:
        for v in values:
            resolver.agent(agent, {param: v})
    _mediator_params(mediator, mediator_param,
                     mediator_thresholds[0] if mediator_thresholds else 1.0, resolver)
    dialogues = select_dialogues(dialogues, max_dialogues, preset=preset, corpus=corpus,
                                 split=split, overrides=overrides)
    plan = plan_windows(dialogues, windows, preset=preset, corpus=corpus, split=split,
                        overrides=overrides, max_windows=max_windows)
    common = {"preset": preset, "corpus": corpus, "split": split, "windows": plan}
    groups: list[tuple[str, str, str, float, list]] = []  # (curve, agent, param, value, specs)
    for th in reactive_thresholds:
        groups.append(("tradeoff", reactive, "silence_threshold_s", th, build_specs(
            [reactive], dialogues, seeds, overrides=overrides, tag=f"tradeoff:{th}",
            agent_params={"silence_threshold_s": th}, **common)))
    for th in mediator_thresholds:
        groups.append(("tradeoff", mediator, mediator_param, th, build_specs(
            [mediator], dialogues, seeds, overrides=overrides, tag=f"tradeoff:{th}",
            agent_params=_mediator_params(mediator, mediator_param, th, resolver), **common)))
    for agent, param, values in families:
        for th in values:
            groups.append(("tradeoff", agent, param, th, build_specs(
                [agent], dialogues, seeds, overrides=overrides, tag=f"tradeoff:{th}",
                agent_params={param: th}, **common)))
    for lat in latencies:
        for agent in (reactive, mediator):
            groups.append(("latency", agent, "perception_latency_s", lat, build_specs(
                [agent], dialogues, seeds, overrides={**overrides, "perception_latency_s": lat},
                tag=f"latency:{lat}", **common)))
    groups = [(curve, agent, param, value, resolver.all(specs))
              for curve, agent, param, value, specs in groups]
    specs = [s for g in groups for s in g[4]]
    out = Path(out_dir)
    records = run_specs(specs, out / RESULTS, workers=workers, progress=progress,
                        episode_fn=episode_fn, desc="sweep", engine=engine)
    by_key = {r["key"]: r for r in records}
    tradeoff, latency = [], []
    for curve, agent, param, value, group in groups:
        recs = [by_key[s.key] for s in group]
        name = names[agent]
        # closed_loop (the people respond to the robot) or open_loop, as the records say
        mode = "+".join(sorted({str(r.get("response", "open_loop")) for r in recs}))
        if curve == "tradeoff":
            tradeoff.append({"agent": name, "param": param, "threshold": value, "response": mode,
                             **tradeoff_point(recs)})
        else:
            latency.append({"agent": name, "perception_latency_s": value, "response": mode,
                            **latency_point(recs)})
    fams: dict[str, list[tuple[float, list[dict]]]] = {}
    params: dict[str, str] = {}
    for curve, agent, param, value, group in groups:
        if curve == "tradeoff":
            fams.setdefault(names[agent], []).append((value, [by_key[s.key] for s in group]))
            params[names[agent]] = param
    points = curve_points(fams, params)
    matched, targets = (matched_recall(fams, targets=matched_recalls, n_boot=n_boot)
                        if len(fams) > 0 else ([], []))
    paths = {"tradeoff_csv": write_rows_csv(tradeoff, out / "tradeoff.csv"),
             "latency_csv": write_rows_csv(latency, out / "latency.csv"),
             "recall_curves_csv": write_rows_csv([p.row() for p in points],
                                                 out / "recall_curves.csv"),
             "matched_csv": write_rows_csv([asdict(r) for r in matched],
                                           out / "matched_recall.csv")}
    (out / "matched_recall.md").write_text(matched_markdown(matched))
    paths["matched_md"] = out / "matched_recall.md"
    if tradeoff:
        paths["tradeoff_png"] = plot_tradeoff(tradeoff, out / "tradeoff.png")
    if latency:
        paths["latency_png"] = plot_latency(latency, out / "latency.png")
    return SweepResult(tradeoff, latency, paths, points, matched, targets)


def parse_family(text: str) -> tuple[str, str, list[float]]:
    """``"AGENT:PARAM=V1,V2,..."`` -> ``(agent, param, values)``, else a ConfigError."""
    agent, sep, rest = text.partition(":")
    param, sep2, values = rest.partition("=")
    try:
        vals = [float(v) for v in values.split(",") if v.strip()]
    except ValueError:
        vals = []
    if not (sep and sep2 and agent.strip() and param.strip() and vals):
        raise ConfigError(f"--family expects AGENT:PARAM=V1,V2,..., got {text!r}",
                          field="--family")
    return agent.strip(), param.strip(), vals


def _check_values(option: str, values: Sequence[float]) -> None:
    """Sweep values must be finite and non-negative (thresholds in seconds or probabilities,
    latencies in seconds)."""
    bad = [v for v in values if not isinstance(v, (int, float)) or isinstance(v, bool)
           or not np.isfinite(v) or v < 0]
    if bad:
        raise ConfigError(f"{option}: values must be finite non-negative numbers, got {bad}",
                          field=option)


def write_rows_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    """Dict rows as CSV, the union of their keys as columns (None -> empty)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in names})
    return path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; no display
    import matplotlib.pyplot as plt

    return plt


def plot_tradeoff(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for agent in dict.fromkeys(r["agent"] for r in rows):
        pts = [r for r in rows if r["agent"] == agent and r["intervention_latency_s"] is not None
               and r["inappropriate_rate"] is not None]
        if not pts:
            continue
        x = [p["intervention_latency_s"] for p in pts]
        y = [p["inappropriate_rate"] for p in pts]
        ax.plot(x, y, marker="o", label=f"{agent} ({pts[0]['param']})")
        for p, xi, yi in zip(pts, x, y, strict=True):
            ax.annotate(f"{p['threshold']:g}", (xi, yi), textcoords="offset points",
                        xytext=(4, 4), fontsize=7)
    ax.set_xlabel("intervention latency (s, median, appropriate interventions)")
    ax.set_ylabel("inappropriate interventions (share)")
    ax.set_title("Intervention latency vs. inappropriate rate (threshold sweep)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_latency(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for agent in dict.fromkeys(r["agent"] for r in rows):
        pts = [r for r in rows if r["agent"] == agent]
        ms = [1000 * p["perception_latency_s"] for p in pts]
        a1.plot(ms, [np.nan if p["gaze_correctness"] is None else p["gaze_correctness"] for p in pts],
                marker="o", label=agent)
        a2.plot(ms, [np.nan if p["shift_latency_median_s"] is None else 1000 * p["shift_latency_median_s"]
                     for p in pts], marker="o", label=agent)
    a1.set_xlabel("perception latency (ms)")
    a1.set_ylabel("gaze correctness")
    a2.set_xlabel("perception latency (ms)")
    a2.set_ylabel("median shift gaze latency (ms)")
    a2.axhline(0, color="grey", lw=0.8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend()
    fig.suptitle("Gaze against perception latency")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
