"""Offline MM-VAP evaluation (zero-shot events, thresholds tuned on validation) and annotation.

* ``model_outputs(model, dialogue)``: the model run offline over a whole dialogue, in blocks
  when it is long: ``va_probs (T, 2)`` and ``vap_probs (T, 256)`` on the dialogue's voice
  activity frames (``T = dialogue.n_frames(frame_hz)``).
* ``evaluate_model(model, val, test)``: events from each dialogue's OWN voice activity
  (``events.extract_events``), zero-shot scores from the predicted distribution
  (``zero_shot.zero_shot_scores``), pooled per split; thresholds tuned on ``val`` only and applied
  unchanged to ``test`` (``metrics.evaluate_events``). Returns one ``EventTable`` row.
* ``evaluate_models`` builds the table with one row per model, named by its variant
  ("VA history only", "audio only", "audio+face"): the baselines are the other variants trained
  with the same recipe (``train.train_variants``), run through exactly the same code.
* ``learning_curve(run_dir, val, test)``: validation loss and the event row of
  every snapshot a training run wrote (``TrainConfig.snapshot_every``), for the model READMEs.
* ``annotate(model, dialogues, out_dir)``: one ``<id>.npz`` per dialogue with the per-frame
  outputs the environment reads; dialogues already written are skipped (resumable, each file
  written atomically) unless their file is stale (:func:`stale_annotation`: written before
  ``p_silence`` joined the contract, or with another ``P_SILENCE_BINS``), which is rewritten.

Blocks: a dialogue longer than ``block_seconds`` is run in blocks, each preceded by
``context_frames`` of left context whose outputs are discarded. With a context at least the
model's ``receptive_field_frames()`` (the default when that bound is finite) the block outputs
equal one pass over the whole dialogue, because the model is causal with bounded memory.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from haru_sim.dialogue.model import Dialogue
from haru_sim.mediation.contract import (
    ANNOTATION_KEYS,
    ANNOTATION_RATE_KEY,
    ANNOTATION_SILENCE_BINS_KEY,
    P_SILENCE_BINS,
)
from haru_sim.vap.data import ChunkConfig, load_window, word_tracks
from haru_sim.vap.events import EventConfig, extract_events
from haru_sim.vap.metrics import EventResult, EventTable, evaluate_events
from haru_sim.vap.model import MMVAP, MMVAPConfig
from haru_sim.vap.zero_shot import EventScores, concat_scores, frame_scores, zero_shot_scores

__all__ = ["VARIANT_ROWS", "variant_of", "row_name", "model_outputs", "split_scores",
           "evaluate_model", "evaluate_models", "annotate", "AnnotateReport", "annotation_path",
           "stale_annotation", "REANNOTATE_HINT", "CurvePoint", "outputs_loss", "run_snapshots",
           "learning_curve"]

# Row names of the results table, in the order the table shows them.
VARIANT_ROWS: dict[str, str] = {"va": "VA history only", "words_va": "words + VA history",
                                "audio": "audio only", "audio_face": "audio+face"}


def variant_of(config: MMVAPConfig) -> str:
    """The variant name of a model config ("va", "words_va", "audio", "audio_face";
    "audio_va", ... for combinations the presets do not name)."""
    words = "words_" if config.use_words else ""
    if words and not config.use_audio:
        return "words_va"
    return words + _sensor_variant(config)


def _sensor_variant(config: MMVAPConfig) -> str:
    if config.use_audio and config.use_face:
        return "audio_face" + ("_va" if config.use_va else "")
    if config.use_audio:
        return "audio" + ("_va" if config.use_va else "")
    return "va"


def row_name(config: MMVAPConfig) -> str:
    v = variant_of(config)
    return VARIANT_ROWS.get(v, v)


def _as_batch(x: torch.Tensor | None) -> torch.Tensor | None:
    return None if x is None else x.unsqueeze(0)


@torch.no_grad()
def model_outputs(model: MMVAP, dialogue: Dialogue, *, block_seconds: float = 120.0,
                  context_frames: int | None = None) -> dict[str, np.ndarray]:
    """``{"va_probs": (T, 2), "vap_probs": (T, 256)}`` float32 over the whole dialogue.

    ``context_frames``: left context of each block after the first (default: the model's
    receptive field, capped at one block when the encoder declares no bound).
    """
    c = model.config
    cfg = ChunkConfig.from_model(c, chunk_seconds=max(block_seconds, 1.0 / c.frame_hz))
    step = cfg.frame_step
    model.eval()
    full_va = dialogue.va_frames(c.frame_hz)
    tracks = word_tracks(dialogue, cfg) if c.use_words else None
    n = len(full_va)
    block = cfg.chunk_frames
    if context_frames is None:
        context_frames = min(model.receptive_field_frames(), block)
    context = -(-int(context_frames) // step) * step  # a whole number of face frames
    va_probs = np.zeros((n, 2), dtype=np.float32)
    vap_probs = np.zeros((n, model.vap_head.out_features), dtype=np.float32)
    for start in range(0, n, block):
        end = min(n, start + block)
        lead = 0 if start == 0 else min(start, context)
        win = load_window(dialogue, start - lead, end - start + lead, cfg, full_va, tracks)
        out = model(audio=_as_batch(win.audio), va=_as_batch(win.va),
                    faces=_as_batch(win.faces), face_mask=_as_batch(win.face_mask),
                    word_ids=_as_batch(win.word_ids), word_feats=_as_batch(win.word_feats))
        va_probs[start:end] = torch.sigmoid(out.va_logits[0, lead:]).numpy()
        vap_probs[start:end] = torch.softmax(out.vap_logits[0, lead:], dim=-1).numpy()
    return {"va_probs": va_probs, "vap_probs": vap_probs}


def split_scores(model: MMVAP, dialogues: Iterable[Dialogue],
                 event_config: EventConfig | None = None, *,
                 block_seconds: float = 120.0) -> dict[str, EventScores]:
    """Zero-shot scores of every event type, pooled over ``dialogues``."""
    ev_cfg = event_config or EventConfig(frame_rate=model.config.frame_hz)
    per = []
    for d in dialogues:
        probs = model_outputs(model, d, block_seconds=block_seconds)["vap_probs"]
        events = extract_events(d.va_frames(model.config.frame_hz), ev_cfg)
        per.append(zero_shot_scores(torch.from_numpy(probs), events))
    return concat_scores(per)


def evaluate_model(model: MMVAP, val_dialogues: Iterable[Dialogue],
                   test_dialogues: Iterable[Dialogue], *,
                   event_config: EventConfig | None = None,
                   fixed_thresholds: Mapping[str, float] | None = None,
                   average: str = "weighted", block_seconds: float = 120.0
                   ) -> dict[str, EventResult]:
    """One ``EventTable`` row: thresholds tuned on ``val_dialogues`` only, scored on
    ``test_dialogues``. Events with no sample in either split are left out of the row."""
    val = split_scores(model, val_dialogues, event_config, block_seconds=block_seconds)
    test = split_scores(model, test_dialogues, event_config, block_seconds=block_seconds)
    return evaluate_events(val, test, fixed_thresholds, average)


def evaluate_models(models: Mapping[str, MMVAP] | Sequence[MMVAP],
                    val_dialogues: Iterable[Dialogue], test_dialogues: Iterable[Dialogue], *,
                    title: str = "", **kwargs) -> EventTable:
    """The results table, one row per model. A sequence of models is named by variant
    (``VARIANT_ROWS``) and ordered VA only, audio only, audio+face; repeated names get a
    number. ``val_dialogues`` / ``test_dialogues`` are iterated once per model (pass lists, or
    re-iterable lazy collections, not one-shot generators)."""
    if isinstance(models, Mapping):
        named = list(models.items())
    else:
        order = list(VARIANT_ROWS.values())
        ranked = sorted(models, key=lambda m: (order.index(row_name(m.config))
                                               if row_name(m.config) in order else len(order)))
        named, seen = [], {}
        for m in ranked:
            name = row_name(m.config)
            seen[name] = seen.get(name, 0) + 1
            named.append((name if seen[name] == 1 else f"{name} ({seen[name]})", m))
    table = EventTable(title=title)
    for name, model in named:
        table.add(name, evaluate_model(model, val_dialogues, test_dialogues, **kwargs))
    return table


# ---- annotation cache ------------------------------------------------------------------------
@dataclass
class AnnotateReport:
    """Files written now and files that were already there (skipped)."""

    written: list[Path] = field(default_factory=list)
    skipped: list[Path] = field(default_factory=list)


def annotation_path(out_dir: str | Path, dialogue_id: str) -> Path:
    """``out_dir/<id>.npz`` with characters unsafe in file names replaced by ``_``."""
    return Path(out_dir) / (re.sub(r"[^A-Za-z0-9._@-]", "_", dialogue_id) + ".npz")


#: How to bring a stale or missing annotation folder up to date.
REANNOTATE_HINT = ("re-annotate: `haru-sim vap annotate --corpus CORPUS --model MODEL --out DIR` "
                   "rewrites stale files (add --overwrite to redo every file)")


def stale_annotation(path: str | Path) -> str | None:
    """Why the annotation file ``path`` cannot be read as today's contract (a missing array, a
    ``p_silence`` of another ``P_SILENCE_BINS``), or None when it is current. An unreadable
    file is stale too, and a missing one is "no such file"."""
    if not Path(path).is_file():
        return "no such file"
    try:
        with np.load(path) as z:
            missing = [k for k in ANNOTATION_KEYS if k not in z.files]
            if missing:
                return (f"missing arrays {missing} (written before they joined the "
                        f"observation contract); has {sorted(z.files)}")
            if ANNOTATION_SILENCE_BINS_KEY in z.files:
                bins = int(z[ANNOTATION_SILENCE_BINS_KEY])
                if bins != P_SILENCE_BINS:
                    return (f"p_silence covers {bins} projection bins, the contract "
                            f"{P_SILENCE_BINS}")
    except (OSError, ValueError, EOFError) as exc:
        return f"unreadable ({exc})"
    return None


def annotate(model: MMVAP, dialogues: Iterable[Dialogue], out_dir: str | Path, *,
             include_vap: bool = False, overwrite: bool = False, block_seconds: float = 120.0,
             progress: bool = False) -> AnnotateReport:
    """Cache per-dialogue model outputs as ``out_dir/<id>.npz``.

    Arrays (float32, one row per voice-activity frame at ``frame_hz``), the contract's
    ``ANNOTATION_KEYS`` (:mod:`haru_sim.mediation.contract`): ``va_probs (T, 2)``,
    ``p_now (T, 2)``, ``p_future (T, 2)``, ``p_bc (T, 2)`` (the per-frame event probabilities
    the zero-shot events read: S/H from ``p_now``, S-pred/S-L/overlap from ``p_future``, BC-pred
    from ``p_bc``), ``p_silence (T,)`` (:func:`haru_sim.vap.probabilities.p_silence`), ``vap_probs (T, 256)``
    when ``include_vap``; scalars ``p_silence_bins`` (``ANNOTATION_SILENCE_BINS_KEY``), ``frame_hz``
    (``ANNOTATION_RATE_KEY``) and ``variant``. An existing file is skipped unless ``overwrite`` or
    it is stale (:func:`stale_annotation`): files are written to a
    temporary name and renamed, so an existing file is always complete.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = AnnotateReport()
    for d in tqdm(dialogues, desc="annotate", unit="dialogue", disable=not progress, leave=False):
        path = annotation_path(out, d.id)
        if path.exists() and not overwrite and stale_annotation(path) is None:
            report.skipped.append(path)
            continue
        outputs = model_outputs(model, d, block_seconds=block_seconds)
        scores = frame_scores(torch.from_numpy(outputs["vap_probs"]))
        per_frame = {"va_probs": outputs["va_probs"], **scores}
        arrays = {k: np.asarray(per_frame[k], np.float32) for k in ANNOTATION_KEYS}
        arrays[ANNOTATION_RATE_KEY] = np.float64(model.config.frame_hz)
        arrays[ANNOTATION_SILENCE_BINS_KEY] = np.int64(P_SILENCE_BINS)
        arrays["variant"] = np.array(variant_of(model.config))
        if include_vap:
            arrays["vap_probs"] = outputs["vap_probs"]
        tmp = path.with_name(path.name + ".tmp")
        with tmp.open("wb") as fh:  # a file handle: np.savez would append ".npz" to a name
            np.savez_compressed(fh, **arrays)
        os.replace(tmp, path)
        report.written.append(path)
    return report


# ---- learning curve ------------------------------------------------------------------------
@dataclass
class CurvePoint:
    """One snapshot of a training run: its step, its validation loss (:func:`outputs_loss`) and
    its event row (thresholds tuned on the validation half, scored on the test half)."""

    step: int
    path: Path
    loss: dict[str, float]
    events: dict[str, EventResult]


def outputs_loss(outputs: Sequence[Mapping[str, np.ndarray]], dialogues: Sequence[Dialogue],
                 frame_hz: float) -> dict[str, float]:
    """Validation loss from whole-dialogue outputs (:func:`model_outputs`): ``vap``, the mean
    negative log-likelihood of the true VAP state over the frames with a full 2 s future, and
    ``va``, the mean binary cross-entropy of the current voice activity (the training loss's
    two main terms; the outputs are the model's with full left context, not chunked)."""
    from haru_sim.vap.codebook import IGNORE_INDEX, labels_from_va

    nll = bce = 0.0
    n_lab = n_va = 0
    eps = 1e-7
    for out, d in zip(outputs, dialogues, strict=True):
        va = d.va_frames(frame_hz)
        labels = labels_from_va(va, frame_hz)
        ok = labels != IGNORE_INDEX
        p = out["vap_probs"][np.flatnonzero(ok), labels[ok]]
        nll += float(-np.log(np.clip(p, eps, 1.0)).sum())
        n_lab += int(ok.sum())
        q = np.clip(out["va_probs"], eps, 1 - eps)
        y = (va >= 0.5).astype(np.float64)
        bce += float(-(y * np.log(q) + (1 - y) * np.log(1 - q)).sum())
        n_va += y.size
    return {"vap": nll / max(n_lab, 1), "va": bce / max(n_va, 1)}


def run_snapshots(run_dir: str | Path) -> list[tuple[int, Path]]:
    """``(step, path)`` of a training run's snapshots (``train.SNAPSHOT``) and its final
    ``model.pt``, by step."""
    from haru_sim.vap.model import load_model

    run = Path(run_dir)
    found = {int(p.stem.rsplit("step", 1)[1]): p for p in run.glob("model_step*.pt")}
    final = run / "model.pt"
    if final.is_file():
        found.setdefault(int(load_model(final)[1].get("steps", 0)), final)
    return sorted(found.items())


def learning_curve(run_dir: str | Path, val_dialogues: Sequence[Dialogue],
                   test_dialogues: Sequence[Dialogue], *,
                   event_config: EventConfig | None = None) -> list[CurvePoint]:
    """For every snapshot of ``run_dir``: the validation loss over all the given dialogues and
    the event row (thresholds tuned on ``val_dialogues``, scored on ``test_dialogues``), from
    one offline pass per dialogue."""
    from haru_sim.vap.model import load_model

    points = []
    for step, path in run_snapshots(run_dir):
        model = load_model(path)[0]
        hz = model.config.frame_hz
        ev_cfg = event_config or EventConfig(frame_rate=hz)
        scores, outs = {}, []
        for name, calls in (("val", val_dialogues), ("test", test_dialogues)):
            per = []
            for d in calls:
                out = model_outputs(model, d)
                outs.append(out)
                per.append(zero_shot_scores(torch.from_numpy(out["vap_probs"]),
                                            extract_events(d.va_frames(hz), ev_cfg)))
            scores[name] = concat_scores(per)
        loss = outputs_loss(outs, [*val_dialogues, *test_dialogues], hz)
        points.append(CurvePoint(step, path, loss, evaluate_events(scores["val"],
                                                                   scores["test"])))
    return points
