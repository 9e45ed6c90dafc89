"""Checks every loader applies to voice-activity segments before a :class:`Dialogue` is built.

A problem is reported as a :class:`~haru_sim.errors.RecordingError` that names the file and the
problem (with the speaker and the offending segment), never as a numpy traceback, and nothing is
silently repaired except what is harmless and documented here:

- segments that touch or overlap by less than ``TOUCH_TOL`` (1 ms, rounding in text formats)
  within a speaker are merged;
- annotation that runs past the end of the audio by at most ``LENGTH_TOL`` (1 s) is clipped to
  the audio's end; more than that is an error (the annotation belongs to another recording, or
  the audio is truncated).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from haru_sim.errors import RecordingError

LENGTH_TOL = 1.0
TOUCH_TOL = 1e-3


def check_segments(
    segments: Sequence | np.ndarray,
    path: str | Path | None,
    speaker: str,
    *,
    sort: bool = False,
) -> np.ndarray:
    """Validate one speaker's ``[start, end]`` seconds and return them as ``(n, 2)`` float64.

    Errors: non-finite, negative, ``end <= start``, out of order, overlapping within the speaker.
    ``sort=True`` sorts by start first (for formats whose order carries no meaning, such as RTTM
    lines); overlaps are still errors then.
    """
    try:
        arr = np.asarray(segments, dtype=np.float64)
        arr = arr.reshape(-1, 2) if arr.size else np.zeros((0, 2))
    except (TypeError, ValueError) as e:
        raise RecordingError(path, f"speaker {speaker}: segments are not [start, end] pairs ({e})") from None
    if len(arr) == 0:
        return arr
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise RecordingError(path, f"speaker {speaker}: segment {_fmt(arr[bad][0])} is not a finite number")
    neg = (arr < 0).any(axis=1)
    if neg.any():
        raise RecordingError(path, f"speaker {speaker}: segment {_fmt(arr[neg][0])} has a negative time")
    empty = arr[:, 1] <= arr[:, 0]
    if empty.any():
        raise RecordingError(path, f"speaker {speaker}: segment {_fmt(arr[empty][0])} ends at or before its start")
    if sort:
        arr = arr[np.argsort(arr[:, 0], kind="stable")]
    back = np.flatnonzero(arr[1:, 0] < arr[:-1, 0])
    if len(back):
        i = back[0]
        raise RecordingError(
            path, f"speaker {speaker}: segments out of order: {_fmt(arr[i + 1])} comes after {_fmt(arr[i])}"
        )
    over = np.flatnonzero(arr[1:, 0] < arr[:-1, 1] - TOUCH_TOL)
    if len(over):
        i = over[0]
        raise RecordingError(
            path, f"speaker {speaker}: segments overlap: {_fmt(arr[i])} and {_fmt(arr[i + 1])}"
        )
    return merge_touching(arr)


def merge_touching(arr: np.ndarray, gap: float = TOUCH_TOL) -> np.ndarray:
    """Merge sorted segments whose gap is below ``gap`` seconds (``gap=0.18`` builds IPUs)."""
    if len(arr) < 2:
        return np.asarray(arr, dtype=np.float64).reshape(-1, 2)
    out = [list(arr[0])]
    for s, e in arr[1:]:
        if s - out[-1][1] < gap:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    return np.asarray(out, dtype=np.float64)


def fit_to_duration(
    va: tuple[np.ndarray, np.ndarray], duration: float, path: str | Path | None, what: str = "annotation"
) -> tuple[np.ndarray, np.ndarray]:
    """Clip segments to ``duration`` (the audio's); error when they run past it by > 1 s."""
    last = max((float(s[-1, 1]) for s in va if len(s)), default=0.0)
    if last > duration + LENGTH_TOL:
        raise RecordingError(
            path,
            f"{what} runs to {last:.3f} s but the audio lasts {duration:.3f} s "
            f"(more than {LENGTH_TOL:g} s apart: lengths disagree)",
        )
    out = []
    for s in va:
        s = s.copy()
        s[:, 1] = np.minimum(s[:, 1], duration)
        out.append(s[s[:, 1] > s[:, 0]])
    return out[0], out[1]


def annotation_end(va: tuple[np.ndarray, np.ndarray]) -> float:
    return max((float(s[-1, 1]) for s in va if len(s)), default=0.0)


def _fmt(seg: np.ndarray) -> str:
    return f"[{seg[0]:.3f}, {seg[1]:.3f}]"
