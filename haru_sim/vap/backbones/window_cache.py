"""Whisper with LoRA on its last block(s), trained from a cache of the frozen layers below.

The causal Whisper encoder (``PastWindowEncoder`` around ``WhisperWindowCore``) re-runs Whisper
on the last ``window`` frames every ``stride`` frames and keeps the last ``stride`` rows of each
run. When LoRA adapts only blocks ``k .. L-1`` (``lora_targets`` naming ``blocks.<i>.``
modules, e.g. ``blocks.3.attn.query``), everything below block ``k`` (the log-mel, the
convolutional stem, the positional embedding, blocks ``0 .. k-1``) is frozen, and its output
for each window is the same in every epoch. It is computed once per session (and rendition)
and kept on disk; a training step runs only blocks ``k .. L-1`` with their adapters,
``ln_post``, and MM-VAP above. The last block runs its queries, output projection and
feed-forward on the ``stride`` kept rows only (its keys and values still span the window),
which is what the full encoder computes for those rows, since Whisper's self-attention has no
mask and no relative positions.

Layout: ``<session>.npy`` float16 ``(R + 1, 2, J, W, d)``: renditions (0 = clean, as in
``feature_cache``), speakers, the session's ``J = ceil(T / stride) - 1`` windows (window ``j``
ends at frame ``(j + 1) * stride`` and gives frames ``[(j + 1) * stride, (j + 2) * stride)``),
``W = window`` rows of ``d`` values (384 for tiny). Windows are those of the whole session (what
streaming sees), not of each training chunk alone.

Cost (measured figures in ``docs/backbones.md``): the cache holds ``window / stride`` copies of
every frame's ``d`` values (2 s / 0.2 s windows of tiny: 10 x 384 float16 per speaker-frame,
2.8 GB per corpus hour of two-channel audio); building it costs one causal pass of the frozen
layers (blocks ``0 .. k-1`` of every window) per rendition. A step then costs the adapted
blocks on ``window / stride`` rows per frame for keys and values, one row for the rest.

``WindowFeatureSource`` plugs this into ``feature_cache``'s trainer (chosen when the Whisper
front-end has trainable adapters); ``feature_cache.forward_from_windows`` is ``MMVAP.forward``
from the cached windows (equal to it on the audio; tested).
"""

from __future__ import annotations

import json
import os
import zlib
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from haru_sim.errors import ConfigError
from haru_sim.vap.model import MMVAP

__all__ = ["whisper_window_parts", "first_adapted_block", "session_windows", "tail_frames",
           "WindowFeatureSource", "window_cache_bytes"]

CACHE_STAMP = "cache.json"


def whisper_window_parts(model: MMVAP):
    """``(PastWindowEncoder, WhisperWindowCore)`` of a model whose audio front-end is the causal
    Whisper encoder, or None for any other front-end."""
    from haru_sim.vap.backbones import WhisperWindowCore
    from haru_sim.vap.backbones.windowed import PastWindowEncoder

    enc = getattr(model.audio_encoder, "encoder", None)
    if isinstance(enc, PastWindowEncoder) and isinstance(enc.core, WhisperWindowCore):
        if getattr(model.audio_encoder, "reads_faces", False):
            return None  # Whisper-Flamingo reads faces in every block: nothing to cache
        return enc, enc.core
    return None


def first_adapted_block(model: MMVAP) -> int | None:
    """Index of the first Whisper block with trainable weights (the cache holds that block's
    input); None when the front-end is frozen whole. ``ConfigError`` if the layers below the
    blocks (stem, positional embedding) train: they could not be cached."""
    parts = whisper_window_parts(model)
    if parts is None:
        raise ConfigError("a window cache needs the causal Whisper front-end (backbone.audio: "
                          "whisper)")
    encoder = parts[1].encoder
    for name, p in encoder.named_parameters():
        if p.requires_grad and not name.startswith(("blocks.", "ln_post.")):
            raise ConfigError(f"Whisper layer {name!r} trains, so the layers below the adapted "
                              "blocks cannot be cached; adapt blocks only (lora_targets "
                              "blocks.<i>.<layer>)")
    for i, block in enumerate(encoder.blocks):
        if any(p.requires_grad for p in block.parameters()):
            return i
    return None


def window_cache_bytes(frames: int, window: int, stride: int, dim: int, renditions: int = 0
                       ) -> int:
    """Bytes of one session's cache: ``(R + 1) x 2 x J x W x d`` float16."""
    n_windows = max(0, -(-frames // stride) - 1)
    return (renditions + 1) * 2 * n_windows * window * dim * 2


@torch.no_grad()
def session_windows(model: MMVAP, audio: np.ndarray, n_frames: int, block: int,
                    batch_windows: int = 32) -> np.ndarray:
    """``audio (2, n)`` -> the input of Whisper block ``block`` for each past-only window of
    the session, ``(2, J, W, d)`` float32 (``J`` for ``n_frames`` frames; audio zero-padded or
    cut to them)."""
    from haru_sim.vap.backbones.whisper import whisper_log_mel

    windowed, core = whisper_window_parts(model)
    w, s, hop = windowed.window, windowed.stride, windowed.hop
    encoder = core.encoder
    x = np.zeros((2, n_frames * hop), np.float32)
    m = min(x.shape[1], audio.shape[1])
    x[:, :m] = audio[:, :m]
    padded = torch.from_numpy(np.concatenate([np.zeros((2, w * hop), np.float32), x], 1))
    n_windows = max(0, -(-n_frames // s) - 1)
    out = np.zeros((2, n_windows, w, encoder.dims.n_state), np.float32)
    for j0 in range(0, n_windows, batch_windows):
        ends = [(j + 1) * s for j in range(j0, min(n_windows, j0 + batch_windows))]
        clips = torch.stack([padded[:, e * hop:(e + w) * hop] for e in ends], 1)  # (2, K, w*hop)
        h = encoder.embed(whisper_log_mel(clips.flatten(0, 1), core.filters))
        for blk in encoder.blocks[:block]:
            h = blk(h)
        out[:, j0:j0 + len(ends)] = h.reshape(2, len(ends), w, -1).numpy()
    return out


def _kept_rows(blk, x: Tensor, s: int) -> Tensor:
    """Whisper block on ``x (M, W, d)`` for the last ``s`` rows only (keys over all rows)."""
    h = blk.attn_ln(x)
    y = x[:, -s:] + blk.attn(h[:, -s:], h)
    return y + blk.mlp(blk.mlp_ln(y))


def tail_frames(model: MMVAP, windows: Tensor, valid: Tensor, block: int) -> Tensor:
    """Cached inputs of block ``block`` for consecutive windows, ``windows (N, K, W, d)`` with
    ``valid (N, K)`` (False: no such window, zeros out) -> the encoder's per-frame outputs
    ``(N, K * stride, d)`` (the frames those windows give)."""
    windowed, core = whisper_window_parts(model)
    encoder, s = core.encoder, windowed.stride
    n, k, w, d = windows.shape
    h = windows.reshape(n * k, w, d).float()
    blocks = list(encoder.blocks)[block:]
    for blk in blocks[:-1]:
        h = blk(h)
    h = _kept_rows(blocks[-1], h, s) if blocks else h[:, -s:]
    h = encoder.ln_post(h).reshape(n, k, s, d)
    h = h * valid.reshape(n, k, 1, 1).to(h.dtype)
    return h.reshape(n, k * s, d)


def _fingerprint(model: MMVAP, block: int) -> dict[str, Any]:
    """What the cached windows depend on: the frozen layers below ``block``, the windowing."""
    windowed, core = whisper_window_parts(model)
    crc = 0
    for name, t in sorted(core.encoder.state_dict().items()):
        if name.startswith("blocks.") and int(name.split(".")[1]) >= block:
            continue
        if name.startswith("ln_post."):
            continue
        crc = zlib.crc32(name.encode(), crc)
        crc = zlib.crc32(t.detach().cpu().contiguous().numpy().tobytes(), crc)
    return {"kind": "whisper windows", "block": block, "window": windowed.window,
            "stride": windowed.stride, "hop": windowed.hop, "weights_crc32": crc}


class WindowFeatureSource:
    """Cached Whisper windows for ``feature_cache``'s trainer: ``build`` (once per corpus),
    ``chunk`` (one training chunk's windows), ``forward`` (the model above the cache)."""

    def __init__(self, model: MMVAP, block: int):
        windowed, _ = whisper_window_parts(model)
        self.block = block
        self.window, self.stride = windowed.window, windowed.stride
        self.root: Path | None = None

    def build(self, model: MMVAP, dialogues, root: str | Path, augment_cfg, renditions: int,
              seed: int, progress: bool = True) -> None:
        """Compute (or reuse) the cache in ``root``; a folder made with other settings is a
        ``ConfigError``. Sessions are written one by one (atomically): a killed build resumes."""
        from tqdm import tqdm

        from haru_sim.vap.augment import degrade_audio, rendition_rng

        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        stamp = json.loads(json.dumps({"frontend": _fingerprint(model, self.block),
                                       "channel_augment": asdict(augment_cfg),
                                       "renditions": renditions, "seed": seed}))
        stamp_path = root / CACHE_STAMP
        if stamp_path.exists():
            old = json.loads(stamp_path.read_text())
            if {k: v for k, v in old.items() if k != "sessions"} != stamp:
                raise ConfigError(f"{root}: a feature cache made with other settings (front-end, "
                                  "adapted blocks, windows, augmentation, renditions or seed); "
                                  "use a new folder", source=root)
        stamp_path.write_text(json.dumps({**stamp, "sessions": [d.id for d in dialogues]},
                                         indent=1))
        hop = model.config.hop
        for d in tqdm(dialogues, desc="whisper windows", unit="session", disable=not progress):
            path = root / f"{d.id}.npy"
            if path.exists():
                continue
            if d.audio is None:
                raise ConfigError(f"dialogue {d.id!r} has no audio; the front-end reads audio")
            va = d.va_frames(model.config.frame_hz)
            audio = np.asarray(d.audio.read(0.0, None), np.float32)
            tmp = root / f"{d.id}.tmp.npy"
            arr = None
            for r in range(renditions + 1):
                x = audio if r == 0 else degrade_audio(audio, augment_cfg,
                                                       rendition_rng(seed, d.id, r), va, hop)
                win = session_windows(model, x, len(va), self.block)
                if arr is None:  # written rendition by rendition: one session can be GBs
                    arr = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.float16,
                                                    shape=(renditions + 1, *win.shape))
                arr[r] = win.astype(np.float16)
            assert arr is not None
            arr.flush()
            del arr
            os.replace(tmp, path)
        self.root = root

    def chunk(self, session: str, rendition: int, start: int, n: int) -> tuple[Tensor, Tensor]:
        """Windows giving frames ``[start, start + n)``: ``(2, n / stride, W, d)`` and which of
        them exist ``(2, n / stride)`` (before the first window and after the last one: zeros;
        the last window's frames may run past the session's end, where the loss is masked)."""
        s = self.stride
        if start % s or n % s:
            raise ConfigError(f"chunks must start and last whole strides of the Whisper "
                              f"windows ({s} frames): chunk at frame {start}, {n} frames (set "
                              "chunk_seconds / chunk_hop_seconds to multiples of "
                              "backbone.stride_seconds)")
        assert self.root is not None
        arr = np.load(self.root / f"{session}.npy", mmap_mode="r")
        k = n // s
        first = start // s - 1  # window j gives frames [(j + 1) s, (j + 2) s)
        lo, hi = max(0, first), min(arr.shape[2], first + k)
        out = np.zeros((2, k, *arr.shape[3:]), np.float32)
        valid = np.zeros((2, k), bool)
        if hi > lo:
            out[:, lo - first:hi - first] = arr[rendition, :, lo:hi]
            valid[:, lo - first:hi - first] = True
        return torch.from_numpy(out), torch.from_numpy(valid)

    def batch(self, items: list[dict], picks: list[int], n: int) -> tuple[Tensor, Tensor]:
        parts = [self.chunk(it["dialogue"], r, it["start"], n)
                 for it, r in zip(items, picks, strict=True)]
        return torch.stack([p[0] for p in parts]), torch.stack([p[1] for p in parts])

    def frames(self, model: MMVAP, feats: Tensor, valid: Tensor | None) -> Tensor:
        """Cached windows ``(B, 2, K, W, d)`` -> the front-end's per-frame output
        ``(B, 2, K * stride, d)`` through the adapted blocks (``tail_frames``)."""
        assert valid is not None
        b, _, k, w, d = feats.shape
        out = tail_frames(model, feats.reshape(2 * b, k, w, d), valid.reshape(2 * b, k),
                          self.block)
        return out.reshape(b, 2, out.shape[1], d)
