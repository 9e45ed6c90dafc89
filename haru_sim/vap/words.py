"""Words as a causal MM-VAP input: what a speech recogniser would have delivered by frame ``t``.

A word is **known** at model frame ``t`` (which ends at ``(t+1)/frame_hz`` seconds) when it has
ended and a recognition delay has passed: ``end + delay_s <= (t+1) / frame_hz``. Everything this
module computes for frame ``t`` reads known words only, so a model fed with it stays causal: a
word that ends after ``(t+1)/frame_hz - delay_s`` cannot change any output up to ``t``.

Per frame and speaker the input is small on purpose (Switchboard has about 100 hours of words,
too little for a language model, and the branch must stay cheap on a CPU):

* ``word_ids (T, 2, 2)`` int64: hashed buckets of that speaker's last and second-to-last known
  words (0 = none). The hash (CRC-32 of the lower-cased token, into ``buckets - 1`` buckets) needs
  no vocabulary file and is the same on every machine; the words that carry turn-taking cues
  are the frequent ones (filled pauses "uh"/"um" before a continuation, "yeah"/"uh-huh"
  backchannels, "you know", question-final words), and at 1024 buckets those rarely collide.
* ``word_feats (T, 2, WORD_FEATURES)`` float32: ``has_word`` (a word is known), the time since
  the last known word ended (``min(dt, 5) / 5`` and ``log1p(dt) / log1p(5)``: its end is the
  recogniser's evidence of a pause), the last known word's duration (``min(d, 1)``: turn-final
  lengthening), and the number of that speaker's known words that ended in the last 3 s
  (``/ 8``, capped at 2: speech rate).

Tokens: those :class:`haru_sim.dialogue.switchboard.SpeechPolicy` counts as speech (words,
partial words, ``[laughter]``), the same tokens the voice activity is made of; ``[noise]`` and
``[vocalized-noise]`` are left out, as a recogniser would not transcribe them.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from haru_sim.dialogue.model import Word
from haru_sim.dialogue.switchboard import DEFAULT_POLICY, SpeechPolicy

__all__ = ["WORD_FEATURES", "WORD_HISTORY", "RECENT_SECONDS", "word_bucket", "WordTrack",
           "word_track", "word_inputs", "known_from_frame"]

#: Columns of ``word_feats``.
WORD_FEATURES = 5
#: Known words per speaker whose identity is read (the last and the one before it).
WORD_HISTORY = 2
#: Window of the speech-rate feature, seconds.
RECENT_SECONDS = 3.0
_MAX_GAP = 5.0


def word_bucket(token: str, buckets: int) -> int:
    """Bucket ``1 .. buckets - 1`` of ``token`` (0 is reserved for "no word")."""
    return 1 + zlib.crc32(token.lower().encode("utf-8")) % (buckets - 1)


def known_from_frame(end: np.ndarray, delay_s: float, frame_hz: float) -> np.ndarray:
    """First frame ``t`` at which words ending at ``end`` are known:
    the smallest ``t >= 0`` with ``end + delay_s <= (t + 1) / frame_hz``."""
    t = np.ceil((np.asarray(end, np.float64) + delay_s) * frame_hz - 1e-9).astype(np.int64) - 1
    return np.maximum(t, 0)


@dataclass(frozen=True)
class WordTrack:
    """One speaker's words, sorted by the frame they become known (``known``), with their
    bucket ids, end times and durations (seconds)."""

    known: np.ndarray  # (n,) int64, non-decreasing
    ids: np.ndarray  # (n,) int64 in 1 .. buckets - 1
    ends: np.ndarray  # (n,) float64, non-decreasing
    durations: np.ndarray  # (n,) float64


def word_track(words: Sequence[Word] | Sequence[tuple], frame_hz: float, delay_s: float,
               buckets: int, policy: SpeechPolicy = DEFAULT_POLICY) -> WordTrack:
    """The :class:`WordTrack` of one speaker's ``words`` (:class:`Word` or ``(start, end,
    token)``)."""
    rows = []
    for w in words:
        s, e, tok = (w.start, w.end, w.text) if isinstance(w, Word) else w
        if e >= s and policy.is_speech(tok):
            rows.append((float(e), float(s), word_bucket(tok, buckets)))
    rows.sort()
    ends = np.asarray([r[0] for r in rows], np.float64)
    starts = np.asarray([r[1] for r in rows], np.float64)
    return WordTrack(known=known_from_frame(ends, delay_s, frame_hz),
                     ids=np.asarray([r[2] for r in rows], np.int64), ends=ends,
                     durations=ends - starts)


def _speaker_inputs(track: WordTrack, frames: np.ndarray, frame_hz: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    n = len(frames)
    ids = np.zeros((n, WORD_HISTORY), np.int64)
    feats = np.zeros((n, WORD_FEATURES), np.float32)
    if len(track.known) == 0:
        return ids, feats
    last = np.searchsorted(track.known, frames, side="right") - 1  # newest known word
    has = last >= 0
    for h in range(WORD_HISTORY):
        k = last - h
        ok = k >= 0
        ids[ok, h] = track.ids[k[ok]]
    now = (frames + 1) / frame_hz
    k = last[has]
    gap = np.clip(now[has] - track.ends[k], 0.0, _MAX_GAP)
    # Known words that ended in the last RECENT_SECONDS: ends are sorted, and every word up to
    # ``last`` is known, so they are the indices in (first ending after now - 3 s) .. last.
    first_recent = np.searchsorted(track.ends, now[has] - RECENT_SECONDS, side="right")
    recent = np.maximum(0, k + 1 - first_recent)
    feats[has, 0] = 1.0
    feats[has, 1] = gap / _MAX_GAP
    feats[has, 2] = np.log1p(gap) / math.log1p(_MAX_GAP)
    feats[has, 3] = np.minimum(track.durations[k], 1.0)
    feats[has, 4] = np.minimum(recent / 8.0, 2.0)
    return ids, feats


def word_inputs(tracks: Sequence[WordTrack], start: int, n_frames: int, frame_hz: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """``word_ids (n_frames, 2, WORD_HISTORY)`` and ``word_feats (n_frames, 2, WORD_FEATURES)``
    for frames ``start .. start + n_frames - 1`` (module docstring)."""
    frames = np.arange(start, start + n_frames, dtype=np.int64)
    per = [_speaker_inputs(t, frames, frame_hz) for t in tracks]
    return (np.stack([p[0] for p in per], axis=1), np.stack([p[1] for p in per], axis=1))
