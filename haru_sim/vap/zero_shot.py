"""Zero-shot event scores: read each event off the predicted 256-state distribution.

No event head is trained; as in the original VAP, each event is a question asked of the VAP
head's distribution at the frames of the event's region (:mod:`haru_sim.vap.events`):

| event     | per-frame score of the region's ``speaker``                       | label 1 |
|-----------|-------------------------------------------------------------------|---------|
| S/H       | ``p_now`` (bins 0-1) of the candidate next speaker                | shift   |
| S-pred    | ``p_future`` (bins 2-3) of the candidate next speaker             | shift   |
| S/L       | ``p_future`` of the speaker who just started                      | long    |
| BC-pred   | ``p_bc``: mass of the backchannel-like states of the listener     | bc      |
| Shift-ov  | ``p_future`` of the speaker who came in during the overlap        | took floor |
| Interrupt | ``p_future`` of the speaker who came in during the overlap        | took floor |

Overlaps use ``p_future`` rather than ``p_now``: during an overlap both speakers are active in
the near bins whoever wins, so only the far bins (0.6-2 s) say who holds the floor afterwards.

Backchannel-like states of listener X (:func:`bc_state_mask`): X active in at least one near bin
(0 or 1, the next 0.6 s) and silent in both far bins (2 and 3). The other speaker is left free by
default (``require_other_far=True`` also asks them to be active in bin 2 or 3).

A region's score is the mean of its frames' scores (``reduce="mean"``, one sample per region);
``reduce="frames"`` makes every frame its own sample (the label repeated), like the original
VAP's frame-wise evaluation.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from haru_sim.vap.codebook import decode_states
from haru_sim.vap.events import EVENT_NAMES, EventRegion, Events
from haru_sim.vap.probabilities import as_probs, n_bins_of, p_future, p_now, p_silence

# Which per-frame score each event reads (see the module table).
EVENT_SCORE: dict[str, str] = {
    "S/H": "p_now",
    "S/L": "p_future",
    "S-pred": "p_future",
    "BC-pred": "p_bc",
    "Shift-ov": "p_future",
    "Interrupt": "p_future",
}


@dataclass(frozen=True)
class EventScores:
    """Scores and 0/1 labels of one event type, one entry per sample."""

    scores: np.ndarray
    labels: np.ndarray

    def __len__(self) -> int:
        return len(self.labels)

    @staticmethod
    def concat(parts: Iterable[EventScores]) -> EventScores:
        parts = list(parts)
        if not parts:
            return EventScores(np.zeros(0), np.zeros(0, dtype=np.int64))
        return EventScores(
            np.concatenate([p.scores for p in parts]), np.concatenate([p.labels for p in parts])
        )


def bc_state_mask(
    n_states: int = 256,
    near_bins: tuple[int, ...] = (0, 1),
    far_bins: tuple[int, ...] = (2, 3),
    require_other_far: bool = False,
) -> torch.Tensor:
    """``(2, n_states)`` bool: row X marks the states where listener X backchannels (see module)."""
    bins = decode_states(torch.arange(n_states), n_bins_of(n_states)).bool()  # (K, 2, n_bins)
    rows = []
    for x in (0, 1):
        me, other = bins[:, x], bins[:, 1 - x]
        mask = me[:, list(near_bins)].any(-1) & ~me[:, list(far_bins)].any(-1)
        if require_other_far:
            mask &= other[:, list(far_bins)].any(-1)
        rows.append(mask)
    return torch.stack(rows)


def p_bc(dist: torch.Tensor, *, logits: bool = False, require_other_far: bool = False) -> torch.Tensor:
    """``(..., 2)``: probability of each speaker's backchannel-like states."""
    probs = as_probs(dist, logits)
    mask = bc_state_mask(probs.shape[-1], require_other_far=require_other_far).to(probs)
    return probs @ mask.T


def frame_scores(
    dist: torch.Tensor | np.ndarray, *, logits: bool = False
) -> dict[str, np.ndarray]:
    """``{"p_now", "p_future", "p_bc"}`` each ``(n_frames, 2)`` and ``"p_silence"``
    ``(n_frames,)`` (:func:`haru_sim.vap.probabilities.p_silence`), float64, from
    ``(n_frames, 256)``."""
    probs = as_probs(torch.as_tensor(dist), logits)
    with torch.no_grad():
        return {
            "p_now": p_now(probs).double().cpu().numpy(),
            "p_future": p_future(probs).double().cpu().numpy(),
            "p_bc": p_bc(probs).double().cpu().numpy(),
            "p_silence": p_silence(probs).double().cpu().numpy(),
        }


def region_scores(
    per_frame: np.ndarray, regions: Iterable[EventRegion], reduce: str = "mean"
) -> EventScores:
    """Score regions with ``per_frame`` ``(n_frames, 2)``: the region speaker's column.

    ``reduce="mean"``: one sample per region, the mean over its frames; ``"frames"``: one sample
    per frame. Regions outside ``per_frame`` raise (a model output shorter than the VA).
    """
    if reduce not in ("mean", "frames"):
        raise ValueError(f"reduce must be 'mean' or 'frames', got {reduce!r}")
    per_frame = np.asarray(per_frame, dtype=np.float64)
    scores: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    for r in regions:
        if r.start < 0 or r.end > len(per_frame) or r.end <= r.start:
            raise ValueError(f"region [{r.start}, {r.end}) outside scores of {len(per_frame)} frames")
        values = per_frame[r.start : r.end, r.speaker]
        if reduce == "mean":
            values = values.mean(keepdims=True)
        scores.append(values)
        labels.append(np.full(len(values), r.label, dtype=np.int64))
    if not scores:
        return EventScores(np.zeros(0), np.zeros(0, dtype=np.int64))
    return EventScores(np.concatenate(scores), np.concatenate(labels))


def zero_shot_scores(
    dist: torch.Tensor | np.ndarray | Mapping[str, np.ndarray],
    events: Events,
    *,
    logits: bool = False,
    reduce: str = "mean",
) -> dict[str, EventScores]:
    """Scores and labels of every event type of one recording, keyed by :data:`EVENT_NAMES`.

    ``dist``: ``(n_frames, 256)`` probabilities (or logits with ``logits=True``) aligned with the
    voice activity the events came from, or a ready :func:`frame_scores` dict (cached outputs).
    """
    per_frame = dist if isinstance(dist, Mapping) else frame_scores(dist, logits=logits)
    regions = events.by_name()
    return {
        name: region_scores(per_frame[EVENT_SCORE[name]], regions[name], reduce)
        for name in EVENT_NAMES
    }


def concat_scores(per_recording: Iterable[Mapping[str, EventScores]]) -> dict[str, EventScores]:
    """Pool the :func:`zero_shot_scores` of several recordings (one split) per event type."""
    parts = list(per_recording)
    names = [n for n in EVENT_NAMES if any(n in p for p in parts)]
    return {n: EventScores.concat(p[n] for p in parts if n in p) for n in names}
