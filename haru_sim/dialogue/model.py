"""The data model of a two-person recording: a :class:`Dialogue`.

One clock for everything: seconds from the recording's start. Speaker A is channel 0, speaker B
is channel 1. Every resampling is explicit (``va_frames(frame_rate=...)``, ``audio.read(...)``).

Conventions
-----------
- Audio: 16 kHz mono float32 per speaker, read lazily through an :class:`AudioSource` so that a
  window of a long recording never loads the whole file.
- Voice activity: per speaker an ``(n, 2)`` float64 array of ``[start, end]`` seconds, sorted,
  non-overlapping, non-negative. Frames are derived from segments (``va_frames``): frame ``i``
  covers ``[i / rate, (i + 1) / rate)`` and is active when at least half of it is covered.
- Faces: an optional :class:`FaceStream` per speaker at 25 fps; missing frames are marked in
  ``present`` and are never silently zero.
- Cue tracks: optional per-speaker :class:`CueTrack` (mouth opening, head pose, gaze, ...), each
  at its own rate, NaN where missing.
- Events: ground-truth events planted by the synthetic generator (shift, hold, backchannel,
  interruption, long silence), empty for real recordings.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

SPEAKERS: tuple[str, str] = ("A", "B")
AUDIO_RATE = 16_000
VA_FRAME_RATE = 50
FACE_FPS = 25


class AudioSource(Protocol):
    """Per-speaker audio that can be read by window without loading the whole recording."""

    sample_rate: int
    duration: float

    def read(self, start: float = 0.0, end: float | None = None) -> np.ndarray:
        """Return ``(2, n)`` float32 samples of ``[start, end)`` seconds at ``sample_rate``."""
        ...


@dataclass
class InMemoryAudio:
    """Audio already in memory: ``samples`` is ``(2, n)`` float32 at ``sample_rate``."""

    samples: np.ndarray
    sample_rate: int = AUDIO_RATE

    def __post_init__(self) -> None:
        self.samples = np.asarray(self.samples, dtype=np.float32)
        if self.samples.ndim != 2 or self.samples.shape[0] != 2:
            raise ValueError(f"audio must be (2, n), got shape {self.samples.shape}")

    @property
    def duration(self) -> float:
        return self.samples.shape[1] / self.sample_rate

    def read(self, start: float = 0.0, end: float | None = None) -> np.ndarray:
        i0 = max(0, int(round(start * self.sample_rate)))
        i1 = self.samples.shape[1] if end is None else int(round(end * self.sample_rate))
        return self.samples[:, i0:max(i0, i1)]


@dataclass(frozen=True)
class Word:
    start: float
    end: float
    text: str


@dataclass(frozen=True)
class Event:
    """A ground-truth event: ``kind`` in {"shift", "hold", "backchannel", "interruption",
    "long_silence", "question", ...}; ``speaker`` is the one who acts (next speaker of a shift,
    the backchanneller, the interrupter), or None."""

    kind: str
    start: float
    end: float
    speaker: str | None = None


@dataclass
class CueTrack:
    """A per-speaker cue sampled at ``rate`` Hz: ``values`` is ``(n, k)`` float32, NaN where
    missing; ``columns`` names the k columns (for example ``("yaw", "pitch", "roll")``)."""

    name: str
    rate: float
    values: np.ndarray
    columns: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float32)
        if self.values.ndim == 1:
            self.values = self.values[:, None]


@dataclass
class FaceStream:
    """Per-speaker face crops at ``fps``: ``frames`` is ``(n, H, W, 3)`` uint8 RGB (or a lazily
    indexable array of that shape, such as a ``np.memmap``), ``present`` is ``(n,)`` bool: False
    where no face was found (those frames hold no meaningful pixels and must be masked, never
    read as black faces). Crops from real video come from :mod:`haru_sim.dialogue.faces`."""

    fps: float
    frames: np.ndarray
    present: np.ndarray

    def __post_init__(self) -> None:
        self.present = np.asarray(self.present, dtype=bool)
        if len(self.present) != len(self.frames):
            raise ValueError(
                f"face stream has {len(self.frames)} frames but {len(self.present)} present flags"
            )


@dataclass
class DialogueMeta:
    id: str
    language: str = "en"
    roles: tuple[str, str] = ("A", "B")
    source: str = ""
    licence: str = ""
    extra: dict = field(default_factory=dict)


def _as_segments(seg) -> np.ndarray:
    arr = np.asarray(seg, dtype=np.float64).reshape(-1, 2) if len(seg) else np.zeros((0, 2))
    return arr


def segments_to_frames(segments: np.ndarray, n_frames: int, frame_rate: float) -> np.ndarray:
    """Frames active when at least half covered by ``segments``: ``(n_frames,)`` bool."""
    cover = np.zeros(n_frames + 1, dtype=np.float64)
    for s, e in segments:
        # Exact coverage per frame via a difference array of fractional edges.
        fs, fe = s * frame_rate, e * frame_rate
        i0, i1 = int(np.floor(fs)), int(np.floor(fe))
        if i0 >= n_frames or fe <= 0:
            continue
        if i0 == i1:
            if 0 <= i0 < n_frames:
                cover[i0] += fe - fs
            continue
        if i0 >= 0:
            cover[i0] += (i0 + 1) - fs
        lo, hi = max(i0 + 1, 0), min(i1, n_frames)
        if hi > lo:
            cover[lo:hi] += 1.0
        if 0 <= i1 < n_frames:
            cover[i1] += fe - i1
    # The tolerance keeps times written at millisecond precision (RTTM, EAF) from flipping a
    # frame that is exactly half covered through float rounding.
    return cover[:n_frames] >= 0.5 - 1e-6


def frames_to_segments(frames: np.ndarray, frame_rate: float) -> np.ndarray:
    """Inverse of :func:`segments_to_frames` at frame resolution: ``(n, 2)`` seconds."""
    f = np.concatenate([[False], np.asarray(frames, dtype=bool), [False]])
    d = np.diff(f.astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return np.stack([starts, ends], axis=1).astype(np.float64) / frame_rate


@dataclass
class Dialogue:
    """A two-person recording. See the module docstring for conventions."""

    meta: DialogueMeta
    duration: float
    va: tuple[np.ndarray, np.ndarray]
    audio: AudioSource | None = None
    words: tuple[list[Word], list[Word]] = field(default_factory=lambda: ([], []))
    faces: tuple[FaceStream | None, FaceStream | None] = (None, None)
    cues: tuple[dict[str, CueTrack], dict[str, CueTrack]] = field(
        default_factory=lambda: ({}, {})
    )
    events: list[Event] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.va = (_as_segments(self.va[0]), _as_segments(self.va[1]))

    @property
    def id(self) -> str:
        return self.meta.id

    def n_frames(self, frame_rate: float = VA_FRAME_RATE) -> int:
        return int(round(self.duration * frame_rate))

    def va_frames(self, frame_rate: float = VA_FRAME_RATE) -> np.ndarray:
        """Voice activity as ``(n_frames, 2)`` float32 (0/1), column 0 = A."""
        n = self.n_frames(frame_rate)
        return np.stack(
            [segments_to_frames(s, n, frame_rate) for s in self.va], axis=1
        ).astype(np.float32)

    def window(self, start: float, end: float) -> Dialogue:
        """The part ``[start, end)`` re-timed to start at 0 (audio stays lazy)."""
        start, end = max(0.0, start), min(self.duration, end)

        def clip(seg: np.ndarray) -> np.ndarray:
            s = np.clip(seg, start, end) - start
            return s[s[:, 1] > s[:, 0]]

        audio = None if self.audio is None else _WindowedAudio(self.audio, start, end)
        words = tuple(
            [replace(w, start=w.start - start, end=w.end - start) for w in ws
             if w.end > start and w.start < end]
            for ws in self.words
        )
        events = [replace(e, start=e.start - start, end=e.end - start) for e in self.events
                  if e.end > start and e.start < end]
        return replace(
            self,
            meta=replace(self.meta, id=f"{self.meta.id}@{start:.2f}-{end:.2f}"),
            duration=end - start,
            va=(clip(self.va[0]), clip(self.va[1])),
            audio=audio,
            words=words,  # type: ignore[arg-type]
            faces=tuple(_window_faces(f, start, end) for f in self.faces),  # type: ignore[arg-type]
            cues=tuple({k: _window_cue(c, start, end) for k, c in d.items()} for d in self.cues),  # type: ignore[arg-type]
            events=events,
        )


@dataclass
class _WindowedAudio:
    source: AudioSource
    offset: float
    stop: float

    @property
    def sample_rate(self) -> int:
        return self.source.sample_rate

    @property
    def duration(self) -> float:
        return self.stop - self.offset

    def read(self, start: float = 0.0, end: float | None = None) -> np.ndarray:
        end = self.duration if end is None else min(end, self.duration)
        return self.source.read(self.offset + start, self.offset + end)


def _window_faces(f: FaceStream | None, start: float, end: float) -> FaceStream | None:
    if f is None:
        return None
    i0, i1 = int(round(start * f.fps)), int(round(end * f.fps))
    return FaceStream(fps=f.fps, frames=f.frames[i0:i1], present=f.present[i0:i1])


def _window_cue(c: CueTrack, start: float, end: float) -> CueTrack:
    i0, i1 = int(round(start * c.rate)), int(round(end * c.rate))
    return replace(c, values=c.values[i0:i1])
