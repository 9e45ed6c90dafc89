"""Face crops from a video: OpenCV's Haar cascade (shipped inside opencv, no download), a simple
tracker, resampling to 25 fps, fixed-size square crops.

Conventions and choices
-----------------------
- Output: a :class:`FaceStream` at ``fps`` (25) with ``frames`` ``(n, size, size, 3)`` uint8
  **RGB** (the same representation as the synthetic corpus's rendered crops) and ``present``
  ``(n,)`` bool. Frames with no face are ``present=False`` and hold zeros that mean nothing.
- Resampling: output frame ``k`` (time ``k / fps``) shows the video frame on screen at that
  time, ``floor(k * video_fps / fps)`` (sample and hold); detection runs once on each frame used. The video is read
  frame by frame with ``cv2.VideoCapture``; only the small crops are kept.
- Detection runs on a grayscale copy scaled to ``detect_width`` pixels wide (speed).
- Tracking: the first face (or the first after ``reacquire`` missing frames) is the largest;
  after that the detection nearest the track's centre is kept, unless it is more than
  ``max_jump`` face sizes away (then that frame is missing: a different person, or a false
  detection). The box (centre and side) is smoothed with an exponential moving average
  (``smooth`` = weight of the past). The crop is the smoothed square scaled by ``margin``,
  zero-padded where it leaves the picture.
- ``duration`` (the recording's, in seconds): the stream gets exactly ``round(duration * fps)``
  frames; a video more than 1 s shorter or longer is an error (lengths disagree), a video a
  little shorter gives missing frames at the end.
- Memory: crops are kept, not frames: ``size**2 * 3`` bytes per frame (12 KB at 64 px, about
  1.1 GB per speaker-hour at 25 fps). With ``memmap=PATH`` (and ``duration`` given) they go to
  a ``.npy`` file opened as a memory map instead, and ``frames`` is that memory map.
- ``detector``: any callable ``gray_image -> [(x, y, w, h), ...]`` (pixels of that image)
  replaces the Haar cascade (tests, or a better detector).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from haru_sim.dialogue.model import FACE_FPS, FaceStream
from haru_sim.dialogue.validate import LENGTH_TOL
from haru_sim.errors import RecordingError

Box = tuple[float, float, float, float]
Detector = Callable[[np.ndarray], Sequence[Box]]


class HaarDetector:
    """``haarcascade_frontalface_default.xml`` from ``cv2.data``."""

    def __init__(self, scale_factor: float = 1.1, min_neighbors: int = 5, min_size: int = 24):
        path = cv2.data.haarcascades + "haarcascade_frontalface_default.xml"
        self.cascade = cv2.CascadeClassifier(path)
        if self.cascade.empty():
            raise RecordingError(path, "OpenCV's Haar face cascade could not be loaded")
        self.kw = dict(scaleFactor=scale_factor, minNeighbors=min_neighbors, minSize=(min_size, min_size))

    def __call__(self, gray: np.ndarray) -> list[Box]:
        found = self.cascade.detectMultiScale(gray, **self.kw)
        return [tuple(map(float, b)) for b in found]


class FaceTracker:
    """Keeps one face across frames (see module docstring); ``update`` returns the smoothed
    ``(cx, cy, side)`` in image pixels, or None for a frame with no usable face."""

    def __init__(self, smooth: float = 0.5, max_jump: float = 1.0, reacquire: int = 12):
        self.smooth, self.max_jump, self.reacquire = smooth, max_jump, reacquire
        self.state: np.ndarray | None = None
        self.missing = 0

    def update(self, boxes: Sequence[Box]) -> np.ndarray | None:
        cand = [np.array([x + w / 2, y + h / 2, max(w, h)], np.float64) for x, y, w, h in boxes]
        pick = None
        if cand:
            if self.state is None or self.missing > self.reacquire:
                pick = max(cand, key=lambda c: c[2])
                self.state = None
            else:
                pick = min(cand, key=lambda c: np.hypot(*(c[:2] - self.state[:2])))
                if np.hypot(*(pick[:2] - self.state[:2])) > self.max_jump * self.state[2]:
                    pick = None
        if pick is None:
            self.missing += 1
            return None
        self.missing = 0
        self.state = pick if self.state is None else self.smooth * self.state + (1 - self.smooth) * pick
        return self.state.copy()


def crop_square(frame: np.ndarray, cx: float, cy: float, side: float, size: int) -> np.ndarray:
    """A ``side``-pixel square around ``(cx, cy)``, zero-padded outside, resized to ``size``."""
    h, w = frame.shape[:2]
    half = max(side, 2.0) / 2
    x0, y0, x1, y1 = (int(round(v)) for v in (cx - half, cy - half, cx + half, cy + half))
    pad = max(0, -x0, -y0, x1 - w, y1 - h)
    if pad:
        frame = cv2.copyMakeBorder(frame, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
        x0, y0, x1, y1 = x0 + pad, y0 + pad, x1 + pad, y1 + pad
    return cv2.resize(frame[y0:y1, x0:x1], (size, size), interpolation=cv2.INTER_AREA)


def extract_faces(
    video: str | Path,
    *,
    size: int = 64,
    fps: float = FACE_FPS,
    duration: float | None = None,
    detector: Detector | None = None,
    detect_width: int = 320,
    margin: float = 1.3,
    smooth: float = 0.5,
    max_jump: float = 1.0,
    memmap: str | Path | None = None,
) -> FaceStream:
    """Face crops of ``video`` at ``fps`` (see the module docstring for every choice)."""
    video = Path(video)
    if not video.is_file():
        raise RecordingError(video, "video file not found")
    cap = cv2.VideoCapture(str(video))
    try:
        if not cap.isOpened():
            raise RecordingError(video, "unreadable video (OpenCV cannot open it)")
        vfps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if not np.isfinite(vfps) or vfps <= 0:
            raise RecordingError(video, f"video reports no usable frame rate ({vfps})")
        declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        detector = detector or HaarDetector()
        tracker = FaceTracker(smooth=smooth, max_jump=max_jump)
        n_out = None if duration is None else int(round(duration * fps))
        store = None  # known length: crops go straight into their final array (or memory map)
        if memmap is not None:
            if n_out is None:
                raise ValueError("extract_faces(memmap=...) needs duration= to size the file")
            store = np.lib.format.open_memmap(Path(memmap), mode="w+", dtype=np.uint8, shape=(n_out, size, size, 3))
        elif n_out is not None:
            store = np.zeros((n_out, size, size, 3), np.uint8)
        crops: list[np.ndarray] = []
        present: list[bool] = []
        i = -1  # index of the last video frame read
        frame = crop = None
        k, detected = 0, -1
        while n_out is None or k < n_out:
            want = int(np.floor(k * vfps / fps + 1e-9))
            while i < want:
                ok, frame = cap.read()
                if not ok:
                    frame = None
                    break
                i += 1
            if frame is None:
                break
            if i != detected:  # a frame shown twice (video slower than fps) is detected once
                box, crop, detected = _detect(frame, detector, tracker, detect_width), None, i
                if box is not None:
                    rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
                    crop = crop_square(rgb, box[0], box[1], box[2] * margin, size)
            if store is not None:
                store[k] = 0 if crop is None else crop
            else:
                crops.append(np.zeros((size, size, 3), np.uint8) if crop is None else crop)
            present.append(crop is not None)
            k += 1
    finally:
        cap.release()
    if i < 0:
        raise RecordingError(video, "unreadable video (no frame could be decoded)")
    if duration is not None:
        # Stopped early: the decoded length counts; ran to the end: the container's frame count.
        video_len = (i + 1) / vfps if k < n_out else max(declared, i + 1) / vfps
        if abs(video_len - duration) > LENGTH_TOL:
            raise RecordingError(
                video, f"lengths disagree: the video lasts {video_len:.2f} s, the recording {duration:.2f} s"
            )
        while len(present) < n_out:  # a little shorter: the tail is missing, not black faces
            if store is None:
                crops.append(np.zeros((size, size, 3), np.uint8))
            else:
                store[len(present)] = 0
            present.append(False)
    if isinstance(store, np.memmap):
        store.flush()
    if store is not None:
        frames = store
    else:
        frames = np.stack(crops) if crops else np.zeros((0, size, size, 3), np.uint8)
    return FaceStream(fps=fps, frames=frames, present=np.array(present, bool))


def _detect(frame: np.ndarray, detector: Detector, tracker: FaceTracker, width: int) -> np.ndarray | None:
    gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    s = min(1.0, width / gray.shape[1])
    small = cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1 else gray
    boxes = [(x / s, y / s, w / s, h / s) for x, y, w, h in detector(small)]
    return tracker.update(boxes)
