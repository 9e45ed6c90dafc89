"""Tiny hand-made corpora for the environment tests (built in seconds, no speech synthesis)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from haru_sim.dialogue.corpus import Corpus, write_session
from haru_sim.dialogue.model import (
    AUDIO_RATE,
    CueTrack,
    Dialogue,
    DialogueMeta,
    Event,
    FaceStream,
    InMemoryAudio,
)

DURATION = 24.0
FACE_SIZE = 16


def tiny_dialogue(seed: int, did: str, faces: bool = True) -> Dialogue:
    """Alternating turns with pauses, a backchannel, an overlap and a long mutual silence."""
    rng = np.random.default_rng(seed)
    a, b, events = [], [], []
    t, spk = 0.5, 0
    while t < DURATION - 2.0:
        length = float(rng.uniform(1.2, 3.0))
        end = min(t + length, DURATION - 1.0)
        (a if spk == 0 else b).append([t, end])
        if rng.random() < 0.3 and end - t > 1.8:  # the listener backchannels mid-turn
            mid = t + 0.8
            (b if spk == 0 else a).append([mid, mid + 0.3])
            events.append(Event("backchannel", mid, mid + 0.3, "B" if spk == 0 else "A"))
        gap = float(rng.choice([0.2, 0.5, 3.0], p=[0.5, 0.3, 0.2]))
        nxt = 1 - spk if rng.random() < 0.7 else spk
        if nxt != spk:
            events.append(Event("shift", end, end + gap, "AB"[nxt]))
        t, spk = end + gap, nxt
    va = [np.array(sorted(x)) for x in (a, b)]
    # Merge overlapping own segments (a backchannel can touch the speaker's own later turn).
    merged = []
    for segs in va:
        out = []
        for s, e in segs:
            if out and s <= out[-1][1]:
                out[-1][1] = max(out[-1][1], e)
            else:
                out.append([s, e])
        merged.append(np.array(out))
    n = int(DURATION * AUDIO_RATE)
    audio = (1e-3 * rng.standard_normal((2, n))).astype(np.float32)
    for k in (0, 1):
        for s, e in merged[k]:
            i0, i1 = int(s * AUDIO_RATE), int(e * AUDIO_RATE)
            audio[k, i0:i1] += (0.1 * rng.standard_normal(i1 - i0)).astype(np.float32)
    nf = int(DURATION * 25)
    cues = []
    for k in (0, 1):
        tg = (np.arange(nf) + 0.5) / 25
        act = np.zeros(nf, np.float32)
        for s, e in merged[k]:
            act[(tg >= s) & (tg < e)] = 0.7
        cues.append({
            "mouth_open": CueTrack("mouth_open", 25.0, act[:, None], ("open",)),
            "head_pose": CueTrack("head_pose", 25.0, 0.05 * rng.standard_normal((nf, 3)),
                                  ("yaw", "pitch", "roll")),
            "gaze_at_partner": CueTrack("gaze_at_partner", 25.0,
                                        (rng.random((nf, 1)) < 0.6).astype(np.float32),
                                        ("at_partner",)),
        })
    face_streams = (None, None)
    if faces:
        face_streams = tuple(FaceStream(25.0, rng.integers(0, 255, (nf, FACE_SIZE, FACE_SIZE),
                                                           dtype=np.uint8),
                                        np.ones(nf, bool)) for _ in range(2))
    return Dialogue(meta=DialogueMeta(id=did), duration=DURATION, va=(merged[0], merged[1]),
                    audio=InMemoryAudio(audio), cues=(cues[0], cues[1]), faces=face_streams,
                    events=events)


def write_tiny_corpus(root: Path, n: int = 4) -> Corpus:
    ids = []
    for i in range(n):
        did = f"tiny-{i}"
        write_session(tiny_dialogue(i, did), root / did)
        ids.append(did)
    corpus = Corpus.create(root, ids, seed=0)
    # Every split must have a session: move one into validation and test when needed.
    return corpus


def write_fake_annotations(corpus: Corpus, out: Path, frame_hz: float = 50.0) -> Path:
    """Annotation files with the keys of haru_sim.vap.evaluate.annotate (values made up)."""
    out.mkdir(parents=True, exist_ok=True)
    for d in corpus:
        va = d.va_frames(frame_hz)
        t = len(va)
        rng = np.random.default_rng(len(d.id))
        p = rng.uniform(0.1, 0.9, (t, 1)).astype(np.float32)
        np.savez(out / f"{d.id}.npz", va_probs=np.clip(va * 0.9 + 0.05, 0, 1).astype(np.float32),
                 p_now=np.concatenate([p, 1 - p], 1), p_future=np.concatenate([1 - p, p], 1),
                 p_bc=rng.uniform(0, 0.3, (t, 2)).astype(np.float32), frame_hz=np.float64(frame_hz),
                 p_silence=rng.uniform(0, 1, t).astype(np.float32),
                 variant=np.array("audio_face"))
    return out


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory) -> Corpus:
    return write_tiny_corpus(tmp_path_factory.mktemp("tiny_corpus"))


@pytest.fixture(scope="session")
def tiny_annotations(tiny_corpus, tmp_path_factory) -> Path:
    return write_fake_annotations(tiny_corpus, tmp_path_factory.mktemp("annotations"))


@pytest.fixture(scope="session")
def tiny_model_path(tmp_path_factory) -> Path:
    """An untrained tiny audio+face MM-VAP (timing and plumbing only, not a useful model)."""
    import torch

    from haru_sim.vap.model import MMVAP, MMVAPConfig, save_model

    torch.manual_seed(0)
    model = MMVAP(MMVAPConfig(dim=16, heads=2, conv_layers=1, conv_kernel=3, self_layers=1,
                              cross_layers=1, n_mels=16, context_seconds=1.0,
                              face_context_seconds=0.2, face_size=FACE_SIZE,
                              face_temporal_layers=1))
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_model(model, path)
    return path


@pytest.fixture(scope="session")
def tiny_va_model_path(tmp_path_factory) -> Path:
    import torch

    from haru_sim.vap.model import MMVAP, MMVAPConfig, save_model

    torch.manual_seed(0)
    model = MMVAP(MMVAPConfig.variant("va", dim=16, heads=2, self_layers=1, cross_layers=1,
                                      context_seconds=1.0))
    path = tmp_path_factory.mktemp("va_model") / "tiny_va.pt"
    save_model(model, path)
    return path
