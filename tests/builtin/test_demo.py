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
    assert args.corpus == tmp_path / "corpora" / "synth_eval"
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
    assert Corpus.open(part.root).splits["test"] == test
    assert sorted(p.name for p in part.root.iterdir()) == sorted(["manifest.json", *test])
    for s in test:  # the same sessions, byte for byte
        for name in ("meta.json", "audio.wav", "va.json", "words.json", "events.json",
                     "cues.npz"):
            assert (part.root / s / name).read_bytes() == (whole.root / s / name).read_bytes()
    for bad in (["train"], ["bogus"], []):  # no sessions / no such split / nothing asked
        with pytest.raises(ConfigError, match="only_splits"):
            synthesize_corpus(tmp_path / "bad", 1.2, seed=1, config=cfg, progress=False,
                              fractions=fractions, only_splits=bad)
    assert cli.main(["corpus", "synth", "--out", str(tmp_path / "cli"), "--minutes", "1",
                     "--only-splits", "test,nope"]) == 2
    assert "--only-splits" in capsys.readouterr().err and not (tmp_path / "cli").exists()
