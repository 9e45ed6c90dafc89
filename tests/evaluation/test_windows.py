"""Independent events: the evaluation plays disjoint windows of each dialogue, the same ones for
every seed, and the tables give every ratio with its numerator and denominator."""

from __future__ import annotations

import pytest

from haru_sim.errors import ConfigError
from haru_sim.evaluation.evaluate import build_specs, evaluate
from haru_sim.evaluation.windows import plan_windows, window_starts


def test_window_starts_tile_the_dialogue_without_overlap():
    assert window_starts(180.0, 60.0, 0.05) == [0.0, 60.0, 120.0]
    assert window_starts(179.9, 60.0, 0.05) == [0.0, 60.0]
    assert window_starts(42.0, None, 0.05) == [0.0]  # whole dialogues
    assert window_starts(10.0, 20.0, 0.05) == []


def test_plan_windows_and_specs(corpus3):
    c = corpus3
    kw = {"corpus": c["root"], "split": "train", "overrides": c["overrides"]}
    plan = plan_windows(c["ids"], "disjoint", **kw)
    assert plan == {d: [0.0, 5.0, 10.0, 15.0] for d in c["ids"]}  # 20 s dialogues, 5 s windows
    assert plan_windows(c["ids"], "disjoint", max_windows=2, **kw)["tiny-0"] == [0.0, 5.0]
    assert plan_windows(c["ids"], "drawn", **kw) == {d: [None] for d in c["ids"]}
    specs = build_specs(["reactive"], c["ids"][:2], [0, 1],
                        windows={"tiny-0": [0.0, 5.0], "tiny-1": []})  # tiny-1: too short
    assert [(s.dialogue_id, s.start_s, s.seed) for s in specs] == [
        ("tiny-0", 0.0, 0), ("tiny-0", 0.0, 1), ("tiny-0", 5.0, 0), ("tiny-0", 5.0, 1)]
    with pytest.raises(ConfigError, match="windows='sliding'"):
        plan_windows(c["ids"], "sliding", **kw)
    with pytest.raises(ConfigError, match="every dialogue is shorter than episode_seconds=30"):
        plan_windows(c["ids"], "disjoint", corpus=c["root"], split="train",
                     overrides={**c["overrides"], "episode_seconds": 30.0})


def test_seeds_replay_the_same_disjoint_windows(corpus3, tmp_path):
    c = corpus3
    result = evaluate(["reactive"], corpus=c["root"], split="train", seeds=[0, 1, 2],
                      out_dir=tmp_path, overrides=c["overrides"], max_dialogues=1,
                      progress=False, n_boot=50)
    starts = sorted({r["start_s"] for r in result.records})
    assert starts == [0.0, 5.0, 10.0, 15.0]
    for seed in (0, 1, 2):  # every seed plays every window once, no two overlap
        mine = sorted(r["start_s"] for r in result.records if r["seed"] == seed)
        assert mine == starts
    assert result.meta["episodes_per_agent"] == 12
    # The table prints each ratio's pooled numerator/denominator beside it.
    row = next(r for r in result.rows if r.metric == "inappropriate_rate")
    n_iv = sum(r["scores"]["interventions"] for r in result.records)
    assert row.denominator == n_iv
    assert row.numerator == sum(r["scores"]["inappropriate"] for r in result.records)
    if n_iv:
        assert f"({row.numerator:g}/{row.denominator:g})" in result.markdown()
