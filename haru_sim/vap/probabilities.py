"""From a distribution over the 256 projection states to turn-taking probabilities.

Every function takes ``dist`` of shape ``(..., 256)`` (torch), probabilities by default or logits
with ``logits=True``, and the state order of :mod:`haru_sim.vap.codebook` (A in bits 0-3, B in
bits 4-7, bin 0 the least significant of each).

- :func:`p_now` / :func:`p_future` follow the original VAP (``probs_next_speaker_aggregate``):
  per state, each speaker's share of the active bins among bins 0-1 (now) or 2-3 (future),
  ``0.5 / 0.5`` for a state silent in those bins, then the expectation over states. The two
  speakers' values sum to 1. ``scale_with_bins=True`` weights bins by their duration.
- :func:`p_silence`: the probability that nobody speaks in the first ``n_bins`` bins (default
  :data:`SILENCE_BINS` = 3, the next 1.2 s): the mass of the states silent for both speakers
  there. Unlike ``p_now`` / ``p_future``, whose 0.5 / 0.5 means "nobody" as much as "both", it
  says "nobody will speak". Three bins because their 1.2 s are the fewest that cover a 1 s
  robot prompt (the scorer's ``intervention_s``): the question a mediator asks before speaking.
- :func:`bin_activity`: the marginal probability that each speaker is active in each bin.
- :func:`dialog_state_probs`: the probability of each dialog state of the first bin, in
  :class:`~haru_sim.vap.codebook.DialogState` order (A only, silence, both, B only).
- :func:`semantic_loss`: cross-entropy of those four groups, computed from logits.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from haru_sim.mediation.contract import P_SILENCE_BINS
from haru_sim.vap.codebook import (
    DEFAULT_BIN_TIMES,
    IGNORE_INDEX,
    DialogState,
    ProjectionCodebook,
    decode_states,
)

NOW_BINS: tuple[int, ...] = (0, 1)
FUTURE_BINS: tuple[int, ...] = (2, 3)
#: Bins ``p_silence`` covers (the observation contract's ``P_SILENCE_BINS``).
SILENCE_BINS: int = P_SILENCE_BINS


def n_bins_of(n_states: int) -> int:
    """Bins per speaker of a codebook with ``n_states`` states (4 for 256)."""
    n_bins = int(round(np.log2(n_states) / 2))
    if 4**n_bins != n_states:
        raise ValueError(f"the last dimension must be 4**n_bins states, got {n_states}")
    return n_bins


def as_probs(dist: torch.Tensor, logits: bool = False) -> torch.Tensor:
    """``dist`` as float probabilities: softmaxed over the last dimension if ``logits``."""
    dist = torch.as_tensor(dist)
    if not dist.is_floating_point():
        dist = dist.float()
    return dist.softmax(dim=-1) if logits else dist


def _state_bins(n_states: int, device: torch.device) -> torch.Tensor:
    """``(n_states, 2, n_bins)`` float bins of every state."""
    return decode_states(torch.arange(n_states, device=device), n_bins_of(n_states)).float()


def bin_activity(dist: torch.Tensor, *, logits: bool = False) -> torch.Tensor:
    """``(..., 2, n_bins)``: P(speaker s active in bin b), marginalised over the states."""
    probs = as_probs(dist, logits)
    bins = _state_bins(probs.shape[-1], probs.device).to(probs.dtype)
    return torch.einsum("...k,ksb->...sb", probs, bins)


def next_speaker_share(
    dist: torch.Tensor,
    bins: tuple[int, ...],
    *,
    logits: bool = False,
    scale_with_bins: bool = False,
    bin_times: tuple[float, ...] = DEFAULT_BIN_TIMES,
) -> torch.Tensor:
    """``(..., 2)``: expected share of each speaker's activity in ``bins`` (sums to 1).

    Per state: ``active_bins(s) / (active_bins(A) + active_bins(B))`` over ``bins`` (weighted by
    bin duration if ``scale_with_bins``), 0.5 each for a state with no activity there; then the
    expectation under ``dist``.
    """
    probs = as_probs(dist, logits)
    sb = _state_bins(probs.shape[-1], probs.device)[..., list(bins)]  # (K, 2, len(bins))
    if scale_with_bins:
        # Only the ratios matter, so the frame rate is irrelevant here.
        sb = sb * torch.tensor([bin_times[b] for b in bins], device=sb.device)
    per_speaker = sb.sum(-1)  # (K, 2)
    total = per_speaker.sum(-1, keepdim=True)
    share = torch.where(total > 0, per_speaker / total.clamp_min(1e-12), torch.full_like(per_speaker, 0.5))
    return probs @ share.to(probs.dtype)


def p_now(dist: torch.Tensor, *, logits: bool = False, scale_with_bins: bool = False) -> torch.Tensor:
    """``(..., 2)``: who is expected to speak in the next 0.6 s (bins 0-1), normalised over A, B."""
    return next_speaker_share(dist, NOW_BINS, logits=logits, scale_with_bins=scale_with_bins)


def p_future(dist: torch.Tensor, *, logits: bool = False, scale_with_bins: bool = False) -> torch.Tensor:
    """``(..., 2)``: the same over bins 2-3 (0.6-2.0 s ahead)."""
    return next_speaker_share(dist, FUTURE_BINS, logits=logits, scale_with_bins=scale_with_bins)


def silence_state_mask(n_states: int = 256, n_bins: int = SILENCE_BINS) -> torch.Tensor:
    """``(n_states,)`` bool: the states in which neither speaker is active in bins
    ``0 .. n_bins - 1`` (bits ``0 .. n_bins - 1`` of A and of B all zero)."""
    total = n_bins_of(n_states)
    if not 1 <= n_bins <= total:
        raise ValueError(f"p_silence covers 1..{total} bins, got {n_bins}")
    low = (1 << n_bins) - 1  # the first n_bins bits of one speaker
    states = torch.arange(n_states)
    return ((states & low) == 0) & (((states >> total) & low) == 0)


def p_silence(dist: torch.Tensor, *, logits: bool = False, n_bins: int = SILENCE_BINS
              ) -> torch.Tensor:
    """``(...)``: P(nobody speaks in projection bins ``0 .. n_bins - 1``), the summed mass of
    :func:`silence_state_mask`. With the default 3 bins at 50 Hz: the next 1.2 s."""
    probs = as_probs(dist, logits)
    mask = silence_state_mask(probs.shape[-1], n_bins).to(probs.dtype)
    return probs @ mask


def first_bin_groups(n_states: int = 256) -> torch.Tensor:
    """``(n_states,)`` int64: the :class:`DialogState` each state implies for bin 0.

    Bin 0 of speaker A is bit 0 of the state index; bin 0 of speaker B is bit ``n_bins`` (bit 4 of
    the default 256 states). So state 1 -> A only, 16 -> B only, 17 -> both, 0 or 2 -> silence.
    """
    n_bins = n_bins_of(n_states)
    states = torch.arange(n_states)
    a0 = states & 1
    b0 = (states >> n_bins) & 1
    return 2 * b0 - a0 + 1  # DialogState numbering: A only 0, silence 1, both 2, B only 3


def _group_log_probs(logits: torch.Tensor) -> torch.Tensor:
    """``(..., 4)`` log P(dialog state of bin 0) from ``(..., K)`` logits, in DialogState order.

    ``state = a + 2**n_bins * b`` with ``a0 = a & 1`` and ``b0 = b & 1``, so a reshape to
    ``(..., b_high, b0, a_high, a0)`` and a logsumexp over the high bits gives every group at once
    without materialising a masked copy per group.
    """
    n_bins = n_bins_of(logits.shape[-1])
    half = 2 ** (n_bins - 1)
    grid = logits.reshape(*logits.shape[:-1], half, 2, half, 2)
    joint = torch.logsumexp(torch.logsumexp(grid, dim=-2), dim=-3)  # (..., b0, a0)
    joint = joint - torch.logsumexp(logits, dim=-1)[..., None, None]
    # DialogState: A only (b0=0, a0=1), silence (0, 0), both (1, 1), B only (1, 0).
    return torch.stack(
        [joint[..., 0, 1], joint[..., 0, 0], joint[..., 1, 1], joint[..., 1, 0]], dim=-1
    )


def dialog_state_probs(dist: torch.Tensor, *, logits: bool = False) -> torch.Tensor:
    """``(..., 4)``: P(A only, silence, both, B only) in bin 0, in :class:`DialogState` order."""
    if logits:
        return _group_log_probs(as_probs(dist)).exp()
    probs = as_probs(dist)
    groups = first_bin_groups(probs.shape[-1]).to(probs.device)
    onehot = F.one_hot(groups, num_classes=len(DialogState)).to(probs.dtype)  # (K, 4)
    return probs @ onehot


def semantic_loss(
    logits: torch.Tensor,
    target: torch.Tensor | np.ndarray,
    *,
    frame_rate: float = 50.0,
    ignore_index: int = IGNORE_INDEX,
) -> torch.Tensor:
    """L_sem: cross-entropy of the dialog state the prediction implies for the first bin.

    ``logits``: ``(..., n_frames, 256)`` VAP-head logits. ``target``: either VAP state labels
    ``(..., n_frames)`` (integers, ``ignore_index`` where unknown) or voice activity
    ``(..., n_frames, 2)``, turned into labels from its real future with
    :func:`~haru_sim.vap.codebook.labels_from_va` at ``frame_rate``.

    Groups: the true group of a label is ``2 * B0 - A0 + 1`` with ``A0`` = bit 0 and ``B0`` = bit 4
    of the state index (:func:`first_bin_groups`). The log-probability of a group is
    ``logsumexp(logits[group]) - logsumexp(logits)``, taken straight from the logits (not the log
    of a softmax fed through a second log-softmax, a bug of the public MM-VAP code; see
    docs/references.md). Mean over
    the frames with a label; 0 if there are none.
    """
    labels = _as_labels(target, logits.shape[:-1], frame_rate).to(logits.device)
    valid = labels != ignore_index
    if not bool(valid.any()):
        return logits.sum() * 0.0  # keeps the graph, so a batch of padding still backpropagates
    groups = first_bin_groups(logits.shape[-1]).to(logits.device)
    true_group = groups[labels[valid]]
    log_p = _group_log_probs(logits[valid])
    return F.nll_loss(log_p, true_group)


def _as_labels(target: torch.Tensor | np.ndarray, shape: torch.Size, frame_rate: float) -> torch.Tensor:
    t = torch.as_tensor(target)
    if tuple(t.shape) == tuple(shape) and not t.dtype.is_floating_point and t.dtype != torch.bool:
        return t.long()
    if tuple(t.shape) == (*shape, 2):
        return torch.from_numpy(ProjectionCodebook(frame_rate).labels(t))
    raise ValueError(
        f"target must be integer labels {tuple(shape)} or voice activity {(*shape, 2)}, "
        f"got {tuple(t.shape)} {t.dtype}"
    )
