"""Every scoring metric on hand-made timelines with known answers (20 Hz frames)."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.mediation.scoring import (
    EpisodeTimeline,
    Intervention,
    expected_gaze,
    opportunities,
    score_episode,
)

RATE = 20


def va_of(seconds, a, b):
    va = np.zeros((int(seconds * RATE), 2))
    for spk, segs in ((0, a), (1, b)):
        for s, e in segs:
            va[int(round(s * RATE)):int(round(e * RATE)), spk] = 1
    return va


def gaze_of(n, changes):
    """``changes``: [(time, who)], piecewise constant from each time on."""
    g = np.full(n, -1, dtype=np.int8)
    for t, who in changes:
        g[int(round(t * RATE)):] = who
    return g


SHIFT = va_of(8, a=[(0.5, 3.0)], b=[(3.5, 6.0)])


def test_expected_gaze_includes_the_next_speaker_in_the_anticipation_window():
    ok = expected_gaze(SHIFT, RATE)
    # A holds from 0.5 s; the window opens 0.5 s before A's speech ends (2.5 s) until B's onset.
    assert ok[10:70, 0].all() and not ok[70:, 0].any()
    assert ok[50:, 1].all() and not ok[:50, 1].any()


def test_anticipatory_gaze_scores_perfectly_with_negative_latency():
    s = score_episode(EpisodeTimeline(SHIFT, gaze_of(160, [(0, 0), (3.2, 1)]), frame_rate=RATE))
    assert s.gaze_correctness == pytest.approx(1.0)
    assert s.shifts == 1
    assert s.shift_latency_median_s == pytest.approx(-0.3)
    assert s.shift_within_quick == pytest.approx(1.0)
    assert s.false_gaze_shifts_per_min == 0.0


def test_gaze_that_never_moves_misses_the_shift():
    s = score_episode(EpisodeTimeline(SHIFT, gaze_of(160, [(0, 0)]), frame_rate=RATE))
    assert s.gaze_correctness == pytest.approx(60 / 150)
    assert s.shift_latency_median_s is None
    assert s.shift_within_quick == 0.0
    assert s.shift_latencies_s == [None]


def test_false_gaze_shift_and_late_arrival():
    gaze = gaze_of(160, [(0, 0), (1.0, 1), (1.5, 0), (3.6, 1)])
    s = score_episode(EpisodeTimeline(SHIFT, gaze, frame_rate=RATE))
    # The glance at B at 1.0 s is false (B takes the floor only at 3.5 s, more than 2 s later).
    assert s.false_gaze_shifts_per_min == pytest.approx(1 / (8 / 60))
    # The first touch on B inside the anticipation window counts: 3.6 s - 3.5 s.
    assert s.shift_latency_median_s == pytest.approx(0.1)
    assert s.shift_within_quick == 1.0
    # Frames 1.0-1.5 s (10 frames) were on B while A held the floor: wrong.
    assert s.gaze_correctness == pytest.approx((150 - 10 - 2) / 150)


def test_glance_shortly_before_a_shift_is_not_false():
    gaze = gaze_of(160, [(0, 0), (1.6, 1), (1.9, 0), (3.5, 1)])
    s = score_episode(EpisodeTimeline(SHIFT, gaze, frame_rate=RATE))
    assert s.false_gaze_shifts_per_min == 0.0  # B took the floor within 2 s of 1.6 s


SILENCE = va_of(10, a=[(0.5, 3.0)], b=[(6.0, 8.0)])


def test_opportunity_from_a_long_mutual_silence_addresses_the_quieter_person():
    opps = opportunities(SILENCE, RATE)
    assert [(o.start, o.end, o.kind, o.addressee) for o in opps] == [(3.0, 6.0, "long_silence", 1)]


def test_interventions_appropriate_inappropriate_collision_and_misaddressed():
    ivs = [Intervention(1.0, 1),   # A is speaking: inappropriate
           Intervention(3.5, 1),   # in the long silence, to the quieter B: appropriate
           Intervention(4.6, 0),   # in the silence but to A: neither
           Intervention(5.5, 1)]   # B starts at 6.0 while the robot speaks: a collision
    s = score_episode(EpisodeTimeline(SILENCE, gaze_of(200, [(0, 0)]), ivs, frame_rate=RATE))
    assert s.interventions == 4
    assert s.inappropriate == 2 and s.collisions == 1
    assert s.inappropriate_rate == pytest.approx(0.5)
    assert s.appropriate == 1
    assert s.opportunities == 1 and s.missed_opportunities == 0
    assert s.mediation_recall == 1.0
    assert s.intervention_latency_median_s == pytest.approx(0.5)


def test_intervention_during_a_backchannel_is_inappropriate_and_missed_opportunity():
    va = va_of(12, a=[(0.5, 4.0), (4.2, 6.0)], b=[(2.0, 2.4), (9.0, 11.0)])
    ivs = [Intervention(2.1, 1)]  # B's "mm-hm"
    s = score_episode(EpisodeTimeline(va, gaze_of(240, [(0, 0)]), ivs, frame_rate=RATE))
    assert s.inappropriate == 1 and s.collisions == 0
    # The 3 s silence 6.0-9.0 s passed with no intervention.
    assert s.opportunities == 1 and s.missed_opportunities == 1 and s.mediation_recall == 0.0


def test_dominance_opportunity_addresses_the_dominated_person():
    va = va_of(40, a=[(0.5, 20.0), (21.2, 30.0)], b=[(33.0, 36.0)])
    opps = opportunities(va, RATE)
    assert [(o.start, o.end, o.kind, o.addressee) for o in opps] == [
        (20.0, 21.2, "dominance", 1), (30.0, 33.0, "long_silence", 1)]
    ivs = [Intervention(20.2, 1)]  # ends exactly as A resumes: no collision
    s = score_episode(EpisodeTimeline(va, gaze_of(800, [(0, 0)]), ivs, frame_rate=RATE))
    assert s.appropriate == 1 and s.inappropriate == 0
    assert s.missed_opportunities == 1


def test_head_travel_per_minute_and_bad_timelines():
    s = score_episode(EpisodeTimeline(SHIFT, gaze_of(160, [(0, 0)]), frame_rate=RATE, head_travel=2.0))
    assert s.head_travel_per_min == pytest.approx(2.0 / (8 / 60))
    from haru_sim.errors import ConfigError

    with pytest.raises(ConfigError, match="gaze must be"):
        EpisodeTimeline(SHIFT, np.zeros(5), frame_rate=RATE)
    with pytest.raises(ConfigError, match="addressee"):
        EpisodeTimeline(SHIFT, gaze_of(160, []), [Intervention(1.0, 2)], frame_rate=RATE)


def test_dominance_counts_the_speech_before_the_window():
    # In the window alone A has all the speech before the 1.5 s pause: a dominance opportunity.
    window = va_of(10, a=[(0.0, 3.0), (4.5, 8.0)], b=[])
    [opp] = opportunities(window, RATE)
    assert (opp.kind, opp.addressee) == ("dominance", 1)
    # With the 50 s of the dialogue before it, in which B spoke most, nobody dominates.
    history = va_of(50, a=[(10.0, 20.0)], b=[(21.0, 49.0)])
    assert opportunities(window, RATE, history=history) == []
    # A long silence goes to the less talkative person since the dialogue's start: A here,
    # though B says nothing inside the window.
    window = va_of(10, a=[(0.0, 3.0), (6.0, 8.0)], b=[])
    [opp] = opportunities(window, RATE, history=history)
    assert (opp.start, opp.kind, opp.addressee) == (3.0, "long_silence", 0)
    assert opportunities(window, RATE)[0].addressee == 1


def test_a_silence_begun_before_the_window_is_no_opportunity():
    history = va_of(5, a=[(0.0, 4.0)], b=[])
    window = va_of(10, a=[(3.0, 8.0)], b=[])  # silent 4-8 s of the dialogue: 4 s, from before
    assert opportunities(window, RATE, history=history) == []
    # A silence that starts on the window's first frame, after speech in the history, is one.
    history = va_of(5, a=[(0.0, 5.0)], b=[])
    [opp] = opportunities(window, RATE, history=history)
    assert (opp.start, opp.end) == (0.0, 3.0)


def test_the_timeline_history_reaches_the_scorer():
    window = va_of(10, a=[(0.0, 3.0), (4.5, 8.0)], b=[])
    history = va_of(50, a=[(10.0, 20.0)], b=[(21.0, 49.0)])
    ivs = [Intervention(3.2, 1)]
    alone = score_episode(EpisodeTimeline(window, gaze_of(200, [(0, 0)]), ivs, frame_rate=RATE))
    assert (alone.opportunities, alone.appropriate) == (1, 1)
    s = score_episode(EpisodeTimeline(window, gaze_of(200, [(0, 0)]), ivs, frame_rate=RATE,
                                      history_va=history))
    assert (s.opportunities, s.appropriate) == (0, 0)


def test_a_gaze_that_never_left_the_new_holder_is_reported_apart():
    # The gaze sits on B from the start, through A's whole turn: B's shift is unmoved, not a
    # 1 s anticipation.
    s = score_episode(EpisodeTimeline(SHIFT, gaze_of(160, [(0, 1)]), frame_rate=RATE))
    assert (s.shifts, s.unmoved_shifts, s.moved_shifts) == (1, 1, 0)
    assert s.shift_latencies_s == [None]
    assert s.shift_latency_median_s is None and s.shift_within_quick is None
    assert s.unmoved_share == 1.0
    # Arriving on B inside the window is a move, however early.
    s = score_episode(EpisodeTimeline(SHIFT, gaze_of(160, [(0, 0), (2.6, 1)]), frame_rate=RATE))
    assert (s.unmoved_shifts, s.moved_shifts, s.quick_shifts) == (0, 1, 1)
    assert s.shift_latency_median_s == pytest.approx(-0.9)
    # Arriving on B during A's turn, before the window opens (a gaze that reads the future
    # well ahead), is a move too: it counts as arriving at the window's start.
    s = score_episode(EpisodeTimeline(SHIFT, gaze_of(160, [(0, 0), (1.0, 1)]), frame_rate=RATE))
    assert (s.unmoved_shifts, s.moved_shifts, s.quick_shifts) == (0, 1, 1)
    assert s.shift_latency_median_s == pytest.approx(-1.0)
    # Leaving B during the window and coming back is a move too.
    s = score_episode(EpisodeTimeline(SHIFT, gaze_of(160, [(0, 1), (2.8, 0), (3.6, 1)]),
                                      frame_rate=RATE))
    assert (s.unmoved_shifts, s.moved_shifts) == (0, 1)
    assert s.shift_latency_median_s == pytest.approx(0.1)
