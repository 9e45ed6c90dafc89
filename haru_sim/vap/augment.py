"""Training augmentation for MM-VAP: modality dropout and speaker swap; and channel
degradation of the waveform (telephone band, 8 kHz round trips, noise, reverberation, level).

Dropout and swap work on a ``MMVAPBatch`` and return a new one (inputs are not modified in
place). All randomness comes from the ``torch.Generator`` passed in, so an augmentation is
reproducible.

``degrade_channel`` / ``degrade_audio`` (with a ``ChannelAugmentConfig``) make synthetic speech
sound like the recordings a deployed model hears: each speaker's channel gets its own chain, in
this order, each step drawn with its probability from a ``numpy.random.Generator``:
reverberation (a synthetic room impulse response: Gaussian noise under an exponential decay of
a drawn RT60, the direct path kept), an 8 kHz round trip (``scipy.signal.resample_poly`` down
and back, which removes everything above 4 kHz), a telephone band-pass (300-3400 Hz, 4th-order
Butterworth), additive noise (white, pink or brown, at a drawn SNR relative to the channel's
speech RMS, so silences get a noise floor as real lines have) and a level change (clipped to
[-1, 1]). The pretrained front-ends' features are cached once per rendition (see
``haru_sim.vap.backbones.feature_cache``).

* Modality dropout is MASKING, never deletion: a dropped face stream sets that speaker's
  ``face_mask`` to False over the whole chunk (the model then reads its "no face" token); a
  dropped audio stream sets that speaker's ``audio_mask`` to False (the model substitutes a
  learned "no audio" vector; the waveform itself is left alone so silence is not confused with
  a missing microphone). Voice activity targets are never dropped.
* Speaker swap exchanges speaker A and B in EVERY per-speaker tensor at once: audio, faces, face
  masks, audio masks, voice activity, and the VAP labels (through the state permutation that
  exchanges A's and B's bits). The public MM-VAP code swapped audio and VA but left the faces
  (docs/references.md), which teaches the model that a face belongs to the wrong voice.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from haru_sim.errors import ConfigError
from haru_sim.vap.model import speaker_swap_permutation

__all__ = ["MMVAPBatch", "modality_dropout", "swap_speakers", "augment",
           "ChannelAugmentConfig", "degrade_channel", "degrade_audio", "room_impulse_response",
           "colored_noise", "rendition_rng"]


@dataclass
class MMVAPBatch:
    """One training batch. Shapes: ``audio (B, 2, n_samples)``, ``va (B, T, 2)``,
    ``faces (B, 2, T_face, ...)``, ``face_mask (B, 2, T_face)`` bool, ``audio_mask (B, 2, T)``
    bool, ``labels (B, T)`` int64 VAP states (negative = no label). Any may be None."""

    audio: Tensor | None = None
    va: Tensor | None = None
    faces: Tensor | None = None
    face_mask: Tensor | None = None
    audio_mask: Tensor | None = None
    labels: Tensor | None = None

    @property
    def batch_size(self) -> int:
        for x in (self.va, self.audio, self.faces, self.labels):
            if x is not None:
                return x.shape[0]
        raise ValueError("empty MMVAPBatch")

    def n_frames(self, hop: int) -> int:
        if self.va is not None:
            return self.va.shape[1]
        if self.audio is not None:
            return self.audio.shape[-1] // hop
        raise ValueError("MMVAPBatch has neither va nor audio")

    def model_inputs(self) -> dict[str, Tensor | None]:
        """Keyword arguments for ``MMVAP.forward``."""
        return {"audio": self.audio, "va": self.va, "faces": self.faces,
                "face_mask": self.face_mask, "audio_mask": self.audio_mask}


def _bernoulli(p: float, shape: tuple[int, ...], gen: torch.Generator | None) -> Tensor:
    return torch.rand(shape, generator=gen) < p


def modality_dropout(batch: MMVAPBatch, face_p: float, audio_p: float, hop: int = 320,
                     generator: torch.Generator | None = None) -> MMVAPBatch:
    """Drop each speaker's face stream with prob. ``face_p`` and audio with ``audio_p``.

    Decisions are per (dialogue, speaker), for the whole chunk. A speaker never loses both
    audio and face here: where both were drawn, only the face is dropped (a fully blind and deaf
    speaker is not a useful training example; VA-only training is a separate variant).
    """
    b = batch.batch_size
    drop_face = _bernoulli(face_p, (b, 2), generator)
    drop_audio = _bernoulli(audio_p, (b, 2), generator) & ~drop_face
    out = batch
    if batch.faces is not None:
        t_face = batch.faces.shape[2]
        mask = batch.face_mask
        if mask is None:
            mask = torch.ones(b, 2, t_face, dtype=torch.bool, device=batch.faces.device)
        keep = (~drop_face).to(mask.device).unsqueeze(-1)
        out = replace(out, face_mask=mask.bool() & keep)
    if batch.audio is not None and bool(drop_audio.any()):
        t = batch.n_frames(hop)
        mask = batch.audio_mask
        if mask is None:
            mask = torch.ones(b, 2, t, dtype=torch.bool, device=batch.audio.device)
        keep = (~drop_audio).to(mask.device).unsqueeze(-1)
        out = replace(out, audio_mask=mask.bool() & keep)
    return out


def swap_speakers(batch: MMVAPBatch, which: Tensor | None = None) -> MMVAPBatch:
    """Exchange A and B in every per-speaker tensor (``which (B,)`` bool: rows to swap; all
    rows when None). Labels are mapped through ``speaker_swap_permutation``; negative labels
    (unknown future) stay as they are."""
    b = batch.batch_size
    rows = torch.ones(b, dtype=torch.bool) if which is None else which.bool().cpu()

    def sel(x: Tensor | None, dim: int) -> Tensor | None:
        if x is None:
            return None
        r = rows.to(x.device).view(b, *([1] * (x.dim() - 1)))
        return torch.where(r, x.flip(dim), x)

    labels = batch.labels
    if labels is not None:
        perm = speaker_swap_permutation().to(labels.device)
        swapped = torch.where(labels >= 0, perm[labels.clamp_min(0)], labels)
        labels = torch.where(rows.to(labels.device).view(b, 1), swapped, labels)
    return MMVAPBatch(audio=sel(batch.audio, 1), va=sel(batch.va, -1), faces=sel(batch.faces, 1),
                      face_mask=sel(batch.face_mask, 1), audio_mask=sel(batch.audio_mask, 1),
                      labels=labels)


def augment(batch: MMVAPBatch, face_p: float, audio_p: float, swap_p: float, hop: int = 320,
            generator: torch.Generator | None = None) -> MMVAPBatch:
    """Speaker swap (per dialogue, prob. ``swap_p``) then modality dropout."""
    which = _bernoulli(swap_p, (batch.batch_size,), generator)
    out = swap_speakers(batch, which) if bool(which.any()) else batch
    return modality_dropout(out, face_p, audio_p, hop, generator)


# --------------------------------------------------------------------------------------------
# Channel degradation of the waveform
# --------------------------------------------------------------------------------------------
@dataclass
class ChannelAugmentConfig:
    """Probabilities and ranges of ``degrade_channel`` (see the module docstring).

    ``*_p`` in [0, 1]; ranges are ``[low, high]`` drawn uniformly: ``rt60_s`` seconds,
    ``snr_db`` dB of speech over noise, ``level_db`` gain in dB. ``noise_colors`` from
    "white", "pink", "brown"."""

    reverb_p: float = 0.4
    rt60_s: tuple[float, float] = (0.15, 0.7)
    resample_8k_p: float = 0.4
    telephone_p: float = 0.4
    noise_p: float = 0.7
    snr_db: tuple[float, float] = (5.0, 35.0)
    noise_colors: tuple[str, ...] = ("white", "pink", "brown")
    level_p: float = 0.8
    level_db: tuple[float, float] = (-20.0, 6.0)
    sample_rate: int = 16000

    def __post_init__(self) -> None:
        for name in ("reverb_p", "resample_8k_p", "telephone_p", "noise_p", "level_p"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:  # also rejects NaN
                raise ConfigError(f"channel augmentation {name} must be in [0, 1], got {v}")
        for name in ("rt60_s", "snr_db", "level_db"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ConfigError(f"channel augmentation {name} must be [low, high] with "
                                  f"low <= high, got {[lo, hi]}")
        if self.rt60_s[0] <= 0:
            raise ConfigError(f"channel augmentation rt60_s must be > 0, got {self.rt60_s}")
        bad = [c for c in self.noise_colors if c not in ("white", "pink", "brown")]
        if bad or not self.noise_colors:
            raise ConfigError(f"channel augmentation noise_colors {list(self.noise_colors)}: "
                              "choose from white, pink, brown")
        if self.sample_rate != 16000:
            raise ConfigError(f"channel augmentation runs at 16 kHz, not {self.sample_rate} Hz")


def rendition_rng(seed: int, session: str, rendition: int) -> np.random.Generator:
    """The generator of degraded rendition ``rendition`` of a session (a cache of a frozen
    front-end's features holds several): a function of ``(seed, session, rendition)`` only."""
    return np.random.default_rng([seed, zlib.crc32(session.encode()), rendition])


def room_impulse_response(rt60_s: float, rng: np.random.Generator,
                          sample_rate: int = 16000) -> np.ndarray:
    """A synthetic room: a unit direct path, then Gaussian noise decaying by 60 dB over
    ``rt60_s`` (starting 2.5 ms later, scaled to a direct-to-reverberant ratio near 0 dB)."""
    n = max(2, int(rt60_s * sample_rate))
    t = np.arange(n) / sample_rate
    tail = rng.standard_normal(n) * np.exp(-6.9078 * t / rt60_s)
    tail[: int(0.0025 * sample_rate)] = 0.0
    tail /= max(np.sqrt(np.sum(tail ** 2)), 1e-9)
    tail[0] = 1.0
    return tail.astype(np.float32)


def colored_noise(n: int, color: str, rng: np.random.Generator) -> np.ndarray:
    """Unit-RMS noise with a power spectrum ``1 / f ** beta``: white 0, pink 1, brown 2."""
    beta = {"white": 0.0, "pink": 1.0, "brown": 2.0}[color]
    spec = rng.standard_normal(n // 2 + 1) + 1j * rng.standard_normal(n // 2 + 1)
    f = np.fft.rfftfreq(n)
    f[0] = f[1] if n > 1 else 1.0
    x = np.fft.irfft(spec / f ** (beta / 2.0), n)
    return (x / max(float(np.sqrt(np.mean(x ** 2))), 1e-12)).astype(np.float32)


def degrade_channel(x: np.ndarray, cfg: ChannelAugmentConfig, rng: np.random.Generator,
                    active: np.ndarray | None = None) -> np.ndarray:
    """One speaker's channel ``(n,)`` float32 through the drawn chain. ``active (n,)`` bool:
    the samples where the speaker talks (the SNR's reference; the whole channel when None)."""
    from scipy.signal import butter, fftconvolve, resample_poly, sosfilt

    y = np.asarray(x, np.float32)
    n = len(y)
    if rng.random() < cfg.reverb_p:
        rir = room_impulse_response(rng.uniform(*cfg.rt60_s), rng, cfg.sample_rate)
        y = fftconvolve(y, rir)[:n].astype(np.float32)
    if rng.random() < cfg.resample_8k_p:
        y = resample_poly(resample_poly(y, 1, 2), 2, 1)[:n].astype(np.float32)
    if rng.random() < cfg.telephone_p:
        sos = butter(4, [300.0, 3400.0], btype="bandpass", fs=cfg.sample_rate, output="sos")
        y = sosfilt(sos, y).astype(np.float32)
    if rng.random() < cfg.noise_p:
        ref = y[active] if active is not None and active.any() else y
        rms = float(np.sqrt(np.mean(np.square(ref, dtype=np.float64)))) if ref.size else 0.0
        rms = rms if rms > 1e-6 else 1e-3  # a silent channel still gets a line noise floor
        color = cfg.noise_colors[int(rng.integers(len(cfg.noise_colors)))]
        snr = rng.uniform(*cfg.snr_db)
        y = y + colored_noise(n, color, rng) * np.float32(rms / 10 ** (snr / 20.0))
    if rng.random() < cfg.level_p:
        y = y * np.float32(10 ** (rng.uniform(*cfg.level_db) / 20.0))
    return np.clip(y, -1.0, 1.0).astype(np.float32)


def degrade_audio(audio: np.ndarray, cfg: ChannelAugmentConfig, rng: np.random.Generator,
                  va: np.ndarray | None = None, hop: int = 320) -> np.ndarray:
    """Both channels ``(2, n)``, each through its own chain (two lines, two rooms).
    ``va (T, 2)`` frame voice activity (the SNR's reference) at ``hop`` samples a frame."""
    out = np.empty_like(np.asarray(audio, np.float32))
    for k in range(audio.shape[0]):
        active = None
        if va is not None:
            active = np.repeat(va[:, k] >= 0.5, hop)[: audio.shape[1]]
            active = np.pad(active, (0, audio.shape[1] - len(active)))
        out[k] = degrade_channel(audio[k], cfg, rng, active)
    return out
