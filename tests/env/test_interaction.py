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


@pytest.mark.parametrize("h", [0, 1, 37, 2999, 3000, 3001, 7000])
def test_history_equals_the_tracker_run_over_it(h):
    """A window's statistics with the frames before it equal the rows of one tracker run from
    the dialogue's start (batch and primed tracker alike), whatever the history's length
    against the 60 s ring (3000 frames)."""
    rng = np.random.default_rng(h)
    seq = np.repeat(rng.random((800, 2)) < 0.35, 12, axis=0).astype(np.float32)  # 0.24 s runs
    past, va = seq[:h], seq[h:h + 1500]
    whole = interaction_stats(seq[:h + 1500])
    np.testing.assert_array_equal(interaction_stats(va, history=past), whole[h:])
    tracker = InteractionTracker()
    tracker.prime(past)
    np.testing.assert_array_equal(np.array([tracker.update(v) for v in va]), whole[h:])
    if h:  # the history matters: without it the first rows differ
        assert not np.array_equal(interaction_stats(va)[:50], whole[h:h + 50])


def test_history_carries_the_share_holder_and_silence_into_the_window():
    # A spoke for 40 s before the window, then silence from 40 s; the window starts at 45 s.
    past = _va((0, 0.0, 40.0), n=45 * HZ)
    va = _va((1, 1.0, 2.0), n=3 * HZ)
    s = interaction_stats(va, history=past)
    assert s[0, 0] == 1.0 and s[0, 1] == 0.0  # A's share of the last 60 s
    assert s[0, 4] == pytest.approx(5.0 + 1 / HZ)  # the silence began 5 s before the window
    assert s[-1, 1] == pytest.approx(1.0 / 41.0)  # B's 1 s against A's 40
    without = interaction_stats(va)
    assert without[0, 0] == 0.5 and without[-1, 1] == 1.0


def test_history_frames_match_the_window_of_the_recording():
    from haru_sim.dialogue.model import Dialogue, DialogueMeta
    from haru_sim.env.interaction import history_frames

    d = Dialogue(DialogueMeta(id="h"), 20.0, (np.array([[0.31, 4.02], [9.5, 12.0]]),
                                             np.array([[3.9, 7.77], [11.0, 19.0]])))
    for start in (0.0, 0.2, 7.6, 10.0):
        np.testing.assert_array_equal(history_frames(d, start, HZ),
                                      d.window(0.0, start).va_frames(HZ))
