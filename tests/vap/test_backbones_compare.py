"""Paired bootstrap differences of event metrics (``haru_sim.vap.backbones.compare``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.vap.backbones.compare import _named_models, difference_table, paired_differences
from haru_sim.vap.zero_shot import EventScores


def scores(labels: np.ndarray, noise: float, seed: int) -> EventScores:
    rng = np.random.default_rng(seed)
    return EventScores(np.clip(labels + rng.normal(0, noise, len(labels)), 0, 1), labels)


def test_paired_differences_find_a_better_model_and_none_between_equals():
    y = (np.random.default_rng(0).random(200) < 0.4).astype(np.int64)
    test = {"base": {"S/H": scores(y, 0.6, 1)}, "same": {"S/H": scores(y, 0.6, 1)},
            "good": {"S/H": scores(y, 0.1, 2)}}
    thr = {m: {"S/H": 0.5} for m in test}
    d = paired_differences(test, thr, "base", resamples=300, seed=0)
    same, good = d["same"]["S/H"], d["good"]["S/H"]
    assert same.f1_weighted == 0 and same.f1_low == same.f1_high == 0  # paired: no spread
    assert good.f1_low > 0 and good.ba_low > 0 and good.n == 200
    assert good.f1_low <= good.f1_weighted <= good.f1_high
    assert paired_differences(test, thr, "base", resamples=300, seed=0) == d  # seeded
    text = difference_table(d, "base", ("S/H", "S-pred"))
    assert "| good | +" in text and "| - |" in text
    with pytest.raises(ConfigError, match="different test samples"):
        paired_differences({"base": test["base"], "x": {"S/H": scores(1 - y, 0.1, 3)}},
                           {"base": {"S/H": 0.5}, "x": {"S/H": 0.5}}, "base", resamples=10)
    with pytest.raises(ConfigError, match="baseline"):
        paired_differences(test, thr, "nope")


def test_model_names_are_checked():
    assert _named_models(["a=x.pt", "b c=y.pt"]) == {"a": Path("x.pt"), "b c": Path("y.pt")}
    with pytest.raises(ConfigError, match="NAME=PATH"):
        _named_models(["x.pt"])
    with pytest.raises(ConfigError, match="twice"):
        _named_models(["a=x.pt", "a=y.pt"])


def test_compare_command_writes_the_table_and_the_differences(tmp_path, capsys):
    import json

    import torch

    from haru_sim.dialogue.corpus import Corpus, write_session
    from haru_sim.vap.backbones.compare import main
    from haru_sim.vap.model import MMVAP, MMVAPConfig, save_model
    from tests.vap.test_backbones_window_cache import burst_dialogue

    root = tmp_path / "corpus"
    for i in range(3):
        write_session(burst_dialogue(i, seconds=12.0), root / f"b{i}")
    Corpus.create(root, ["b0", "b1", "b2"],
                  splits={"train": ["b0"], "validation": ["b1"], "test": ["b2"]})
    paths = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        model = MMVAP(MMVAPConfig.variant("va", dim=16, heads=2, self_layers=1, cross_layers=1,
                                          context_seconds=1.0))
        paths.append(tmp_path / f"m{seed}.pt")
        save_model(model.eval(), paths[-1])
    out = tmp_path / "c.json"
    assert main(["--corpus", str(root), "--model", f"a={paths[0]}", f"b={paths[1]}",
                 "--baseline", "a", "--resamples", "50", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Weighted F1 (test)" in text and "Difference from a" in text
    data = json.loads(out.read_text())
    assert set(data["table"]) == {"a", "b"} and set(data["differences"]) == {"b"}
    with pytest.raises(ConfigError, match="baseline"):
        main(["--corpus", str(root), "--model", f"a={paths[0]}", "--baseline", "z"])
