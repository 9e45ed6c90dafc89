"""Weighted F1, balanced accuracy, validation-only thresholds and the results table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from haru_sim.vap.metrics import (
    ORIGINAL_VAP_FIXED,
    EventResult,
    EventTable,
    balanced_accuracy,
    binary_f1,
    evaluate,
    evaluate_events,
    tune_threshold,
    weighted_f1,
)
from haru_sim.vap.zero_shot import EventScores


def test_weighted_f1_and_balanced_accuracy_by_hand():
    y = [1, 1, 1, 0, 0]
    p = [1, 0, 1, 1, 0]
    # class 1: TP 2, predicted 3, true 3 -> 2/3; class 0: TP 1, predicted 2, true 2 -> 1/2.
    assert weighted_f1(y, p) == pytest.approx((3 * 2 / 3 + 2 * 0.5) / 5)
    assert binary_f1(y, p) == pytest.approx(2 / 3)
    assert balanced_accuracy(y, p) == pytest.approx((2 / 3 + 1 / 2) / 2)


def test_degenerate_predictions():
    y = [1, 0, 0, 0]
    # All negative: class 1 F1 = 0 (no predictions), class 0 F1 = 2*3/(4+3) = 6/7.
    assert weighted_f1(y, [0, 0, 0, 0]) == pytest.approx(3 * 6 / 7 / 4)
    assert balanced_accuracy(y, [0, 0, 0, 0]) == pytest.approx(0.5)
    assert balanced_accuracy([1, 1], [1, 0]) == pytest.approx(0.5)  # only class 1 present
    assert math.isnan(weighted_f1([], []))


def test_tune_threshold_by_hand_with_ties_to_the_highest():
    # Weighted F1 by cut: none 1/3, top-1 0.733, top-2 0.5, top-3 0.733, all 1/3.
    t = tune_threshold([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1])
    assert t == pytest.approx(0.6)
    assert tune_threshold([0.1, 0.2, 0.7, 0.9], [0, 0, 1, 1]) == pytest.approx(0.45)
    # Scores inverted to the labels: predicting everything negative or positive is best.
    t = tune_threshold([0.9, 0.1], [0, 1], average="binary")
    assert t == pytest.approx(0.1)


def test_tuned_threshold_matches_brute_force():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 300)
    s = np.round(rng.random(300) * 0.6 + 0.3 * y, 2)  # ties on purpose
    t = tune_threshold(s, y)
    best = max(weighted_f1(y, s >= c) for c in np.r_[np.unique(s), 2.0])
    assert weighted_f1(y, s >= t) == pytest.approx(best)


def test_threshold_comes_from_validation_only():
    val = EventScores(np.array([0.1, 0.2, 0.7, 0.9]), np.array([0, 0, 1, 1]))
    test = EventScores(np.array([0.3, 0.4, 0.5, 0.6]), np.array([0, 1, 0, 1]))
    res = evaluate_events({"S-pred": val}, {"S-pred": test})["S-pred"]
    assert res.threshold == pytest.approx(0.45)
    assert tune_threshold(test.scores, test.labels) == pytest.approx(0.55)  # what test would pick
    assert res == evaluate(test.scores, test.labels, res.threshold)
    # 0.45 on test: predictions [0, 0, 1, 1] -> weighted F1 0.5, balanced accuracy 0.5.
    assert res.f1_weighted == pytest.approx(0.5) and res.balanced_accuracy == pytest.approx(0.5)
    assert (res.n_pos, res.n_neg) == (2, 2)
    fixed = evaluate_events({}, {"S/H": test}, fixed_thresholds=ORIGINAL_VAP_FIXED)["S/H"]
    assert fixed.threshold == 0.5 and not fixed.tuned
    assert evaluate_events({}, {"BC-pred": test}) == {}  # nothing to tune on: left out


def test_event_table_markdown():
    table = EventTable(title="synthetic test split")
    table.add(
        "audio+face",
        {
            "S/H": EventResult(0.912, 0.9, 0.45, 10, 12),
            "S-pred": EventResult(0.8, 0.75, 0.5, 3, 4, tuned=False),
        },
    )
    table.add("va only", {"S/H": EventResult(0.7, 0.65, 0.5, 10, 12)})
    md = table.to_markdown()
    assert md.startswith("### synthetic test split")
    assert "| model | S/H | S/L | S-pred | BC-pred | Shift-ov | Interrupt |" in md
    assert "| audio+face | 0.912 | - | 0.800 | - | - | - |" in md
    assert "| audio+face | 0.450 | - | 0.500* | - | - | - |" in md
    assert "| va only | 10 / 12 | - | - | - | - | - |" in md
    assert "**Balanced accuracy (test)**" in md
    assert table.to_dict()["va only"]["S/H"]["f1_weighted"] == 0.7


def test_bad_input():
    with pytest.raises(ValueError):
        tune_threshold([], [])
    with pytest.raises(ValueError):
        tune_threshold([0.1, 0.2], [0, 2])
    with pytest.raises(ValueError):
        evaluate([0.1], [0, 1], 0.5)
