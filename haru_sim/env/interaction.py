"""Causal interaction statistics of the conversation, one row per voice-activity frame.

:class:`InteractionTracker` is fed one frame of (perceived) voice activity at a time and reads
nothing else, so a statistic at frame ``t`` depends only on frames ``<= t``.
:func:`interaction_stats` runs it over a whole array (the environment does this at reset when the
perceived voice activity is known in advance). Columns, in :data:`COLUMNS` order:

- ``speaking_share_A``, ``speaking_share_B``: each person's share of the speech frames in the
  last ``window_s`` (60 s, like ``ScoringConfig.dominance_window_s``); 0.5 / 0.5 before anyone
  has spoken in the window. Overlapping speech counts for both.
- ``floor_acquisitions_per_min_A`` / ``_B``: how often each person took the floor in the last
  ``window_s``, per minute. A causal floor: a person takes it once they have spoken alone for
  ``floor_take_s`` (0.5 s) while someone else (or nobody) held it, so a short backchannel does
  not take it. The rate divides by the elapsed time in the window, at least ``min_rate_s``
  (10 s) so the first seconds do not produce huge rates.
- ``current_mutual_silence_s``: seconds since both fell silent (0 while anyone speaks; before
  the first speech: time since the start).
- ``overlaps_per_min``: onsets of overlapping speech (both active where they were not in the
  previous frame) in the last ``window_s``, per minute, with the same divisor.

Voice activity counts as active where it is ``>= 0.5`` (a perceived probability is thresholded).

**History.** An episode's window rarely starts at the dialogue's start. Both the tracker
(:meth:`InteractionTracker.prime`) and :func:`interaction_stats` (``history=``) take the
frames before the first one, so the statistics at the window's first frame are those of the
whole conversation so far (a 60 s share, the floor holder, a silence that began before the
window), as the scorer's ``GroundTruth(history=)`` counts opportunities. The environment
passes the recording's voice activity before the window (:func:`history_frames`): nothing
was perceived before the episode began.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haru_sim.dialogue.model import Dialogue, segments_to_frames
from haru_sim.mediation.contract import INTERACTION_BLOCK, NEUTRAL_STATS

#: The statistics' names: the first columns of the contract's interaction block.
COLUMNS: tuple[str, ...] = INTERACTION_BLOCK.columns[:len(NEUTRAL_STATS)]


@dataclass(frozen=True)
class InteractionConfig:
    frame_rate: float = 50.0
    window_s: float = 60.0
    floor_take_s: float = 0.5
    min_rate_s: float = 10.0


class InteractionTracker:
    """Running statistics over a stream of voice-activity frames (see the module docstring)."""

    def __init__(self, config: InteractionConfig | None = None):
        self.config = config or InteractionConfig()
        c = self.config
        self._window = max(1, int(round(c.window_s * c.frame_rate)))
        self._take = max(1, int(round(c.floor_take_s * c.frame_rate)))
        self.reset()

    def reset(self) -> None:
        w = self._window
        # Ring buffers of the last `window` frames (plain lists: a frame at a time, numpy
        # scalar indexing would cost more than the arithmetic): speech of A and B,
        # acquisitions of A and B, overlaps.
        self._speech_a, self._speech_b = [0] * w, [0] * w
        self._acq_a, self._acq_b = [0] * w, [0] * w
        self._ovl = [0] * w
        self._sums = [0, 0, 0, 0, 0]  # speech A, B, acq A, B, overlaps
        self._t = 0
        self._run = [0, 0]  # frames each person has spoken alone in a row
        self._holder = -1
        self._silence = 0
        self._both_prev = False

    def prime(self, history: np.ndarray | None) -> None:
        """Reset, then take ``history`` ``(h, 2)`` (activity or probabilities) as the frames
        already seen: the state :meth:`add` would reach over them, set with array operations
        (a dialogue's minutes before the window cost a few array passes, not a loop)."""
        self.reset()
        if history is None or len(history) == 0:
            return
        act = _active(history)
        h, w = len(act), self._window
        speech = act.astype(np.int64)
        acq, ovl, holder = _acquisitions(act, self._take)
        last = slice(max(0, h - w), h)
        slots = np.arange(last.start, h) % w  # where add() put each of the last w frames

        def ring(col: np.ndarray) -> list[int]:
            buf = np.zeros(w, np.int64)
            buf[slots] = col[last]
            return buf.tolist()

        self._speech_a, self._speech_b = ring(speech[:, 0]), ring(speech[:, 1])
        self._acq_a, self._acq_b, self._ovl = ring(acq[:, 0]), ring(acq[:, 1]), ring(ovl)
        self._sums = [int(speech[last, 0].sum()), int(speech[last, 1].sum()),
                      int(acq[last, 0].sum()), int(acq[last, 1].sum()), int(ovl[last].sum())]
        self._t = h
        alone = act & ~act[:, ::-1]
        self._run = [int(_run_lengths(alone[:, 0])[-1]), int(_run_lengths(alone[:, 1])[-1])]
        self._holder = holder
        self._silence = int(_run_lengths(~act.any(axis=1))[-1])
        self._both_prev = bool(act[-1, 0] and act[-1, 1])

    def update(self, va_frame) -> np.ndarray:
        """Add one frame (``(2,)`` activity or probabilities); return the ``(6,)`` row."""
        self.add(int(va_frame[0] >= 0.5), int(va_frame[1] >= 0.5))
        return self.row()

    def add(self, a: int, b: int) -> None:
        """Add one frame of activity (``a``, ``b``: 0 or 1) without computing the row."""
        i = self._t % self._window
        s = self._sums
        # Drop the frame leaving the window from the running sums.
        if self._t >= self._window:
            s[0] -= self._speech_a[i]
            s[1] -= self._speech_b[i]
            s[2] -= self._acq_a[i]
            s[3] -= self._acq_b[i]
            s[4] -= self._ovl[i]
        both = bool(a and b)
        acq = [0, 0]
        run = self._run
        for k, active, other in ((0, a, b), (1, b, a)):
            run[k] = run[k] + 1 if (active and not other) else 0
            if run[k] >= self._take and self._holder != k:
                self._holder = k
                acq[k] = 1
        ovl = int(both and not self._both_prev)
        self._both_prev = both
        self._speech_a[i], self._speech_b[i] = a, b
        self._acq_a[i], self._acq_b[i] = acq
        self._ovl[i] = ovl
        s[0] += a
        s[1] += b
        s[2] += acq[0]
        s[3] += acq[1]
        s[4] += ovl
        self._silence = 0 if (a or b) else self._silence + 1
        self._t += 1

    def row(self) -> np.ndarray:
        """The ``(6,)`` statistics after the frames added so far."""
        c, s = self.config, self._sums
        spoken = s[0] + s[1]
        share = (s[0] / spoken, s[1] / spoken) if spoken else (0.5, 0.5)
        elapsed_min = max(min(self._t, self._window) / c.frame_rate, c.min_rate_s) / 60.0
        return np.array([share[0], share[1], s[2] / elapsed_min, s[3] / elapsed_min,
                         self._silence / c.frame_rate, s[4] / elapsed_min], dtype=np.float32)


def interaction_stats(va: np.ndarray, config: InteractionConfig | None = None, *,
                      history: np.ndarray | None = None) -> np.ndarray:
    """``(n, 6)`` float32: the rows :class:`InteractionTracker` gives over ``va`` ``(n, 2)``
    (after :meth:`~InteractionTracker.prime` with ``history`` ``(h, 2)``, the frames before
    ``va``), computed with array operations (the environment calls this at every reset)."""
    c = config or InteractionConfig()
    w = max(1, int(round(c.window_s * c.frame_rate)))
    take = max(1, int(round(c.floor_take_s * c.frame_rate)))
    n = len(va)
    out = np.zeros((n, len(COLUMNS)), dtype=np.float32)
    if n == 0:
        return out
    past = np.zeros((0, 2), bool) if history is None or len(history) == 0 else _active(history)
    h = len(past)
    act = np.concatenate([past, _active(va)]) if h else _active(va)
    acq = _acquisitions(act, take)[0]
    both = act[:, 0] & act[:, 1]
    ovl = both & ~np.concatenate([[False], both[:-1]])

    def windowed(x: np.ndarray) -> np.ndarray:
        csum = np.cumsum(x, axis=0)
        lagged = np.zeros_like(csum)
        lagged[w:] = csum[:-w]
        return (csum - lagged)[h:]

    speech = windowed(act.astype(np.int64))
    spoken = speech.sum(axis=1)
    safe = np.maximum(spoken, 1)
    out[:, 0] = np.where(spoken > 0, speech[:, 0] / safe, 0.5)
    out[:, 1] = np.where(spoken > 0, speech[:, 1] / safe, 0.5)
    seen = np.arange(h + 1, h + n + 1)
    elapsed_min = np.maximum(np.minimum(seen, w) / c.frame_rate, c.min_rate_s) / 60
    acq_w = windowed(acq)
    out[:, 2] = acq_w[:, 0] / elapsed_min
    out[:, 3] = acq_w[:, 1] / elapsed_min
    out[:, 4] = _run_lengths(~act.any(axis=1))[h:] / c.frame_rate
    out[:, 5] = windowed(ovl.astype(np.int64)) / elapsed_min
    return out


def history_frames(dialogue: Dialogue, start_s: float, frame_rate: float) -> np.ndarray:
    """``(h, 2)`` float32: the recording's voice activity before ``start_s`` at
    ``frame_rate`` (the frames of ``dialogue.window(0, start_s).va_frames(frame_rate)``,
    without windowing the rest of the dialogue)."""
    h = max(0, int(round(start_s * frame_rate)))
    if h == 0:
        return np.zeros((0, 2), np.float32)
    return np.stack([segments_to_frames(seg, h, frame_rate) for seg in dialogue.va],
                    axis=1).astype(np.float32)


def _active(va: np.ndarray) -> np.ndarray:
    va = np.asarray(va)
    if va.ndim != 2 or va.shape[1] != 2:
        raise ValueError(f"voice activity must be (n, 2), got {va.shape}")
    return va >= 0.5


def _acquisitions(act: np.ndarray, take: int) -> tuple[np.ndarray, np.ndarray, int]:
    """``(acquisitions (n, 2) int64, overlap onsets (n,) bool, the floor holder after the last
    frame (-1: nobody yet))`` of the activity ``act`` (the tracker's floor rule)."""
    n = len(act)
    alone = act & ~act[:, ::-1]
    # The holder changes only where a solo run reaches `take` frames, so a short sequential
    # pass over those candidate frames is enough.
    acq = np.zeros((n, 2), dtype=np.int64)
    candidates = []
    for k in (0, 1):
        run = _run_lengths(alone[:, k])
        candidates += [(int(t), k) for t in np.flatnonzero(run == take)]
    holder = -1
    for t, k in sorted(candidates):
        if holder != k:
            holder = k
            acq[t, k] = 1
    both = act[:, 0] & act[:, 1]
    ovl = both & ~np.concatenate([[False], both[:-1]]) if n else both
    return acq, ovl, holder


def _run_lengths(x: np.ndarray) -> np.ndarray:
    """Length of the run of True ending at each frame (0 where False)."""
    x = np.asarray(x, dtype=bool)
    idx = np.arange(1, len(x) + 1)
    last_false = np.maximum.accumulate(np.where(x, 0, idx))
    return idx - last_false
