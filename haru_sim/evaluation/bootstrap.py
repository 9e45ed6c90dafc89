"""Percentile bootstrap intervals over dialogues, and paired differences from a baseline.

The resampling unit is the dialogue: seeds of the same dialogue are averaged (or, for ratio
metrics, their numerators and denominators summed) before resampling, because episodes of one
recording are not independent. Every function is seeded and vectorised (``n_boot`` x ``n``
index draws at once).

- :func:`bootstrap_mean`: the mean of per-dialogue values.
- :func:`bootstrap_ratio`: a pooled ratio ``sum(num) / sum(den)`` (e.g. inappropriate
  interventions over interventions), which weights dialogues by how much they contain instead of
  averaging noisy per-dialogue ratios.
- :func:`paired_difference` / :func:`paired_ratio_difference`: agent minus baseline over the
  dialogues both have, resampled jointly, so between-dialogue variation cancels.

Values that are None or NaN (nothing to measure) are left out; an estimate with no data has
``value=None``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

DEFAULT_BOOT = 2000
DEFAULT_CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    value: float | None
    low: float | None
    high: float | None
    n: int

    def as_dict(self) -> dict:
        return asdict(self)


def _clean(values: Sequence[float | None]) -> np.ndarray:
    a = np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    return a[np.isfinite(a)]


def _interval(stat: Callable[[np.ndarray], np.ndarray], n: int, value: float, n_boot: int,
              confidence: float, seed: int) -> Estimate:
    """``stat(idx)`` maps an ``(n_boot, n)`` index array to ``n_boot`` statistics."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n == 1:
        return Estimate(value, value, value, 1)
    rng = np.random.default_rng(seed)
    boot = stat(rng.integers(0, n, size=(n_boot, n)))
    boot = boot[np.isfinite(boot)]
    if len(boot) == 0:
        return Estimate(value, None, None, n)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    return Estimate(value, float(lo), float(hi), n)


def bootstrap_mean(values: Sequence[float | None], *, n_boot: int = DEFAULT_BOOT,
                   confidence: float = DEFAULT_CONFIDENCE, seed: int = 0) -> Estimate:
    x = _clean(values)
    if len(x) == 0:
        return Estimate(None, None, None, 0)
    return _interval(lambda idx: x[idx].mean(axis=1), len(x), float(x.mean()), n_boot,
                     confidence, seed)


def _ratio_pairs(pairs: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    arr = np.array([(np.nan, np.nan) if p is None else p for p in pairs], dtype=np.float64).reshape(-1, 2)
    keep = np.isfinite(arr).all(axis=1)
    return arr[keep, 0], arr[keep, 1]


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def bootstrap_ratio(num: Sequence[float], den: Sequence[float], *, n_boot: int = DEFAULT_BOOT,
                    confidence: float = DEFAULT_CONFIDENCE, seed: int = 0) -> Estimate:
    """``sum(num) / sum(den)`` over dialogues (None where the denominators sum to 0)."""
    nu, de = _ratio_pairs(list(zip(num, den, strict=True)))
    if len(nu) == 0 or de.sum() <= 0:
        return Estimate(None, None, None, int((de > 0).sum()))
    n = int((de > 0).sum())  # dialogues that contribute to the ratio
    value = float(nu.sum() / de.sum())
    e = _interval(lambda idx: _ratio(nu[idx].sum(axis=1), de[idx].sum(axis=1)), len(nu), value,
                  n_boot, confidence, seed)
    return _with_n(e, n)


def _with_n(e: Estimate, n: int) -> Estimate:
    return Estimate(e.value, e.low, e.high, n)


def paired_difference(agent: Mapping[str, float | None], baseline: Mapping[str, float | None], *,
                      n_boot: int = DEFAULT_BOOT, confidence: float = DEFAULT_CONFIDENCE,
                      seed: int = 0) -> Estimate:
    """Mean over shared dialogues of ``agent[d] - baseline[d]``, with its interval."""
    diffs = [agent[k] - baseline[k] for k in sorted(set(agent) & set(baseline))
             if _finite(agent[k]) and _finite(baseline[k])]
    return bootstrap_mean(diffs, n_boot=n_boot, confidence=confidence, seed=seed)


def paired_ratio_difference(agent: Mapping[str, tuple[float, float]],
                            baseline: Mapping[str, tuple[float, float]], *,
                            n_boot: int = DEFAULT_BOOT, confidence: float = DEFAULT_CONFIDENCE,
                            seed: int = 0) -> Estimate:
    """Pooled ratio of the agent minus that of the baseline, over the dialogues both have,
    resampled jointly (a resample where either denominator sums to 0 is dropped)."""
    keys = sorted(set(agent) & set(baseline))
    a = np.array([agent[k] for k in keys], dtype=np.float64).reshape(-1, 2)
    b = np.array([baseline[k] for k in keys], dtype=np.float64).reshape(-1, 2)
    keep = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    a, b = a[keep], b[keep]
    if len(a) == 0 or a[:, 1].sum() <= 0 or b[:, 1].sum() <= 0:
        return Estimate(None, None, None, len(a))
    value = float(a[:, 0].sum() / a[:, 1].sum() - b[:, 0].sum() / b[:, 1].sum())

    def stat(idx: np.ndarray) -> np.ndarray:
        return (_ratio(a[idx, 0].sum(axis=1), a[idx, 1].sum(axis=1))
                - _ratio(b[idx, 0].sum(axis=1), b[idx, 1].sum(axis=1)))

    return _interval(stat, len(a), value, n_boot, confidence, seed)


def _finite(v: float | None) -> bool:
    return v is not None and bool(np.isfinite(v))
