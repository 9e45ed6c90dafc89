"""A documented hyperparameter search for the RL baselines, on the VALIDATION split only.

:func:`grid_search` trains one short run per combination of a grid (hyperparameters, zoo keys
such as ``frame_stack``, or env fields such as reward weights: anything ``--set`` takes) and
scores each by an objective over the validation episodes its final validation ran (the
objective language of ``haru-sim tune``, :func:`haru_sim.evaluation.tune.parse_objective`;
ratios pooled over episodes, other metrics averaged). The test split is refused before
anything runs. ``OUT/trials.csv`` gets one row per trial as it finishes (a killed search
resumes: a finished trial is not trained again, its validation is read back), and
``OUT/search.json`` the grid, the objective, every trial and the best::

    haru-sim rl search --algo ppo --grid frame_stack=1,4 --grid ent_coef=0.01,0.003 \\
        --timesteps 40000 --set corpus=corpora/synth_rl ... \\
        --eval-set corpus=corpora/synth_eval --eval-set annotations=corpora/synth_eval/annotations
"""

from __future__ import annotations

import csv
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.scoring import metric as metric_spec

DEFAULT_OBJECTIVE = "gaze_correctness + mediation_recall - 0.5*inappropriate"


@dataclass
class SearchResult:
    """Every trial (its settings, metrics and objective value) and the best one."""

    trials: list[dict[str, Any]]
    best: dict[str, Any] | None
    out_dir: Path
    objective: str = DEFAULT_OBJECTIVE
    grid: dict[str, list[Any]] = field(default_factory=dict)


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of ``grid`` (in key order, the last key varying fastest)."""
    for key, values in grid.items():
        if not values:
            raise ConfigError(f"grid {key!r} has no values", field=key)
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True)) for combo in
            itertools.product(*(list(grid[k]) for k in keys))]


def validation_metrics(scores: Sequence[Mapping[str, Any]], names: Sequence[str]
                       ) -> dict[str, float | None]:
    """Point estimates over episodes' scores: ratios pooled (``sum(num) / sum(den)``), every
    other metric the mean of its defined values (None: none defined)."""
    out: dict[str, float | None] = {}
    for name in names:
        spec = metric_spec(name)
        if spec.kind == "ratio":
            num = sum(float(s.get(spec.numerator) or 0) for s in scores)
            den = sum(float(s.get(spec.denominator) or 0) for s in scores)
            out[name] = num / den if den > 0 else None
        else:
            vals = [float(s[name]) for s in scores if s.get(name) is not None
                    and np.isfinite(float(s[name]))]
            out[name] = float(np.mean(vals)) if vals else None
    return out


def last_validation(run_dir: str | Path) -> tuple[int, list[dict[str, Any]]]:
    """The step and the episodes' scores of a run's last validation (``eval/scores.jsonl``)."""
    path = Path(run_dir) / "eval" / "scores.jsonl"
    if not path.is_file():
        raise ConfigError(f"{path}: the run has no validation (eval_freq 0?)", source=path)
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    step = max(x["timesteps"] for x in lines)
    return step, [x["scores"] for x in lines if x["timesteps"] == step]


def grid_search(algo: str, grid: Mapping[str, Sequence[Any]], out_dir: str | Path, *,
                timesteps: int, objective: str = DEFAULT_OBJECTIVE, seed: int = 0,
                overrides: Mapping[str, Any] | None = None, eval_split: str = "validation",
                n_eval_episodes: int = 7, **train_kwargs: Any) -> SearchResult:
    """Train every grid point for ``timesteps`` (validated once, at the end, on
    ``n_eval_episodes`` of ``eval_split``) and pick the best by ``objective``; see the module
    doc. ``train_kwargs`` go to :func:`~haru_sim.training.train.train_rl` (``preset``,
    ``n_envs``, ``eval_overrides``, ``hyperparams_path``, ...)."""
    from haru_sim.evaluation.tune import parse_objective
    from haru_sim.training.train import train_rl

    if eval_split == "test":
        raise ConfigError("the search reads the validation split, never test (the test split "
                          "is for the final evaluation)", field="eval_split")
    obj = parse_objective(objective)
    points = grid_points(grid)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trials: list[dict[str, Any]] = []
    best: dict[str, Any] | None = None
    for i, point in enumerate(points):
        run = out / f"trial_{i:03d}"
        train_rl(algo, timesteps=timesteps, seed=seed, out_dir=run,
                 overrides={**dict(overrides or {}), **point}, eval_freq=timesteps,
                 n_eval_episodes=n_eval_episodes, eval_split=eval_split, checkpoint_freq=0,
                 **train_kwargs)
        step, scores = last_validation(run)
        metrics = validation_metrics(scores, obj.metrics)
        value = obj.value(metrics)
        trial = {"trial": i, **point, "steps": step, "objective": value, **metrics}
        trials.append(trial)
        if value is not None and (best is None or obj.better(value, best["objective"])):
            best = trial
        _write_csv(out / "trials.csv", trials)
    result = SearchResult(trials, best, out, objective, {k: list(v) for k, v in grid.items()})
    (out / "search.json").write_text(json.dumps(
        {"algo": algo, "grid": result.grid, "objective": objective, "timesteps": timesteps,
         "seed": seed, "eval_split": eval_split, "episodes": n_eval_episodes,
         "overrides": dict(overrides or {}), "eval_overrides": train_kwargs.get("eval_overrides"),
         "trials": trials, "best": best}, indent=2, default=str))
    return result


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
