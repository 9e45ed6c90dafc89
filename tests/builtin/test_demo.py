"""`haru-sim demo`: its steps and their arguments (the steps themselves are tested where they live),
and where it writes when the package runs from a wheel (the current folder, not site-packages)."""

from __future__ import annotations

import json

import pytest

import haru_sim.cli as cli
from haru_sim.cli import demo
from haru_sim.errors import ConfigError


@pytest.fixture
def recorded(monkeypatch):
    """The commands the demo would run, not run."""
    calls: list = []

    def fake_main(argv=None):
        if argv is not None and argv[:1] != ["demo"]:
            calls.append(list(argv))
            return 0
        return real_main(argv)

    real_main = cli.main
    monkeypatch.setattr(cli, "main", fake_main)
    monkeypatch.setattr(demo, "_annotate", lambda *a: calls.append(["annotate", *map(str, a)]) or 0)
    return calls


def test_steps_and_the_agents_they_compare(tmp_path, recorded, capsys):
    corpus = tmp_path / "corpus"
    agents = "reactive,agents/mmvap_tuned.yaml,oracle"
    assert cli.main(["demo", "--corpus", str(corpus), "--agents", agents, "--baseline", "reactive",
                     "--seeds", "0", "--out", str(tmp_path / "out")]) == 0
    synth, faces, annotate, evaluate = recorded
    assert synth[:2] == ["corpus", "synth"] and "--splits" in synth
    assert synth[synth.index("--only-splits") + 1] == "test"  # the demo reads no other split
    # The matched difficulty: mediation-rich timing, the matched cue strength.
    assert synth[synth.index("--timing") + 1] == "mediation_rich"
    assert float(synth[synth.index("--cue-strength") + 1]) == demo.DEMO_CUE_STRENGTH
    assert faces == ["corpus", "faces", str(corpus), "--split", "test"]
    assert annotate[0] == "annotate" and annotate[1] == str(corpus)
    assert evaluate[0] == "evaluate"
    assert evaluate[evaluate.index("--agents") + 1] == agents
    assert evaluate[evaluate.index("--baseline") + 1] == "reactive"
    assert evaluate[evaluate.index("--out") + 1] == str(tmp_path / "out")
    assert "[4/4]" in capsys.readouterr().out
    # A corpus that is there already is not synthesised again; no --baseline: evaluate's default.
    corpus.mkdir()
    (corpus / "manifest.json").write_text("{}")
    recorded.clear()
    assert cli.main(["demo", "--corpus", str(corpus)]) == 0
    assert [c[0] for c in recorded] == ["corpus", "annotate", "evaluate"]
    assert "--baseline" not in recorded[-1]
    assert recorded[-1][recorded[-1].index("--agents") + 1] == demo.DEFAULT_AGENTS


def test_defaults_go_to_the_current_folder_outside_a_checkout(tmp_path, monkeypatch):
    import haru_sim.paths

    assert demo._work_root() == haru_sim.paths.REPO_ROOT  # the tests run from a checkout
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(demo, "in_checkout", lambda: False)
    assert demo._work_root() == tmp_path
    args = cli.build_parser().parse_args(["demo"])
    assert args.corpus == tmp_path / "corpora" / "synth_demo"  # not the older synth_eval
    assert args.out == tmp_path / "out" / "demo"
    assert args.model == haru_sim.paths.MMVAP_AUDIO_FACE


def test_only_the_test_split_is_synthesised_and_it_is_the_whole_corpus_test_split(tmp_path,
                                                                                   capsys):
    from haru_sim.dialogue.corpus import Corpus
    from haru_sim.dialogue.synth import SynthConfig, synthesize_corpus

    cfg, fractions = SynthConfig(dialogue_minutes=0.3), (0.0, 0.5, 0.5)  # 4 sessions of 18 s
    whole = synthesize_corpus(tmp_path / "whole", 1.2, seed=1, config=cfg, progress=False,
                              fractions=fractions)
    part = synthesize_corpus(tmp_path / "part", 1.2, seed=1, config=cfg, progress=False,
                             fractions=fractions, only_splits=["test"])
    test, validation = whole.splits["test"], whole.splits["validation"]
    assert len(test) == len(validation) == 2
    assert part.sessions == test and part.splits == {"train": [], "validation": [], "test": test}
    manifest = json.loads((part.root / "manifest.json").read_text())
    assert manifest["omitted"] == {"validation": validation} and manifest["seed"] == 1
    assert manifest["recipe"] == {"minutes": 1.2, "fractions": [0.0, 0.5, 0.5]}
    # The split left out is not silently empty: the error says how to write it.
    assert cli.main(["corpus", "faces", str(part.root), "--split", "validation"]) == 2
    err = capsys.readouterr().err
    assert "left out" in err and f"--out {part.root} --minutes 1.2 --seed 1 --splits 0,0.5,0.5" in err
    assert Corpus.open(part.root).splits["test"] == test
    assert sorted(p.name for p in part.root.iterdir()) == sorted(["manifest.json", *test])
    for s in test:  # the same sessions, byte for byte
        for name in ("meta.json", "audio.wav", "va.json", "words.json", "events.json",
                     "cues.npz"):
            assert (part.root / s / name).read_bytes() == (whole.root / s / name).read_bytes()
    # Writing the whole corpus over it: the rest is added, the test sessions are the same.
    full = synthesize_corpus(part.root, 1.2, seed=1, config=cfg, progress=False,
                             fractions=fractions)
    assert full.splits == whole.splits and "omitted" not in full.info
    for s in whole.sessions:
        assert (full.root / s / "audio.wav").read_bytes() == (whole.root / s / "audio.wav").read_bytes()
    for bad in (["train"], ["bogus"], []):  # no sessions / no such split / nothing asked
        with pytest.raises(ConfigError, match="only_splits"):
            synthesize_corpus(tmp_path / "bad", 1.2, seed=1, config=cfg, progress=False,
                              fractions=fractions, only_splits=bad)
    assert cli.main(["corpus", "synth", "--out", str(tmp_path / "cli"), "--minutes", "1",
                     "--only-splits", "test,nope"]) == 2
    assert "--only-splits" in capsys.readouterr().err and not (tmp_path / "cli").exists()


def test_face_crops_are_decompressed_only_when_read(tmp_path):
    """An evaluation episode reads its session and a window of it for every episode; the face
    crops stay compressed on disk until something reads them, and then read as before."""
    import pickle

    import numpy as np

    from haru_sim.dialogue.corpus import NpzFrames, read_session, write_session
    from haru_sim.dialogue.model import Dialogue, DialogueMeta, FaceStream
    from haru_sim.errors import RecordingError

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (100, 8, 8), dtype=np.uint8)
    present = rng.random(100) < 0.9
    d = Dialogue(meta=DialogueMeta("s"), duration=4.0,
                 va=(np.array([[0.1, 1.0]]), np.zeros((0, 2))),
                 faces=(FaceStream(25.0, frames, present), None))
    write_session(d, tmp_path / "s")
    r = read_session(tmp_path / "s")
    lazy = r.faces[0].frames
    assert isinstance(lazy, NpzFrames) and lazy.shape == (100, 8, 8) and len(lazy) == 100
    assert lazy.dtype == np.uint8 and lazy.ndim == 3 and r.faces[1] is None
    w = r.window(1.0, 2.6)  # 25 fps: frames 25..65
    assert isinstance(w.faces[0].frames, NpzFrames) and w.faces[0].frames.shape == (40, 8, 8)
    assert lazy._array is None  # nothing decompressed yet
    np.testing.assert_array_equal(w.faces[0].frames, frames[25:65])
    np.testing.assert_array_equal(w.faces[0].frames[3:7], frames[28:32])
    np.testing.assert_array_equal(lazy[::2, ::2], frames[::2, ::2])
    np.testing.assert_array_equal(lazy[r.faces[0].present], frames[present])
    assert (lazy == frames).all() and lazy.astype(int).sum() == frames.astype(int).sum()
    mine = np.array(lazy[:10], copy=True)  # a copy is the caller's own
    mine[:] = 0
    np.testing.assert_array_equal(lazy[:10], frames[:10])
    pickled = pickle.dumps(w.faces[0].frames)  # the file and the range, not the crops
    assert len(pickled) < 1000
    np.testing.assert_array_equal(np.asarray(pickle.loads(pickled)), frames[25:65])
    # A file whose crops cannot be decompressed: a RecordingError naming it, when read.
    data = bytearray((tmp_path / "s" / "faces_A.npz").read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = bytes(64)
    (tmp_path / "s" / "faces_A.npz").write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="faces_A.npz"):
        np.asarray(read_session(tmp_path / "s").faces[0].frames)
    (tmp_path / "s" / "faces_A.npz").write_bytes(b"not a zip")
    with pytest.raises(RecordingError, match="unreadable face stream"):
        read_session(tmp_path / "s")


def _burn(seconds: float) -> float:
    import time

    t0 = time.process_time()
    while time.process_time() - t0 < seconds:
        pass
    return time.process_time() - t0


@pytest.mark.skipif(not __import__("os").path.isdir("/proc"), reason="reads /proc (Linux)")
def test_cpu_seconds_counts_the_workers_a_forkserver_has_finished():
    """The demo's CPU figures include the synthesis workers, children of a forkserver that
    lives on after each step (so never waited for by this process)."""
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    before = demo.cpu_seconds()
    with ctx.Pool(1, maxtasksperchild=1) as pool:
        burnt = pool.apply(_burn, (0.3,))
        pool.close()
        pool.join()
    assert burnt >= 0.3 and demo.cpu_seconds() - before >= 0.28


def test_the_demo_uses_the_matched_cue_strength():
    """The demo's cue strength is the one the search table calls matched: the searched strength
    whose held-out S/H weighted F1 is nearest the seed paper's real-data 0.85."""
    import csv

    from haru_sim.paths import REPO_ROOT

    table = REPO_ROOT / "docs" / "figures" / "cue_strength_events.csv"
    if not table.exists():
        pytest.skip(f"{table} is not in this checkout")
    rows = list(csv.DictReader(table.open()))
    nearest = min(rows, key=lambda r: (abs(float(r["sh_f1"]) - 0.85), float(r["strength"])))
    assert float(nearest["strength"]) == demo.DEMO_CUE_STRENGTH
    assert "mediation_rich" == demo.DEMO_TIMING
