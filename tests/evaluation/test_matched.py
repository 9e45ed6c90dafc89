"""Rates at matched recall along threshold families, with cluster bootstrap intervals."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.evaluation.matched import curve_points, matched_markdown, matched_recall
from haru_sim.evaluation.sweep import parse_family


def _family(points, n_dialogues=20, seed=0):
    """[(threshold, records)]: each threshold's (recall, inappropriate rate) on every
    dialogue, 10 opportunities and 10 interventions per dialogue (small noise)."""
    rng = np.random.default_rng(seed)
    fam = []
    for th, recall, rate in points:
        recs = []
        for d in range(n_dialogues):
            cov = int(np.clip(round(10 * recall + rng.integers(-1, 2)), 0, 10))
            bad = int(np.clip(round(10 * rate + rng.integers(-1, 2)), 0, 10))
            recs.append({"dialogue_id": f"d{d}", "scores": {
                "covered_opportunities": cov, "opportunities": 10, "inappropriate": bad,
                "interventions": 10, "pre_empted_onsets": bad // 2, "duration_s": 60.0}})
        fam.append((th, recs))
    return fam


def test_matched_recall_reads_each_curve_at_the_shared_top():
    fams = {"reactive": _family([(3.0, 0.2, 0.2), (2.0, 0.5, 0.5), (1.0, 0.8, 0.8)]),
            "mmvap": _family([(2.0, 0.3, 0.1), (1.0, 0.6, 0.2)], seed=1)}
    rows, targets = matched_recall(fams, n_boot=400, rates=("inappropriate_rate",))
    pts = {(p.agent, p.threshold): p for p in curve_points(fams, {})}
    top = min(pts[("reactive", 1.0)].recall, pts[("mmvap", 1.0)].recall)
    assert targets == [pytest.approx(top)]
    by = {r.agent: r for r in rows}
    # The reactive curve read at the mediator's top recall, linearly between its points.
    lo, hi = pts[("reactive", 2.0)], pts[("reactive", 1.0)]
    w = (top - lo.recall) / (hi.recall - lo.recall)
    expect = (1 - w) * lo.rate("inappropriate_rate") + w * hi.rate("inappropriate_rate")
    assert by["reactive"].value == pytest.approx(expect)
    assert by["mmvap"].value == pytest.approx(pts[("mmvap", 1.0)].rate("inappropriate_rate"))
    assert by["mmvap"].diff == pytest.approx(by["mmvap"].value - by["reactive"].value)
    assert by["mmvap"].diff_high < 0  # clearly fewer inappropriate prompts at that recall
    assert by["reactive"].low < by["reactive"].value < by["reactive"].high
    assert "| inappropriate_rate |" in matched_markdown(rows)


def test_a_recall_outside_a_curve_has_no_value():
    fams = {"a": _family([(1.0, 0.2, 0.2), (2.0, 0.4, 0.3)])}
    rows, _ = matched_recall(fams, targets=[0.9], n_boot=50, rates=("inappropriate_rate",))
    assert rows[0].value is None and rows[0].boot_defined == 0.0


def test_parse_family():
    assert parse_family("last_speaker:silence_threshold_s=1,1.5") == (
        "last_speaker", "silence_threshold_s", [1.0, 1.5])
    for bad in ("last_speaker", "a:b", "a:b=", "a:b=x"):
        with pytest.raises(ConfigError, match="--family expects AGENT:PARAM=V1,V2"):
            parse_family(bad)
