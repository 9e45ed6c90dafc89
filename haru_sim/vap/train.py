"""Train MM-VAP on a corpus: seeded, checkpointed, resumable after being killed.

``train(TrainConfig(...), corpus_dir_or_dialogues) -> Path`` writes into ``config.out_dir``:

* ``checkpoint.pt``: model, AdamW state, the number of steps done, and every RNG state (torch's
  global generator, which drives dropout, and the augmentation generator), written atomically
  (temporary file, then ``os.replace``) every ``checkpoint_every`` steps and at the end. A rerun
  with the same ``out_dir`` resumes from it; the steps after it are recomputed exactly as an
  uninterrupted run would have computed them (same batches, same augmentation, same dropout).
* ``train_log.jsonl``: one JSON line per step (``step``, ``total``, ``va``, ``vap``, ``sem``,
  ``lr``, ``epoch``), appended as training goes; on resume, lines after the checkpoint's step
  (written before the kill but not covered by a checkpoint) are dropped so the log matches the
  run.
* ``model_step000300.pt`` ... every ``snapshot_every`` steps when set: the weights at that
  step, loadable like the final model (the learning curve is computed from them).
* ``model.pt``: the final model (``model.save_model``), with the training config in ``extra``.

Batches: step ``s`` reads batch ``s mod n_batches`` of epoch ``s // n_batches``, in the chunk
order ``MMVAPChunks.epoch_order(seed, epoch)``; so the data a step sees is a function of
``(seed, s)`` alone, which is what makes resuming exact.

Bit-identical resumption assumes the same machine, torch version and ``threads`` (CPU kernels
can reduce in a different order with another thread count); checked by killing a CLI run with
``kill -9`` and resuming it.

Learning rate: linear warm-up over ``warmup_steps``, then constant or cosine decay to
``min_lr_ratio * lr`` at the run's last step. The schedule depends on the total ``steps``: a
run resumed with a different ``steps`` follows the new schedule from its resume point.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from haru_sim.configs import from_mapping, read_yaml_mapping
from haru_sim.dialogue.model import Dialogue
from haru_sim.errors import ConfigError, RecordingError
from haru_sim.vap.augment import augment
from haru_sim.vap.data import (
    DEFAULT_FACE_CUES,
    ChunkConfig,
    MMVAPChunks,
    collate_chunks,
    collate_words,
    face_cue_columns,
)
from haru_sim.vap.loss import mmvap_loss
from haru_sim.vap.model import MMVAP, MMVAPConfig, save_model

__all__ = ["TrainConfig", "train", "train_variants", "load_dialogues", "CHECKPOINT", "FINAL_MODEL",
           "LOG", "SNAPSHOT"]

CHECKPOINT = "checkpoint.pt"
FINAL_MODEL = "model.pt"
LOG = "train_log.jsonl"
SNAPSHOT = "model_step{step:06d}.pt"

# Fields that do not change what a step computes: a resumed run may change them.
_RESUMABLE_CHANGES = {"steps", "epochs", "checkpoint_every", "snapshot_every", "out_dir",
                      "progress", "threads"}


@dataclass
class TrainConfig:
    """Everything a training run depends on (loadable from YAML with ``from_yaml``).

    ``model``: ``MMVAPConfig`` overrides on top of ``variant`` ("audio_face", "audio", "va").
    ``face_input``: what the face branch reads when ``model`` does not set ``face_branch``:
    "crops" (``dialogue.faces``, the "cnn" branch), "cues" (the cue tracks
    ``data.DEFAULT_FACE_CUES``, the "features" branch with ``face_features`` set to their column
    count unless given), or "auto": crops if any training dialogue has them, else cues if any
    has them (the synthetic corpus), else crops (the face branch then only ever sees masks).
    ``steps``: optimizer steps; if None, ``epochs`` passes over the chunks (rounded up to whole
    batches). ``split``: the corpus split trained on when a corpus folder is given.
    """

    variant: str = "audio_face"
    model: dict[str, Any] = field(default_factory=dict)
    chunk_seconds: float = 10.0
    chunk_hop_seconds: float | None = None
    min_chunk_seconds: float = 3.0
    batch_size: int = 4
    lr: float = 3e-4
    weight_decay: float = 0.01
    warmup_steps: int = 20
    lr_schedule: str = "cosine"
    min_lr_ratio: float = 0.1
    grad_clip: float | None = 1.0
    steps: int | None = 1000
    epochs: float | None = None
    seed: int = 0
    checkpoint_every: int = 100
    snapshot_every: int | None = None
    out_dir: str = "runs/mmvap"
    split: str = "train"
    face_input: str = "auto"
    augment: bool = True
    progress: bool = True
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.steps is None and self.epochs is None:
            raise ConfigError("TrainConfig needs steps or epochs")
        if self.steps is not None and self.steps < 1:
            raise ConfigError(f"steps must be >= 1, got {self.steps}")
        if self.epochs is not None and not (math.isfinite(self.epochs) and self.epochs > 0):
            raise ConfigError(f"epochs must be a finite number > 0, got {self.epochs}")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.checkpoint_every < 1:
            raise ConfigError(f"checkpoint_every must be >= 1, got {self.checkpoint_every}")
        if self.snapshot_every is not None and self.snapshot_every < 1:
            raise ConfigError(f"snapshot_every must be >= 1 or null, got {self.snapshot_every}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"lr must be a finite number > 0, got {self.lr}")
        if self.lr_schedule not in ("cosine", "constant"):
            raise ConfigError(f"lr_schedule must be 'cosine' or 'constant', got {self.lr_schedule!r}")
        if self.threads is not None and self.threads < 1:
            raise ConfigError(f"threads must be >= 1 or null, got {self.threads}")
        for name in ("chunk_seconds", "min_chunk_seconds", "weight_decay", "min_lr_ratio"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {getattr(self, name)}")
        if not self.chunk_seconds > 0:
            raise ConfigError(f"chunk_seconds must be > 0, got {self.chunk_seconds}")
        if self.chunk_hop_seconds is not None and not (
                math.isfinite(self.chunk_hop_seconds) and self.chunk_hop_seconds > 0):
            raise ConfigError(f"chunk_hop_seconds must be > 0 or null, got {self.chunk_hop_seconds}")
        if self.warmup_steps < 0:
            raise ConfigError(f"warmup_steps must be >= 0, got {self.warmup_steps}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ConfigError(f"grad_clip must be > 0 or null, got {self.grad_clip}")
        if self.face_input not in ("auto", "crops", "cues"):
            raise ConfigError(f"face_input must be 'auto', 'crops' or 'cues', got {self.face_input!r}")
        mcfg = self.model_config()  # validates the variant and the overrides now, not mid-run
        if mcfg.use_words and self.augment and mcfg.swap_p > 0:
            raise ConfigError("the words variant trains with augment: false (the speaker swap "
                              "does not swap the words; the model is speaker-symmetric, so the "
                              "swap adds nothing to it)")

    def model_config(self) -> MMVAPConfig:
        return MMVAPConfig.variant(self.variant, source="model", **self.model)

    def resolved_model_config(self, dialogues: Sequence[Dialogue]) -> MMVAPConfig:
        """``model_config()`` with the face branch chosen from ``face_input`` and the data."""
        mcfg = self.model_config()
        if not mcfg.use_face or "face_branch" in self.model or self.face_input == "crops":
            return mcfg
        has_crops = any(f is not None for d in dialogues for f in d.faces)
        if self.face_input == "auto" and (has_crops or not any(
                face_cue_columns(d) is not None for d in dialogues)):
            return mcfg
        columns = next((c for d in dialogues if (c := face_cue_columns(d)) is not None), None)
        if columns is None:
            raise ConfigError(f"face_input 'cues': no training dialogue has the cue tracks "
                              f"{list(DEFAULT_FACE_CUES)}")
        return replace(mcfg, face_branch="features",
                       face_features=self.model.get("face_features", columns))

    def chunk_config(self, model: MMVAPConfig | None = None) -> ChunkConfig:
        return ChunkConfig.from_model(model or self.model_config(), self.chunk_seconds,
                                      self.chunk_hop_seconds, self.min_chunk_seconds)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> TrainConfig:
        """Type-checked (``haru_sim.configs.from_mapping``); unknown keys are an error."""
        return from_mapping(cls, data, source=source, what="training option")

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> TrainConfig:
        """Read a YAML mapping of these fields; ``overrides`` (not None) win over the file."""
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"{p}: training config not found", source=p)
        data = read_yaml_mapping(p, "training options")
        base = cls.from_dict(data, source=str(p))
        given = {k: v for k, v in overrides.items() if v is not None}
        return from_mapping(cls, given, source="the command-line options", base=base,
                            what="training option") if given else base


def load_dialogues(data: str | Path | Sequence[Dialogue], split: str) -> list[Dialogue]:
    """A corpus folder's ``split`` (a ``RecordingError`` naming the folder when it is not a
    corpus), or the given dialogues unchanged."""
    if isinstance(data, (str, Path)):
        from haru_sim.dialogue.corpus import Corpus

        root = Path(data)
        if not root.is_dir():
            raise RecordingError(root, "corpus folder not found")
        return Corpus.open(root).split(split)
    return list(data)


def _lr_at(step: int, total: int, cfg: TrainConfig) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.lr_schedule == "constant":
        return cfg.lr
    span = max(1, total - cfg.warmup_steps)
    progress = min(1.0, (step - cfg.warmup_steps) / span)
    floor = cfg.min_lr_ratio * cfg.lr
    return floor + (cfg.lr - floor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def _atomic_save(obj: Any, path: Path) -> None:
    """Write ``path`` so that a kill leaves either the old file or the new one, never half."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def resume_state(ckpt_path: Path, trajectory: dict, model: torch.nn.Module,
                 optimizer: torch.optim.Optimizer, aug_gen: torch.Generator,
                 log_path: Path) -> int:
    """Restore a killed run from ``ckpt_path`` (weights, optimiser, RNG states) and return the
    steps it had done; 0 for a fresh run. A checkpoint of another run (its ``trajectory``, the
    recipe without the run-length keys, differs) or an unreadable one is a ConfigError naming
    the file; log lines after the checkpoint are dropped, as those steps are redone."""
    if not ckpt_path.exists():
        if log_path.exists():
            log_path.unlink()  # a log without a checkpoint belongs to no step we can resume
        return 0
    try:
        state = torch.load(ckpt_path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a checkpoint from elsewhere, or damaged
        raise ConfigError(f"{ckpt_path}: cannot read the training checkpoint ({exc})") from exc
    if not _same_run(state.get("trajectory"), trajectory):
        raise ConfigError(f"{ckpt_path}: checkpoint of a different training run (config "
                          "differs); use a new output folder")
    model.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    torch.set_rng_state(state["torch_rng"])
    aug_gen.set_state(state["augment_rng"])
    done = int(state["step"])
    _trim_log(log_path, done)
    return done


def _same_run(saved: Any, trajectory: dict) -> bool:
    """Whether a checkpoint's trajectory is this run's. A model option added to ``MMVAPConfig``
    after the checkpoint was written is absent from it; the run is the same when that option
    has its default value now (the default reproduces what the older code computed)."""
    if saved == trajectory:
        return True
    if not isinstance(saved, dict) or set(saved) != set(trajectory):
        return False
    old, new = saved.get("resolved_model"), trajectory.get("resolved_model")
    if not isinstance(old, dict) or not isinstance(new, dict) or not set(old) < set(new):
        return False
    defaults = MMVAPConfig().to_dict()
    added = set(new) - set(old)
    if any(k not in defaults or new[k] != defaults[k] for k in added):
        return False
    return {**saved, "resolved_model": {**old, **{k: new[k] for k in added}}} == trajectory


def _trim_log(path: Path, done: int) -> None:
    """Keep the log lines of steps ``<= done`` (later ones were lost with the kill)."""
    if not path.exists():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["step"] <= done:
                keep.append(line)
        except (json.JSONDecodeError, KeyError, TypeError):
            break  # a half-written last line
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(k + "\n" for k in keep))
    os.replace(tmp, path)


def _trajectory(cfg: TrainConfig) -> dict[str, Any]:
    return {k: v for k, v in cfg.to_dict().items() if k not in _RESUMABLE_CHANGES}


def train(config: TrainConfig, data: str | Path | Sequence[Dialogue], *,
          stop_after: int | None = None) -> Path:
    """Train (or resume training) and return the path of the final model.

    ``data``: a corpus folder (its ``config.split`` is used) or a list of dialogues.
    ``stop_after``: stop once this many steps are done, after checkpointing (simulates a
    run killed at that point); the checkpoint's path is returned instead of the model's.
    ``config.threads`` sets torch's CPU threads for the run (restored afterwards).
    """
    if not config.threads:
        return _train(config, data, stop_after)
    before = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        return _train(config, data, stop_after)
    finally:
        torch.set_num_threads(before)


def _train(cfg: TrainConfig, data: str | Path | Sequence[Dialogue],
           stop_after: int | None) -> Path:
    from tqdm import tqdm

    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path, log_path, final_path = out / CHECKPOINT, out / LOG, out / FINAL_MODEL

    dialogues = load_dialogues(data, cfg.split)
    mcfg = cfg.resolved_model_config(dialogues)
    dataset = MMVAPChunks(dialogues, cfg.chunk_config(mcfg))
    if len(dataset) == 0:
        where = f"split {cfg.split!r} of {data}" if isinstance(data, (str, Path)) else "dialogues"
        raise ConfigError(f"no training chunks: the {where} are empty or missing")
    n_batches = math.ceil(len(dataset) / cfg.batch_size)
    total = cfg.steps if cfg.steps is not None else math.ceil(cfg.epochs * n_batches)

    torch.manual_seed(cfg.seed)
    model = MMVAP(mcfg)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    aug_gen = torch.Generator().manual_seed(int(np.random.SeedSequence([cfg.seed, 1])
                                                .generate_state(1)[0]))
    # What a checkpoint must agree on to be resumed: the recipe and the resolved model.
    trajectory = {**_trajectory(cfg), "resolved_model": mcfg.to_dict()}
    done = resume_state(ckpt_path, trajectory, model, optimizer, aug_gen, log_path)

    def checkpoint(step: int) -> None:
        _atomic_save({"step": step, "model": model.state_dict(),
                      "optimizer": optimizer.state_dict(), "torch_rng": torch.get_rng_state(),
                      "augment_rng": aug_gen.get_state(), "trajectory": trajectory,
                      "train_config": cfg.to_dict()}, ckpt_path)

    def snapshot(step: int) -> None:
        # The weights as they are after ``step`` steps, loadable like the final model: the
        # learning curve (validation loss and event F1 per snapshot) is computed from these.
        path = out / SNAPSHOT.format(step=step)
        model.eval()
        save_model(model, path.with_name(path.name + ".tmp"),
                   extra={"train_config": cfg.to_dict(), "steps": step, "variant": cfg.variant})
        os.replace(path.with_name(path.name + ".tmp"), path)
        model.train()

    last = min(total, stop_after) if stop_after is not None else total
    model.train()
    orders: dict[int, list[int]] = {}
    bar = tqdm(total=total, initial=min(done, total), desc=f"mmvap {cfg.variant}", unit="step",
               disable=not cfg.progress)
    last_loss: dict[str, float] = {}
    try:
        with log_path.open("a") as log:
            for step in range(done, last):
                epoch, b = divmod(step, n_batches)
                if epoch not in orders:
                    orders = {epoch: dataset.epoch_order(cfg.seed, epoch)}
                idx = orders[epoch][b * cfg.batch_size:(b + 1) * cfg.batch_size]
                items = [dataset[i] for i in idx]
                batch, frame_mask = collate_chunks(items)
                if cfg.augment:
                    batch = augment(batch, mcfg.face_drop_p, mcfg.audio_drop_p, mcfg.swap_p,
                                    mcfg.hop, aug_gen)
                lr = _lr_at(step, total, cfg)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                output = model(**batch.model_inputs(), **collate_words(items))
                loss = mmvap_loss(output, batch.va, batch.labels, mu=mcfg.mu,
                                  frame_rate=mcfg.frame_hz, frame_mask=frame_mask)
                optimizer.zero_grad(set_to_none=True)
                loss.total.backward()
                if cfg.grad_clip:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                optimizer.step()
                last_loss = loss.as_floats()
                log.write(json.dumps({"step": step + 1, **last_loss, "lr": lr, "epoch": epoch,
                                      "time": round(time.time(), 3)}) + "\n")
                log.flush()
                bar.update(1)
                bar.set_postfix(loss=f"{last_loss['total']:.3f}")
                if cfg.snapshot_every and (step + 1) % cfg.snapshot_every == 0:
                    snapshot(step + 1)
                if (step + 1) % cfg.checkpoint_every == 0 or step + 1 == last:
                    checkpoint(step + 1)
    finally:
        bar.close()
    if last < total:
        return ckpt_path
    if done >= total and final_path.exists():
        return final_path  # already finished: nothing to do
    model.eval()
    tmp = final_path.with_name(final_path.name + ".tmp")
    save_model(model, tmp, extra={"train_config": cfg.to_dict(), "steps": max(done, total),
                                  "variant": cfg.variant, "final_loss": last_loss})
    os.replace(tmp, final_path)
    return final_path


def train_variants(config: TrainConfig, data: str | Path | Sequence[Dialogue],
                   variants: Sequence[str] = ("va", "audio", "audio_face")) -> dict[str, Path]:
    """Train the same recipe once per variant, each into ``out_dir/<variant>``: the baselines
    of the results table (VA history only, audio only) beside the audio+face model.

    ``config.model`` overrides apply to every variant (settings a variant does not use, such as
    face settings for "audio", are ignored by it). Each run is resumable on its own.
    """
    data = load_dialogues(data, config.split) if isinstance(data, (str, Path)) else list(data)
    return {v: train(replace(config, variant=v, out_dir=str(Path(config.out_dir) / v)), data)
            for v in variants}
