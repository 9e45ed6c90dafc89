"""Causal interaction statistics."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.env.interaction import (
    COLUMNS,
    InteractionConfig,
    InteractionTracker,
    interaction_stats,
)

HZ = 50


def _va(*spans, n=None):
    """``spans``: (speaker, start_s, end_s)."""
    n = n or int(max(e for _, _, e in spans) * HZ) + 1
    va = np.zeros((n, 2), np.float32)
    for spk, s, e in spans:
        va[int(s * HZ):int(e * HZ), spk] = 1
    return va


def test_tracker_matches_batch_and_is_causal():
    rng = np.random.default_rng(0)
    va = (rng.random((1500, 2)) < 0.3).astype(np.float32)
    full = interaction_stats(va)
    prefix = interaction_stats(va[:700])
    np.testing.assert_array_equal(full[:700], prefix)  # nothing after t changes row t
    tracker = InteractionTracker()
    np.testing.assert_array_equal(np.array([tracker.update(v) for v in va]), full)
    assert full.shape == (1500, len(COLUMNS))


def test_speaking_share_and_mutual_silence():
    va = _va((0, 0.0, 3.0), (1, 4.0, 5.0), n=6 * HZ)
    s = interaction_stats(va)
    assert s[0, 0] == 1.0 and s[0, 1] == 0.0
    assert s[-1, 0] == pytest.approx(0.75) and s[-1, 1] == pytest.approx(0.25)
    # Silence 3.0 .. 4.0 s: grows to 1 s, then 0 while B speaks.
    assert s[int(4.0 * HZ) - 1, 4] == pytest.approx(1.0)
    assert s[int(4.5 * HZ), 4] == 0.0
    assert s[-1, 4] == pytest.approx(1.0)


def test_floor_acquisitions_ignore_short_backchannels():
    # A takes the floor; B says "mm-hm" (0.3 s) inside; then B takes the floor properly.
    va = _va((0, 0.0, 4.0), (1, 1.0, 1.3), (1, 5.0, 8.0), n=10 * HZ)
    s = interaction_stats(va)
    minutes = 10.0 / 60  # the divisor: elapsed time, at least 10 s
    assert s[-1, 2] == pytest.approx(1 / minutes)
    assert s[-1, 3] == pytest.approx(1 / minutes)


def test_overlaps_per_minute_and_window():
    va = _va((0, 0.0, 2.0), (1, 1.5, 3.0), (0, 2.8, 4.0), n=20 * HZ)
    s = interaction_stats(va)
    assert s[-1, 5] == pytest.approx(2 / (20 / 60))
    short = interaction_stats(va, InteractionConfig(window_s=5.0, min_rate_s=1.0))
    assert short[-1, 5] == 0.0  # both overlaps left the 5 s window
    assert short[-1, 0] == 0.5 and short[-1, 1] == 0.5  # nobody spoke in the window
