"""The MM-VAP training objective: ``L = L_VA + L_VAP + mu * L_sem``.

* ``L_VA``: binary cross-entropy of the VA head's two logits against each speaker's voice
  activity in the CURRENT frame, mean over frames (and over the optional ``frame_mask``).
* ``L_VAP``: cross-entropy over the 256 projection states against the codebook labels; frames
  whose future is unknown carry ``IGNORE_INDEX`` and are left out (never silence-filled).
* ``L_sem``: ``probabilities.semantic_loss``, the cross-entropy of the dialog state (A only,
  silence, both, B only) that the prediction implies for bin 0, computed from logits.

Shapes: ``va_target (B, T, 2)`` in [0, 1] (>= 0.5 counts as active for the labels);
``labels (B, T)`` int64 with ``IGNORE_INDEX`` where unknown. When ``labels`` is None they are
computed from ``va_target`` itself, so the last 2 s of each chunk get no label: pass labels made
by ``codebook.chunk_labels`` (which read the real future after the chunk) to keep those frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from haru_sim.vap.model import MMVAPOutput

__all__ = ["LossTerms", "mmvap_loss"]


@dataclass
class LossTerms:
    """The total loss (to backpropagate) and its three terms (detached, for logging)."""

    total: Tensor
    va: Tensor
    vap: Tensor
    sem: Tensor

    def as_floats(self) -> dict[str, float]:
        return {k: float(getattr(self, k).detach()) for k in ("total", "va", "vap", "sem")}


def mmvap_loss(output: MMVAPOutput, va_target: Tensor, labels: Tensor | None = None,
               mu: float = 0.5, frame_rate: float = 50.0,
               frame_mask: Tensor | None = None) -> LossTerms:
    """Compute ``L_VA + L_VAP + mu * L_sem`` for one batch.

    ``frame_mask (B, T)`` bool, optional: False for padding frames (excluded from all terms).
    """
    # Imported here: the codebook and probabilities modules are owned by another part of vap.
    from haru_sim.vap.codebook import IGNORE_INDEX, labels_from_va
    from haru_sim.vap.probabilities import semantic_loss

    va_logits, vap_logits = output.va_logits, output.vap_logits
    if va_target.shape != va_logits.shape:
        raise ValueError(f"va_target {tuple(va_target.shape)} does not match the VA logits "
                         f"{tuple(va_logits.shape)}")
    if labels is None:
        labels = torch.from_numpy(labels_from_va(va_target, frame_rate))
    labels = labels.to(vap_logits.device).long()
    if labels.shape != vap_logits.shape[:-1]:
        raise ValueError(f"labels {tuple(labels.shape)} do not match the VAP logits "
                         f"{tuple(vap_logits.shape[:-1])}")
    target = va_target.float().clamp(0.0, 1.0)  # bool or soft activity

    bce = F.binary_cross_entropy_with_logits(va_logits, target, reduction="none").mean(-1)
    if frame_mask is not None:
        frame_mask = frame_mask.to(bce.device).bool()
        l_va = (bce * frame_mask).sum() / frame_mask.sum().clamp_min(1)
        labels = labels.masked_fill(~frame_mask, IGNORE_INDEX)
    else:
        l_va = bce.mean()

    valid = labels != IGNORE_INDEX
    if bool(valid.any()):
        l_vap = F.cross_entropy(vap_logits[valid], labels[valid])
    else:
        l_vap = vap_logits.sum() * 0.0  # keeps the graph for an all-padding batch
    l_sem = semantic_loss(vap_logits, labels, frame_rate=frame_rate, ignore_index=IGNORE_INDEX)
    total = l_va + l_vap + mu * l_sem
    return LossTerms(total=total, va=l_va.detach(), vap=l_vap.detach(), sem=l_sem.detach())
