"""The Silero VAD front-end: the published network (checked against the package's own
TorchScript model), strict loading, 50 Hz causal features, streaming equal to offline; MM-VAP
above it trains only its new layers, from a feature cache equal to the live front-end; the
channel degradations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from haru_sim.dialogue.model import Dialogue, DialogueMeta, InMemoryAudio
from haru_sim.errors import ConfigError
from haru_sim.vap.augment import (
    ChannelAugmentConfig,
    colored_noise,
    degrade_audio,
    room_impulse_response,
)
from haru_sim.vap.backbone import check_causal
from haru_sim.vap.backbones.feature_cache import (
    FrontEndRecipe,
    build_feature_cache,
    forward_from_features,
    train_from_cache,
)
from haru_sim.vap.backbones.silero import (
    SILERO_CHUNK,
    SILERO_FEATURES,
    SileroFrontEnd,
    SileroVAD,
    load_silero,
    silero_weights_path,
)
from haru_sim.vap.model import MMVAP, MMVAPConfig, load_model, save_model
from haru_sim.vap.streaming import StreamingMMVAP

HOP = 320
SR = 16000
SILERO = {"audio": "silero", "audio_checkpoint": "pkg:silero_vad", "lora_r": 0}
TINY = dict(dim=16, heads=2, self_layers=1, cross_layers=1, context_seconds=1.0, dropout=0.0)


def speechy(seconds: float, seed: int = 0) -> torch.Tensor:
    """Voiced bursts (harmonics of a gliding F0 under a syllable envelope) in faint noise."""
    rng = np.random.default_rng(seed)
    n = int(seconds * SR)
    t = np.arange(n) / SR
    x = rng.normal(0, 0.003, n)
    f0 = 120 + 30 * np.sin(2 * np.pi * 0.7 * t)
    phase = 2 * np.pi * np.cumsum(f0) / SR
    voiced = sum(np.sin(k * phase) / k for k in range(1, 12))
    on = np.zeros(n)
    s = 0.3
    while s < seconds - 0.5:
        d = rng.uniform(0.4, 1.5)
        i0, i1 = int(s * SR), int(min(seconds, s + d) * SR)
        on[i0:i1] = np.abs(np.sin(np.pi * 4 * t[: i1 - i0]))
        s += d + rng.uniform(0.3, 1.0)
    return torch.from_numpy((x + 0.2 * on * voiced).astype(np.float32))


def test_silero_reproduces_the_packages_torchscript_model():
    jit = torch.jit.load(str(silero_weights_path().with_name("silero_vad.jit"))).eval()
    x = speechy(6.0)
    ref = []
    with torch.no_grad():
        for i in range(0, len(x) - SILERO_CHUNK + 1, SILERO_CHUNK):
            ref.append(float(jit(x[i:i + SILERO_CHUNK].unsqueeze(0), SR)))
        vad, info = load_silero()
        ours = SileroFrontEnd(vad).chunk_features(x.unsqueeze(0))[0, :, 0]
    assert "Silero VAD" in info
    assert len(ref) == ours.shape[0] == len(x) // SILERO_CHUNK
    # float32 reductions in another order: agreement to 1e-4 in probability
    assert torch.allclose(ours, torch.tensor(ref), atol=1e-4)
    assert max(ref) > 0.5 > min(ref)  # the check saw both speech and silence


def test_silero_loads_its_file_layout_and_refuses_a_mismatched_one(tmp_path):
    from safetensors.torch import save_file

    state = {k: torch.randn_like(v) for k, v in SileroVAD().state_dict().items()}
    save_file(state, str(tmp_path / "silero_vad_16k.safetensors"))
    vad, _ = load_silero(str(tmp_path))  # a folder holding the file
    assert torch.equal(vad.conv1.weight, state["conv1.weight"])
    bad = dict(state)
    bad["lstm.weight_ih"] = bad.pop("lstm_cell.weight_ih")
    save_file(bad, str(tmp_path / "renamed.safetensors"))
    with pytest.raises(ConfigError, match="lstm"):
        load_silero(str(tmp_path / "renamed.safetensors"))
    bad = dict(state, **{"conv2.weight": torch.zeros(64, 128, 5)})
    save_file(bad, str(tmp_path / "shape.safetensors"))
    with pytest.raises(ConfigError, match="conv2.weight"):
        load_silero(str(tmp_path / "shape.safetensors"))
    with pytest.raises(ConfigError, match="not found"):
        load_silero(str(tmp_path / "absent.safetensors"))
    with pytest.raises(ConfigError, match="not installed"):
        silero_weights_path("pkg:no_such_package_here")


def test_front_end_is_50hz_causal_and_streams_exactly():
    vad, _ = load_silero()
    fe = SileroFrontEnd(vad)
    audio = torch.stack([speechy(3.0, 1), speechy(3.0, 2)])
    with torch.no_grad():
        off = fe(audio)
    assert off.shape == (2, 3 * 50, SILERO_FEATURES)
    # frame t reads chunk floor(320 (t + 1) / 512) - 1: frame 0 has none yet
    assert torch.equal(off[:, 0], torch.zeros(2, SILERO_FEATURES))
    assert torch.equal(off[:, 1], fe.chunk_features(audio)[:, 0])
    assert check_causal(fe, audio, time_dim=1, steps_per_frame=HOP, n_probes=5)
    state = fe.init_state(2)
    with torch.no_grad():
        streamed = []
        for t in range(off.shape[1]):
            y, state = fe.step(audio[:, t * HOP:(t + 1) * HOP], state)
            streamed.append(y)
    assert torch.allclose(torch.stack(streamed, 1), off, atol=1e-5)


def tiny_silero_mmvap(**kw) -> MMVAP:
    torch.manual_seed(0)
    return MMVAP(MMVAPConfig.variant("audio", **{**TINY, **kw}, backbone=SILERO))


def test_mmvap_above_silero_trains_only_new_layers_and_streams_like_offline():
    model = tiny_silero_mmvap()
    vad = model.audio_encoder.encoder.vad
    assert all(not p.requires_grad for p in vad.parameters())
    n_vad = sum(p.numel() for p in vad.parameters())
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    assert trainable == sum(p.numel() for p in model.parameters()) - n_vad
    assert trainable > 0 and model.audio_encoder.proj.weight.requires_grad
    with pytest.raises(ConfigError, match="lora_r"):
        MMVAP(MMVAPConfig.variant("audio", **TINY, backbone={**SILERO, "lora_r": 4}))
    model.eval()
    audio = torch.stack([speechy(2.0, 3), speechy(2.0, 4)]).unsqueeze(0)
    with torch.no_grad():
        off = model(audio=audio)
        streamer = StreamingMMVAP(model)
        va = torch.stack([streamer.step(audio[0, :, t * HOP:(t + 1) * HOP]).va_probs
                          for t in range(100)])
    assert torch.allclose(va, torch.sigmoid(off.va_logits[0]), atol=1e-5)


def test_forward_from_features_equals_the_model_on_audio_and_round_trips(tmp_path):
    model = tiny_silero_mmvap().eval()
    audio = torch.stack([speechy(2.0, 5), speechy(2.0, 6)]).unsqueeze(0)
    mask = torch.ones(1, 2, 100, dtype=torch.bool)
    mask[0, 1, 40:60] = False
    with torch.no_grad():
        feats = model.audio_encoder.encoder(audio[0]).unsqueeze(0)
        a = model(audio=audio, audio_mask=mask)
        b = forward_from_features(model, feats, mask)
    assert torch.allclose(a.vap_logits, b.vap_logits, atol=1e-5)
    save_model(model, tmp_path / "m.pt")
    loaded, _ = load_model(tmp_path / "m.pt")
    with torch.no_grad():
        assert torch.equal(loaded(audio=audio).va_logits, model(audio=audio).va_logits)


def test_channel_degradations_are_seeded_and_do_what_they_say():
    cfg = ChannelAugmentConfig()
    x = np.stack([speechy(2.0, 7).numpy(), speechy(2.0, 8).numpy()])
    a = degrade_audio(x, cfg, np.random.default_rng(3))
    assert np.array_equal(a, degrade_audio(x, cfg, np.random.default_rng(3)))
    assert a.shape == x.shape and a.dtype == np.float32 and np.abs(a).max() <= 1.0
    # the telephone band and the 8 kHz round trip remove what is above 4 kHz
    only = ChannelAugmentConfig(reverb_p=0, resample_8k_p=1, telephone_p=1, noise_p=0, level_p=0)
    y = degrade_audio(x, only, np.random.default_rng(0))
    spec_x, spec_y = np.abs(np.fft.rfft(x[0])), np.abs(np.fft.rfft(y[0]))
    f = np.fft.rfftfreq(x.shape[1], 1 / SR)
    high = f > 4500
    assert spec_y[high].sum() < 1e-2 * spec_x[high].sum()
    # noise at the drawn SNR, relative to the active samples' RMS
    noisy = ChannelAugmentConfig(reverb_p=0, resample_8k_p=0, telephone_p=0, noise_p=1,
                                 snr_db=(10.0, 10.0), noise_colors=("white",), level_p=0)
    z = degrade_audio(x, noisy, np.random.default_rng(1))
    snr = 10 * math.log10(np.mean(x[0] ** 2) / np.mean((z[0] - x[0]) ** 2))
    assert abs(snr - 10.0) < 0.5
    rir = room_impulse_response(0.5, np.random.default_rng(0))
    assert rir[0] == 1.0 and len(rir) == 8000
    brown = colored_noise(16000, "brown", np.random.default_rng(0))
    assert abs(np.sqrt(np.mean(brown ** 2)) - 1.0) < 1e-3
    with pytest.raises(ConfigError, match="noise_colors"):
        ChannelAugmentConfig(noise_colors=("purple",))
    with pytest.raises(ConfigError, match="reverb_p"):
        ChannelAugmentConfig(reverb_p=1.5)


def small_dialogue(i: int, seconds: float = 12.0) -> Dialogue:
    rng = np.random.default_rng(i)
    segs = ([[0.5, 2.0], [5.0, 6.5], [9.0, 10.0]], [[2.3, 4.6], [6.8, 8.6], [10.3, 11.5]])
    wave = rng.normal(0, 0.003, (2, int(seconds * SR))).astype(np.float32)
    for k in (0, 1):
        for s, e in segs[k]:
            burst = speechy(e - s + 0.01, i * 10 + k).numpy()[: int(e * SR) - int(s * SR)]
            wave[k, int(s * SR):int(s * SR) + len(burst)] += burst
    return Dialogue(DialogueMeta(id=f"s{i}"), seconds, (np.array(segs[0]), np.array(segs[1])),
                    audio=InMemoryAudio(wave))


def test_feature_cache_matches_the_live_front_end_and_training_resumes(tmp_path):
    from haru_sim.vap.train import TrainConfig

    dialogues = [small_dialogue(i) for i in range(2)]
    train = TrainConfig(variant="audio", model={**TINY, "backbone": SILERO}, chunk_seconds=4.0,
                        batch_size=2, steps=6, warmup_steps=1, checkpoint_every=3,
                        out_dir=str(tmp_path / "run"), progress=False)
    recipe = FrontEndRecipe(train=train, renditions=2)
    model = tiny_silero_mmvap()
    cache = build_feature_cache(model, dialogues, tmp_path / "cache", recipe.channel_augment, 2,
                                seed=0, progress=False)
    feats = cache.features("s0")
    assert feats.shape == (3, 2, 600, SILERO_FEATURES) and feats.dtype == np.float16
    with torch.no_grad():
        clean = model.audio_encoder.encoder(torch.from_numpy(dialogues[0].audio.read(0, None)))
    assert np.allclose(feats[0], clean.numpy(), atol=2e-3)  # float16 storage
    assert not np.allclose(feats[1], feats[0], atol=2e-2)  # a degraded rendition differs
    with pytest.raises(ConfigError, match="other settings"):
        build_feature_cache(model, dialogues, tmp_path / "cache", recipe.channel_augment, 3,
                            seed=0, progress=False)
    # killed after 3 steps, resumed: the same weights as one uninterrupted run
    stopped = train_from_cache(recipe, dialogues, tmp_path / "cache", stop_after=3)
    assert stopped.name == "checkpoint.pt"
    resumed = train_from_cache(recipe, dialogues, tmp_path / "cache")
    from dataclasses import replace

    whole = train_from_cache(replace(recipe, train=replace(train, out_dir=str(tmp_path / "b"))),
                             dialogues, tmp_path / "cache")
    a, _ = load_model(resumed)
    b, _ = load_model(whole)
    for (name, p), q in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(p, q), name
    log = [json.loads(line) for line in (tmp_path / "run" / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [1, 2, 3, 4, 5, 6]


def test_probability_only_front_end_is_the_first_column_and_streams():
    vad, _ = load_silero()
    audio = torch.stack([speechy(1.5, 9), speechy(1.5, 10)])
    with torch.no_grad():
        every = SileroFrontEnd(vad)(audio)
        prob = SileroFrontEnd(vad, features="probability")
        off = prob(audio)
        state, streamed = prob.init_state(2), []
        for t in range(off.shape[1]):
            y, state = prob.step(audio[:, t * HOP:(t + 1) * HOP], state)
            streamed.append(y)
    assert off.shape == (2, 75, 1) and torch.equal(off[..., 0], every[..., 0])
    assert torch.allclose(torch.stack(streamed, 1), off, atol=1e-5)
    model = MMVAP(MMVAPConfig.variant("audio", **TINY,
                                      backbone={**SILERO, "silero_features": "probability"}))
    assert model.audio_encoder.proj.in_features == 1
    with pytest.raises(ConfigError, match="silero_features"):
        MMVAPConfig.variant("audio", **TINY, backbone={**SILERO, "silero_features": "mel"})


def test_shipped_silero_recipes_parse():
    from pathlib import Path

    root = Path(__file__).parents[2] / "assets" / "mmvap" / "recipes"
    for name, features in (("silero_audio", "all"), ("silero_prob_audio", "probability")):
        recipe = FrontEndRecipe.from_yaml(root / f"{name}.yaml")
        backbone = recipe.train.model_config().backbone
        assert backbone["audio"] == "silero" and recipe.renditions == 4
        assert backbone.get("silero_features", "all") == features
        assert recipe.channel_augment.telephone_p > 0 and recipe.channel_augment.noise_p > 0
