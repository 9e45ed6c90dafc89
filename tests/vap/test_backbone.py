"""Encoders and the pretrained-backbone interface: causal front end, LoRA, trainable new layers."""

from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

from haru_sim.errors import ConfigError
from haru_sim.vap.backbone import (
    AudioEncoder,
    CausalConv1d,
    CausalConvStack,
    CausalLogMel,
    ConvAudioEncoder,
    FaceCNNEncoder,
    FaceEncoder,
    LoraSettings,
    PretrainedBackbone,
    apply_lora,
    assert_new_layers_trainable,
    check_causal,
    window_mask,
)
from haru_sim.vap.loss import mmvap_loss
from haru_sim.vap.model import MMVAP, MMVAPConfig
from haru_sim.vap.streaming import StreamingMMVAP, stream_offline

HOP = 320


def tiny_transformer(d_model: int = 16, layers: int = 2) -> nn.Module:
    """Stands in for a downloaded pretrained encoder (no download is possible here)."""
    torch.manual_seed(123)
    layer = nn.TransformerEncoderLayer(d_model, nhead=2, dim_feedforward=32, dropout=0.0,
                                       batch_first=True)
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


def tiny_config(**kw) -> MMVAPConfig:
    base = dict(dim=32, heads=2, conv_layers=2, conv_kernel=3, self_layers=1, cross_layers=1,
                context_seconds=0.3, face_context_seconds=0.2, face_size=16, dropout=0.0)
    base.update(kw)
    return MMVAPConfig(**base)


def backbone_model(**kw) -> tuple[MMVAP, PretrainedBackbone]:
    backbone = PretrainedBackbone(tiny_transformer(), encoder_dim=16, dim=32,
                                  lora=LoraSettings(target_modules=["linear1", "linear2"], r=4),
                                  context_frames=4, **kw)
    torch.manual_seed(0)
    return MMVAP(tiny_config(), audio_encoder=backbone), backbone


def batch(n_frames: int = 40, b: int = 2, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    return dict(audio=torch.randn(b, 2, n_frames * HOP, generator=g) * 0.1,
                faces=torch.randint(0, 256, (b, 2, n_frames // 2, 16, 16), generator=g,
                                    dtype=torch.uint8),
                face_mask=torch.ones(b, 2, n_frames // 2, dtype=torch.bool))


# ---- causal front end ------------------------------------------------------------------------
def test_logmel_frame_t_reads_only_samples_up_to_the_end_of_frame_t():
    mel = CausalLogMel(hop=HOP, n_fft=512)
    x = torch.randn(1, 20 * HOP + 100)  # a trailing partial hop is dropped
    base = mel(x)
    assert base.shape == (1, 20, 40)
    for s in (0, 5 * HOP - 1, 5 * HOP, 12 * HOP + 7):
        y = x.clone()
        y[0, s] += 1.0
        changed = (mel(y) - base).abs().amax(-1)[0] > 0
        expected = torch.tensor([(t + 1) * HOP - 512 <= s < (t + 1) * HOP for t in range(20)])
        assert torch.equal(changed, expected), s


def test_logmel_matches_a_left_padded_torch_stft():
    mel = CausalLogMel(hop=HOP, n_fft=512)
    x = torch.randn(2, 16000)
    ref = torch.stft(torch.nn.functional.pad(x, (512 - HOP, 0)), n_fft=512, hop_length=HOP,
                     window=torch.hann_window(512), center=False, return_complex=True)
    ref = torch.log(ref.abs().square().transpose(1, 2) @ mel.filters + 1e-6)
    assert torch.allclose(mel(x), ref, atol=1e-3)


def test_causal_convs_step_like_forward():
    torch.manual_seed(0)
    stack = CausalConvStack(dim=8, n_layers=3, kernel=3).eval()
    x = torch.randn(2, 30, 8)
    offline = stack(x)
    state = stack.init_state(2)
    steps = []
    for t in range(30):
        y, state = stack.step(x[:, t], state)
        steps.append(y)
    assert torch.allclose(torch.stack(steps, 1), offline, atol=1e-5)
    assert stack.receptive_field_frames == 1 + 2 * (1 + 2 + 4)


def test_check_causal_tells_causal_from_centred_convolution():
    torch.manual_seed(0)
    causal = CausalConv1d(4, 4, kernel=5)
    centred = nn.Conv1d(4, 4, 5, padding=2)
    x = torch.randn(1, 20, 4)
    assert check_causal(causal, x, time_dim=1)
    assert not check_causal(lambda z: centred(z.transpose(1, 2)).transpose(1, 2), x, time_dim=1)
    enc = ConvAudioEncoder(dim=8, n_layers=2).eval()
    assert check_causal(enc, torch.randn(1, 15 * HOP), time_dim=1, steps_per_frame=HOP)


def test_face_cnn_embeds_each_frame_on_its_own():
    torch.manual_seed(0)
    enc = FaceCNNEncoder(dim=8).eval()
    faces = torch.randint(0, 256, (1, 6, 16, 16), dtype=torch.uint8)
    base = enc(faces)
    faces[0, 3] = 255 - faces[0, 3]
    changed = (enc(faces) - base).abs().amax(-1)[0] > 0
    assert changed.tolist() == [False, False, False, True, False, False]


def test_default_encoders_meet_the_protocols():
    assert isinstance(ConvAudioEncoder(dim=8), AudioEncoder)
    assert isinstance(FaceCNNEncoder(dim=8), FaceEncoder)


def test_window_mask_is_causal_and_bounded():
    m = window_mask(6, 6, 3)
    assert m[5].tolist() == [False, False, False, True, True, True]
    assert m[0].tolist() == [True, False, False, False, False, False]
    with pytest.raises(ConfigError):
        window_mask(4, 4, 0)


# ---- LoRA on a frozen pretrained encoder (public-code bug 7, docs/references.md) ------------------------------------------
def test_lora_trains_adapters_and_new_layers_while_the_base_stays_frozen():
    model, backbone = backbone_model()
    model.train()
    base = {n: p.detach().clone() for n, p in backbone.encoder.named_parameters()
            if "lora_" not in n}
    assert base and all(not p.requires_grad for n, p in backbone.encoder.named_parameters()
                        if "lora_" not in n)
    assert_new_layers_trainable(model)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    x = batch()
    va = (torch.rand(2, 40, 2) > 0.5).float()
    labels = torch.randint(0, 256, (2, 40))  # a 0.8 s chunk has no real 2 s future: any labels
    for _ in range(2):  # lora_B starts at 0, so lora_A only gets gradient from step 2
        opt.zero_grad()
        mmvap_loss(model(**x), va, labels).total.backward()
        opt.step()
    params = dict(model.named_parameters())
    for n, p in backbone.encoder.named_parameters():
        if "lora_" in n:
            assert p.requires_grad and p.grad is not None and p.grad.abs().sum() > 0, n
        else:
            assert p.grad is None, n
            assert torch.equal(p, base[n]), n  # unchanged by the optimizer
    new_layers = [n for n in params if n.startswith(
        ("audio_encoder.in_proj", "audio_encoder.out_proj", "face_fusion", "cross_blocks",
         "speaker_blocks", "va_head", "vap_head", "face_encoder"))]
    assert new_layers
    for n in new_layers:
        assert params[n].grad is not None and params[n].grad.abs().sum() > 0, n


def test_frozen_new_layers_are_refused():
    model, _ = backbone_model()
    for p in model.vap_head.parameters():
        p.requires_grad_(False)
    with pytest.raises(ConfigError, match="vap_head"):
        assert_new_layers_trainable(model)


def test_lora_targets_that_match_nothing_are_refused():
    with pytest.raises(ConfigError, match="matched no layer"):
        PretrainedBackbone(tiny_transformer(), 16, 32, LoraSettings(target_modules=["q_proj"]))


def test_non_causal_pretrained_encoder_is_refused():
    # Calling the transformer without the causal mask lets frame t read the whole chunk
    # (public-code bug 8, docs/references.md); the wrapper's probe must notice.
    with pytest.raises(ConfigError, match="not causal"):
        PretrainedBackbone(tiny_transformer(), 16, 32, call=lambda enc, x, mask: enc(x))


def test_pretrained_backbone_is_causal_inside_the_model_and_streams():
    model, backbone = backbone_model(receptive_field_frames=8)
    model.eval()
    x = batch(n_frames=60, b=1)
    with torch.no_grad():
        base = model(**x).vap_logits
        y = {k: v.clone() for k, v in x.items()}
        y["audio"][..., 31 * HOP:] = torch.randn_like(y["audio"][..., 31 * HOP:])
        out = model(**y).vap_logits
    assert torch.allclose(base[:, :31], out[:, :31], atol=1e-5)
    streamed = stream_offline(StreamingMMVAP(model), audio=x["audio"][0], faces=x["faces"][0],
                              face_mask=x["face_mask"][0])
    probs = torch.stack([o.vap_probs for o in streamed])
    assert (probs - base[0].softmax(-1)).abs().max() < 1e-4


def test_streaming_refuses_an_unbounded_encoder():
    model, _ = backbone_model()  # no receptive_field_frames declared
    with pytest.raises(ConfigError, match="receptive_field_frames"):
        StreamingMMVAP(model)


def test_lora_settings_are_configurable():
    backbone = PretrainedBackbone(copy.deepcopy(tiny_transformer()), 16, 32,
                                  LoraSettings(target_modules=["linear2"], r=2, alpha=4))
    lora_names = [n for n, p in backbone.named_parameters() if p.requires_grad and "lora_" in n]
    assert lora_names and all("linear2" in n for n in lora_names)
    assert backbone.frozen_parameter_names()


class PretrainedFaceNet(nn.Module):
    """A per-frame face CNN standing in for a pretrained visual front end."""

    causal = True
    dim = 32

    def __init__(self):
        super().__init__()
        torch.manual_seed(7)
        self.conv1 = nn.Conv2d(1, 8, 3, stride=2, padding=1)
        self.conv2 = nn.Conv2d(8, 16, 3, stride=2, padding=1)
        self.head = nn.Linear(16, 32)

    def forward(self, faces):
        n, t, h, w = faces.shape
        x = faces.float().reshape(n * t, 1, h, w) / 255
        x = torch.relu(self.conv2(torch.relu(self.conv1(x)))).mean((-2, -1))
        return self.head(x).reshape(n, t, 32)


def test_lora_on_a_pretrained_face_cnn_used_as_the_face_encoder():
    face_net = apply_lora(PretrainedFaceNet(), LoraSettings(target_modules=["conv1", "conv2"]))
    base = {n: p.detach().clone() for n, p in face_net.named_parameters() if "lora_" not in n}
    torch.manual_seed(0)
    model = MMVAP(tiny_config(), face_encoder=face_net).train()
    assert_new_layers_trainable(model)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    x = batch()
    for _ in range(2):
        opt.zero_grad()
        mmvap_loss(model(**x), (torch.rand(2, 40, 2) > 0.5).float(),
                   torch.randint(0, 256, (2, 40))).total.backward()
        opt.step()
    for n, p in face_net.named_parameters():
        if "lora_" in n:
            assert p.grad is not None and p.grad.abs().sum() > 0, n
        else:
            assert p.grad is None and torch.equal(p, base[n]), n
    assert model.face_fusion.q.weight.grad.abs().sum() > 0
