"""Floor holder on hand-made voice-activity timelines with known answers (50 Hz frames)."""

from __future__ import annotations

import numpy as np

from haru_sim.mediation.floor import NOBODY, floor_holder, floor_transfers, ipus

FPS = 50


def timeline(seconds: float, a: list[tuple[float, float]], b: list[tuple[float, float]]) -> np.ndarray:
    va = np.zeros((int(seconds * FPS), 2), dtype=np.float32)
    for spk, segs in ((0, a), (1, b)):
        for s, e in segs:
            va[int(s * FPS):int(e * FPS), spk] = 1
    return va


def test_ipus():
    np.testing.assert_array_equal(ipus(np.array([0, 1, 1, 0, 1], bool)), [[1, 3], [4, 5]])


def test_nobody_before_first_speech_then_pauses_are_filled():
    va = timeline(6, a=[(1, 2), (2.6, 4)], b=[])
    h = floor_holder(va)
    assert (h[:50] == NOBODY).all()
    assert (h[50:] == 0).all()  # A keeps the floor through the pause and after


def test_shift_passes_the_floor_at_the_new_speakers_onset():
    va = timeline(8, a=[(0.5, 3)], b=[(3.2, 6)])
    h = floor_holder(va)
    assert (h[25:160] == 0).all() and (h[160:] == 1).all()
    kinds = [(t.frame, t.to, t.kind) for t in floor_transfers(va)]
    assert kinds == [(25, 0, "first"), (160, 1, "shift")]


def test_backchannel_never_takes_the_floor():
    # B says "mm-hm" (0.4 s), isolated by more than 1 s of B's silence on both sides.
    va = timeline(10, a=[(0.5, 4), (4.3, 8)], b=[(2.0, 2.4)])
    h = floor_holder(va)
    assert (h[25:] == 0).all()


def test_short_segment_that_is_not_isolated_takes_the_floor():
    # B's short "yes" is followed by more of B 0.5 s later: it starts B's turn.
    va = timeline(10, a=[(0.5, 3)], b=[(3.3, 3.7), (4.2, 7)])
    h = floor_holder(va)
    assert (h[165:] == 1).all() and (h[25:165] == 0).all()


def test_interruption_passes_the_floor_at_the_interrupters_onset():
    # B starts at 2.5 s while A speaks; A stops at 3.0 s, B goes on: B took the floor at 2.5 s.
    va = timeline(8, a=[(0.5, 3.0)], b=[(2.5, 6)])
    h = floor_holder(va)
    assert (h[125:] == 1).all() and (h[25:125] == 0).all()
    assert floor_transfers(va)[-1].kind == "overlap"


def test_failed_interruption_leaves_the_floor_with_the_speaker():
    # B starts a 1.5 s segment inside A's long IPU and stops first: A keeps the floor.
    va = timeline(10, a=[(0.5, 7)], b=[(2.0, 3.5)])
    h = floor_holder(va)
    assert (h[25:] == 0).all()
    assert len(floor_transfers(va)) == 1
