"""Tune an agent's documented parameters on the validation split, by the evaluation's own code.

:func:`tune` runs a grid search: every combination of the agent's search space (the
documented grid :data:`GRIDS` of its policy, or one the caller gives) is a *trial*, evaluated
like ``haru-sim evaluate`` does (every dialogue of the split, every seed, through
:func:`~haru_sim.evaluation.evaluate.run_specs` and the episode runner) and scored by an
:class:`Objective`. The tuned agent preset (the base preset's parameters with the best trial's,
and a ``provenance`` block: corpus, split, dialogues, seeds, objective, constraints, search
space, best value, date, the exact command) is written as YAML, ready for
``haru-sim evaluate --agents PATH``.

**The test split is never read.** ``split="test"`` (and the Switchboard test calls) is refused
with a :class:`~haru_sim.errors.ConfigError` before anything runs: the test split is for the
final ``evaluate`` only, or the table would report a tuned, optimistic number.

**Objective.** A text, parsed by :func:`parse_objective`:

- ``gaze_correctness``: one metric, maximised or minimised as the metric says it is better
  (:data:`haru_sim.mediation.scoring.METRICS`);
- ``0.7*gaze_correctness - 0.3*inappropriate_rate``: a weighted sum, maximised (prefix
  ``min`` to minimise; ``max`` / ``min`` may prefix a single metric too);
- with constraints (:func:`parse_constraint`), e.g. ``min inappropriate_rate`` with
  ``mediation_recall>=0.6``: a trial that breaks a constraint (or lacks one of the metrics)
  is infeasible and never chosen.

A trial's metric values are the evaluation's point estimates: a ratio metric pooled over
every episode (``sum(numerator) / sum(denominator)``), any other the mean over dialogues of the
per-dialogue means (seeds averaged), as in the tables of :mod:`haru_sim.evaluation.report`.
Ties go to the first trial in grid order (deterministic).

**Resumable.** Episode records are appended to ``tune_results.jsonl`` as they finish and a
trial's line to ``trials.jsonl`` (and ``trials.csv``) as each trial finishes; calling again
with the same ``out_dir`` skips every finished episode (the results key covers the agent's
parameters), so a killed search resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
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
from haru_sim.evaluation.report import per_dialogue
from haru_sim.evaluation.runner import run_episode
from haru_sim.evaluation.spec import SpecResolver
from haru_sim.evaluation.sweep import write_rows_csv
from haru_sim.evaluation.windows import plan_windows
from haru_sim.mediation.scoring import METRIC_NAMES
from haru_sim.mediation.scoring import metric as metric_spec

RESULTS = "tune_results.jsonl"
TRIALS = "trials.jsonl"

#: The documented search grid of each scripted policy: the parameters that decide its
#: trade-offs (values around the shipped presets'), wide enough that the tuned values found so
#: far lie inside, not at an edge, except where the edge is physical: a hangover of 0 s (the
#: gaze follows the first frame of voice activity) cannot go lower. ``oracle`` shares the
#: mediator's. :func:`grid_edges` names a best value at an edge; ``tune`` records it.
_MEDIATOR_GRID: dict[str, tuple[Any, ...]] = {
    "hangover_s": (0.05, 0.1, 0.2, 0.3),
    "shift_threshold": (0.6, 0.7, 0.8),
    "silence_s": (0.4, 0.8, 1.2, 1.6),
    "quiet_max_p_now": (0.6, 0.7, 0.8),
}
GRIDS: dict[str, dict[str, tuple[Any, ...]]] = {
    "reactive": {"hangover_s": (0.0, 0.05, 0.1, 0.2, 0.3),
                 "silence_threshold_s": (0.5, 1.0, 1.5, 2.0, 2.5)},
    "last_speaker": {"silence_threshold_s": (None, 0.5, 1.0, 1.5, 2.0, 2.5)},
    "mmvap": _MEDIATOR_GRID,
    "oracle": _MEDIATOR_GRID,
    # The bound is tuned too: how far ahead its head must read depends on the head's speed.
    "ceiling": {"lead_s": (0.2, 0.3, 0.45, 0.6)},
}
#: Splits tuning refuses (normalised names), and Switchboard's held-out calls.
_REFUSED_SPLITS = ("test",)


# --- objective ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Constraint:
    """``metric >= bound`` or ``metric <= bound``."""

    metric: str
    op: str  # ">=" or "<="
    bound: float

    def holds(self, value: float | None) -> bool:
        if value is None:
            return False
        return value >= self.bound - 1e-12 if self.op == ">=" else value <= self.bound + 1e-12

    def __str__(self) -> str:
        return f"{self.metric}{self.op}{self.bound:g}"


@dataclass(frozen=True)
class Objective:
    """A weighted sum of metrics, maximised (``maximize``) or minimised, under constraints."""

    weights: tuple[tuple[str, float], ...]
    maximize: bool = True
    constraints: tuple[Constraint, ...] = ()
    text: str = ""

    @property
    def metrics(self) -> list[str]:
        return list(dict.fromkeys([m for m, _ in self.weights]
                                  + [c.metric for c in self.constraints]))

    def value(self, metrics: Mapping[str, float | None]) -> float | None:
        """The objective of a trial's metric values; None when infeasible or undefined."""
        if not all(c.holds(metrics.get(c.metric)) for c in self.constraints):
            return None
        vals = [metrics.get(m) for m, _ in self.weights]
        if any(v is None for v in vals):
            return None
        return float(sum(w * v for (_, w), v in zip(self.weights, vals, strict=True)))

    def better(self, a: float, b: float) -> bool:
        """Whether objective value ``a`` is strictly better than ``b``."""
        return a > b if self.maximize else a < b

    def describe(self) -> str:
        head = self.text or " + ".join(f"{w:g}*{m}" for m, w in self.weights)
        return head + "".join(f" subject to {c}" for c in self.constraints)


_TERM = re.compile(r"^\s*(?:(?P<w>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*\*\s*)?(?P<m>[A-Za-z_][A-Za-z0-9_]*)\s*$")


def _check_metric(name: str, option: str) -> str:
    if name not in METRIC_NAMES:
        raise ConfigError(f"{option}: unknown metric {name!r}; valid: {', '.join(METRIC_NAMES)}",
                          field=option)
    return name


def parse_constraint(text: str, option: str = "--constraint") -> Constraint:
    """``metric>=number`` or ``metric<=number``."""
    m = re.fullmatch(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(>=|<=)\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*",
                     text or "")
    if m is None:
        raise ConfigError(f"{option} expects METRIC>=NUMBER or METRIC<=NUMBER, got {text!r}",
                          field=option)
    return Constraint(_check_metric(m.group(1), option), m.group(2), float(m.group(3)))


def parse_objective(text: str, constraints: Sequence[str | Constraint] = (),
                    option: str = "--objective") -> Objective:
    """An :class:`Objective` from ``[max|min] [w*]metric [(+|-) [w*]metric ...]``."""
    src = (text or "").strip()
    direction = None
    head = src.split(None, 1)
    if head and head[0] in ("max", "min"):
        direction = head[0] == "max"
        src = head[1] if len(head) > 1 else ""
    if not src:
        raise ConfigError(f"{option} names no metric, got {text!r}", field=option)
    parts = re.split(r"\s*([+-])\s*", src)
    if parts[0] == "":  # a leading sign
        parts = parts[1:]
    else:
        parts = ["+", *parts]
    if len(parts) % 2:
        raise ConfigError(f"{option}: cannot read {text!r} (expected terms like "
                          "0.7*gaze_correctness - 0.3*inappropriate_rate)", field=option)
    weights = []
    for sign, term in zip(parts[::2], parts[1::2], strict=True):
        m = _TERM.match(term)
        if m is None:
            raise ConfigError(f"{option}: cannot read the term {term!r} of {text!r} (expected "
                              "METRIC or NUMBER*METRIC)", field=option)
        w = float(m.group("w")) if m.group("w") else 1.0
        weights.append((_check_metric(m.group("m"), option), -w if sign == "-" else w))
    if direction is None:
        if len(weights) == 1 and weights[0][1] > 0:
            better = metric_spec(weights[0][0]).higher_is_better
            if better is None:
                raise ConfigError(f"{option}: {weights[0][0]} is neither better high nor low; "
                                  f"say 'max {weights[0][0]}' or 'min {weights[0][0]}'",
                                  field=option)
            direction = bool(better)
        else:
            direction = True
    cons = tuple(c if isinstance(c, Constraint) else parse_constraint(c) for c in constraints)
    return Objective(tuple(weights), direction, cons, (text or "").strip())


# --- metrics of a trial -------------------------------------------------------------------

def ratio_counts(records: Sequence[dict], agent: str, metrics: Sequence[str]) -> dict[str, list[float]]:
    """``[numerator, denominator]`` summed over the episodes of ``agent``, per ratio metric."""
    out: dict[str, list[float]] = {}
    for name in metrics:
        if metric_spec(name).kind == "ratio":
            vals = per_dialogue(records, agent, name).values()
            out[name] = [float(sum(v[0] for v in vals)), float(sum(v[1] for v in vals))]
    return out


def trial_metrics(records: Sequence[dict], agent: str, metrics: Sequence[str]) -> dict[str, float | None]:
    """Point estimates over ``records`` of ``agent``: ratios pooled over episodes, the other
    metrics the mean over dialogues of the per-dialogue means."""
    out: dict[str, float | None] = {}
    counts = ratio_counts(records, agent, metrics)
    for name in metrics:
        vals = per_dialogue(records, agent, name)
        if name in counts:
            num, den = counts[name]
            out[name] = float(num / den) if den > 0 else None
        else:
            finite = [v for v in vals.values() if v is not None and np.isfinite(v)]
            out[name] = float(np.mean(finite)) if finite else None
    return out


# --- the search ---------------------------------------------------------------------------

@dataclass
class Trial:
    index: int
    params: dict[str, Any]
    metrics: dict[str, float | None]
    value: float | None  # None: infeasible or undefined
    episodes: int
    #: ``[numerator, denominator]`` of each ratio metric, summed over the episodes.
    counts: dict[str, list[float]] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        counts = {f"{k}:{part}": v[i] for k, v in self.counts.items()
                  for i, part in enumerate(("numerator", "denominator"))}
        return {"trial": self.index, **{f"param:{k}": v for k, v in self.params.items()},
                **self.metrics, **counts, "objective": self.value, "episodes": self.episodes}


@dataclass
class TuneResult:
    trials: list[Trial]
    best: Trial | None
    preset_path: Path | None
    paths: dict[str, Path] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)


def check_split(split: str, corpus: str | None, option: str = "--split") -> str:
    """``split`` unless it (or the corpus, ``swb:test``) is the test split: a ConfigError then."""
    norm = "validation" if split == "val" else split
    why = ("tuning never reads the test split (it is for the final `haru-sim evaluate` only; "
           "tuning on it would report an optimistic result); use --split validation (or "
           "--corpus swb:val)")
    if norm in _REFUSED_SPLITS:
        raise ConfigError(f"{option} {split!r}: {why}", field=option)
    if corpus is not None and str(corpus).startswith("swb:test"):
        raise ConfigError(f"--corpus {corpus!r}: {why}", field="--corpus")
    return norm


def search_space(agent_policy: str, config: Any, space: Mapping[str, Sequence[Any]] | None,
                 ) -> dict[str, list[Any]]:
    """The grid to search: ``space`` when given, else the policy's documented :data:`GRIDS`;
    every parameter checked against the policy's config dataclass."""
    if space:
        grid = {k: list(v) for k, v in space.items()}
    elif agent_policy in GRIDS:
        grid = {k: list(v) for k, v in GRIDS[agent_policy].items()}
    else:
        raise ConfigError(f"policy {agent_policy!r} has no documented search space; give one "
                          f"(--space NAME=V1,V2,...); documented: {', '.join(sorted(GRIDS))}",
                          field="space")
    names = {f.name for f in dataclasses.fields(config)} if dataclasses.is_dataclass(config) else set()
    unknown = sorted(set(grid) - names)
    if unknown:
        raise ConfigError(f"search space: {unknown} not parameters of policy {agent_policy!r}; "
                          f"valid: {', '.join(sorted(names))}", field="space")
    empty = sorted(k for k, v in grid.items() if not v)
    if empty:
        raise ConfigError(f"search space: no values for {empty}", field="space")
    return grid


#: Values a parameter cannot go below (or above): a best value there is no grid edge to widen.
PHYSICAL_LIMITS: dict[str, tuple[float, float]] = {"hangover_s": (0.0, math.inf),
                                                   "lead_s": (0.0, math.inf)}


def grid_edges(params: Mapping[str, Any], space: Mapping[str, Sequence[Any]]) -> dict[str, str]:
    """The parameters whose value in ``params`` is the lowest or highest number their grid in
    ``space`` searched (of at least two): ``{name: "lowest" | "highest"}``, with
    ``" (physical limit)"`` added where the value is a limit of :data:`PHYSICAL_LIMITS`, which
    no wider grid could pass. A value at an edge may have a better one beyond it."""
    out = {}
    for name, value in params.items():
        numbers = sorted({float(v) for v in space.get(name, ()) if isinstance(v, (int, float))
                          and not isinstance(v, bool)})
        if len(numbers) < 2 or not isinstance(value, (int, float)) or isinstance(value, bool):
            continue
        side = ("lowest" if float(value) == numbers[0] else
                "highest" if float(value) == numbers[-1] else None)
        if side is None:
            continue
        lo, hi = PHYSICAL_LIMITS.get(name, (-math.inf, math.inf))
        if float(value) == (lo if side == "lowest" else hi):
            side += " (physical limit)"
        out[name] = side
    return out


def _grid(space: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    names = list(space)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*space.values())]


def tune(agent: str, preset: str = "default", corpus: str | None = None,
         split: str = "validation", seeds: Sequence[int] = (0, 1, 2),
         out_dir: str | Path = "out/tune", *, objective: str | Objective = "gaze_correctness",
         constraints: Sequence[str] = (), space: Mapping[str, Sequence[Any]] | None = None,
         write: str | Path | None = None, workers: int = 1,
         overrides: dict[str, Any] | None = None, max_dialogues: int | None = None,
         progress: bool = True, episode_fn: EpisodeFn = run_episode,
         dialogues: Sequence[str] | None = None, engine: str | Engine | None = None,
         command: str | None = None, windows: str = "disjoint",
         max_windows: int | None = None) -> TuneResult:
    """Grid-search ``agent``'s parameters on ``split`` (never "test"); write the trials and the
    tuned preset (``write``, default ``out_dir/<agent>_tuned.yaml``). See the module doc."""
    split = check_split(split, corpus)
    seeds = check_seeds(seeds)
    obj = objective if isinstance(objective, Objective) else parse_objective(objective, constraints)
    if isinstance(objective, Objective) and constraints:
        obj = dataclasses.replace(obj, constraints=obj.constraints + tuple(
            parse_constraint(c) for c in constraints))
    resolver = SpecResolver()
    base = resolver.agent(agent)
    if not base.policy:
        raise ConfigError(f"agent {agent!r} is no preset of a registered policy", field="agent")
    grid = search_space(base.policy, base.config, space)
    trials_params = _grid(grid)
    for p in trials_params:  # every combination valid before any episode runs
        resolver.agent(agent, p)
    overrides = dict(overrides or {})
    dialogues = select_dialogues(dialogues, max_dialogues, preset=preset, corpus=corpus,
                                 split=split, overrides=overrides)
    plan = plan_windows(dialogues, windows, preset=preset, corpus=corpus, split=split,
                        overrides=overrides, max_windows=max_windows)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trials_path = out / TRIALS
    trials_path.write_text("")  # rewritten from the (resumed) episode records
    trials: list[Trial] = []
    best: Trial | None = None
    metrics = list(dict.fromkeys([*obj.metrics, "gaze_correctness", "inappropriate_rate",
                                  "mediation_recall", "interventions", "opportunities"]))
    for i, params in enumerate(trials_params):
        specs = build_specs([agent], dialogues, seeds, preset=preset, corpus=corpus,
                            split=split, overrides=overrides, tag="tune", agent_params=params,
                            windows=plan)
        records = run_specs(resolver.all(specs), out / RESULTS, workers=workers,
                            progress=progress, episode_fn=episode_fn,
                            desc=f"trial {i + 1}/{len(trials_params)}", engine=engine)
        m = trial_metrics(records, base.name, metrics)
        trial = Trial(i, dict(params), m, obj.value(m), len(records),
                      ratio_counts(records, base.name, metrics))
        trials.append(trial)
        if trial.value is not None and (best is None or obj.better(trial.value, best.value)):
            best = trial
        with trials_path.open("a") as fh:
            fh.write(json.dumps(trial.row(), default=str) + "\n")
        write_rows_csv([t.row() for t in trials], out / "trials.csv")
    provenance = {
        "tool": "haru-sim tune", "command": command, "date": _now(),
        "base_agent": base.name, "base_preset": str(agent),
        "env_preset": preset, "corpus": corpus if corpus is not None else _preset_corpus(preset, overrides),
        "split": split, "dialogues": list(dialogues), "seeds": list(seeds),
        "env_overrides": overrides, "objective": obj.describe(),
        "direction": "maximize" if obj.maximize else "minimize",
        "constraints": [str(c) for c in obj.constraints], "search": "grid",
        "search_space": grid, "trials": len(trials),
        "feasible_trials": sum(t.value is not None for t in trials),
        "best_value": None if best is None else best.value,
        "best_params": None if best is None else best.params,
        # best values at the edge of the searched grid: a better one may lie beyond
        "best_at_grid_edge": None if best is None else grid_edges(best.params, grid),
        "best_metrics": None if best is None else best.metrics,
        # numerator and denominator of each ratio of the best trial, over its episodes
        "best_counts": None if best is None else best.counts,
        "windows": windows, "max_windows": max_windows,
        "episodes_per_trial": sum(len(w) for w in plan.values()) * len(seeds),
    }
    paths = {"results": out / RESULTS, "trials": trials_path, "trials_csv": out / "trials.csv"}
    preset_path = None
    if best is not None:
        preset_path = Path(write) if write is not None else out / f"{base.name}_tuned.yaml"
        write_tuned_preset(agent, best.params, provenance, preset_path)
        paths["preset"] = preset_path
    return TuneResult(trials, best, preset_path, paths, provenance)


def write_tuned_preset(agent: str, params: Mapping[str, Any], provenance: Mapping[str, Any],
                       path: str | Path) -> Path:
    """The base preset ``agent`` with ``params`` over its own, and the ``provenance`` block."""
    import yaml

    from haru_sim.policies.base import load_agent

    base = load_agent(agent)
    merged = {**base.params, **dict(params)}
    data = {"description": f"{base.name} tuned by haru-sim tune on {provenance.get('split')} "
                           f"({provenance.get('objective')})",
            "policy": base.policy, "params": merged, "env": dict(base.env),
            "provenance": _plain(dict(provenance))}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    header = (f"# Written by `haru-sim tune` from agent {base.name!r}: the best of "
              f"{provenance.get('trials')} grid trials on the {provenance.get('split')} split\n"
              "# (never the test split). Evaluate it with `haru-sim evaluate --agents "
              f"{p}`.\n")
    p.write_text(header + yaml.safe_dump(data, sort_keys=False))
    load_agent(p)  # the written preset loads (validated)
    return p


def _plain(x: Any) -> Any:
    """JSON/YAML-safe values (tuples to lists, numpy scalars to Python)."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and callable(x.item):
        return x.item()
    return x


def _preset_corpus(preset: str, overrides: Mapping[str, Any]) -> str:
    from haru_sim.env.config import load_config

    return str(load_config(preset, **{k: v for k, v in overrides.items()}).corpus)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


