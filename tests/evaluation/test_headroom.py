"""Headroom shares: each agent's share of the tuned-baseline-to-ceiling gap, with intervals."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.evaluation.bootstrap import headroom_ratio_share, headroom_share
from haru_sim.evaluation.report import headroom, headroom_markdown


def test_a_mean_metric_half_way_to_the_bound_has_share_one_half():
    rng = np.random.default_rng(0)
    ids = [f"d{i}" for i in range(30)]
    base = {d: 0.5 + rng.normal(0, 0.05) for d in ids}
    top = {d: base[d] + 0.4 for d in ids}
    agent = {d: base[d] + 0.2 + rng.normal(0, 0.02) for d in ids}
    est = headroom_share(agent, base, top, n_boot=500)
    assert est.value == pytest.approx(0.5, abs=0.03)
    assert est.low < 0.5 < est.high and est.high - est.low < 0.2
    assert headroom_share(top, base, top, n_boot=200).value == pytest.approx(1.0)
    # The bound no better than the baseline: no share.
    assert headroom_share(agent, base, base, n_boot=200).value is None


def test_a_lower_is_better_ratio_share_keeps_its_sign():
    # inappropriate / interventions per dialogue: baseline 6/10, bound 0/10, agent 3/10.
    ids = [f"d{i}" for i in range(8)]
    base = {d: (6.0 + (i % 2), 10.0) for i, d in enumerate(ids)}
    top = {d: (0.0, 10.0) for d in ids}
    agent = {d: (3.0 + (i % 3 == 0), 10.0) for i, d in enumerate(ids)}
    est = headroom_ratio_share(agent, base, top, n_boot=500)
    expect = (np.mean([a[0] for a in agent.values()]) - 6.5) / (0.0 - 6.5)
    assert est.value == pytest.approx(expect)
    assert 0 < est.low < est.value < est.high < 1
    worse = {d: (8.0, 10.0) for d in ids}  # worse than the baseline: negative
    assert headroom_ratio_share(worse, base, top, n_boot=200).value < 0


def _records(agent, values):
    return [{"agent": agent, "dialogue_id": f"d{i}", "seed": 0,
             "scores": {"gaze_correctness": g, "inappropriate": k, "interventions": 10}}
            for i, (g, k) in enumerate(values)]


def test_the_headroom_table():
    recs = (_records("reactive_tuned", [(0.7, 6), (0.72, 5), (0.69, 7), (0.71, 6)])
            + _records("ceiling", [(0.9, 0), (0.92, 0), (0.89, 1), (0.91, 0)])
            + _records("mmvap", [(0.8, 3), (0.82, 3), (0.79, 4), (0.81, 3)]))
    rows = headroom(recs, ["reactive_tuned", "mmvap", "ceiling"], "reactive_tuned", "ceiling",
                    metrics=("gaze_correctness", "inappropriate_rate"), n_boot=200)
    by = {r.metric: r for r in rows}
    assert [r.agent for r in rows] == ["mmvap", "mmvap"]
    assert by["gaze_correctness"].share == pytest.approx(0.5)
    assert by["inappropriate_rate"].share == pytest.approx((13 / 40 - 24 / 40) / (1 / 40 - 24 / 40))
    assert by["gaze_correctness"].baseline == pytest.approx(0.705)
    md = headroom_markdown(rows, "reactive_tuned", "ceiling")
    assert "| gaze_correctness | 0.705 | 0.905 | 0.500 [" in md


def test_no_share_where_the_bound_is_not_better():
    # The "bound" is worse than the baseline on inappropriate interventions: no headroom.
    recs = (_records("reactive_tuned", [(0.7, 2), (0.72, 3), (0.69, 2)])
            + _records("ceiling", [(0.9, 5), (0.92, 4), (0.89, 6)])
            + _records("mmvap", [(0.8, 1), (0.82, 1), (0.79, 2)]))
    rows = headroom(recs, ["reactive_tuned", "mmvap", "ceiling"], "reactive_tuned", "ceiling",
                    metrics=("gaze_correctness", "inappropriate_rate"), n_boot=100)
    by = {r.metric: r for r in rows}
    assert by["gaze_correctness"].bound_better and by["gaze_correctness"].share is not None
    assert not by["inappropriate_rate"].bound_better and by["inappropriate_rate"].share is None
    md = headroom_markdown(rows, "reactive_tuned", "ceiling")
    assert "ceiling not shown better" in md
    assert "Where ceiling is not shown better than reactive_tuned" in md


def test_no_share_where_the_bound_is_better_only_within_noise():
    # The ceiling's mean is a hair above the baseline's, with dialogues going both ways: the
    # paired interval includes zero, so a share would be a ratio of noise.
    recs = (_records("reactive_tuned", [(0.70, 6), (0.74, 5), (0.69, 7), (0.73, 6)])
            + _records("ceiling", [(0.72, 6), (0.72, 5), (0.71, 7), (0.72, 6)])
            + _records("mmvap", [(0.8, 3), (0.82, 3), (0.79, 4), (0.81, 3)]))
    rows = headroom(recs, ["reactive_tuned", "mmvap", "ceiling"], "reactive_tuned", "ceiling",
                    metrics=("gaze_correctness",), n_boot=200)
    assert rows[0].bound > rows[0].baseline
    assert not rows[0].bound_better and rows[0].share is None


def test_no_negative_zero_in_printed_intervals():
    """An agent equal to the baseline printed "-0.000 [0.000, -0.000]" (negative zeros, an
    interval whose ends read reversed); the table prints +0.000 [0.000, 0.000]."""
    from haru_sim.evaluation.report import _ci

    assert _ci(-0.0, 0.0, -0.0) == "0.000 [0.000, 0.000]"
    assert _ci(-0.0, -0.0, 0.0, signed=True) == "+0.000 [0.000, 0.000]"
    assert _ci(-1e-9, -4e-4, 1e-4, signed=True) == "+0.000 [0.000, 0.000]"
    assert _ci(-0.0126, -0.02, -0.005, signed=True) == "-0.013 [-0.020, -0.005]"
