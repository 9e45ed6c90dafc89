"""Learning curves per algorithm over training seeds, with the scripted agents' levels.

For each algorithm, every seed's Monitor file (:func:`~haru_sim.training.monitor.read_monitor`:
one row per training episode with the scoring table's metrics) gives a trailing mean of a
metric over ``window`` episodes against env steps; the seeds' curves are put on one step grid
(linear interpolation, no extrapolation) and drawn as their mean with a band from the lowest to
the highest seed. The scripted agents' levels (dashed lines) are their means on episodes drawn
the same way as training episodes (:func:`scripted_levels`: the training split and env
settings of the first run, deterministic agents, fixed seeds), so a curve and a line measure
the same thing. Training episodes are the learner's stochastic policy; validation and test
numbers (deterministic actions) come from ``rl eval``.

    haru-sim rl curves --run ppo=runs/rl/ppo --run a2c=runs/rl/a2c \\
        --agents reactive_tuned,mmvap --out docs/figures/rl_curves.png
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.training.monitor import read_monitor
from haru_sim.training.plots import rolling_mean

#: The curves' metrics: gaze, inappropriate interventions, participation balance.
CURVE_METRICS: tuple[str, ...] = ("gaze_correctness", "inappropriate", "balance")
_LABELS = {"gaze_correctness": "gaze correctness", "inappropriate":
           "inappropriate interventions / episode", "balance": "participation balance"}


def seed_runs(folder: str | Path) -> list[Path]:
    """The runs of a ``--seeds`` folder (``seed_<s>`` sub-folders), or the folder itself."""
    d = Path(folder)
    runs = sorted(p for p in d.glob("seed_*") if p.is_dir())
    if not runs and (d / "monitor").is_dir():
        runs = [d]
    if not runs:
        raise ConfigError(f"{d}: no training runs (seed_<s>/monitor or monitor/)", source=d)
    return runs


def seed_curves(runs: Sequence[Path], metric: str, window: int = 10, points: int = 60
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)``: a common grid of env steps (the learner's steps times the run's
    ``action_repeat``) and each run's trailing mean on it (``(n_runs, points)``, NaN outside
    what the run covers)."""
    curves = []
    for run in runs:
        mon = read_monitor(run)
        if metric not in mon or not len(mon["steps"]):
            raise ConfigError(f"{run}: no finished episodes with {metric!r} in its Monitor "
                              f"files", source=run)
        y = rolling_mean(np.asarray(mon[metric], float), window)
        ok = np.isfinite(y)
        # Monitor counts the learner's steps; each is action_repeat env steps.
        cfg = Path(run) / "config.json"
        repeat = json.loads(cfg.read_text()).get("action_repeat", 1) if cfg.is_file() else 1
        curves.append((np.asarray(mon["steps"], float)[ok] * repeat, y[ok]))
    lo = min(x[0] for x, _ in curves if len(x))
    hi = max(x[-1] for x, _ in curves if len(x))
    grid = np.linspace(lo, hi, points)
    out = np.full((len(curves), points), np.nan)
    for i, (x, y) in enumerate(curves):
        inside = (grid >= x[0]) & (grid <= x[-1])
        out[i, inside] = np.interp(grid[inside], x, y)
    return grid, out


def scripted_levels(agents: Sequence[str], config_json: str | Path, n_episodes: int = 6,
                    seed: int = 0, metrics: Sequence[str] = CURVE_METRICS
                    ) -> dict[str, dict[str, float | None]]:
    """Each agent's mean of ``metrics`` over ``n_episodes`` training-split episodes in the env
    settings of a run's ``config.json`` (its corpus, its reward and speed settings)."""
    from haru_sim.evaluation.runner import run_episode
    from haru_sim.training.search import validation_metrics
    from haru_sim.training.validation import validation_specs

    cfg = json.loads(Path(config_json).read_text())
    env = dict(cfg["env_kwargs"])
    env.pop("action_mode", None)  # scripted agents act in the multidiscrete space
    specs = validation_specs(env, env.get("split", "train"), n_episodes, seed)
    out = {}
    for agent in agents:
        records = [run_episode(dataclasses.replace(s, agent=agent)) for s in specs]
        out[agent] = validation_metrics([r["scores"] for r in records], metrics)
    return out


def plot_algorithm_curves(runs: Mapping[str, Sequence[Path]], out_png: str | Path, *,
                          levels: Mapping[str, Mapping[str, float | None]] | None = None,
                          metrics: Sequence[str] = CURVE_METRICS, window: int = 10,
                          title: str = "") -> Path:
    """One panel per metric: each algorithm's mean over seeds (band: lowest to highest seed)
    against env steps, and each scripted agent's level as a dashed line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(metrics), figsize=(4.6 * len(metrics), 3.6), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, metric in zip(axes[0], metrics, strict=True):
        for i, (algo, seeds) in enumerate(runs.items()):
            steps, values = seed_curves(seeds, metric, window)
            with warnings.catch_warnings():  # a grid point no seed reaches stays NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(values, axis=0)
                low, high = np.nanmin(values, axis=0), np.nanmax(values, axis=0)
            c = colours[i % len(colours)]
            ax.plot(steps, mean, color=c, label=f"{algo} ({len(seeds)} seeds)")
            ax.fill_between(steps, low, high, color=c, alpha=0.2, linewidth=0)
        for j, (agent, vals) in enumerate((levels or {}).items()):
            v = vals.get(metric)
            if v is not None:
                ax.axhline(v, color="k", alpha=0.7, linestyle=("--", ":", "-.")[j % 3],
                           linewidth=1, label=agent)
        ax.set(xlabel="env steps", title=_LABELS.get(metric, metric))
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_levels(levels: Mapping[str, Any], path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(levels, indent=2))
    return p
