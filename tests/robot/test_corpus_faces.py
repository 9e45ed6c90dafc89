"""Synthetic corpora get face crops rendered from the scene's people (`corpus faces`)."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.cli import main
from haru_sim.dialogue.corpus import Corpus

pytestmark = pytest.mark.render


def test_corpus_synth_with_faces_writes_face_streams_and_resumes(tmp_path, capsys, monkeypatch):
    from haru_sim.robot import face_table

    # A small render table (quick to build; the default one is tested in test_face_table.py),
    # in a cache of this test's own.
    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(face_table, "DEFAULT_GRID", face_table.FaceGrid(
        yaw=(-0.7, 0.0, 0.7), pitch=(-0.2, 0.0, 0.2), roll=(-0.1, 0.1), jaw=(0.0, 0.5, 1.0)))
    out = tmp_path / "corpus"
    assert main(["corpus", "synth", "--out", str(out), "--minutes", "0.4", "--dialogue-minutes",
                 "0.2", "--seed", "3", "--faces", "--face-size", "24", "--workers", "1"]) == 0
    corpus = Corpus.open(out)
    assert len(corpus) >= 2
    for dialogue in corpus:
        for speaker, face in zip("AB", dialogue.faces, strict=True):
            assert face is not None, speaker
            n = int(round(dialogue.duration * 25))
            assert face.frames.shape == (n, 24, 24) and face.present.all()
            # The jaw follows speech: while this speaker talks the crop changes over time.
            frames = face.frames.astype(int)
            va = dialogue.va_frames(25)[:n, "AB".index(speaker)] > 0
            motion = np.abs(np.diff(frames, axis=0)).mean(axis=(1, 2))
            assert motion[va[1:]].mean() > motion[~va[1:]].mean()
    capsys.readouterr()
    assert main(["corpus", "faces", str(out)]) == 0
    assert "already has face streams" in capsys.readouterr().out
