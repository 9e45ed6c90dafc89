"""The MM-VAP network: per-speaker audio/face/voice-activity branches, cross-modal fusion,
inter-speaker cross-attention, a VA head (2 logits) and a VAP head (256 logits).

Shapes and time (``B`` dialogues, two speakers, channel 0 = speaker A):

* audio ``(B, 2, n_samples)`` float32 at ``sample_rate`` (16 kHz); ``T = n_samples // hop`` model
  frames, ``hop = sample_rate / frame_hz`` (320 at 50 Hz). Frame ``t`` covers
  ``[t/frame_hz, (t+1)/frame_hz)`` seconds and reads samples ``< (t+1) * hop`` only.
* voice activity ``va`` ``(B, T, 2)`` in [0, 1] at ``frame_hz``: activity during frame ``t``.
* faces ``(B, 2, T_face, H, W)`` grayscale or ``(B, 2, T_face, H, W, 3)`` RGB (uint8, or float
  in [0, 1]), or cue vectors
  ``(B, 2, T_face, F)`` at ``face_fps``, with ``face_mask`` ``(B, 2, T_face)`` bool (False = no
  face: the frame is never read, its pixels are zeroed before the encoder and its attention key
  is masked). Face frame ``k`` covers ``[k/fps, (k+1)/fps)`` and is usable at model frames ``t``
  whose END time ``(t+1)/frame_hz`` is ``>= (k+1)/fps`` (``face_available_frame``).
* outputs: ``va_logits (B, T, 2)`` and ``vap_logits (B, T, 256)``; state index
  ``sum_b A[b] 2^b + sum_b B[b] 2^(4+b)`` (speaker A in the low bits), the original VAP order.

Causality: output ``t`` depends on no input after ``t``: left-padded STFT and convolutions,
per-frame LayerNorm (no batch or time statistics), attention masked causally AND to a window of
``context_frames`` frames (``context_seconds`` converted to frames by the config, never passed
as seconds), face keys gated by their availability frame. The receptive field is bounded
(``MMVAP.receptive_field_frames``), which is what lets ``streaming.StreamingMMVAP`` run with
bounded memory and match this offline pass.

Speaker symmetry: both speakers go through the same weights (stacked as ``N = 2B`` rows); the VA
head is per speaker and the VAP head is symmetrised, so swapping the two speakers' inputs swaps
the VA logits and permutes the VAP logits by exchanging A's and B's bits
(``speaker_swap_permutation``).
"""

from __future__ import annotations

import math
import pickle
from dataclasses import asdict, dataclass
from fractions import Fraction
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from haru_sim.configs import from_mapping
from haru_sim.errors import ConfigError
from haru_sim.vap.backbone import (
    CausalConvStack,
    ConvAudioEncoder,
    FaceCNNEncoder,
    FaceFeatureEncoder,
    VAEncoder,
    window_mask,
)
from haru_sim.vap.words import WORD_FEATURES, WORD_HISTORY

__all__ = [
    "N_STATES",
    "MMVAPConfig",
    "MMVAP",
    "MMVAPOutput",
    "WindowedAttention",
    "FaceFusion",
    "SpeakerBlock",
    "CrossSpeakerBlock",
    "WordEncoder",
    "face_available_frame",
    "latest_face_index",
    "speaker_swap_permutation",
    "parameter_megabytes",
    "save_model",
    "load_model",
]

N_STATES = 256
N_BINS = 4


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------
@dataclass
class MMVAPConfig:
    """Hyperparameters of ``MMVAP``. Times are in seconds; frame counts are derived properties.

    Modality flags select the variant: audio+face (default), audio-only (``use_face=False``),
    VA-only (``use_audio=False, use_face=False, use_va=True``: the Switchboard model). At least
    one of ``use_audio`` / ``use_va`` must be on (they drive the model's frame grid).
    ``use_words`` adds the lexical branch (``WordEncoder``; its input is ``haru_sim.vap.words``:
    each word known from its end plus ``word_delay_s``, hashed into ``word_buckets``).

    ``face_branch``: "cnn" for grayscale crops ``(.., H, W)``, "features" for cue vectors
    ``(.., face_features)``. ``face_temporal_layers`` causal convolutions (kernel 3, dilations
    1, 2, ...) run over each speaker's face embeddings at the face rate, so motion (nods, a
    mouth opening) is visible, not only single frames; 0 turns them off. ``face_drop_p`` / ``audio_drop_p`` / ``swap_p`` are the training
    augmentation probabilities (``augment.py``), kept here so a checkpoint records them.
    ``mu`` weighs the semantic loss (the MM-VAP paper does not publish its value; see
    docs/references.md).
    """

    sample_rate: int = 16000
    frame_hz: int = 50
    face_fps: float = 25.0
    use_audio: bool = True
    use_face: bool = True
    use_va: bool = False
    use_words: bool = False
    word_buckets: int = 1024
    word_delay_s: float = 0.3
    face_branch: Literal["cnn", "features"] = "cnn"
    face_size: int = 64
    face_features: int = 8
    n_fft: int | None = None
    n_mels: int = 40
    dim: int = 128
    heads: int = 4
    conv_layers: int = 4
    conv_kernel: int = 5
    face_temporal_layers: int = 2
    self_layers: int = 1
    cross_layers: int = 2
    ff_mult: int = 2
    context_seconds: float = 10.0
    face_context_seconds: float = 1.0
    dropout: float = 0.1
    face_drop_p: float = 0.3
    audio_drop_p: float = 0.1
    swap_p: float = 0.5
    mu: float = 0.5
    # Pretrained audio/face encoders (``haru_sim.vap.backbones.BackboneSpec`` as a mapping).
    backbone: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        for name in ("sample_rate", "frame_hz", "face_size", "face_features", "n_mels", "dim",
                     "heads", "conv_kernel", "ff_mult"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("conv_layers", "face_temporal_layers", "self_layers", "cross_layers"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("face_fps", "context_seconds", "face_context_seconds", "mu"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ConfigError(f"{name} must be a finite number > 0, got {getattr(self, name)}")
        if self.sample_rate % self.frame_hz:
            raise ConfigError(f"sample_rate {self.sample_rate} is not a whole multiple of "
                              f"frame_hz {self.frame_hz}")
        if self.dim % self.heads:
            raise ConfigError(f"dim {self.dim} is not divisible by heads {self.heads}")
        if not (self.use_audio or self.use_va):
            raise ConfigError("MM-VAP needs use_audio or use_va (they set the frame grid)")
        if self.word_buckets < 2:
            raise ConfigError(f"word_buckets must be >= 2 (bucket 0 is 'no word'), got "
                              f"{self.word_buckets}")
        if not (math.isfinite(self.word_delay_s) and self.word_delay_s >= 0):
            raise ConfigError(f"word_delay_s must be a finite number >= 0, got "
                              f"{self.word_delay_s}")
        if self.face_branch not in ("cnn", "features"):
            raise ConfigError(f"face_branch must be 'cnn' or 'features', got {self.face_branch!r}")
        if self.context_frames < 1 or self.face_context_frames < 1:
            raise ConfigError(f"context of {self.context_seconds} s / face context of "
                              f"{self.face_context_seconds} s is under one frame at "
                              f"{self.frame_hz} Hz")
        if self.n_fft is not None and self.n_fft < self.hop:
            raise ConfigError(f"n_fft {self.n_fft} is shorter than a hop of {self.hop} samples")
        for name in ("face_drop_p", "audio_drop_p", "swap_p", "dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:  # also rejects NaN
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.backbone is not None:
            from haru_sim.vap.backbones import BackboneSpec

            BackboneSpec.from_dict(self.backbone)

    @property
    def hop(self) -> int:
        """Waveform samples per model frame (320 at 16 kHz, 50 Hz)."""
        return self.sample_rate // self.frame_hz

    @property
    def fft_size(self) -> int:
        """STFT window: ``n_fft`` if set, else the smallest power of two >= max(512, hop)
        (512 samples = 32 ms at 50 Hz; 1024 at 25 Hz, where a hop is 640 samples)."""
        if self.n_fft is not None:
            return self.n_fft
        return 1 << (max(512, self.hop) - 1).bit_length()

    @property
    def context_frames(self) -> int:
        """Attention window in FRAMES: ``round(context_seconds * frame_hz)``, never seconds passed
        as a frame count (the public code's context-limit bug, docs/references.md)."""
        return int(round(self.context_seconds * self.frame_hz))

    @property
    def face_context_frames(self) -> int:
        """How many model frames a face frame stays readable after it becomes available."""
        return int(round(self.face_context_seconds * self.frame_hz))

    @classmethod
    def variant(cls, name: str, source: str | None = None, **overrides: Any) -> MMVAPConfig:
        """``"audio_face"`` (default), ``"audio"`` (face branch off), ``"va"`` (VA history only),
        ``"words_va"`` (VA history and the words known so far), with ``overrides`` type-checked
        (``source`` names where they came from in an error)."""
        flags = {"audio_face": dict(use_audio=True, use_face=True, use_va=False),
                 "audio": dict(use_audio=True, use_face=False, use_va=False),
                 "va": dict(use_audio=False, use_face=False, use_va=True),
                 "words_va": dict(use_audio=False, use_face=False, use_va=True,
                                  use_words=True)}
        if name not in flags:
            where = f"{source}: " if source else ""
            raise ConfigError(f"{where}unknown MM-VAP variant {name!r}; choose from "
                              f"{sorted(flags)}", source=source)
        return from_mapping(cls, {**flags[name], **overrides}, source=source,
                            what="MM-VAP option")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> MMVAPConfig:
        """Type-checked (``haru_sim.configs.from_mapping``); unknown keys are an error."""
        return from_mapping(cls, data, source=source, what="MM-VAP option")


# --------------------------------------------------------------------------------------------
# Time alignment and the speaker-swap permutation
# --------------------------------------------------------------------------------------------
def face_available_frame(face_index: Tensor, frame_hz: float, face_fps: float) -> Tensor:
    """First model frame at which face frame ``k`` may be read.

    Face frame ``k`` ends at ``(k+1)/fps``; model frame ``t`` ends at ``(t+1)/frame_hz``; the
    face is usable from the first ``t`` with ``(t+1)/frame_hz >= (k+1)/fps``, i.e.
    ``t = ceil((k+1) * frame_hz / fps) - 1``. Exact rational arithmetic (29.97 fps works). At
    50 Hz and 25 fps: ``t = 2k + 1``.
    """
    ratio = Fraction(frame_hz).limit_denominator(10**6) / Fraction(face_fps).limit_denominator(10**6)
    num, den = ratio.numerator, ratio.denominator
    return ((face_index + 1) * num + den - 1) // den - 1


def latest_face_index(n_frames: int, n_face: int, frame_hz: float, face_fps: float) -> Tensor:
    """``(n_frames,)``: the newest face frame usable at each model frame, -1 before the first.

    One face index per model frame across the whole clip (a face stream is never reduced to one
    frame: the public code's one-face-frame bug, docs/references.md). Frames past the face
    stream's end keep its last frame.
    (For display and caching; ``MMVAP`` itself reads a face frame only during the
    ``face_context_seconds`` after it becomes available.)
    """
    avail = face_available_frame(torch.arange(n_face), frame_hz, face_fps)
    t = torch.arange(n_frames)
    return torch.searchsorted(avail, t, right=True) - 1


def speaker_swap_permutation() -> Tensor:
    """``perm[s]`` = the state ``s`` becomes when A and B are exchanged (an involution)."""
    s = torch.arange(N_STATES)
    return ((s & 0xF) << N_BINS) | (s >> N_BINS)


def _swap_rows(x: Tensor) -> Tensor:
    """Speaker-stacked ``(2B, ...)`` -> the other speaker's rows in the same places."""
    return x.reshape(-1, 2, *x.shape[1:]).flip(1).reshape(x.shape)


# --------------------------------------------------------------------------------------------
# Attention with a causal window
# --------------------------------------------------------------------------------------------
def alibi_slopes(heads: int) -> Tensor:
    """ALiBi slopes ``2^(-8 (h+1) / H)``: a recency bias that is translation invariant, so a
    sliding KV cache reproduces the offline pass exactly (absolute positions would not)."""
    return torch.tensor([2.0 ** (-8.0 * (h + 1) / heads) for h in range(heads)])


class WindowedAttention(nn.Module):
    """Multi-head attention, causal and limited to the last ``context_frames`` frames.

    ``forward(x_q, x_kv)``: ``(N, T, D)`` each, same frame grid -> ``(N, T, D)``.
    ``step(x_q, x_kv, cache)``: one frame ``(N, D)``; ``cache`` is a ring buffer of exactly
    ``context_frames`` key/value slots, so memory is constant and the result equals ``forward``
    at that frame.
    """

    def __init__(self, dim: int, heads: int, context_frames: int, dropout: float = 0.0):
        super().__init__()
        if context_frames < 1:
            raise ConfigError(f"context_frames must be >= 1, got {context_frames}")
        self.heads, self.context_frames, self.dropout = heads, int(context_frames), dropout
        self.query_block = 256  # offline pass: queries per block on long inputs
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)
        self.register_buffer("slopes", alibi_slopes(heads), persistent=False)

    def _split(self, x: Tensor) -> Tensor:
        n, t, d = x.shape
        return x.reshape(n, t, self.heads, d // self.heads).transpose(1, 2)

    def _bias(self, n_q: int, n_k: int, device) -> Tensor:
        allowed = window_mask(n_q, n_k, self.context_frames, device)
        offset = n_k - n_q
        dist = (torch.arange(n_q, device=device).unsqueeze(1) + offset
                - torch.arange(n_k, device=device).unsqueeze(0)).float()
        bias = -self.slopes.view(-1, 1, 1) * dist
        return bias.masked_fill(~allowed, float("-inf"))

    def _attend(self, q: Tensor, k: Tensor, v: Tensor, bias: Tensor) -> Tensor:
        p = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=bias, dropout_p=p)
        n, h, t, dh = y.shape
        return self.out(y.transpose(1, 2).reshape(n, t, h * dh))

    def forward(self, x_q: Tensor, x_kv: Tensor | None = None) -> Tensor:
        x_kv = x_q if x_kv is None else x_kv
        if x_kv.shape[1] != x_q.shape[1]:
            raise ValueError("offline attention needs queries and keys on the same frames")
        k, v = self._kv(x_kv)
        q = self._split(self.q(x_q))
        n_frames, w = x_q.shape[1], self.context_frames
        block = max(w, self.query_block)
        if n_frames <= 2 * block:
            return self._attend(q, k, v, self._bias(n_frames, n_frames, x_q.device))
        # Long inputs: query blocks read only their window of keys, so memory is O(T * W)
        # instead of O(T^2) (an hour at 50 Hz would not fit otherwise); same numbers.
        outs = []
        for start in range(0, n_frames, block):
            end = min(n_frames, start + block)
            k0 = max(0, start - w + 1)
            bias = self._bias(end - start, end - k0, x_q.device)
            outs.append(self._attend(q[:, :, start:end], k[:, :, k0:end], v[:, :, k0:end], bias))
        return torch.cat(outs, dim=1)

    def _kv(self, x: Tensor) -> tuple[Tensor, Tensor]:
        k, v = self.kv(x).chunk(2, dim=-1)
        return self._split(k), self._split(v)

    def init_cache(self) -> dict[str, Any]:
        """A ring buffer of ``context_frames`` key/value slots, allocated on the first step."""
        return {"k": None, "v": None, "times": None, "frame": 0}

    def step(self, x_q: Tensor, x_kv: Tensor, cache: dict[str, Any]) -> Tensor:
        """One frame: write its key/value into slot ``frame % context_frames``, attend over the
        slots. Softmax ignores the slots' order, and the ALiBi bias is computed from each slot's
        frame index, so this equals ``forward`` at that frame without ever shifting memory."""
        k, v = self._kv(x_kv.unsqueeze(1))
        t = cache["frame"]
        if cache["k"] is None:
            n, h, _, dh = k.shape
            cache["k"] = k.new_zeros(n, h, self.context_frames, dh)
            cache["v"] = v.new_zeros(n, h, self.context_frames, dh)
            cache["times"] = torch.full((self.context_frames,), -1, dtype=torch.long,
                                        device=k.device)
        slot = t % self.context_frames
        cache["k"][:, :, slot] = k[:, :, 0]
        cache["v"][:, :, slot] = v[:, :, 0]
        cache["times"][slot] = t
        cache["frame"] = t + 1
        times = cache["times"]
        bias = -self.slopes.view(-1, 1, 1) * (t - times).float().view(1, 1, -1)
        bias = bias.masked_fill((times < 0).view(1, 1, -1), float("-inf"))
        q = self._split(self.q(x_q.unsqueeze(1)))
        return self._attend(q, cache["k"], cache["v"], bias).squeeze(1)


class FeedForward(nn.Module):
    def __init__(self, dim: int, mult: int, dropout: float):
        super().__init__()
        self.net = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, mult * dim), nn.GELU(),
                                 nn.Dropout(dropout), nn.Linear(mult * dim, dim))

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


# --------------------------------------------------------------------------------------------
# Cross-modal fusion: audio queries over face keys
# --------------------------------------------------------------------------------------------
class FaceFusion(nn.Module):
    """Each frame's audio state attends over the face frames available to it.

    Keys: a learned "no face" token (always readable, so a speaker with every face missing gets
    a clean, constant fallback instead of a NaN softmax) plus face frame ``k`` when it is
    present (mask True), available (``face_available_frame(k) <= t``) and younger than
    ``face_context_frames`` model frames. A per-head recency bias (ALiBi on the face's age in
    model frames) lets the newest face dominate. Residual, pre-norm, then a feed-forward layer.
    """

    def __init__(self, dim: int, heads: int, face_context_frames: int, ff_mult: int,
                 dropout: float):
        super().__init__()
        self.heads, self.face_context_frames, self.dropout = heads, face_context_frames, dropout
        self.query_block = 256  # offline pass: queries per block on long inputs
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(dim)
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)
        self.null = nn.Parameter(torch.randn(dim) * 0.02)
        self.ff = FeedForward(dim, ff_mult, dropout)
        self.register_buffer("slopes", alibi_slopes(heads), persistent=False)

    def _split(self, x: Tensor) -> Tensor:
        n, t, d = x.shape
        return x.reshape(n, t, self.heads, d // self.heads).transpose(1, 2)

    def face_kv(self, face_emb: Tensor) -> tuple[Tensor, Tensor]:
        """``(N, K, D)`` face embeddings -> keys and values ``(N, H, K, D/H)``."""
        k, v = self.kv(self.norm_kv(face_emb)).chunk(2, dim=-1)
        return self._split(k), self._split(v)

    def null_kv(self, n: int) -> tuple[Tensor, Tensor]:
        return self.face_kv(self.null.expand(n, 1, -1))

    def _bias(self, t: Tensor, avail: Tensor, present: Tensor) -> Tensor:
        """``t (T,)`` query frames, ``avail (K,)``, ``present (N, K)`` -> ``(N, H, T, 1 + K)``."""
        age = (t.unsqueeze(1) - avail.unsqueeze(0)).float()  # (T, K)
        ok = (age >= 0) & (age < self.face_context_frames)
        ok = ok.unsqueeze(0) & present.unsqueeze(1)  # (N, T, K)
        bias = -self.slopes.view(1, -1, 1, 1) * age.view(1, 1, *age.shape)
        bias = bias.masked_fill(~ok.unsqueeze(1), float("-inf"))
        null = torch.zeros(*bias.shape[:3], 1, device=bias.device)
        return torch.cat([null, bias], dim=-1)

    def _fuse(self, x: Tensor, k: Tensor, v: Tensor, bias: Tensor) -> Tensor:
        q = self._split(self.q(self.norm_q(x)))
        p = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=bias, dropout_p=p)
        n, h, t, dh = y.shape
        x = x + self.out(y.transpose(1, 2).reshape(n, t, h * dh))
        return x + self.ff(x)

    def forward(self, x: Tensor, face_emb: Tensor | None, avail: Tensor | None,
                present: Tensor | None) -> Tensor:
        """``x (N, T, D)``; ``face_emb (N, K, D)`` at face rate, ``avail (K,)`` model frames,
        ``present (N, K)`` bool. ``face_emb=None``: no face at all (null token only)."""
        n, t_len, _ = x.shape
        nk, nv = self.null_kv(n)
        t = torch.arange(t_len, device=x.device)
        if face_emb is None or face_emb.shape[1] == 0:
            bias = torch.zeros(n, self.heads, t_len, 1, device=x.device)
            return self._fuse(x, nk, nv, bias)
        fk, fv = self.face_kv(face_emb)
        if t_len <= 2 * self.query_block:
            k, v = torch.cat([nk, fk], dim=2), torch.cat([nv, fv], dim=2)
            return self._fuse(x, k, v, self._bias(t, avail, present))
        # Long inputs: each block of queries reads only the face frames its window can reach
        # (avail is non-decreasing, so they are one contiguous range).
        outs = []
        for start in range(0, t_len, self.query_block):
            end = min(t_len, start + self.query_block)
            lo = int(torch.searchsorted(avail, start - self.face_context_frames + 1))
            hi = int(torch.searchsorted(avail, end - 1, right=True))
            k = torch.cat([nk, fk[:, :, lo:hi]], dim=2)
            v = torch.cat([nv, fv[:, :, lo:hi]], dim=2)
            bias = self._bias(t[start:end], avail[lo:hi], present[:, lo:hi])
            outs.append(self._fuse(x[:, start:end], k, v, bias))
        return torch.cat(outs, dim=1)

    # Streaming: the cache holds K/V of the face frames still inside the face context.
    def init_cache(self) -> dict[str, Any]:
        return {"k": None, "v": None, "avail": None, "present": None}

    def push_face(self, face_emb: Tensor, present: Tensor, frame: int, cache: dict) -> None:
        """Add one face frame ``(N, D)`` that becomes available at model frame ``frame``."""
        k, v = self.face_kv(face_emb.unsqueeze(1))
        avail = torch.tensor([frame], device=face_emb.device)
        pres = present.reshape(-1, 1)
        if cache["k"] is not None:
            k = torch.cat([cache["k"], k], dim=2)
            v = torch.cat([cache["v"], v], dim=2)
            avail = torch.cat([cache["avail"], avail])
            pres = torch.cat([cache["present"], pres], dim=1)
        cache.update(k=k, v=v, avail=avail, present=pres)

    def step(self, x: Tensor, frame: int, cache: dict) -> Tensor:
        """One frame ``x (N, D)`` at model frame ``frame``; drops faces too old to be read."""
        n = x.shape[0]
        nk, nv = self.null_kv(n)
        if cache["k"] is not None:
            keep = (frame - cache["avail"]) < self.face_context_frames
            if not bool(keep.all()):
                cache.update(k=cache["k"][:, :, keep], v=cache["v"][:, :, keep],
                             avail=cache["avail"][keep], present=cache["present"][:, keep])
        if cache["k"] is None or cache["k"].shape[2] == 0:
            bias = torch.zeros(n, self.heads, 1, 1, device=x.device)
            return self._fuse(x.unsqueeze(1), nk, nv, bias).squeeze(1)
        k = torch.cat([nk, cache["k"]], dim=2)
        v = torch.cat([nv, cache["v"]], dim=2)
        t = torch.tensor([frame], device=x.device)
        bias = self._bias(t, cache["avail"], cache["present"])
        return self._fuse(x.unsqueeze(1), k, v, bias).squeeze(1)


# --------------------------------------------------------------------------------------------
# Transformer blocks
# --------------------------------------------------------------------------------------------
class SpeakerBlock(nn.Module):
    """Per-speaker causal self-attention + feed-forward (pre-norm, residual)."""

    def __init__(self, dim: int, heads: int, context_frames: int, ff_mult: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.attn = WindowedAttention(dim, heads, context_frames, dropout)
        self.ff = FeedForward(dim, ff_mult, dropout)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        h = self.norm(x)
        x = x + self.drop(self.attn(h, h))
        return x + self.drop(self.ff(x))

    def init_cache(self) -> dict:
        return self.attn.init_cache()

    def step(self, x: Tensor, cache: dict) -> Tensor:
        h = self.norm(x)
        x = x + self.attn.step(h, h, cache)
        return x + self.ff(x)


class CrossSpeakerBlock(nn.Module):
    """Self-attention, then attention from each speaker's stream to the other's, then FFN.

    Operates on speaker-stacked ``(2B, T, D)``; both speakers use the same weights, so the block
    is speaker-symmetric. Both attentions are causal and windowed.
    """

    def __init__(self, dim: int, heads: int, context_frames: int, ff_mult: int, dropout: float):
        super().__init__()
        self.norm_self = nn.LayerNorm(dim)
        self.self_attn = WindowedAttention(dim, heads, context_frames, dropout)
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(dim)
        self.cross_attn = WindowedAttention(dim, heads, context_frames, dropout)
        self.ff = FeedForward(dim, ff_mult, dropout)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        h = self.norm_self(x)
        x = x + self.drop(self.self_attn(h, h))
        x = x + self.drop(self.cross_attn(self.norm_q(x), self.norm_kv(_swap_rows(x))))
        return x + self.drop(self.ff(x))

    def init_cache(self) -> dict:
        return {"self": self.self_attn.init_cache(), "cross": self.cross_attn.init_cache()}

    def step(self, x: Tensor, cache: dict) -> Tensor:
        h = self.norm_self(x)
        x = x + self.self_attn.step(h, h, cache["self"])
        x = x + self.cross_attn.step(self.norm_q(x), self.norm_kv(_swap_rows(x)), cache["cross"])
        return x + self.ff(x)


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------
@dataclass
class MMVAPOutput:
    """``va_logits (B, T, 2)`` (speaker A, B) and ``vap_logits (B, T, 256)``."""

    va_logits: Tensor
    vap_logits: Tensor


class MMVAP(nn.Module):
    """Multimodal voice activity projection (see the module docstring for shapes and timing).

    ``audio_encoder`` / ``face_encoder`` replace the default small encoders (any module meeting
    ``backbone.AudioEncoder`` / ``backbone.FaceEncoder``, e.g. a ``PretrainedBackbone`` with
    LoRA); their output dimension must equal ``config.dim``.
    """

    def __init__(self, config: MMVAPConfig | None = None, audio_encoder: nn.Module | None = None,
                 face_encoder: nn.Module | None = None):
        super().__init__()
        self.config = c = config or MMVAPConfig()
        self.audio_encoder: nn.Module | None = None
        self.va_encoder: VAEncoder | None = None
        self.face_encoder: nn.Module | None = None
        self.face_temporal: CausalConvStack | None = None
        self.face_fusion: FaceFusion | None = None
        if c.backbone is not None:
            from haru_sim.vap.backbones import build_encoders

            built_audio, built_face = build_encoders(c.backbone, c.dim, c.frame_hz,
                                                     c.sample_rate, c.face_fps)
            audio_encoder = audio_encoder or (built_audio if c.use_audio else None)
            face_encoder = face_encoder or (built_face if c.use_face else None)
        if c.use_audio:
            self.audio_encoder = audio_encoder or ConvAudioEncoder(
                c.dim, c.sample_rate, c.hop, c.fft_size, c.n_mels, c.conv_layers, c.conv_kernel,
                c.dropout)
            self._check_encoder(self.audio_encoder, "audio")
            if getattr(self.audio_encoder, "hop", c.hop) != c.hop:
                raise ConfigError(f"audio encoder hop {self.audio_encoder.hop} != {c.hop}")
            self.missing_audio = nn.Parameter(torch.zeros(c.dim))
        if c.use_va:
            self.va_encoder = VAEncoder(c.dim, c.conv_layers, c.conv_kernel, c.dropout)
        self.word_encoder: WordEncoder | None = (WordEncoder(c.dim, c.word_buckets)
                                                 if c.use_words else None)
        if c.use_face:
            if face_encoder is None:
                face_encoder = (FaceCNNEncoder(c.dim) if c.face_branch == "cnn"
                                else FaceFeatureEncoder(c.dim, c.face_features))
            self.face_encoder = face_encoder
            self._check_encoder(self.face_encoder, "face")
            self.face_temporal = (CausalConvStack(c.dim, c.face_temporal_layers, 3, c.dropout)
                                  if c.face_temporal_layers > 0 else None)
            self.face_fusion = FaceFusion(c.dim, c.heads, c.face_context_frames, c.ff_mult,
                                          c.dropout)
        w = c.context_frames
        self.speaker_blocks = nn.ModuleList(
            SpeakerBlock(c.dim, c.heads, w, c.ff_mult, c.dropout) for _ in range(c.self_layers))
        self.cross_blocks = nn.ModuleList(
            CrossSpeakerBlock(c.dim, c.heads, w, c.ff_mult, c.dropout)
            for _ in range(c.cross_layers))
        self.out_norm = nn.LayerNorm(c.dim)
        self.va_head = nn.Linear(c.dim, 1)
        self.vap_head = nn.Linear(2 * c.dim, N_STATES)
        self.register_buffer("swap_perm", speaker_swap_permutation(), persistent=False)
        self.face_chunk = 1024  # face frames per encoder call in the offline pass

    def _check_encoder(self, encoder: nn.Module, kind: str) -> None:
        if not getattr(encoder, "causal", False):
            raise ConfigError(f"the {kind} encoder does not declare causal=True")
        if getattr(encoder, "dim", self.config.dim) != self.config.dim:
            raise ConfigError(f"{kind} encoder dim {encoder.dim} != model dim {self.config.dim}")

    @property
    def context_frames(self) -> int:
        return self.config.context_frames

    def receptive_field_frames(self) -> int:
        """Upper bound on how many frames (current included) an output can depend on."""
        c, w = self.config, self.config.context_frames
        enc = 1
        if self.audio_encoder is not None:
            enc = max(enc, getattr(self.audio_encoder, "receptive_field_frames", None) or 10**9)
        if self.va_encoder is not None:
            enc = max(enc, self.va_encoder.receptive_field_frames)
        if self.face_fusion is not None:
            face_rf = self.face_temporal.receptive_field_frames if self.face_temporal else 1
            # a face may be older than the audio it joins, and its embedding reads older faces
            enc += c.face_context_frames + math.ceil((face_rf - 1) * c.frame_hz / c.face_fps) + 1
        return enc + len(self.speaker_blocks) * (w - 1) + len(self.cross_blocks) * 2 * (w - 1)

    def n_parameters(self, trainable_only: bool = False) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)

    # ---- stages shared by the offline pass and streaming ----
    def encode_frames(self, audio: Tensor | None, va: Tensor | None,
                      audio_mask: Tensor | None, faces: Tensor | None = None,
                      face_mask: Tensor | None = None, word_ids: Tensor | None = None,
                      word_feats: Tensor | None = None) -> Tensor:
        """Audio, VA and words branches -> speaker-stacked ``(2B, T, D)``."""
        parts = []
        if self.audio_encoder is not None:
            if audio is None:
                raise ValueError("this MM-VAP variant reads audio; pass audio (B, 2, n_samples)")
            b, _, s = audio.shape
            if getattr(self.audio_encoder, "reads_faces", False):  # an audio-visual backbone
                from haru_sim.vap.backbones.adapted import speaker_face_rows

                a = self.audio_encoder(audio.reshape(2 * b, s).float(),
                                       speaker_face_rows(faces, face_mask))
            else:
                a = self.audio_encoder(audio.reshape(2 * b, s).float())
            if audio_mask is not None:
                m = audio_mask.reshape(2 * b, -1)[:, : a.shape[1]].unsqueeze(-1)
                a = torch.where(m, a, self.missing_audio)
            parts.append(a)
        if self.va_encoder is not None:
            if va is None:
                raise ValueError("this MM-VAP variant reads voice activity; pass va (B, T, 2)")
            b, t, _ = va.shape
            parts.append(self.va_encoder(va.float().transpose(1, 2).reshape(2 * b, t)))
        if self.word_encoder is not None:
            if word_ids is None or word_feats is None:
                raise ValueError("this MM-VAP variant reads words; pass word_ids (B, T, 2, "
                                 f"{WORD_HISTORY}) and word_feats (B, T, 2, {WORD_FEATURES}) "
                                 "(haru_sim.vap.words)")
            b, t = word_ids.shape[:2]
            w = self.word_encoder(word_ids, word_feats)  # (B, T, 2, D)
            parts.append(w.transpose(1, 2).reshape(2 * b, t, -1))
        n_frames = {p.shape[1] for p in parts}
        if len(n_frames) != 1:
            raise ValueError(f"the inputs cover {sorted(n_frames)} frames: audio, va and words "
                             "must cover the same frames")
        return sum(parts[1:], parts[0])

    def encode_faces(self, faces: Tensor, face_mask: Tensor | None) -> tuple[Tensor, Tensor]:
        """``(B, 2, K, ...)`` -> per-frame embeddings ``(2B, K, D)`` and presence ``(2B, K)``.

        Absent frames are zeroed BEFORE the encoder, so their pixels (even NaN) never reach the
        network, and their embeddings are zeroed after it; their keys are also masked in
        ``FaceFusion``.
        """
        b, _, k = faces.shape[:3]
        if face_mask is None:
            face_mask = torch.ones(b, 2, k, dtype=torch.bool, device=faces.device)
        present = face_mask.reshape(2 * b, k).bool()
        frames = faces.reshape(2 * b, k, *faces.shape[3:])
        keep = present.view(2 * b, k, *([1] * (frames.dim() - 2)))
        frames = torch.where(keep, frames, torch.zeros((), dtype=frames.dtype,
                                                       device=frames.device))
        assert self.face_encoder is not None
        if k <= self.face_chunk:
            emb = self.face_encoder(frames)
        else:
            # Face encoders are per-frame, so chunking over time is exact and bounds memory.
            emb = torch.cat([self.face_encoder(frames[:, i:i + self.face_chunk])
                             for i in range(0, k, self.face_chunk)], dim=1)
        # An absent frame contributes a zero embedding to the temporal convolution.
        return emb * present.unsqueeze(-1).to(emb.dtype), present

    def face_embeddings(self, faces: Tensor, face_mask: Tensor | None) -> tuple[Tensor, Tensor]:
        """``encode_faces`` then the causal temporal convolutions over face frames."""
        emb, present = self.encode_faces(faces, face_mask)
        if self.face_temporal is not None:
            emb = self.face_temporal(emb)
        return emb, present

    def output_heads(self, x: Tensor) -> MMVAPOutput:
        """Speaker-stacked final states ``(2B, T, D)`` -> logits."""
        x = self.out_norm(x)
        n, t, d = x.shape
        b = n // 2
        va = self.va_head(x).reshape(b, 2, t).transpose(1, 2)
        h = x.reshape(b, 2, t, d)
        ab = torch.cat([h[:, 0], h[:, 1]], dim=-1)
        ba = torch.cat([h[:, 1], h[:, 0]], dim=-1)
        # Symmetrised: swapping A and B permutes the 256 logits by swap_perm exactly.
        vap = self.vap_head(ab) + self.vap_head(ba)[..., self.swap_perm]
        return MMVAPOutput(va_logits=va, vap_logits=vap)

    def forward(self, audio: Tensor | None = None, va: Tensor | None = None,
                faces: Tensor | None = None, face_mask: Tensor | None = None,
                audio_mask: Tensor | None = None, word_ids: Tensor | None = None,
                word_feats: Tensor | None = None) -> MMVAPOutput:
        """Offline pass over whole chunks. ``audio_mask (B, 2, T)`` False = audio dropped (a
        learned "no audio" vector replaces that frame's audio features). ``word_ids`` /
        ``word_feats`` (``use_words`` only): ``haru_sim.vap.words.word_inputs`` per dialogue."""
        _check_shapes(audio, va, faces, face_mask, self.config, word_ids, word_feats)
        x = self.encode_frames(audio, va, audio_mask, faces, face_mask, word_ids, word_feats)
        if self.face_fusion is not None:
            if faces is None:
                x = self.face_fusion(x, None, None, None)
            else:
                emb, present = self.face_embeddings(faces, face_mask)
                avail = face_available_frame(torch.arange(emb.shape[1], device=x.device),
                                             self.config.frame_hz, self.config.face_fps)
                x = self.face_fusion(x, emb, avail, present)
        for block in self.speaker_blocks:
            x = block(x)
        for block in self.cross_blocks:
            x = block(x)
        return self.output_heads(x)


class WordEncoder(nn.Module):
    """The lexical branch: ``word_ids (..., WORD_HISTORY)`` and ``word_feats (...,
    WORD_FEATURES)`` -> ``(..., D)``, one frame at a time (no temporal mixing: what the words
    say about time is in the features, and the transformer above mixes frames causally).

    One embedding table per history slot (the last known word, the one before it), bucket 0
    ("no word") fixed at zero, plus a linear map of the features.
    """

    causal = True

    def __init__(self, dim: int, buckets: int):
        super().__init__()
        self.dim = dim
        self.embed = nn.ModuleList(nn.Embedding(buckets, dim, padding_idx=0)
                                   for _ in range(WORD_HISTORY))
        self.feats = nn.Linear(WORD_FEATURES, dim)

    def forward(self, word_ids: Tensor, word_feats: Tensor) -> Tensor:
        x = self.feats(word_feats.float())
        for h, table in enumerate(self.embed):
            x = x + table(word_ids[..., h].long())
        return x


def _check_shapes(audio: Tensor | None, va: Tensor | None, faces: Tensor | None,
                  face_mask: Tensor | None, c: MMVAPConfig, word_ids: Tensor | None = None,
                  word_feats: Tensor | None = None) -> None:
    """Name the argument and the expected layout instead of failing deep inside a layer."""
    if audio is not None and (audio.dim() != 3 or audio.shape[1] != 2):
        raise ValueError(f"audio must be (B, 2, n_samples), got {tuple(audio.shape)}")
    if va is not None and (va.dim() != 3 or va.shape[-1] != 2):
        raise ValueError(f"va must be (B, T, 2), got {tuple(va.shape)}")
    if word_ids is not None and (word_ids.dim() != 4 or word_ids.shape[2:] != (2, WORD_HISTORY)):
        raise ValueError(f"word_ids must be (B, T, 2, {WORD_HISTORY}), got {tuple(word_ids.shape)}")
    if word_feats is not None and (word_feats.dim() != 4
                                   or word_feats.shape[2:] != (2, WORD_FEATURES)):
        raise ValueError(f"word_feats must be (B, T, 2, {WORD_FEATURES}), got "
                         f"{tuple(word_feats.shape)}")
    if faces is not None and c.use_face:
        frame_dims = (1,) if c.face_branch == "features" else (2, 3)
        if faces.shape[1:2] != (2,) or faces.dim() - 3 not in frame_dims:
            want = ("(B, 2, T_face, F)" if c.face_branch == "features"
                    else "(B, 2, T_face, H, W) or (B, 2, T_face, H, W, 3)")
            raise ValueError(f"faces must be {want}, got {tuple(faces.shape)}")
        if face_mask is not None and face_mask.shape != faces.shape[:3]:
            raise ValueError(f"face_mask must be {tuple(faces.shape[:3])} (B, 2, T_face), got "
                             f"{tuple(face_mask.shape)}")


def save_model(model: MMVAP, path, extra: dict[str, Any] | None = None) -> None:
    """Write ``{"config", "state_dict", "extra"}`` with ``torch.save`` (float32 weights).

    Only models built from their config alone (the default encoders) can be re-created by
    ``load_model``; a model with a custom or pretrained encoder needs that encoder rebuilt.
    """
    torch.save({"format": "haru-sim-mmvap-1", "config": model.config.to_dict(),
                "state_dict": model.state_dict(), "extra": extra or {}}, path)


def load_model(path, map_location: str = "cpu") -> tuple[MMVAP, dict[str, Any]]:
    """Inverse of ``save_model``: the model in eval mode and the ``extra`` dict."""
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except (OSError, RuntimeError, EOFError, ValueError) as err:
        raise ConfigError(f"{path}: cannot read the MM-VAP checkpoint "
                          f"({' '.join(str(err).split())[:200]})", source=path) from None
    except pickle.UnpicklingError:
        # torch's own text here is advice about weights_only, which would mislead.
        raise ConfigError(f"{path}: not an MM-VAP checkpoint (it holds Python objects beyond "
                          "tensors and plain data, or is no torch file at all)",
                          source=path) from None
    except Exception as err:  # other pickle/zip errors from a file that is not a checkpoint
        first = (str(err).strip().splitlines() or [""])[0][:120]
        raise ConfigError(f"{path}: not a torch checkpoint ({type(err).__name__}: {first})",
                          source=path) from None
    if not isinstance(data, dict) or data.get("format") != "haru-sim-mmvap-1":
        raise ConfigError(f"{path}: not an MM-VAP checkpoint written by save_model", source=path)
    if not isinstance(data.get("config"), dict) or not isinstance(data.get("state_dict"), dict):
        raise ConfigError(f"{path}: MM-VAP checkpoint without a config or weights", source=path)
    model = MMVAP(MMVAPConfig.from_dict(data["config"], source=f"{path}: config"))
    _check_weights(model, data["state_dict"], path)
    model.load_state_dict(data["state_dict"])
    extra = data.get("extra", {})
    return model.eval(), extra if isinstance(extra, dict) else {}


def _check_weights(model: nn.Module, state: dict[str, Any], path) -> None:
    """ConfigError naming the file and the first key whose weights do not fit ``model`` (a
    missing, unexpected or differently shaped tensor), instead of torch's RuntimeError."""
    expected = model.state_dict()
    for key, want in expected.items():
        if key not in state:
            raise ConfigError(f"{path}: the weights do not fit its config: {key!r} is missing "
                              f"({len(set(expected) - set(state))} of {len(expected)} tensors "
                              "missing)", source=path, field=key)
        got = state[key]
        if not isinstance(got, Tensor) or tuple(got.shape) != tuple(want.shape):
            shape = tuple(got.shape) if isinstance(got, Tensor) else type(got).__name__
            raise ConfigError(f"{path}: the weights do not fit its config: {key!r} is "
                              f"{shape}, the model needs {tuple(want.shape)}", source=path,
                              field=key)
    unexpected = [k for k in state if k not in expected]
    if unexpected:
        raise ConfigError(f"{path}: the weights do not fit its config: unexpected tensor "
                          f"{unexpected[0]!r} ({len(unexpected)} unexpected)", source=path,
                          field=unexpected[0])


def parameter_megabytes(model: nn.Module) -> float:
    """Size of the float32 weights in MB (what a checkpoint costs)."""
    return sum(p.numel() for p in model.parameters()) * 4 / 1e6

