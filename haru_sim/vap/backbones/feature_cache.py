"""Train MM-VAP above a frozen audio front-end from features cached once per corpus.

A frozen front-end (``backbone.audio: silero``) computes the same features in every epoch, so
they are computed once per session and per *rendition* and kept on disk: rendition 0 is the
clean audio, renditions ``1 .. renditions`` are the audio through
``haru_sim.vap.augment.degrade_audio`` (telephone band, 8 kHz round trip, noise, reverberation,
level), each drawn from a generator seeded by ``(seed, session, rendition)``. Training then
reads a chunk's features from the cache (a rendition drawn per chunk and epoch) and runs only
the layers above the front-end: its projection, MM-VAP's transformer and heads
(:func:`forward_from_features`, equal to ``MMVAP.forward`` on the audio; tested).

The cache folder holds ``<session>.npy`` (float16 ``(R + 1, 2, T, F)``, memory-mapped when
read) and ``cache.json`` (the front-end, the augmentation, the renditions, the seed and the
sessions); a folder made with other settings is an error, never silently reused.

Recipe: a YAML mapping of ``haru_sim.vap.train.TrainConfig`` fields (the model with
``backbone.audio`` set) plus ``channel_augment`` (``ChannelAugmentConfig`` fields) and
``renditions``. Run::

    python -m haru_sim.vap.backbones.feature_cache --corpus corpora/synth40_a \\
        --config assets/mmvap/recipes/silero_audio.yaml --out runs/silero_audio

It writes ``checkpoint.pt`` every ``checkpoint_every`` steps (a rerun resumes from it),
``train_log.jsonl`` and ``model.pt`` (``haru_sim.vap.model.save_model``; the front-end's weights
are inside, ``load_model`` reads it like any other MM-VAP file).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
import zlib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from haru_sim.configs import from_mapping, read_yaml_mapping
from haru_sim.dialogue.model import Dialogue
from haru_sim.errors import ConfigError
from haru_sim.vap.augment import (
    ChannelAugmentConfig,
    MMVAPBatch,
    augment,
    degrade_audio,
    rendition_rng,
)
from haru_sim.vap.model import MMVAP, MMVAPOutput

__all__ = ["FrontEndRecipe", "FeatureCache", "FrameFeatureSource", "build_feature_cache",
           "feature_source", "forward_from_features", "forward_from_windows", "recipe_trainer", "train_from_cache",
           "train_recipe", "CACHED_TRAINER", "main"]

CACHE_STAMP = "cache.json"
# A recipe's ``trainer`` key: ``haru-sim vap train`` trains end to end (the default) or, with
# this value, from features cached once per corpus (this module).
CACHED_TRAINER = "cached_features"
END_TO_END_TRAINER = "end_to_end"


def recipe_trainer(path: str | Path) -> str:
    """The ``trainer`` a recipe YAML names: "end_to_end" (default) or "cached_features"."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: training recipe not found", source=p)
    trainer = read_yaml_mapping(p, "training options").get("trainer", END_TO_END_TRAINER)
    if trainer not in (END_TO_END_TRAINER, CACHED_TRAINER):
        raise ConfigError(f"{p}: trainer {trainer!r}: choose {END_TO_END_TRAINER!r} or "
                          f"{CACHED_TRAINER!r}", source=p)
    return trainer


def train_recipe(corpus: str | Path, config: str | Path, out: str | Path, *,
                 cache: str | Path | None = None, **overrides: Any) -> Path:
    """Train a cached-feature recipe on a corpus's train split into ``out`` (what
    ``haru-sim vap train --config`` runs for ``trainer: cached_features``); ``overrides``:
    ``TrainConfig`` fields (None = the recipe's)."""
    from haru_sim.vap.train import load_dialogues

    recipe = FrontEndRecipe.from_yaml(config, out_dir=str(out), **overrides)
    dialogues = load_dialogues(corpus, recipe.train.split)
    return train_from_cache(recipe, dialogues, cache or Path(out) / "features")


@dataclass
class FrontEndRecipe:
    """A ``TrainConfig`` (``train``) plus how the cached renditions are made."""

    train: Any  # haru_sim.vap.train.TrainConfig
    channel_augment: ChannelAugmentConfig = field(default_factory=ChannelAugmentConfig)
    renditions: int = 4

    def __post_init__(self) -> None:
        if self.renditions < 0:
            raise ConfigError(f"renditions must be >= 0, got {self.renditions}")
        backbone = self.train.model_config().backbone or {}
        if not backbone.get("audio"):
            raise ConfigError("a cached-feature recipe needs model.backbone.audio (a frozen "
                              "pretrained front-end, e.g. silero)")

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> FrontEndRecipe:
        from haru_sim.vap.train import TrainConfig

        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"{p}: training recipe not found", source=p)
        data = dict(read_yaml_mapping(p, "training options"))
        trainer = data.pop("trainer", CACHED_TRAINER)
        if trainer != CACHED_TRAINER:
            raise ConfigError(f"{p}: trainer {trainer!r}: this recipe is trained from cached "
                              f"features only with trainer: {CACHED_TRAINER}", source=p)
        aug = data.pop("channel_augment", None) or {}
        renditions = data.pop("renditions", 4)
        if not isinstance(renditions, int) or isinstance(renditions, bool):
            raise ConfigError(f"{p}: renditions must be a whole number, got {renditions!r}",
                              source=p)
        train = TrainConfig.from_dict(data, source=str(p))
        given = {k: v for k, v in overrides.items() if v is not None}
        if given:
            train = from_mapping(TrainConfig, given, source="the command-line options",
                                 base=train, what="training option")
        augment_cfg = from_mapping(ChannelAugmentConfig, aug, source=f"{p}: channel_augment",
                                   what="channel augmentation option")
        return cls(train=train, channel_augment=augment_cfg, renditions=renditions)

    def to_dict(self) -> dict[str, Any]:
        return {"train": self.train.to_dict(), "channel_augment": asdict(self.channel_augment),
                "renditions": self.renditions}


# --------------------------------------------------------------------------------------------
# The cache
# --------------------------------------------------------------------------------------------
def _frontend_fingerprint(model: MMVAP) -> dict[str, Any]:
    enc = model.audio_encoder
    crc = 0
    for name, t in sorted(enc.encoder.state_dict().items()):
        crc = zlib.crc32(name.encode(), crc)
        crc = zlib.crc32(t.detach().cpu().contiguous().numpy().tobytes(), crc)
    return {"backbone": model.config.backbone, "weights_crc32": crc, "hop": model.config.hop,
            "frame_hz": model.config.frame_hz}


@torch.no_grad()
def session_features(model: MMVAP, audio: np.ndarray, n_frames: int) -> np.ndarray:
    """``audio (2, n)`` -> the front-end's ``(2, n_frames, F)`` float32 (zero-padded or cut
    to the dialogue's frames)."""
    feats = model.audio_encoder.encoder(torch.from_numpy(np.ascontiguousarray(audio)).float())
    out = np.zeros((2, n_frames, feats.shape[-1]), np.float32)
    m = min(n_frames, feats.shape[1])
    out[:, :m] = feats[:, :m].numpy()
    return out


@dataclass
class FeatureCache:
    """Memory-mapped cached features of a corpus's sessions (see the module docstring)."""

    root: Path
    stamp: dict[str, Any]

    def features(self, session: str) -> np.ndarray:
        """``(R + 1, 2, T, F)`` float16, memory-mapped."""
        return np.load(self.root / f"{session}.npy", mmap_mode="r")


def build_feature_cache(model: MMVAP, dialogues: list[Dialogue], root: str | Path,
                        augment_cfg: ChannelAugmentConfig, renditions: int, seed: int,
                        progress: bool = True) -> FeatureCache:
    """Compute (or reuse) the cache in ``root``; a folder made with other settings is a
    ``ConfigError``. Sessions are written one by one (atomically), so a killed build resumes."""
    from tqdm import tqdm

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    stamp = {"frontend": _frontend_fingerprint(model), "channel_augment": asdict(augment_cfg),
             "renditions": renditions, "seed": seed}
    stamp = json.loads(json.dumps(stamp))  # tuples as lists, as they read back
    stamp_path = root / CACHE_STAMP
    if stamp_path.exists():
        old = json.loads(stamp_path.read_text())
        if {k: v for k, v in old.items() if k != "sessions"} != stamp:
            raise ConfigError(f"{root}: a feature cache made with other settings (front-end, "
                              "augmentation, renditions or seed); use a new folder", source=root)
    stamp_path.write_text(json.dumps({**stamp, "sessions": [d.id for d in dialogues]}, indent=1))
    hop = model.config.hop
    for d in tqdm(dialogues, desc="features", unit="session", disable=not progress):
        path = root / f"{d.id}.npy"
        if path.exists():
            continue
        if d.audio is None:
            raise ConfigError(f"dialogue {d.id!r} has no audio; the front-end reads audio")
        va = d.va_frames(model.config.frame_hz)
        audio = np.asarray(d.audio.read(0.0, None), np.float32)
        out = []
        for r in range(renditions + 1):
            x = audio if r == 0 else degrade_audio(audio, augment_cfg,
                                                   rendition_rng(seed, d.id, r), va, hop)
            out.append(session_features(model, x, len(va)))
        tmp = root / f"{d.id}.tmp.npy"
        np.save(tmp, np.stack(out).astype(np.float16))
        os.replace(tmp, path)
    return FeatureCache(root, stamp)


# --------------------------------------------------------------------------------------------
# The model above the front-end
# --------------------------------------------------------------------------------------------
def forward_from_features(model: MMVAP, feats: Tensor, audio_mask: Tensor | None = None
                          ) -> MMVAPOutput:
    """``MMVAP.forward`` of an audio-only model whose front-end output ``feats (B, 2, T, F)``
    is given: the encoder's new projection, the "no audio" substitution, the transformer, the
    heads."""
    if model.face_encoder is not None or model.va_encoder is not None:
        raise ConfigError("cached features train audio-only models (use_face and use_va off)")
    b, _, t, f = feats.shape
    x = model.audio_encoder.proj(feats.reshape(2 * b, t, f).float())
    if audio_mask is not None:
        m = audio_mask.reshape(2 * b, -1)[:, :t].unsqueeze(-1)
        x = torch.where(m, x, model.missing_audio)
    for block in model.speaker_blocks:
        x = block(x)
    for block in model.cross_blocks:
        x = block(x)
    return model.output_heads(x)


def _chunk_features(cache: FeatureCache, session: str, rendition: int, start: int,
                    n: int) -> Tensor:
    arr = cache.features(session)
    seg = np.asarray(arr[rendition, :, start:start + n], np.float32)
    out = np.zeros((2, n, arr.shape[-1]), np.float32)
    out[:, : seg.shape[1]] = seg
    return torch.from_numpy(out)


class FrameFeatureSource:
    """Per-frame features of a front-end frozen whole (``session_features``), for the trainer:
    ``build`` (once per corpus), ``batch`` (the chunks' features), ``forward``."""

    cache: FeatureCache | None = None

    def build(self, model: MMVAP, dialogues: list[Dialogue], root: str | Path,
              augment_cfg: ChannelAugmentConfig, renditions: int, seed: int,
              progress: bool = True) -> None:
        trainable = [n for n, p in model.audio_encoder.encoder.named_parameters()
                     if p.requires_grad]
        if trainable:
            raise ConfigError(f"the front-end has trainable weights ({trainable[0]!r}, ...) that "
                              "a cache of its outputs would freeze: set backbone.lora_r: 0, or "
                              "adapt only Whisper's last blocks (a window cache)")
        self.cache = build_feature_cache(model, dialogues, root, augment_cfg, renditions, seed,
                                         progress)

    def batch(self, items: list[dict], picks: list[int], n: int) -> tuple[Tensor, None]:
        assert self.cache is not None
        return torch.stack([_chunk_features(self.cache, it["dialogue"], r, it["start"], n)
                            for it, r in zip(items, picks, strict=True)]), None

    def frames(self, model: MMVAP, feats: Tensor, valid: Tensor | None) -> Tensor:
        return feats


def forward_from_windows(model: MMVAP, windows: Tensor, valid: Tensor, block: int,
                         audio_mask: Tensor | None = None) -> MMVAPOutput:
    """``MMVAP.forward`` of an audio-only Whisper model from the cached inputs of block
    ``block`` for consecutive windows ``(B, 2, K, W, d)`` (``valid (B, 2, K)``): the adapted
    blocks, ``ln_post``, the projection, the transformer, the heads (``window_cache``)."""
    from haru_sim.vap.backbones.window_cache import WindowFeatureSource

    source = WindowFeatureSource(model, block)
    return forward_from_features(model, source.frames(model, windows, valid), audio_mask)


def feature_source(model: MMVAP) -> FrameFeatureSource | Any:
    """The cache a recipe's front-end trains from: Whisper with trainable adapters on its last
    blocks -> cached windows (``window_cache``); any front-end frozen whole -> cached frames."""
    from haru_sim.vap.backbones.window_cache import (
        WindowFeatureSource,
        first_adapted_block,
        whisper_window_parts,
    )

    if whisper_window_parts(model) is not None:
        block = first_adapted_block(model)
        if block is not None:
            return WindowFeatureSource(model, block)
    return FrameFeatureSource()


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def train_from_cache(recipe: FrontEndRecipe, dialogues: list[Dialogue], cache_dir: str | Path,
                     *, stop_after: int | None = None) -> Path:
    """Train (or resume) into ``recipe.train.out_dir``; returns ``model.pt`` (the checkpoint's
    path when ``stop_after`` stops it early)."""
    cfg = recipe.train
    before = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        return _train(recipe, dialogues, Path(cache_dir), stop_after)
    finally:
        torch.set_num_threads(before)


def _train(recipe: FrontEndRecipe, dialogues: list[Dialogue], cache_dir: Path,
           stop_after: int | None) -> Path:
    from tqdm import tqdm

    from haru_sim.vap.data import MMVAPChunks, collate_chunks
    from haru_sim.vap.loss import mmvap_loss
    from haru_sim.vap.model import save_model
    from haru_sim.vap.train import _lr_at, resume_state

    cfg = recipe.train
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path, log_path, final_path = out / "checkpoint.pt", out / "train_log.jsonl", out / "model.pt"
    mcfg = cfg.model_config()
    if mcfg.use_face or mcfg.use_va:
        raise ConfigError("cached features train audio-only models: use variant 'audio'")
    torch.manual_seed(cfg.seed)
    model = MMVAP(mcfg)
    source = feature_source(model)
    source.build(model, dialogues, cache_dir, recipe.channel_augment, recipe.renditions,
                 cfg.seed, cfg.progress)
    chunk_cfg = replace(cfg.chunk_config(mcfg), use_audio=False, use_face=False)
    dataset = MMVAPChunks(dialogues, chunk_cfg)
    if len(dataset) == 0:
        raise ConfigError("no training chunks: the dialogues are empty")
    n_batches = math.ceil(len(dataset) / cfg.batch_size)
    total = cfg.steps if cfg.steps is not None else math.ceil(cfg.epochs * n_batches)
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=cfg.lr, weight_decay=cfg.weight_decay)
    aug_gen = torch.Generator().manual_seed(int(np.random.SeedSequence([cfg.seed, 1])
                                                .generate_state(1)[0]))
    trajectory = json.loads(json.dumps({**recipe.to_dict(), "resolved_model": mcfg.to_dict()}))
    for k in ("steps", "epochs", "checkpoint_every", "out_dir", "progress", "threads"):
        trajectory["train"].pop(k, None)
    done = resume_state(ckpt_path, trajectory, model, optimizer, aug_gen, log_path)
    n_frames = chunk_cfg.chunk_frames
    last = min(total, stop_after) if stop_after is not None else total
    model.train()
    orders: dict[int, tuple[list[int], np.ndarray]] = {}
    last_loss: dict[str, float] = {}
    bar = tqdm(total=total, initial=min(done, total), desc="mmvap cached", unit="step",
               disable=not cfg.progress)
    with log_path.open("a") as log:
        for step in range(done, last):
            epoch, b = divmod(step, n_batches)
            if epoch not in orders:
                pick = np.random.default_rng([cfg.seed, epoch, 2]).integers(
                    recipe.renditions + 1, size=len(dataset))
                orders = {epoch: (dataset.epoch_order(cfg.seed, epoch), pick)}
            order, pick = orders[epoch]
            idx = order[b * cfg.batch_size:(b + 1) * cfg.batch_size]
            items = [dataset[i] for i in idx]
            batch, frame_mask = collate_chunks(items)
            feats, valid = source.batch(items, [int(pick[i]) for i in idx], n_frames)
            batch = MMVAPBatch(audio=feats, va=batch.va, labels=batch.labels)
            if cfg.augment:
                batch = augment(batch, 0.0, mcfg.audio_drop_p, mcfg.swap_p, mcfg.hop, aug_gen)
            lr = _lr_at(step, total, cfg)
            for group in optimizer.param_groups:
                group["lr"] = lr
            output = forward_from_features(model, source.frames(model, batch.audio, valid),
                                           batch.audio_mask)
            loss = mmvap_loss(output, batch.va, batch.labels, mu=mcfg.mu,
                              frame_rate=mcfg.frame_hz, frame_mask=frame_mask)
            optimizer.zero_grad(set_to_none=True)
            loss.total.backward()
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(trainable, cfg.grad_clip)
            optimizer.step()
            last_loss = loss.as_floats()
            log.write(json.dumps({"step": step + 1, **last_loss, "lr": lr, "epoch": epoch,
                                  "time": round(time.time(), 3)}) + "\n")
            log.flush()
            bar.update(1)
            bar.set_postfix(loss=f"{last_loss['total']:.3f}")
            if (step + 1) % cfg.checkpoint_every == 0 or step + 1 == last:
                _atomic_save({"step": step + 1, "model": model.state_dict(),
                              "optimizer": optimizer.state_dict(),
                              "torch_rng": torch.get_rng_state(),
                              "augment_rng": aug_gen.get_state(), "trajectory": trajectory},
                             ckpt_path)
    bar.close()
    if last < total:
        return ckpt_path
    model.eval()
    tmp = final_path.with_name(final_path.name + ".tmp")
    save_model(model, tmp, extra={"train_config": cfg.to_dict(), "variant": cfg.variant,
                                  "recipe": recipe.to_dict(), "steps": total,
                                  "final_loss": last_loss, "trained_from": "cached features"})
    os.replace(tmp, final_path)
    return final_path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m haru_sim.vap.backbones.feature_cache",
                                description="train MM-VAP above a frozen front-end from "
                                            "features cached once per corpus")
    p.add_argument("--corpus", required=True, help="corpus folder")
    p.add_argument("--config", required=True, help="recipe YAML (TrainConfig fields, "
                   "channel_augment, renditions)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--cache", default=None, help="feature cache folder (default OUT/features)")
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--threads", type=int, default=None)
    args = p.parse_args(argv)
    print(train_recipe(args.corpus, args.config, args.out, cache=args.cache, steps=args.steps,
                       threads=args.threads))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
