"""Streaming video encoding: frames go to the encoder one at a time, never held in memory.

MP4 is H.264 (``libx264``, yuv420p) through the ffmpeg binary that ``imageio-ffmpeg`` ships, so
it plays in a browser; ``.webm`` is VP9. Frame sizes must be even (yuv420p).
"""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import numpy as np

from haru_sim.errors import ConfigError

_CODECS = {".mp4": ("libx264", "yuv420p"), ".webm": ("libvpx-vp9", "yuv420p")}


class VideoWriter:
    """``with VideoWriter("out.mp4", fps=25, size=(640, 360)) as w: w.write(frame)``."""

    def __init__(self, path: str | Path, *, fps: float, size: tuple[int, int], quality: int = 7):
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in _CODECS:
            raise ConfigError(f"{self.path}: unsupported video type {suffix!r}; use .mp4 or .webm")
        width, height = size
        if width % 2 or height % 2:
            raise ConfigError(f"video size must be even, got {width}x{height}")
        self.size = (int(width), int(height))
        self.fps = fps
        self.frames = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        codec, pix_fmt = _CODECS[suffix]
        self._gen = imageio_ffmpeg.write_frames(
            str(self.path), self.size, fps=fps, codec=codec, pix_fmt_out=pix_fmt,
            quality=quality, macro_block_size=2, ffmpeg_log_level="error",
        )
        self._gen.send(None)

    def write(self, frame: np.ndarray) -> None:
        if frame.shape != (self.size[1], self.size[0], 3) or frame.dtype != np.uint8:
            raise ValueError(
                f"frame must be uint8 {self.size[1]}x{self.size[0]}x3, got {frame.dtype} {frame.shape}"
            )
        self._gen.send(np.ascontiguousarray(frame))
        self.frames += 1

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
            self._gen = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
