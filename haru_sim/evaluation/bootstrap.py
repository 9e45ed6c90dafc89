"""Cluster (dialogue-level) BCa bootstrap intervals, and paired differences from a baseline.

The resampling unit is the dialogue: seeds of the same dialogue are averaged (or, for ratio
metrics, their numerators and denominators summed) before resampling, because episodes of one
recording are not independent. The intervals are SciPy's bias-corrected and accelerated
bootstrap (``scipy.stats.bootstrap(method="BCa")``), seeded and vectorised.

- :func:`bootstrap_mean`: the mean of per-dialogue values.
- :func:`bootstrap_ratio`: a pooled ratio ``sum(num) / sum(den)`` (e.g. inappropriate
  interventions over interventions): dialogues are resampled with their numerator and
  denominator together (the ratio of sums of the resample), which weights dialogues by how
  much they contain instead of averaging noisy per-dialogue ratios.
- :func:`paired_difference` / :func:`paired_ratio_difference`: agent minus baseline over the
  dialogues both have, resampled jointly, so between-dialogue variation cancels.
- :func:`headroom_share` / :func:`headroom_ratio_share`: the share of the baseline-to-bound
  headroom an agent closes, ``(agent - baseline) / (bound - baseline)``, the three resampled
  jointly over the dialogues all have (1: as good as the bound; 0: no better than the
  baseline; negative: worse). A resample whose bound equals the baseline has no share.

**Small samples.** A bootstrap interval is too narrow with few clusters: it uses the plug-in
spread (divisor n, not n - 1) and normal rather than Student tails, so a nominal 95 % BCa
interval of a mean covers about 88 % of the time at 7 dialogues. Two corrections, both of which
vanish as n grows:

1. the BCa interval is computed at the *expanded* level of Hesterberg's expanded percentile
   interval ("What teachers should know about the bootstrap", The American Statistician 69(4),
   2015): ``2 * Phi(sqrt(n / (n - 1)) * t_{n-1}(1 - alpha / 2)) - 1`` (99.2 % at n = 7,
   96.3 % at 30, 95.4 % at 100);
2. each end is at least as far from the estimate as the cluster t interval's
   (``value -+ t_{n-1}(1 - alpha / 2) * se``, ``se`` the jackknife standard error over
   dialogues, which for a mean is ``s / sqrt(n)``): even expanded, BCa covers only about 92 %
   at 7 dialogues of a skewed metric, and the t interval alone ignores skewness.

``tests/evaluation/test_bootstrap_coverage.py`` checks the coverage at 7, 30 and 100 dialogues
for a mean, a pooled ratio and a paired difference.

**Degenerate cases** (documented fallbacks; :attr:`Estimate.method` says which applied):

- no usable value: ``value=None`` (``method="empty"``);
- fewer than :data:`MIN_CLUSTERS` (3) dialogues: the value without an interval
  (``low = high = None``, ``method="too_few"``): the jackknife acceleration and the small-sample
  expansion need at least 3, and an interval from 1 or 2 dialogues would only look precise;
- every dialogue identical (all values, or all numerator/denominator pairs, equal): the
  zero-width interval ``[value, value]`` (``method="constant"``): no resample can differ;
- BCa undefined although the data vary (a bootstrap distribution with a single value, or
  resamples whose denominators sum to 0): the percentile interval of the finite resampled
  statistics at the same expanded level (``method="percentile"``); none finite: no interval.

Values that are None or NaN (nothing to measure) are left out.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

DEFAULT_BOOT = 2000
DEFAULT_CONFIDENCE = 0.95
#: Fewest dialogues for which an interval is given.
MIN_CLUSTERS = 3

Statistic = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Estimate:
    """A statistic over dialogues with its interval (``low``/``high`` None: no interval).

    ``method``: "bca", "percentile", "constant", "too_few" or "empty" (see the module doc)."""

    value: float | None
    low: float | None
    high: float | None
    n: int
    method: str = "bca"

    def as_dict(self) -> dict:
        return asdict(self)


def expanded_level(n: int, confidence: float = DEFAULT_CONFIDENCE) -> float:
    """The confidence level the bootstrap is run at for ``n`` clusters so that its interval
    covers ``confidence`` of the time (Hesterberg's expansion; module doc)."""
    from scipy import stats

    if n < 2:
        raise ValueError(f"the expansion needs n >= 2, got {n}")
    alpha = (1.0 - confidence) / 2.0
    z = np.sqrt(n / (n - 1.0)) * stats.t.ppf(1.0 - alpha, n - 1)
    return float(2.0 * stats.norm.cdf(z) - 1.0)


def _check(confidence: float, n_boot: int) -> None:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if int(n_boot) < 2:
        raise ValueError(f"n_boot must be at least 2, got {n_boot}")


def _clean(values: Sequence[float | None]) -> np.ndarray:
    a = np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    return a[np.isfinite(a)]


def _interval(samples: tuple[np.ndarray, ...], statistic: Statistic, value: float, *,
              n_boot: int, confidence: float, seed: int) -> Estimate:
    """The cluster bootstrap of ``statistic(*samples, axis=-1)``: the samples are columns of
    one table of dialogues (resampled together, ``paired=True``)."""
    _check(confidence, n_boot)
    n = len(samples[0])
    if n < MIN_CLUSTERS:
        return Estimate(value, None, None, n, "too_few")
    table = np.stack(samples)
    if np.all(table == table[:, :1]):
        return Estimate(value, value, value, n, "constant")
    from scipy import stats

    level = expanded_level(n, confidence)
    with warnings.catch_warnings():
        # Degenerate resamples warn; they are handled below.
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", getattr(stats, "DegenerateDataWarning", RuntimeWarning))
        res = stats.bootstrap(samples, statistic, n_resamples=int(n_boot), paired=True,
                              vectorized=True, axis=-1, confidence_level=level, method="BCa",
                              random_state=np.random.default_rng(seed))
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if np.isfinite(low) and np.isfinite(high):
        method = "bca"
    else:
        boot = np.asarray(res.bootstrap_distribution, dtype=np.float64)
        boot = boot[np.isfinite(boot)]
        if len(boot) == 0:
            return Estimate(value, None, None, n, "percentile")
        a = (1.0 - level) / 2.0
        low, high = (float(q) for q in np.quantile(boot, [a, 1.0 - a]))
        method = "percentile"
    half = _t_half_width(samples, statistic, n, confidence)
    if np.isfinite(half):
        low, high = min(low, value - half), max(high, value + half)
    return Estimate(value, low, high, n, method)


def _t_half_width(samples: tuple[np.ndarray, ...], statistic: Statistic, n: int,
                  confidence: float) -> float:
    """Half the width of the cluster t interval: ``t_{n-1} * se``, ``se`` the jackknife
    standard error (the statistic with each dialogue left out; NaN if one is undefined)."""
    from scipy import stats

    leave_one_out = ~np.eye(n, dtype=bool)
    jack = statistic(*(np.broadcast_to(s, (n, n))[leave_one_out].reshape(n, n - 1)
                       for s in samples), axis=-1)
    se = float(np.sqrt((n - 1) / n * np.sum((jack - jack.mean()) ** 2)))
    return float(stats.t.ppf(1.0 - (1.0 - confidence) / 2.0, n - 1) * se)


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def _pooled(num: np.ndarray, den: np.ndarray, axis: int = -1) -> np.ndarray:
    return _ratio(np.sum(num, axis=axis), np.sum(den, axis=axis))


def _pooled_difference(an: np.ndarray, ad: np.ndarray, bn: np.ndarray, bd: np.ndarray,
                       axis: int = -1) -> np.ndarray:
    return _pooled(an, ad, axis) - _pooled(bn, bd, axis)


def bootstrap_mean(values: Sequence[float | None], *, n_boot: int = DEFAULT_BOOT,
                   confidence: float = DEFAULT_CONFIDENCE, seed: int = 0) -> Estimate:
    """The mean of per-dialogue ``values`` with its cluster BCa interval."""
    x = _clean(values)
    if len(x) == 0:
        return Estimate(None, None, None, 0, "empty")
    return _interval((x,), _mean, float(x.mean()), n_boot=n_boot, confidence=confidence,
                     seed=seed)


def _ratio_pairs(pairs: Sequence[tuple[float, float] | None]) -> tuple[np.ndarray, np.ndarray]:
    arr = np.array([(np.nan, np.nan) if p is None else p for p in pairs],
                   dtype=np.float64).reshape(-1, 2)
    keep = np.isfinite(arr).all(axis=1)
    return arr[keep, 0], arr[keep, 1]


def bootstrap_ratio(num: Sequence[float], den: Sequence[float], *, n_boot: int = DEFAULT_BOOT,
                    confidence: float = DEFAULT_CONFIDENCE, seed: int = 0) -> Estimate:
    """``sum(num) / sum(den)`` over dialogues (None where the denominators sum to 0), with the
    cluster BCa interval of the ratio of sums. ``n`` counts the dialogues that contribute
    (denominator > 0); dialogues with a zero denominator are still resampled (they dilute no
    ratio but take a draw, as they would in a new sample of dialogues)."""
    nu, de = _ratio_pairs(list(zip(num, den, strict=True)))
    n = int((de > 0).sum())
    if len(nu) == 0 or de.sum() <= 0:
        return Estimate(None, None, None, n, "empty")
    value = float(nu.sum() / de.sum())
    if n < MIN_CLUSTERS:
        return Estimate(value, None, None, n, "too_few")
    e = _interval((nu, de), _pooled, value, n_boot=n_boot, confidence=confidence, seed=seed)
    return Estimate(e.value, e.low, e.high, n, e.method)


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
    resampled jointly (resamples where either denominator sums to 0 are undefined: BCa then
    falls back to the percentile interval of the others)."""
    keys = sorted(set(agent) & set(baseline))
    a = np.array([agent[k] for k in keys], dtype=np.float64).reshape(-1, 2)
    b = np.array([baseline[k] for k in keys], dtype=np.float64).reshape(-1, 2)
    keep = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    a, b = a[keep], b[keep]
    if len(a) == 0 or a[:, 1].sum() <= 0 or b[:, 1].sum() <= 0:
        return Estimate(None, None, None, len(a), "empty")
    value = float(a[:, 0].sum() / a[:, 1].sum() - b[:, 0].sum() / b[:, 1].sum())
    return _interval((a[:, 0], a[:, 1], b[:, 0], b[:, 1]), _pooled_difference, value,
                     n_boot=n_boot, confidence=confidence, seed=seed)


def _finite(v: float | None) -> bool:
    return v is not None and bool(np.isfinite(v))


def _share(agent: np.ndarray, base: np.ndarray, bound: np.ndarray) -> np.ndarray:
    gap = bound - base
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(gap != 0, (agent - base) / np.where(gap != 0, gap, 1.0), np.nan)


def _mean_share(a: np.ndarray, b: np.ndarray, c: np.ndarray, axis: int = -1) -> np.ndarray:
    return _share(np.mean(a, axis=axis), np.mean(b, axis=axis), np.mean(c, axis=axis))


def _ratio_share(an: np.ndarray, ad: np.ndarray, bn: np.ndarray, bd: np.ndarray,
                 cn: np.ndarray, cd: np.ndarray, axis: int = -1) -> np.ndarray:
    return _share(_pooled(an, ad, axis), _pooled(bn, bd, axis), _pooled(cn, cd, axis))


def headroom_share(agent: Mapping[str, float | None], baseline: Mapping[str, float | None],
                   bound: Mapping[str, float | None], *, n_boot: int = DEFAULT_BOOT,
                   confidence: float = DEFAULT_CONFIDENCE, seed: int = 0) -> Estimate:
    """``(mean agent - mean baseline) / (mean bound - mean baseline)`` over the dialogues all
    three have, with its cluster interval (None when the bound equals the baseline)."""
    keys = [k for k in sorted(set(agent) & set(baseline) & set(bound))
            if _finite(agent[k]) and _finite(baseline[k]) and _finite(bound[k])]
    if not keys:
        return Estimate(None, None, None, 0, "empty")
    cols = tuple(np.array([m[k] for k in keys], dtype=np.float64)
                 for m in (agent, baseline, bound))
    value = float(_mean_share(*cols))
    if not np.isfinite(value):
        return Estimate(None, None, None, len(keys), "empty")
    return _interval(cols, _mean_share, value, n_boot=n_boot, confidence=confidence, seed=seed)


def headroom_ratio_share(agent: Mapping[str, tuple[float, float]],
                         baseline: Mapping[str, tuple[float, float]],
                         bound: Mapping[str, tuple[float, float]], *,
                         n_boot: int = DEFAULT_BOOT, confidence: float = DEFAULT_CONFIDENCE,
                         seed: int = 0) -> Estimate:
    """:func:`headroom_share` of pooled ratios (``(num, den)`` per dialogue)."""
    keys = sorted(set(agent) & set(baseline) & set(bound))
    parts = [np.array([m[k] for k in keys], dtype=np.float64).reshape(-1, 2)
             for m in (agent, baseline, bound)]
    keep = np.all([np.isfinite(x).all(axis=1) for x in parts], axis=0) if keys else []
    parts = [x[keep] for x in parts]
    if not keys or not len(parts[0]) or any(x[:, 1].sum() <= 0 for x in parts):
        return Estimate(None, None, None, len(parts[0]) if keys else 0, "empty")
    cols = tuple(c for x in parts for c in (x[:, 0], x[:, 1]))
    value = float(_ratio_share(*cols))
    if not np.isfinite(value):
        return Estimate(None, None, None, len(parts[0]), "empty")
    return _interval(cols, _ratio_share, value, n_boot=n_boot, confidence=confidence,
                     seed=seed)
