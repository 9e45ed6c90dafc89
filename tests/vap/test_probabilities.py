"""p_now / p_future / bin activity / dialog-state groups / semantic loss from logits."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from haru_sim.vap.codebook import IGNORE_INDEX, DialogState, labels_from_va
from haru_sim.vap.probabilities import (
    bin_activity,
    dialog_state_probs,
    first_bin_groups,
    p_future,
    p_now,
    p_silence,
    semantic_loss,
    silence_state_mask,
)


def one_hot(*states: int) -> torch.Tensor:
    out = torch.zeros(len(states), 256)
    out[torch.arange(len(states)), torch.tensor(states)] = 1
    return out


def test_p_now_and_p_future_of_known_states():
    # 3 = A in bins 0, 1; 52 = A bin 2 + B bins 0, 1 (4 + 16 + 32); 49 = A bin 0 + B bins 0, 1.
    dist = one_hot(3, 52, 49, 0)
    torch.testing.assert_close(p_now(dist), torch.tensor([[1, 0], [0, 1], [1 / 3, 2 / 3], [0.5, 0.5]]))
    torch.testing.assert_close(p_future(dist), torch.tensor([[0.5, 0.5], [1, 0], [0.5, 0.5], [0.5, 0.5]]))


def test_p_now_is_an_expectation_and_accepts_logits():
    dist = 0.25 * one_hot(3)[0] + 0.75 * one_hot(48)[0]  # A now vs B now (bins 0, 1 of B)
    torch.testing.assert_close(p_now(dist), torch.tensor([0.25, 0.75]))
    logits = torch.randn(5, 7, 256)
    torch.testing.assert_close(p_now(logits, logits=True), p_now(logits.softmax(-1)))
    assert p_future(logits, logits=True).shape == (5, 7, 2)
    torch.testing.assert_close(p_now(logits, logits=True).sum(-1), torch.ones(5, 7))


def test_float64_in_float64_out():
    dist = torch.softmax(torch.randn(3, 256, dtype=torch.float64), -1)
    for fn in (p_now, p_future, bin_activity, dialog_state_probs):
        assert fn(dist).dtype == torch.float64
    assert dialog_state_probs(dist.log(), logits=True).dtype == torch.float64


def test_scale_with_bins_weights_by_duration():
    # A active in bin 0 (0.2 s), B in bin 1 (0.4 s): 1 + 32.
    torch.testing.assert_close(p_now(one_hot(33)), torch.tensor([[0.5, 0.5]]))
    torch.testing.assert_close(p_now(one_hot(33), scale_with_bins=True), torch.tensor([[1 / 3, 2 / 3]]))


def brute_force_p_silence(dist: torch.Tensor, n_bins: int) -> torch.Tensor:
    """Sum over the 256 states, decoding each one by hand (no bit tricks shared with the code)."""
    out = torch.zeros(dist.shape[:-1], dtype=dist.dtype)
    for state in range(256):
        a_bins = [(state // 2**b) % 2 for b in range(4)]
        b_bins = [(state // 2 ** (4 + b)) % 2 for b in range(4)]
        if not any(a_bins[:n_bins]) and not any(b_bins[:n_bins]):
            out += dist[..., state]
    return out


def test_p_silence_of_known_states():
    # 0 = everyone silent; 8 = A in bin 3 only (1.2-2 s: after the default 3 bins); 128 = B in
    # bin 3 only; 4 = A in bin 2 (0.6-1.2 s); 1 = A in bin 0; 64 = B in bin 2; 255 = both always.
    dist = one_hot(0, 8, 128, 136, 4, 1, 64, 255)
    torch.testing.assert_close(p_silence(dist), torch.tensor([1.0, 1, 1, 1, 0, 0, 0, 0]))
    # Two bins (the next 0.6 s): A in bin 2 no longer counts.
    torch.testing.assert_close(p_silence(one_hot(4, 64, 2), n_bins=2), torch.tensor([1.0, 1, 0]))
    assert int(silence_state_mask().sum()) == 4  # only bit 3 of A and of B is free
    assert int(silence_state_mask(n_bins=4).sum()) == 1


def test_p_silence_matches_a_brute_force_sum_over_the_256_states():
    g = torch.Generator().manual_seed(0)
    dist = torch.softmax(3 * torch.randn(6, 5, 256, generator=g, dtype=torch.float64), -1)
    for n_bins in (1, 2, 3, 4):
        torch.testing.assert_close(p_silence(dist, n_bins=n_bins), brute_force_p_silence(dist, n_bins))
    logits = dist.log()
    torch.testing.assert_close(p_silence(logits, logits=True), brute_force_p_silence(dist, 3))
    assert p_silence(dist).dtype == torch.float64 and p_silence(dist).shape == (6, 5)
    with pytest.raises(ValueError, match="bins"):
        p_silence(dist, n_bins=5)


def test_p_silence_of_true_futures():
    # A speaks 0-1 s, then silence; at 50 Hz frame t's projection starts at t + 1.
    va = np.zeros((400, 2), np.float32)
    va[:50, 0] = 1
    labels = labels_from_va(va)
    dist = torch.zeros(len(labels), 256)
    valid = labels != IGNORE_INDEX
    dist[torch.from_numpy(valid), torch.from_numpy(labels[valid])] = 1
    silent = p_silence(dist)[torch.from_numpy(valid)]
    # Frames 0-44: A active in bin 0 (frames t+1..t+10, at least 5 of them active) -> 0.
    assert torch.all(silent[:45] == 0) and torch.all(silent[45:] == 1)


def test_bin_activity_marginals():
    dist = 0.5 * one_hot(2)[0] + 0.5 * one_hot(16)[0]
    expected = torch.tensor([[0, 0.5, 0, 0], [0.5, 0, 0, 0]])
    torch.testing.assert_close(bin_activity(dist), expected)


def test_first_bin_groups_use_bit0_for_a_and_bit4_for_b():
    groups = first_bin_groups()
    assert groups[1] == DialogState.A_ONLY
    assert groups[16] == DialogState.B_ONLY  # B's bin 0 is bit 4 (public-code bug 5, docs/references.md, used the wrong bits)
    assert groups[17] == DialogState.BOTH
    assert groups[0] == groups[2] == groups[32] == groups[2 + 32 + 64] == DialogState.SILENCE
    assert groups[255] == DialogState.BOTH
    # 64 states per group
    assert torch.bincount(groups).tolist() == [64, 64, 64, 64]
    probs = dialog_state_probs(one_hot(16, 1, 17, 2))
    assert probs.argmax(-1).tolist() == [3, 0, 2, 1]


def test_dialog_state_probs_from_logits_equals_from_probs():
    logits = torch.randn(4, 256)
    torch.testing.assert_close(
        dialog_state_probs(logits, logits=True), dialog_state_probs(logits.softmax(-1))
    )


def hand_group(state: int) -> str:
    a0, b0 = state & 1, (state >> 4) & 1
    return {(1, 0): "A", (0, 1): "B", (1, 1): "both", (0, 0): "silence"}[(a0, b0)]


def test_semantic_loss_matches_hand_computation():
    torch.manual_seed(0)
    logits = torch.randn(2, 3, 256)
    labels = torch.tensor([[16, 1, 17], [0, IGNORE_INDEX, 48]])
    expected = []
    for i in range(2):
        for j in range(3):
            lab = int(labels[i, j])
            if lab == IGNORE_INDEX:
                continue
            members = [k for k in range(256) if hand_group(k) == hand_group(lab)]
            log_p = torch.logsumexp(logits[i, j, members], 0) - torch.logsumexp(logits[i, j], 0)
            expected.append(-log_p)
    torch.testing.assert_close(semantic_loss(logits, labels), torch.stack(expected).mean())


def test_semantic_loss_is_computed_from_logits():
    # Group B holds all the mass, but its states' logits are far below the rest: log p(B) = -1000.
    logits = torch.zeros(1, 256)
    b_only = first_bin_groups() == DialogState.B_ONLY
    logits[0, b_only] = -1000.0
    logits.requires_grad_(True)
    loss = semantic_loss(logits, torch.tensor([16]))
    expected = -(torch.logsumexp(torch.full((64,), -1000.0), 0) - torch.logsumexp(logits[0].detach(), 0))
    torch.testing.assert_close(loss, expected)
    assert torch.isfinite(loss)
    loss.backward()
    assert torch.isfinite(logits.grad).all()
    # The defective form (log of softmax probabilities, re-log-softmaxed) is not the same loss.
    probs_group = dialog_state_probs(logits.detach().softmax(-1))
    buggy = -torch.log_softmax(torch.log(probs_group), -1)[0, DialogState.B_ONLY]
    assert not torch.isfinite(buggy) or not torch.allclose(buggy, loss)


def test_semantic_loss_from_va_equals_from_labels():
    rng = np.random.default_rng(0)
    va = (rng.random((2, 300, 2)) < 0.5).astype(np.float32)
    logits = torch.randn(2, 300, 256)
    from_va = semantic_loss(logits, torch.from_numpy(va))
    from_labels = semantic_loss(logits, torch.from_numpy(labels_from_va(va)))
    torch.testing.assert_close(from_va, from_labels)


def test_semantic_loss_all_ignored_is_zero_and_differentiable():
    logits = torch.randn(3, 256, requires_grad=True)
    loss = semantic_loss(logits, torch.full((3,), IGNORE_INDEX))
    assert loss.item() == 0.0
    loss.backward()
    with pytest.raises(ValueError):
        semantic_loss(logits, torch.zeros(4, dtype=torch.long))
