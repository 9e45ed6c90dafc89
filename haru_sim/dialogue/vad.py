"""Voice activity from audio with the Silero VAD model shipped inside the ``silero-vad`` package
(``silero_vad.load_silero_vad()`` reads the packaged TorchScript file; nothing is downloaded).

Per channel, the model scores consecutive 512-sample windows (32 ms at 16 kHz) with its recurrent
state carried across the whole channel, the audio being read in ``chunk_s`` pieces so a long
recording never sits in memory. The probabilities are turned into segments by the same rules as
``silero_vad.get_speech_timestamps``: speech starts at a window with probability >= ``threshold``,
ends after ``min_silence_ms`` below ``threshold - 0.15``; segments shorter than ``min_speech_ms``
are dropped; each is padded by ``pad_ms`` (never into a neighbour). The result is deterministic:
inference runs in one thread under ``torch.no_grad`` with the state reset per channel.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from haru_sim.dialogue.model import AUDIO_RATE, AudioSource

WINDOW = 512  # samples per Silero window at 16 kHz


@dataclass(frozen=True)
class SileroParams:
    threshold: float = 0.5
    min_speech_ms: float = 250.0
    min_silence_ms: float = 100.0
    pad_ms: float = 30.0
    chunk_s: float = 60.0


@lru_cache(maxsize=1)
def _model():
    import silero_vad

    with warnings.catch_warnings():
        # torch >= 2.9 marks torch.jit.load deprecated; the packaged model is TorchScript.
        warnings.simplefilter("ignore", DeprecationWarning)
        return silero_vad.load_silero_vad()


def speech_probabilities(audio: AudioSource, channel: int, chunk_s: float = 60.0) -> np.ndarray:
    """Silero speech probability per 512-sample window of one channel, ``(n_windows,)``."""
    import torch

    if audio.sample_rate != AUDIO_RATE:
        raise ValueError(f"Silero VAD needs {AUDIO_RATE} Hz audio, got {audio.sample_rate}")
    model = _model()
    chunk = max(1, int(chunk_s * AUDIO_RATE) // WINDOW) * WINDOW
    n_total = int(round(audio.duration * AUDIO_RATE))
    probs: list[float] = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.no_grad():
            model.reset_states()
            for i0 in range(0, n_total, chunk):
                i1 = min(n_total, i0 + chunk)
                x = audio.read(i0 / AUDIO_RATE, i1 / AUDIO_RATE)[channel]
                n = len(x) // WINDOW * WINDOW
                if n == 0:
                    break
                t = torch.from_numpy(np.ascontiguousarray(x[:n], dtype=np.float32))
                for j in range(0, n, WINDOW):
                    probs.append(float(model(t[j:j + WINDOW], AUDIO_RATE)))
    finally:
        torch.set_num_threads(threads)
    return np.asarray(probs, dtype=np.float64)


def probabilities_to_segments(probs: np.ndarray, params: SileroParams = SileroParams(),
                              duration: float | None = None) -> np.ndarray:
    """Hysteresis, minimum lengths and padding (see module docstring): ``(n, 2)`` seconds."""
    win = WINDOW / AUDIO_RATE
    neg = max(params.threshold - 0.15, 0.01)
    min_sil = params.min_silence_ms / 1000
    segs: list[list[float]] = []
    start = temp_end = None
    for j, p in enumerate(probs):
        t = j * win
        if p >= params.threshold:
            temp_end = None
            if start is None:
                start = t
        elif start is not None and p < neg:
            if temp_end is None:
                temp_end = t
            if t + win - temp_end >= min_sil:
                segs.append([start, temp_end])
                start = temp_end = None
    if start is not None:
        segs.append([start, len(probs) * win])
    segs = [s for s in segs if s[1] - s[0] >= params.min_speech_ms / 1000]
    pad = params.pad_ms / 1000
    end_limit = len(probs) * win if duration is None else duration
    orig = [tuple(x) for x in segs]
    for k, (s0, e0) in enumerate(orig):
        lo = (orig[k - 1][1] + s0) / 2 if k else 0.0  # never pad into a neighbour
        hi = (e0 + orig[k + 1][0]) / 2 if k + 1 < len(orig) else end_limit
        segs[k] = [max(s0 - pad, lo), min(e0 + pad, hi)]
    return np.asarray(segs, np.float64).reshape(-1, 2)


def silero_segments(audio: AudioSource, channel: int, params: SileroParams = SileroParams()) -> np.ndarray:
    """One channel's speech segments, ``(n, 2)`` seconds."""
    probs = speech_probabilities(audio, channel, params.chunk_s)
    return probabilities_to_segments(probs, params, audio.duration)


def silero_va(audio: AudioSource, params: SileroParams = SileroParams()) -> tuple[np.ndarray, np.ndarray]:
    """Both speakers' segments (channel 0 = A)."""
    return silero_segments(audio, 0, params), silero_segments(audio, 1, params)
