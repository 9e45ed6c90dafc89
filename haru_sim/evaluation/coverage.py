"""Do the tables' intervals hold? The achieved coverage of the cluster bootstrap, simulated.

Dialogues are drawn from a model with a known answer, the 95 % interval of
:mod:`haru_sim.evaluation.bootstrap` is computed, and the share of replications whose interval
covers the answer is the achieved coverage (95 % is the goal; the Monte Carlo standard error
at 800 replications is 0.8 %). Three statistics, as the tables use them:

- ``mean``: per-dialogue gaze correctness ~ Beta(8, 3) (mean 8/11, skewed and bounded);
- ``ratio``: a pooled ratio, 1 + Poisson(5) interventions per dialogue, each inappropriate
  with probability 0.3 (the target);
- ``paired``: a paired difference of two agents over dialogues that share a random effect
  N(0.7, 0.1), the agent 0.05 better with N(0, 0.03) noise.

``tests/evaluation/test_bootstrap_coverage.py`` asserts 93-97 % at the tables' sizes;
``python -m haru_sim.evaluation.coverage --out docs/figures`` writes
``bootstrap_coverage.csv`` / ``.png`` (a few minutes of one core at the defaults).
"""

from __future__ import annotations

import argparse
import csv
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from haru_sim.evaluation.bootstrap import (
    Estimate,
    bootstrap_mean,
    bootstrap_ratio,
    paired_difference,
)

REPLICATIONS = 800
N_BOOT = 1000
#: The tables' sizes: 7 demo test dialogues, 20-40 Switchboard calls, 100 synthetic sessions.
SIZES: tuple[int, ...] = (7, 20, 30, 100)
KINDS: tuple[str, ...] = ("mean", "ratio", "paired")


def _mean(rng: np.random.Generator, n: int, seed: int, n_boot: int) -> Estimate:
    return bootstrap_mean(list(rng.beta(8.0, 3.0, n)), n_boot=n_boot, seed=seed)


def _ratio(rng: np.random.Generator, n: int, seed: int, n_boot: int) -> Estimate:
    den = 1 + rng.poisson(5.0, n)
    return bootstrap_ratio(list(rng.binomial(den, 0.3)), list(den), n_boot=n_boot, seed=seed)


def _paired(rng: np.random.Generator, n: int, seed: int, n_boot: int) -> Estimate:
    base = rng.normal(0.7, 0.1, n)  # dialogue effects, shared by both agents
    agent = base + 0.05 + rng.normal(0, 0.03, n)
    return paired_difference({f"d{i}": v for i, v in enumerate(agent)},
                             {f"d{i}": v for i, v in enumerate(base)}, n_boot=n_boot, seed=seed)


#: kind -> (one replication's estimate, the true value)
MODELS: dict[str, tuple[Callable[..., Estimate], float]] = {
    "mean": (_mean, 8 / 11), "ratio": (_ratio, 0.3), "paired": (_paired, 0.05)}
#: The random stream of each (kind, n): the seeds the test has always used.
_STREAM = {"mean": 0, "ratio": 100, "paired": 0}


def coverage(kind: str, n: int, *, replications: int = REPLICATIONS, n_boot: int = N_BOOT,
             seed: int | None = None) -> float:
    """The share of ``replications`` whose 95 % interval covers the model's true value."""
    estimate, truth = MODELS[kind]
    rng = np.random.default_rng(_STREAM[kind] + n if seed is None else seed)
    hits = 0
    for r in range(replications):
        e = estimate(rng, n, r, n_boot)
        if e.low is None or e.high is None:
            raise ValueError(f"{kind} at n = {n}: replication {r} has no interval")
        hits += e.low <= truth <= e.high
    return hits / replications


def coverage_table(sizes: Sequence[int] = SIZES, kinds: Sequence[str] = KINDS, *,
                   replications: int = REPLICATIONS, n_boot: int = N_BOOT) -> list[dict]:
    return [{"kind": k, "n": n, "replications": replications, "n_boot": n_boot,
             "coverage": coverage(k, n, replications=replications, n_boot=n_boot)}
            for k in kinds for n in sizes]


def plot_coverage(rows: Sequence[dict], path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for kind in dict.fromkeys(r["kind"] for r in rows):
        pts = [r for r in rows if r["kind"] == kind]
        ax.plot([r["n"] for r in pts], [r["coverage"] for r in pts], marker="o", label=kind)
    reps = rows[0]["replications"] if rows else REPLICATIONS
    se = float(np.sqrt(0.95 * 0.05 / reps))
    ax.axhline(0.95, color="black", lw=0.8)
    ax.axhspan(0.95 - 2 * se, 0.95 + 2 * se, color="grey", alpha=0.2,
               label="95 % +- 2 Monte Carlo SE")
    ax.set_xscale("log")
    ax.set_xticks([r["n"] for r in rows if r["kind"] == rows[0]["kind"]])
    ax.get_xaxis().set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.set_xlabel("dialogues (clusters)")
    ax.set_ylabel("achieved coverage of the 95 % interval")
    ax.set_ylim(0.85, 1.0)
    ax.set_title(f"Cluster bootstrap coverage ({reps} replications)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures", help="folder for the CSV and PNG")
    ap.add_argument("--replications", type=int, default=REPLICATIONS)
    ap.add_argument("--n-boot", type=int, default=N_BOOT)
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)))
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",") if x.strip()]
    rows = coverage_table(sizes, replications=args.replications, n_boot=args.n_boot)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "bootstrap_coverage.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot_coverage(rows, out / "bootstrap_coverage.png")
    for r in rows:
        print(f"{r['kind']:>7} n = {r['n']:>3}: coverage {r['coverage']:.3f}")
    print(f"wrote {out / 'bootstrap_coverage.csv'}, {out / 'bootstrap_coverage.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
