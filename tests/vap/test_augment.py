"""Augmentation: speaker swap moves faces with their audio (public-code bug 6, docs/references.md); modality dropout masks."""

from __future__ import annotations

import torch

from haru_sim.vap.augment import MMVAPBatch, augment, modality_dropout, swap_speakers
from haru_sim.vap.codebook import IGNORE_INDEX, labels_from_va
from haru_sim.vap.model import MMVAP, MMVAPConfig, speaker_swap_permutation

HOP = 320


def make_batch(b: int = 3, n_frames: int = 120, seed: int = 0) -> MMVAPBatch:
    g = torch.Generator().manual_seed(seed)
    va = (torch.rand(b, n_frames, 2, generator=g) > 0.5).float()
    return MMVAPBatch(
        audio=torch.randn(b, 2, n_frames * HOP, generator=g),
        va=va,
        faces=torch.randint(0, 256, (b, 2, n_frames // 2, 8, 8), generator=g, dtype=torch.uint8),
        face_mask=torch.rand(b, 2, n_frames // 2, generator=g) > 0.2,
        audio_mask=torch.rand(b, 2, n_frames, generator=g) > 0.1,
        labels=torch.from_numpy(labels_from_va(va)),
    )


def test_speaker_swap_swaps_every_per_speaker_tensor_including_faces():
    x = make_batch()
    y = swap_speakers(x)
    assert torch.equal(y.audio[:, 0], x.audio[:, 1]) and torch.equal(y.audio[:, 1], x.audio[:, 0])
    assert torch.equal(y.faces[:, 0], x.faces[:, 1]) and torch.equal(y.faces[:, 1], x.faces[:, 0])
    assert torch.equal(y.face_mask, x.face_mask.flip(1))
    assert torch.equal(y.audio_mask, x.audio_mask.flip(1))
    assert torch.equal(y.va, x.va.flip(-1))
    # labels follow: the swapped labels are those of the swapped voice activity
    assert torch.equal(y.labels, torch.from_numpy(labels_from_va(y.va)))
    assert torch.equal(y.labels == IGNORE_INDEX, x.labels == IGNORE_INDEX)
    back = swap_speakers(y)
    for name in ("audio", "va", "faces", "face_mask", "audio_mask", "labels"):
        assert torch.equal(getattr(back, name), getattr(x, name)), name


def test_speaker_swap_of_selected_rows_only():
    x = make_batch()
    which = torch.tensor([True, False, True])
    y = swap_speakers(x, which)
    assert torch.equal(y.faces[0], x.faces[0].flip(0)) and torch.equal(y.faces[1], x.faces[1])
    assert torch.equal(y.va[1], x.va[1]) and torch.equal(y.va[2], x.va[2].flip(-1))
    perm = speaker_swap_permutation()
    valid = x.labels[2] >= 0
    assert torch.equal(y.labels[2][valid], perm[x.labels[2][valid]])


def test_a_model_sees_a_consistent_dialogue_after_the_swap():
    torch.manual_seed(0)
    model = MMVAP(MMVAPConfig(dim=16, heads=2, conv_layers=2, self_layers=1, cross_layers=1,
                              context_seconds=0.3, dropout=0.0, use_va=True)).eval()
    x = make_batch(b=2, n_frames=40)
    x.faces = torch.randint(0, 256, (2, 2, 20, 16, 16), dtype=torch.uint8)
    x.face_mask = x.face_mask[:, :, :20]
    with torch.no_grad():
        out = model(**x.model_inputs())
        out_swapped = model(**swap_speakers(x).model_inputs())
    assert torch.allclose(out_swapped.va_logits, out.va_logits.flip(-1), atol=1e-5)
    assert torch.allclose(out_swapped.vap_logits, out.vap_logits[..., speaker_swap_permutation()],
                          atol=1e-5)


def test_modality_dropout_masks_whole_streams_deterministically():
    x = make_batch(b=64)
    a = modality_dropout(x, face_p=0.5, audio_p=0.5, generator=torch.Generator().manual_seed(7))
    b = modality_dropout(x, face_p=0.5, audio_p=0.5, generator=torch.Generator().manual_seed(7))
    assert torch.equal(a.face_mask, b.face_mask) and torch.equal(a.audio_mask, b.audio_mask)
    face_dropped = ~a.face_mask.any(-1) & x.face_mask.any(-1)
    audio_dropped = ~a.audio_mask.any(-1) & x.audio_mask.any(-1)
    assert face_dropped.any() and audio_dropped.any()
    assert not (face_dropped & audio_dropped).any()  # never both streams of one speaker
    kept = ~face_dropped
    assert torch.equal(a.face_mask[kept], x.face_mask[kept])  # the rest is untouched
    assert torch.equal(a.audio, x.audio) and torch.equal(a.faces, x.faces)  # masking only


def test_modality_dropout_extremes_and_no_in_place_change():
    x = make_batch()
    before = x.face_mask.clone()
    none = modality_dropout(x, 0.0, 0.0, generator=torch.Generator().manual_seed(0))
    assert torch.equal(none.face_mask, x.face_mask) and torch.equal(none.audio_mask, x.audio_mask)
    allf = modality_dropout(x, 1.0, 0.0, generator=torch.Generator().manual_seed(0))
    assert not allf.face_mask.any()
    assert torch.equal(x.face_mask, before)
    no_mask = MMVAPBatch(audio=x.audio, va=x.va)
    alla = modality_dropout(no_mask, 0.0, 1.0, generator=torch.Generator().manual_seed(0))
    assert alla.audio_mask.shape == (3, 2, 120) and not alla.audio_mask.any()


def test_augment_is_reproducible():
    x = make_batch(b=16)
    a = augment(x, 0.3, 0.1, 0.5, generator=torch.Generator().manual_seed(3))
    b = augment(x, 0.3, 0.1, 0.5, generator=torch.Generator().manual_seed(3))
    for name in ("audio", "va", "faces", "face_mask", "audio_mask", "labels"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
