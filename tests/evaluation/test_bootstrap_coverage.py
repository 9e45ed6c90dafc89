"""The evaluation's intervals hold: simulated dialogues with a known mean, the 95 % cluster
BCa interval (haru_sim.evaluation.bootstrap) covers it 93-97 % of the time at the table's
sample sizes (7 demo test dialogues, 30, 100 held-out synthetic sessions), for a mean and for a
pooled ratio, and for a paired difference at 7. The models are in
haru_sim/evaluation/coverage.py, which also draws the figure
(``python -m haru_sim.evaluation.coverage --out docs/figures``). Run with ``-s`` to see the
figures."""

from __future__ import annotations

import pytest

from haru_sim.evaluation.bootstrap import expanded_level
from haru_sim.evaluation.coverage import REPLICATIONS, coverage


@pytest.mark.parametrize("n", [7, 30, 100])
def test_mean_interval_covers_the_true_mean(n):
    cov = coverage("mean", n)
    print(f"\nmean, n = {n}: 95 % cluster BCa interval covers the true mean in "
          f"{cov:.3f} of {REPLICATIONS} replications")
    assert 0.93 <= cov <= 0.97


@pytest.mark.parametrize("n", [7, 30, 100])
def test_pooled_ratio_interval_covers_the_true_ratio(n):
    cov = coverage("ratio", n)
    print(f"\npooled ratio, n = {n}: covers the true ratio in {cov:.3f} of {REPLICATIONS}")
    assert 0.93 <= cov <= 0.97


def test_paired_difference_covers_the_true_difference():
    cov = coverage("paired", 7)
    print(f"\npaired difference, n = 7: covers the true difference in {cov:.3f}")
    assert 0.93 <= cov <= 0.97


def test_expanded_level():
    assert expanded_level(7) == pytest.approx(0.9918, abs=1e-3)
    assert expanded_level(100) == pytest.approx(0.9539, abs=1e-3)
    assert expanded_level(10_000) == pytest.approx(0.95, abs=1e-3)
