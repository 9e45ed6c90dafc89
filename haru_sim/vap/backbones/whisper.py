"""The Whisper encoder (openai-whisper module names), its log-mel front end, the Hugging Face
key layout, and Whisper-Flamingo's gated cross-attention to AV-HuBERT visual features.

Layer names follow openai-whisper so its checkpoints load by their own keys
(``encoder.conv1``, ``encoder.positional_embedding``, ``encoder.blocks.{i}.attn.{query,key,
value,out}``, ``attn_ln``, ``mlp.0``, ``mlp.2``, ``mlp_ln``, ``encoder.ln_post``);
``hf_to_openai`` renames a Hugging Face ``WhisperModel`` / ``WhisperForConditionalGeneration``
state dict (``model.encoder.layers.{i}.self_attn.q_proj``, ``fc1``, ``embed_positions`` ...)
to those names. Rates: the log-mel runs at 100 Hz (hop 160 at 16 kHz) and ``conv2`` has stride
2, so encoder frames are 50 Hz, one per MM-VAP frame.

Whisper-Flamingo (gated cross-attention, Flamingo style): before each encoder block's
self-attention, ``x += tanh(attn_gate) * gated_x_attn(gated_x_attn_ln(x), v)`` and
``x += tanh(ff_gate) * ff(ff_ln(x))`` with ``v = video_projection_scalar *
video_projection(avhubert_features)``; the gates start at 0, so an untrained model is exactly
Whisper. Block key names are Whisper-Flamingo's (``gated_x_attn.{query,key,value,out}``,
``gated_x_attn_ln``, ``attn_gate``, ``ff_ln``, ``ff.0``, ``ff.2``, ``ff_gate``,
``encoder.video_projection``, ``encoder.video_projection_scalar``). Whisper-Flamingo puts these
layers in its text decoder; MM-VAP has no decoder, so here they sit in the encoder blocks, new
and trained (the published decoder layers are skipped when loading).
AV-HuBERT itself (a 325 M-parameter ResNet + transformer) is not re-implemented: its features
(1024-d for the large model, 25 fps) are the visual input.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from haru_sim.errors import ConfigError
from haru_sim.vap.backbones.checkpoint import (
    LoadReport,
    load_checked,
    read_torch_checkpoint,
    strip_prefix,
    unwrap_state_dict,
)

__all__ = ["WhisperDims", "WHISPER_SIZES", "WhisperEncoder", "GatedCrossAttention",
           "whisper_log_mel", "slaney_mel_filters", "hf_to_openai", "load_whisper_encoder",
           "WHISPER_LORA_TARGETS"]

SAMPLE_RATE = 16000
N_FFT = 400
MEL_HOP = 160

# Attention and feed-forward projections: the layers LoRA adapts.
WHISPER_LORA_TARGETS = ["query", "key", "value", "out", "mlp.0", "mlp.2"]


@dataclass(frozen=True)
class WhisperDims:
    """Encoder dimensions (openai-whisper ``ModelDimensions``, audio half)."""

    n_mels: int = 80
    n_ctx: int = 1500
    n_state: int = 384
    n_head: int = 6
    n_layer: int = 4


WHISPER_SIZES = {
    "tiny": WhisperDims(80, 1500, 384, 6, 4),
    "base": WhisperDims(80, 1500, 512, 8, 6),
    "small": WhisperDims(80, 1500, 768, 12, 12),
    "medium": WhisperDims(80, 1500, 1024, 16, 24),
    "large": WhisperDims(128, 1500, 1280, 20, 32),  # large-v3 (v1/v2: 80 mels)
}


# --------------------------------------------------------------------------------------------
# Log-mel front end (openai-whisper's recipe)
# --------------------------------------------------------------------------------------------
def slaney_mel_filters(n_mels: int = 80, n_fft: int = N_FFT, sample_rate: int = SAMPLE_RATE
                       ) -> Tensor:
    """Slaney-scale, area-normalised triangular filters ``(n_mels, n_fft // 2 + 1)`` (the
    filters Whisper ships, librosa's defaults)."""
    def hz_to_mel(f: Tensor) -> Tensor:
        lin = f / (200.0 / 3)
        log = 15.0 + torch.log(torch.clamp(f, min=1e-10) / 1000.0) / (math.log(6.4) / 27.0)
        return torch.where(f >= 1000.0, log, lin)

    def mel_to_hz(m: Tensor) -> Tensor:
        lin = m * (200.0 / 3)
        log = 1000.0 * torch.exp((math.log(6.4) / 27.0) * (m - 15.0))
        return torch.where(m >= 15.0, log, lin)

    fft_freqs = torch.linspace(0, sample_rate / 2, n_fft // 2 + 1, dtype=torch.float64)
    top = hz_to_mel(torch.tensor(sample_rate / 2, dtype=torch.float64))
    mel_f = mel_to_hz(torch.linspace(0.0, float(top), n_mels + 2, dtype=torch.float64))
    fdiff = mel_f.diff()
    ramps = mel_f.unsqueeze(1) - fft_freqs.unsqueeze(0)
    lower = -ramps[:-2] / fdiff[:-1].unsqueeze(1)
    upper = ramps[2:] / fdiff[1:].unsqueeze(1)
    weights = torch.clamp(torch.minimum(lower, upper), min=0.0)
    weights *= (2.0 / (mel_f[2:] - mel_f[:-2])).unsqueeze(1)
    return weights.float()


def whisper_log_mel(audio: Tensor, filters: Tensor) -> Tensor:
    """``(N, n_samples)`` 16 kHz -> ``(N, n_mels, n_samples // 160)``: centred STFT (400-point
    Hann, hop 160), power, mel, ``log10``, clamped to 8 below the clip's maximum, ``(x+4)/4``.

    The max is over the given clip: on a past-only window it reads that window only.
    """
    window = torch.hann_window(N_FFT, device=audio.device)
    stft = torch.stft(audio, N_FFT, MEL_HOP, window=window, return_complex=True)
    power = stft[..., :-1].abs() ** 2
    mel = filters.to(audio.device) @ power
    log_spec = torch.clamp(mel, min=1e-10).log10()
    peak = log_spec.amax(dim=(-2, -1), keepdim=True)
    return (torch.maximum(log_spec, peak - 8.0) + 4.0) / 4.0


def sinusoids(length: int, channels: int, max_timescale: float = 10000.0) -> Tensor:
    """Whisper's fixed positional embedding ``(length, channels)``."""
    increment = math.log(max_timescale) / (channels // 2 - 1)
    inv = torch.exp(-increment * torch.arange(channels // 2, dtype=torch.float32))
    t = torch.arange(length, dtype=torch.float32).unsqueeze(1) * inv.unsqueeze(0)
    return torch.cat([t.sin(), t.cos()], dim=1)


# --------------------------------------------------------------------------------------------
# Encoder
# --------------------------------------------------------------------------------------------
class MultiHeadAttention(nn.Module):
    """Whisper attention: ``query``/``value``/``out`` with bias, ``key`` without."""

    def __init__(self, n_state: int, n_head: int):
        super().__init__()
        self.n_head = n_head
        self.query = nn.Linear(n_state, n_state)
        self.key = nn.Linear(n_state, n_state, bias=False)
        self.value = nn.Linear(n_state, n_state)
        self.out = nn.Linear(n_state, n_state)

    def forward(self, x: Tensor, xa: Tensor | None = None) -> Tensor:
        kv = x if xa is None else xa
        n, t, d = x.shape
        q = self.query(x).view(n, t, self.n_head, -1).transpose(1, 2)
        k = self.key(kv).view(n, kv.shape[1], self.n_head, -1).transpose(1, 2)
        v = self.value(kv).view(n, kv.shape[1], self.n_head, -1).transpose(1, 2)
        y = F.scaled_dot_product_attention(q, k, v)  # scale d^-1/2 = Whisper's d^-1/4 twice
        return self.out(y.transpose(1, 2).reshape(n, t, d))


class GatedCrossAttention(nn.Module):
    """Flamingo gated cross-attention + gated feed-forward (Whisper-Flamingo key names)."""

    def __init__(self, n_state: int, n_head: int):
        super().__init__()
        self.gated_x_attn = MultiHeadAttention(n_state, n_head)
        self.gated_x_attn_ln = nn.LayerNorm(n_state)
        self.attn_gate = nn.Parameter(torch.zeros(1))
        self.ff_ln = nn.LayerNorm(n_state)
        self.ff = nn.Sequential(nn.Linear(n_state, 4 * n_state), nn.GELU(),
                                nn.Linear(4 * n_state, n_state))
        self.ff_gate = nn.Parameter(torch.zeros(1))

    def forward(self, x: Tensor, xv: Tensor) -> Tensor:
        x = x + self.gated_x_attn(self.gated_x_attn_ln(x), xv) * self.attn_gate.tanh()
        return x + self.ff(self.ff_ln(x)) * self.ff_gate.tanh()


class ResidualAttentionBlock(nn.Module):
    def __init__(self, n_state: int, n_head: int):
        super().__init__()
        self.attn = MultiHeadAttention(n_state, n_head)
        self.attn_ln = nn.LayerNorm(n_state)
        self.mlp = nn.Sequential(nn.Linear(n_state, 4 * n_state), nn.GELU(),
                                 nn.Linear(4 * n_state, n_state))
        self.mlp_ln = nn.LayerNorm(n_state)

    def forward(self, x: Tensor) -> Tensor:
        x = x + self.attn(self.attn_ln(x))
        return x + self.mlp(self.mlp_ln(x))


class WhisperEncoder(nn.Module):
    """``mel (N, n_mels, 2T)`` -> ``(N, T, n_state)``; ``T <= n_ctx`` (a window shorter than
    30 s uses the first ``T`` positional embeddings).

    ``video_dim``: when set, Whisper-Flamingo's gated cross-attention layers (one per block,
    ``flamingo.{i}``) and ``video_projection`` are added; ``forward`` then needs ``video
    (N, T_v, video_dim)``.
    """

    def __init__(self, dims: WhisperDims, video_dim: int | None = None):
        super().__init__()
        self.dims = dims
        self.conv1 = nn.Conv1d(dims.n_mels, dims.n_state, 3, padding=1)
        self.conv2 = nn.Conv1d(dims.n_state, dims.n_state, 3, stride=2, padding=1)
        self.register_buffer("positional_embedding", sinusoids(dims.n_ctx, dims.n_state))
        self.blocks = nn.ModuleList(ResidualAttentionBlock(dims.n_state, dims.n_head)
                                    for _ in range(dims.n_layer))
        self.ln_post = nn.LayerNorm(dims.n_state)
        self.video_dim = video_dim
        self.flamingo: nn.ModuleList | None = None
        if video_dim is not None:
            self.video_projection = nn.Linear(video_dim, dims.n_state)
            self.video_projection_scalar = nn.Parameter(torch.tensor(1.0))
            self.flamingo = nn.ModuleList(GatedCrossAttention(dims.n_state, dims.n_head)
                                          for _ in range(dims.n_layer))

    def whisper_state_dict(self) -> dict[str, Tensor]:
        """The state dict without the Flamingo layers (what a Whisper checkpoint holds)."""
        return {k: v for k, v in self.state_dict().items()
                if not k.startswith(("flamingo.", "video_projection"))}

    def embed(self, mel: Tensor) -> Tensor:
        """The convolutional stem and positional embedding: ``mel`` -> the first block's input
        ``(N, T, n_state)`` (what a cache of the frozen layers below a LoRA-adapted block
        starts from)."""
        x = F.gelu(self.conv1(mel))
        x = F.gelu(self.conv2(x)).transpose(1, 2)
        if x.shape[1] > self.dims.n_ctx:
            raise ValueError(f"{x.shape[1]} frames exceed Whisper's {self.dims.n_ctx}-frame "
                             "context (30 s)")
        return x + self.positional_embedding[: x.shape[1]]

    def forward(self, mel: Tensor, video: Tensor | None = None) -> Tensor:
        x = self.embed(mel)
        xv = None
        if self.flamingo is not None:
            if video is None:
                raise ValueError("Whisper-Flamingo needs AV-HuBERT features (N, T_v, "
                                 f"{self.video_dim})")
            xv = self.video_projection_scalar * self.video_projection(video)
        for i, block in enumerate(self.blocks):
            if self.flamingo is not None:
                x = self.flamingo[i](x, xv)
            x = block(x)
        return self.ln_post(x)


# --------------------------------------------------------------------------------------------
# Checkpoint layouts
# --------------------------------------------------------------------------------------------
_HF_RENAMES = (("self_attn.q_proj", "attn.query"), ("self_attn.k_proj", "attn.key"),
               ("self_attn.v_proj", "attn.value"), ("self_attn.out_proj", "attn.out"),
               ("self_attn_layer_norm", "attn_ln"), ("final_layer_norm", "mlp_ln"),
               ("fc1", "mlp.0"), ("fc2", "mlp.2"))


def hf_to_openai(state: Mapping[str, Tensor]) -> dict[str, Tensor]:
    """Rename a Hugging Face Whisper encoder state dict (``encoder.``-relative keys) to
    openai-whisper names. Keys it does not recognise pass through unchanged (and are then
    refused by the loader, naming them)."""
    out = {}
    for k, v in state.items():
        new = k
        if k == "embed_positions.weight":
            new = "positional_embedding"
        elif k.startswith("layer_norm."):
            new = "ln_post." + k[len("layer_norm."):]
        elif k.startswith("layers."):
            new = "blocks." + k[len("layers."):]
            for a, b in _HF_RENAMES:
                new = new.replace("." + a + ".", "." + b + ".")
        out[new] = v
    return out


def detect_layout(state: Mapping[str, Tensor]) -> str:
    """"openai", "hf" or "whisper-flamingo" from the key names of a full checkpoint."""
    keys = list(state)
    if any("encoder.video_projection" in k for k in keys):
        return "whisper-flamingo"
    if any(k.startswith(("encoder.layers.", "model.encoder.layers.")) for k in keys):
        return "hf"
    return "openai"


def encoder_state(state: Mapping[str, Tensor], layout: str | None = None
                  ) -> tuple[dict[str, Tensor], str, list[str]]:
    """The encoder half of a full Whisper / Whisper-Flamingo / HF checkpoint, in openai names
    relative to the encoder; and the prefixes of the keys that MM-VAP does not use."""
    layout = layout or detect_layout(state)
    if layout == "hf":
        flat = strip_prefix(state, ("model.",))
        enc = {k[len("encoder."):]: v for k, v in flat.items() if k.startswith("encoder.")}
        other = sorted({k.split(".")[0] + "." for k in flat if not k.startswith("encoder.")})
        return hf_to_openai(enc), layout, other
    flat = strip_prefix(state, ("model.", "module."))
    enc = {k[len("encoder."):]: v for k, v in flat.items() if k.startswith("encoder.")}
    other = sorted({k.split(".")[0] + "." for k in flat if not k.startswith("encoder.")})
    return enc, layout, other


def load_whisper_encoder(encoder: WhisperEncoder, source: str | Mapping[str, Tensor],
                         layout: str | None = None) -> LoadReport:
    """Load the Whisper weights of a checkpoint (a path or a state dict) into ``encoder``.

    Accepted: openai-whisper ``.pt`` (``{"dims", "model_state_dict"}``), a Hugging Face state
    dict, a Whisper-Flamingo Lightning checkpoint (``model.encoder.*``; its AV-HuBERT tower
    ``encoder.video_model.*`` and decoder are skipped; its ``video_projection`` loads when the
    encoder has Flamingo layers). The Flamingo cross-attention layers are new in the encoder
    and keep their init (gates at 0).
    """
    raw = read_torch_checkpoint(source) if isinstance(source, str) else source
    state = unwrap_state_dict(raw, ("model_state_dict", "state_dict", "model"))
    enc, layout, other = encoder_state(state, layout)
    skip = [p for p in other] + ["video_model."]
    target = encoder
    if encoder.flamingo is not None:
        # Whisper weights (+ the projection when the file has it) into a Flamingo encoder.
        own = encoder.state_dict()
        fill = {k: v for k, v in own.items() if k.startswith("flamingo.")}
        if "video_projection.weight" not in enc:
            fill.update({k: v for k, v in own.items() if k.startswith("video_projection")})
        enc = {**fill, **enc}
    else:
        skip.append("video_projection")
    report = load_checked(target, enc, f"whisper ({layout})", unused_prefixes=skip)
    if encoder.flamingo is None and not any(k.startswith("blocks.") for k in enc):
        raise ConfigError("checkpoint holds no Whisper encoder blocks")
    return report
