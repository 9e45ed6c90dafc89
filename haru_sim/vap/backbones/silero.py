"""Silero VAD (v5/v6, 16 kHz) as a causal MM-VAP audio front-end, trained on real speech.

The ``silero-vad`` package ships the network's weights as ``silero_vad_16k.safetensors`` (MIT);
:class:`SileroVAD` is that network in PyTorch with the file's own key names (``stft_conv``,
``conv1`` .. ``conv4``, ``lstm_cell``, ``final_conv``). Every 512 samples (32 ms) it reads the
new chunk plus the 64 samples before it (zeros before the stream's start), a learned STFT (256
points, hop 128), four convolutions and an LSTM cell, and gives the speech probability of the
chunk. It is checked against the package's own TorchScript model (``silero_vad.jit``) in the
tests.

:class:`SileroFrontEnd` turns it into a per-speaker ``AudioEncoder`` at 50 Hz:
``(N, S) -> (N, S // 320, 129)``, the chunk's speech probability and the LSTM's hidden state
(128 values). Chunks are on a 31.25 Hz grid; model frame ``t`` (ending at sample
``320 (t + 1)``) reads the newest chunk that has ended by then, chunk
``floor(320 (t + 1) / 512) - 1`` (zeros before the first chunk ends): a sample-and-hold
resampling, causal by construction (output ``t`` reads samples ``< 320 (t + 1)`` only), with a
delay of 0-32 ms. ``step`` runs the LSTM one chunk at a time as chunks complete and gives the
same numbers as ``forward`` (tested).

The network stays frozen (no LoRA: its features are cached once per corpus for training, see
``haru_sim.vap.backbones.feature_cache``); what learns is MM-VAP above it.

Importing the ``silero_vad`` package sets torch's thread count to 1 as a side effect, so the
weights are located through the import system without importing it.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from haru_sim.errors import ConfigError

__all__ = ["SileroVAD", "SileroFrontEnd", "silero_weights_path", "load_silero",
           "SILERO_CHUNK", "SILERO_CONTEXT", "SILERO_FEATURES", "SILERO_FILE"]

SILERO_CHUNK = 512  # samples per chunk at 16 kHz
SILERO_CONTEXT = 64  # samples of the previous chunk read with each chunk
SILERO_HIDDEN = 128
SILERO_FEATURES = 1 + SILERO_HIDDEN  # speech probability + LSTM hidden state
SILERO_FILE = "silero_vad_16k.safetensors"


class SileroVAD(nn.Module):
    """The 16 kHz Silero VAD network; module names follow ``silero_vad_16k.safetensors``."""

    n_fft, stft_hop, pad = 256, 128, 64

    def __init__(self):
        super().__init__()
        self.stft_conv = nn.Conv1d(1, 2 * (self.n_fft // 2 + 1), self.n_fft, self.stft_hop,
                                   bias=False)
        self.conv1 = nn.Conv1d(129, 128, 3, padding=1)
        self.conv2 = nn.Conv1d(128, 64, 3, stride=2, padding=1)
        self.conv3 = nn.Conv1d(64, 64, 3, stride=2, padding=1)
        self.conv4 = nn.Conv1d(64, 128, 3, padding=1)
        self.lstm_cell = nn.LSTMCell(SILERO_HIDDEN, SILERO_HIDDEN)
        self.final_conv = nn.Conv1d(SILERO_HIDDEN, 1, 1)

    def encode(self, windows: Tensor) -> Tensor:
        """``(M, 576)`` chunks with their 64 samples of context -> ``(M, 128)`` (before the
        LSTM); each row on its own, so any number of chunks can be encoded at once."""
        x = F.pad(windows, (0, self.pad), mode="reflect").unsqueeze(1)
        x = self.stft_conv(x)
        cut = self.n_fft // 2 + 1
        x = torch.sqrt(x[:, :cut] ** 2 + x[:, cut:] ** 2)
        for conv in (self.conv1, self.conv2, self.conv3, self.conv4):
            x = F.relu(conv(x))
        return x.squeeze(-1)

    def decode(self, h: Tensor) -> Tensor:
        """LSTM hidden state ``(M, 128)`` -> speech probability ``(M,)``."""
        return torch.sigmoid(self.final_conv(F.relu(h).unsqueeze(-1))).mean(-1).squeeze(-1)

    def forward(self, windows: Tensor, state: tuple[Tensor, Tensor] | None = None
                ) -> tuple[Tensor, Tensor, tuple[Tensor, Tensor]]:
        """``(N, K, 576)`` consecutive chunks -> probabilities ``(N, K)``, hidden states
        ``(N, K, 128)`` and the LSTM state after the last chunk."""
        n, k = windows.shape[:2]
        enc = self.encode(windows.reshape(n * k, -1)).reshape(n, k, -1)
        hs = []
        for i in range(k):  # the LSTM cell is sequential in time
            state = self.lstm_cell(enc[:, i], state)
            hs.append(state[0])
        h = torch.stack(hs, 1) if hs else enc.new_zeros(n, 0, SILERO_HIDDEN)
        return self.decode(h.reshape(n * k, -1)).reshape(n, k), h, state


def silero_weights_path(ref: str | None = "pkg:silero_vad") -> Path:
    """``pkg:silero_vad`` (the installed package's ``data/`` folder, found without importing
    it), a folder holding ``silero_vad_16k.safetensors``, or that file itself."""
    ref = ref or "pkg:silero_vad"
    if ref.startswith("pkg:"):
        name = ref[4:]
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise ConfigError(f"checkpoint {ref!r}: package {name!r} is not installed "
                              "(pip install silero-vad)")
        path = Path(next(iter(spec.submodule_search_locations))) / "data" / SILERO_FILE
    else:
        path = Path(ref)
        if path.is_dir():
            path = path / SILERO_FILE
    if not path.is_file():
        raise ConfigError(f"checkpoint {ref}: {path} not found (nothing is downloaded)")
    return path


def load_silero(ref: str | None = "pkg:silero_vad") -> tuple[SileroVAD, str]:
    """The network with the weights of ``ref`` (see :func:`silero_weights_path`), strictly:
    a missing, unexpected or differently shaped tensor is a ``ConfigError`` naming the key."""
    from safetensors.torch import load_file

    from haru_sim.vap.backbones.checkpoint import load_checked

    path = silero_weights_path(ref)
    try:
        state = load_file(str(path))
    except Exception as err:  # safetensors raises its own error types
        raise ConfigError(f"{path}: not a safetensors file ({err})") from None
    model = SileroVAD()
    load_checked(model, state, f"Silero VAD ({path})")
    return model.eval(), f"Silero VAD 16 kHz ({path})"


class SileroFrontEnd(nn.Module):
    """Causal 50 Hz per-speaker features from Silero VAD (see the module docstring):
    ``forward(waveform (N, S)) -> (N, S // hop, 129)``, ``[probability, hidden (128)]``;
    with ``features="probability"`` the probability alone, ``(N, S // hop, 1)``."""

    causal = True

    def __init__(self, vad: SileroVAD, hop: int = 320, features: str = "all"):
        super().__init__()
        if features not in ("all", "probability"):
            raise ConfigError(f"Silero features {features!r}: choose 'all' or 'probability'")
        self.vad, self.hop, self.features = vad, hop, features
        self.dim = SILERO_FEATURES if features == "all" else 1

    @property
    def receptive_field_frames(self) -> None:
        return None  # an LSTM: unbounded

    def chunk_of_frame(self, n_frames: int) -> Tensor:
        """``(n_frames,)``: the chunk each model frame reads (-1: none has ended yet)."""
        t = torch.arange(n_frames)
        return (t + 1) * self.hop // SILERO_CHUNK - 1

    def chunk_features(self, waveform: Tensor) -> Tensor:
        """``(N, S)`` -> ``(N, S // 512, 129)`` per whole chunk."""
        n, s = waveform.shape
        k = s // SILERO_CHUNK
        x = torch.cat([waveform.new_zeros(n, SILERO_CONTEXT), waveform[:, : k * SILERO_CHUNK]], 1)
        windows = x.unfold(1, SILERO_CHUNK + SILERO_CONTEXT, SILERO_CHUNK)  # (N, K, 576)
        prob, h, _ = self.vad(windows.contiguous())
        return torch.cat([prob.unsqueeze(-1), h], -1)

    def forward(self, waveform: Tensor) -> Tensor:
        waveform = waveform.float()
        n_frames = waveform.shape[1] // self.hop
        feats = self.chunk_features(waveform)[..., : self.dim]
        return self._hold(feats, self.chunk_of_frame(n_frames))

    @staticmethod
    def _hold(feats: Tensor, idx: Tensor) -> Tensor:
        padded = torch.cat([feats.new_zeros(feats.shape[0], 1, feats.shape[-1]), feats], 1)
        return padded[:, (idx + 1).clamp(max=padded.shape[1] - 1)]

    # ---- streaming ----
    def init_state(self, n: int, device=None) -> dict:
        return {"pending": None, "lstm": None, "last": None, "samples": 0}

    def step(self, hop_samples: Tensor, state: dict) -> tuple[Tensor, dict]:
        """One model frame ``(N, hop)`` -> ``(N, 129)``: run every chunk that completed."""
        hop_samples = hop_samples.float()
        n = hop_samples.shape[0]
        if state["pending"] is None:
            state["pending"] = hop_samples.new_zeros(n, SILERO_CONTEXT)
            state["last"] = hop_samples.new_zeros(n, self.dim)
        buf = torch.cat([state["pending"], hop_samples], 1)
        while buf.shape[1] >= SILERO_CONTEXT + SILERO_CHUNK:
            window = buf[:, : SILERO_CONTEXT + SILERO_CHUNK]
            prob, h, state["lstm"] = self.vad(window.unsqueeze(1), state["lstm"])
            state["last"] = torch.cat([prob, h[:, 0]], -1)[:, : self.dim]
            buf = buf[:, SILERO_CHUNK:]
        state["pending"] = buf
        return state["last"], state
