"""Whisper with LoRA on its last block trained from cached windows (``window_cache``), and
``haru-sim vap train`` running the cached-feature trainer when a recipe says so. Random
Whisper weights: no download."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from haru_sim.dialogue.corpus import Corpus, write_session
from haru_sim.dialogue.model import Dialogue, DialogueMeta, InMemoryAudio
from haru_sim.errors import ConfigError
from haru_sim.vap.backbones.feature_cache import (
    FrameFeatureSource,
    feature_source,
    recipe_trainer,
)
from haru_sim.vap.backbones.window_cache import (
    WindowFeatureSource,
    first_adapted_block,
    session_windows,
    tail_frames,
    window_cache_bytes,
)
from haru_sim.vap.model import MMVAP, MMVAPConfig, load_model

HOP = 320
LAST_BLOCK = [f"blocks.3.{m}" for m in ("attn.query", "attn.key", "attn.value", "attn.out",
                                        "mlp.0", "mlp.2")]
# 0.4 s windows every 0.08 s: 20 rows, stride 4 frames (small enough for a test)
WHISPER = {"audio": "whisper", "window_seconds": 0.4, "stride_seconds": 0.08, "lora_r": 2,
           "lora_targets": LAST_BLOCK}
TINY = dict(dim=16, heads=2, self_layers=1, cross_layers=1, context_seconds=1.0, dropout=0.0)


def whisper_mmvap(**backbone) -> MMVAP:
    torch.manual_seed(0)
    model = MMVAP(MMVAPConfig.variant("audio", backbone={**WHISPER, **backbone}, **TINY))
    with torch.no_grad():  # adapters that change the output (lora_B starts at zero)
        for name, p in model.named_parameters():
            if "lora_B" in name:
                p.normal_(0, 0.05)
    return model.eval()


def noisy_audio(frames: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 0.01, (2, frames * HOP)).astype(np.float32)
    x[0, 20 * HOP:60 * HOP] += rng.normal(0, 0.3, 40 * HOP)
    x[1, 70 * HOP:110 * HOP] += rng.normal(0, 0.3, 40 * HOP)
    return x


def test_only_the_last_blocks_train_and_the_cache_splits_below_them():
    model = whisper_mmvap()
    whisper = model.audio_encoder.encoder.core.encoder
    trained = {n.split(".")[1] for n, p in whisper.named_parameters() if p.requires_grad}
    assert trained == {"3"}  # blocks.3 only: its LoRA adapters
    assert all("lora_" in n for n, p in whisper.named_parameters() if p.requires_grad)
    assert first_adapted_block(model) == 3
    assert isinstance(feature_source(model), WindowFeatureSource)
    frozen = whisper_mmvap(lora_r=0, lora_targets=None)
    assert first_adapted_block(frozen) is None
    assert isinstance(feature_source(frozen), FrameFeatureSource)
    every = whisper_mmvap(lora_targets=None)  # the default: every block adapted
    assert first_adapted_block(every) == 0
    with pytest.raises(ConfigError, match="conv1"):
        first_adapted_block(whisper_mmvap(lora_targets=["conv1", *LAST_BLOCK]))
    # 2 speakers x J windows x W rows x d float16
    assert window_cache_bytes(150, 20, 4, 384) == 2 * 37 * 20 * 384 * 2


def test_cached_windows_reproduce_the_causal_encoder_and_the_model(tmp_path):
    model = whisper_mmvap()
    frames = 150
    audio = noisy_audio(frames)
    with torch.no_grad():
        inner = model.audio_encoder.encoder(torch.from_numpy(audio))  # (2, T, 384)
        ref = model(audio=torch.from_numpy(audio)[None])
    windows = session_windows(model, audio, frames, block=3)
    assert windows.shape == (2, 37, 20, 384)  # ceil(150 / 4) - 1 windows of 20 rows
    source = WindowFeatureSource(model, 3)
    with torch.no_grad():
        valid = torch.ones(2, 37, dtype=torch.bool)
        whole = tail_frames(model, torch.from_numpy(windows), valid, 3)
        # window j gives frames [4 (j + 1), 4 (j + 2)); the first stride is zeros, the last
        # window's frames run past the session's end
        assert whole.shape == (2, 148, 384)
        assert torch.allclose(whole[:, :146], inner[:, 4:], atol=1e-5)
        # a chunk read from a cache on disk: frames [start, start + n), past its end zeros
        np.save(tmp_path / "s.npy", windows[None].astype(np.float32))
        source.root = tmp_path
        for start, n in ((0, 40), (40, 40), (120, 40)):
            win, ok = source.chunk("s", 0, start, n)
            got = tail_frames(model, win, ok, 3)
            m = min(n, frames - start)
            assert torch.allclose(got[:, :m], inner[:, start:start + m], atol=1e-5), start
            assert torch.equal(got[:, 152 - start:], torch.zeros_like(got[:, 152 - start:]))
        with pytest.raises(ConfigError, match="whole strides"):
            source.chunk("s", 0, 2, 40)
        win, ok = source.chunk("s", 0, 0, 152)
        from haru_sim.vap.backbones.feature_cache import forward_from_windows

        out = forward_from_windows(model, win[None], ok[None], 3)
    assert torch.allclose(out.vap_logits[:, :frames], ref.vap_logits, atol=1e-4)
    assert torch.allclose(out.va_logits[:, :frames], ref.va_logits, atol=1e-4)


def burst_dialogue(i: int, seconds: float = 6.0) -> Dialogue:
    rng = np.random.default_rng(i)
    segs = ([[0.4, 2.0], [4.0, 5.0]], [[2.3, 3.6], [5.2, 5.8]])
    w = rng.normal(0, 0.005, (2, int(seconds * 16000))).astype(np.float32)
    for k in (0, 1):
        for a, b in segs[k]:
            w[k, int(a * 16000):int(b * 16000)] += rng.normal(0, 0.3, int(b * 16000) - int(a * 16000))
    return Dialogue(DialogueMeta(id=f"b{i}"), seconds, tuple(np.array(s) for s in segs),
                    audio=InMemoryAudio(w))


def test_vap_train_runs_the_cached_trainer_for_whisper_lora_and_resumes(tmp_path):
    from haru_sim.cli import main

    root = tmp_path / "corpus"
    for i in range(3):
        write_session(burst_dialogue(i), root / f"b{i}")
    Corpus.create(root, ["b0", "b1", "b2"],
                  splits={"train": ["b0", "b1"], "validation": ["b2"], "test": ["b2"]})
    recipe = tmp_path / "whisper_cached.yaml"
    model_keys = {**TINY, "backbone": WHISPER}
    recipe.write_text(json.dumps({  # JSON is YAML
        "trainer": "cached_features", "variant": "audio", "model": model_keys,
        "chunk_seconds": 2.4, "min_chunk_seconds": 0.8, "batch_size": 2, "steps": 4,
        "warmup_steps": 1, "checkpoint_every": 2, "seed": 0, "renditions": 0}))
    assert recipe_trainer(recipe) == "cached_features"
    args = ["vap", "train", "--corpus", str(root), "--config", str(recipe), "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "run"), "--steps", "2"]) == 0  # "killed" at 2
    assert (tmp_path / "run" / "checkpoint.pt").exists()
    assert main([*args, "--out", str(tmp_path / "run")]) == 0  # resumed to 4
    assert main([*args, "--out", str(tmp_path / "whole")]) == 0
    cache = tmp_path / "run" / "features"
    assert json.loads((cache / "cache.json").read_text())["frontend"]["block"] == 3
    assert np.load(cache / "b0.npy", mmap_mode="r").shape == (1, 2, 74, 20, 384)
    a, extra = load_model(tmp_path / "run" / "model.pt")
    b, _ = load_model(tmp_path / "whole" / "model.pt")
    assert extra["trained_from"] == "cached features"
    lora_b = {n: p for n, p in a.named_parameters() if "lora_B" in n}
    assert lora_b and all(".blocks.3." in n for n in lora_b)
    assert any(p.abs().sum() > 0 for p in lora_b.values())  # the adapters trained
    for (name, p), q in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(p, q), name  # resumed == uninterrupted
    log = [json.loads(x) for x in (tmp_path / "run" / "train_log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [1, 2, 3, 4]
    # a recipe naming an unknown trainer is refused, naming the file
    bad = tmp_path / "bad.yaml"
    bad.write_text("trainer: magic\nvariant: audio\n")
    assert main([*args[:5], str(bad), "--out", str(tmp_path / "x")]) == 2
    with pytest.raises(ConfigError, match="bad.yaml: trainer 'magic'"):
        recipe_trainer(bad)


def test_a_frame_cache_refuses_a_front_end_with_adapters(tmp_path):
    model = whisper_mmvap(lora_targets=None)
    from haru_sim.vap.augment import ChannelAugmentConfig

    with pytest.raises(ConfigError, match="trainable weights"):
        FrameFeatureSource().build(model, [burst_dialogue(0)], tmp_path, ChannelAugmentConfig(),
                                   0, 0, progress=False)
