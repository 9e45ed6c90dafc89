"""``haru-sim tune``: objectives, the refusal of the test split, the grid search (fake
episodes), the tuned preset and its provenance, resuming, and a real run that, like ``sweep``
on the validation split, never opens a test session."""

from __future__ import annotations

import json

import pytest
import yaml

from haru_sim.errors import ConfigError
from haru_sim.evaluation.tune import (
    GRIDS,
    check_split,
    parse_constraint,
    parse_objective,
    search_space,
    tune,
)
from haru_sim.policies import load_agent
from haru_sim.policies.reactive import ReactiveConfig
from tests.evaluation.conftest import FAST, env_helpers


@pytest.fixture(scope="module")
def corpus6(tmp_path_factory) -> dict:
    """Six tiny dialogues: two each in train, validation and test."""
    from haru_sim.dialogue.corpus import Corpus, write_session

    helpers = env_helpers()
    root = tmp_path_factory.mktemp("corpus6")
    ids = [f"tiny-{i}" for i in range(6)]
    for i, did in enumerate(ids):
        write_session(helpers.tiny_dialogue(i % 3, did), root / "corpus" / did)
    corpus = Corpus.create(root / "corpus", ids, seed=0, fractions=(0.34, 0.33, 0.33))
    ann = helpers.write_fake_annotations(corpus, root / "annotations")
    splits = {k: list(v) for k, v in corpus.splits.items()}
    assert splits.get("validation") and splits.get("test")
    return {"root": str(root / "corpus"), "splits": splits,
            "overrides": {**FAST, "annotations": str(ann)}}


# --- objectives -----------------------------------------------------------------------------

def test_objective_directions_and_weights():
    o = parse_objective("gaze_correctness")
    assert o.maximize and o.weights == (("gaze_correctness", 1.0),)
    assert not parse_objective("inappropriate_rate").maximize  # lower is better
    w = parse_objective("0.7*gaze_correctness - 0.3*inappropriate_rate")
    assert w.maximize and w.weights == (("gaze_correctness", 0.7), ("inappropriate_rate", -0.3))
    assert w.value({"gaze_correctness": 0.8, "inappropriate_rate": 0.5}) == pytest.approx(0.41)
    c = parse_objective("min inappropriate_rate", ["mediation_recall>=0.6"])
    assert not c.maximize
    assert c.value({"inappropriate_rate": 0.2, "mediation_recall": 0.5}) is None  # infeasible
    assert c.value({"inappropriate_rate": 0.2, "mediation_recall": 0.6}) == 0.2
    assert c.value({"inappropriate_rate": None, "mediation_recall": 0.9}) is None
    assert c.better(0.1, 0.2) and not w.better(0.1, 0.2)
    assert "subject to mediation_recall>=0.6" in c.describe()


@pytest.mark.parametrize("bad", ["", "gaze_corectness", "2*", "gaze_correctness * 2",
                                 "interventions"])
def test_bad_objectives_are_config_errors(bad):
    with pytest.raises(ConfigError, match="--objective"):
        parse_objective(bad)


def test_constraints():
    assert parse_constraint("mediation_recall >= 0.6").holds(0.6)
    assert not parse_constraint("inappropriate_rate<=0.3").holds(0.31)
    for bad in ("recall>=0.6", "mediation_recall>0.6", "mediation_recall>=x"):
        with pytest.raises(ConfigError, match="--constraint"):
            parse_constraint(bad)


def test_test_split_is_refused():
    for split, corpus in (("test", None), ("validation", "swb:test")):
        with pytest.raises(ConfigError, match="never reads the test split"):
            check_split(split, corpus)
    assert check_split("val", None) == "validation"
    with pytest.raises(ConfigError, match="never reads the test split"):
        tune("reactive", split="test", out_dir="/nonexistent/never/written")


def test_search_space_is_documented_and_checked():
    cfg = ReactiveConfig()
    assert search_space("reactive", cfg, None) == {k: list(v) for k, v in GRIDS["reactive"].items()}
    assert search_space("reactive", cfg, {"hangover_s": [0.1]}) == {"hangover_s": [0.1]}
    with pytest.raises(ConfigError, match="not parameters of policy 'reactive'"):
        search_space("reactive", cfg, {"shift_threshold": [0.5]})
    with pytest.raises(ConfigError, match="no documented search space"):
        search_space("random", cfg, None)
    # Every documented grid names parameters of its policy, with values its config accepts.
    from haru_sim.policies import build_config, policy_entry

    for policy, grid in GRIDS.items():
        search_space(policy, policy_entry(policy).config_cls(), None)
        for name, values in grid.items():
            for v in values:
                build_config(policy, {name: v})


# --- the search, on fake episodes -------------------------------------------------------------

CALLS: list[str] = []


def fake_episode(resolved) -> dict:
    """Gaze correctness peaks at hangover 0.1; recall falls with the silence threshold."""
    CALLS.append(resolved.key)
    cfg = resolved.agent.config
    s = resolved.spec
    gaze = 0.9 - abs(cfg.hangover_s - 0.1) + 0.01 * s.seed
    opps = 4
    covered = 4 if cfg.silence_threshold_s <= 1.0 else (3 if cfg.silence_threshold_s <= 1.5 else 1)
    scores = {"gaze_correctness": gaze, "interventions": covered + 1,
              "inappropriate": 1 if cfg.silence_threshold_s <= 1.0 else 0,
              "opportunities": opps, "covered_opportunities": covered,
              "missed_opportunities": opps - covered}
    return {"key": resolved.key, "agent": resolved.agent.name, "dialogue_id": s.dialogue_id,
            "seed": s.seed, "tag": s.tag, "agent_params": s.agent_params, "scores": scores}


def test_grid_edges_name_best_values_a_wider_grid_might_beat():
    from haru_sim.evaluation.tune import grid_edges

    space = {"hangover_s": [0.0, 0.05, 0.1], "silence_threshold_s": [1.0, 1.5, 2.0],
             "silence_s": [0.4, 0.8], "single": [3.0], "flag": [None, 1.0]}
    assert grid_edges({"hangover_s": 0.0, "silence_threshold_s": 1.5}, space) == {
        "hangover_s": "lowest (physical limit)"}
    assert grid_edges({"silence_threshold_s": 2.0, "silence_s": 0.4, "single": 3.0,
                       "flag": None}, space) == {"silence_threshold_s": "highest",
                                                 "silence_s": "lowest"}
    # The documented grids hold the values tuned so far inside them.
    assert grid_edges({"hangover_s": 0.05, "silence_threshold_s": 1.0}, GRIDS["reactive"]) == {}


def test_grid_search_writes_the_tuned_preset_with_provenance(tmp_path):
    CALLS.clear()
    space = {"hangover_s": [0.05, 0.1, 0.3], "silence_threshold_s": [1.0, 1.5, 2.0]}
    kw = dict(split="validation", seeds=(0, 1), dialogues=["d1", "d2"], space=space,
              episode_fn=fake_episode, progress=False, out_dir=tmp_path / "run",
              command="haru-sim tune --agent reactive", corpus="some/corpus",
              windows="drawn")  # made-up dialogues: no durations to tile
    r = tune("reactive", objective="gaze_correctness", **kw)
    assert len(r.trials) == 9 and len(CALLS) == 9 * 2 * 2
    assert r.best.params["hangover_s"] == 0.1 and r.best.params["silence_threshold_s"] == 1.0
    assert r.best.value == pytest.approx(0.905)
    # The preset: the base's parameters with the best ones, loadable, with its provenance.
    preset = load_agent(r.preset_path)
    assert preset.policy == "reactive" and preset.params["hangover_s"] == 0.1
    assert preset.params["min_seconds_between_interventions"] == 5.0  # kept from the base
    prov = preset.provenance
    assert prov["split"] == "validation" and prov["corpus"] == "some/corpus"
    assert prov["objective"] == "gaze_correctness" and prov["best_value"] == pytest.approx(0.905)
    assert prov["search_space"] == space and prov["trials"] == 9 and prov["dialogues"] == ["d1", "d2"]
    assert prov["command"] == "haru-sim tune --agent reactive" and prov["date"]
    assert prov["best_at_grid_edge"] == {"silence_threshold_s": "lowest"}  # 1.0 of 1.0-2.0
    assert preset.config().hangover_s == 0.1
    rows = [json.loads(x) for x in (tmp_path / "run" / "trials.jsonl").read_text().splitlines()]
    assert len(rows) == 9 and rows[0]["param:hangover_s"] == 0.05
    assert (tmp_path / "run" / "trials.csv").read_text().count("\n") == 10

    # Resumed: no episode runs again; a constrained objective picks another trial.
    CALLS.clear()
    c = tune("reactive", objective="min inappropriate_rate",
             constraints=["mediation_recall>=0.7"], write=tmp_path / "mine.yaml", **kw)
    assert CALLS == []
    assert c.best.params["silence_threshold_s"] == 1.5  # recall 0.75, no inappropriate
    assert c.best.value == 0.0 and c.preset_path == tmp_path / "mine.yaml"
    assert yaml.safe_load(c.preset_path.read_text())["provenance"]["constraints"] == [
        "mediation_recall>=0.7"]
    # Nothing feasible: no preset.
    none = tune("reactive", objective="gaze_correctness", constraints=["mediation_recall>=1.1"],
                write=tmp_path / "none.yaml", **kw)
    assert none.best is None and none.preset_path is None and not (tmp_path / "none.yaml").exists()


# --- real episodes: the test split is never opened ------------------------------------------

@pytest.fixture()
def opened(monkeypatch) -> list[str]:
    """Every dialogue the environment loads, in this process."""
    from haru_sim.env.source import DialogueSource

    seen: list[str] = []
    real = DialogueSource.get

    def get(self, dialogue_id):
        seen.append(dialogue_id)
        return real(self, dialogue_id)

    monkeypatch.setattr(DialogueSource, "get", get)
    return seen


def test_tune_never_opens_a_test_session(corpus6, opened, tmp_path):
    test_ids = set(corpus6["splits"]["test"])
    r = tune("reactive", corpus=corpus6["root"], split="validation", seeds=(0,),
             out_dir=tmp_path / "tune", overrides=corpus6["overrides"], progress=False,
             space={"silence_threshold_s": [1.0, 2.0]})
    records = [json.loads(x) for x in (tmp_path / "tune" / "tune_results.jsonl").read_text().splitlines()]
    assert {x["dialogue_id"] for x in records} == set(corpus6["splits"]["validation"])
    assert opened and not set(opened) & test_ids
    assert set(opened) <= set(corpus6["splits"]["validation"])
    assert r.best is not None and load_agent(r.preset_path).provenance["split"] == "validation"


def test_sweep_on_validation_never_opens_a_test_session(corpus6, opened, tmp_path):
    from haru_sim.evaluation.sweep import sweep

    sweep(corpus=corpus6["root"], split="validation", seeds=(0,), out_dir=tmp_path / "sweep",
          overrides=corpus6["overrides"], reactive_thresholds=(2.0,), mediator_thresholds=(1.2,),
          latencies=(0.0,), progress=False)
    assert opened and not set(opened) & set(corpus6["splits"]["test"])
    assert set(opened) <= set(corpus6["splits"]["validation"])


def test_trials_carry_the_numerators_and_denominators(tmp_path):
    r = tune("reactive", split="validation", seeds=(0,), dialogues=["d1", "d2"],
             space={"silence_threshold_s": [1.5]}, episode_fn=fake_episode, progress=False,
             out_dir=tmp_path, objective="mediation_recall", windows="drawn")
    t = r.trials[0]
    assert t.counts["mediation_recall"] == [6.0, 8.0] and t.metrics["mediation_recall"] == 0.75
    assert t.counts["inappropriate_rate"] == [0.0, 8.0]
    assert r.provenance["best_counts"]["mediation_recall"] == [6.0, 8.0]
    assert t.row()["mediation_recall:denominator"] == 8.0


def test_cli_tune(corpus6, tmp_path, capsys):
    from haru_sim.cli import main

    sets = [x for k, v in corpus6["overrides"].items() for x in ("--set", f"{k}={v}")]
    assert main(["tune", "--agent", "reactive", "--split", "test", "--corpus", corpus6["root"]]) == 2
    assert "never reads the test split" in capsys.readouterr().err
    assert main(["tune", "--agent", "reactive", "--objective", "nope"]) == 2
    out = tmp_path / "cli"
    args = ["tune", "--agent", "reactive", "--corpus", corpus6["root"], "--split", "validation",
            "--seeds", "0", "--space", "silence_threshold_s=1.0,null", "--space", "hangover_s=0.1",
            "--objective", "max gaze_correctness", "--constraint", "inappropriate_rate<=1",
            "--out", str(out), "--no-progress", *sets]
    # null is no valid reactive threshold: refused (exit 2) before any episode runs
    assert main(args) == 2
    assert "silence_threshold_s" in capsys.readouterr().err and not out.exists()
    args[args.index("silence_threshold_s=1.0,null")] = "silence_threshold_s=1.0,2.0"
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "trial   1" in printed and "best: trial" in printed
    preset = load_agent(out / "reactive_tuned.yaml")
    prov = preset.provenance
    assert prov["command"].startswith("haru-sim") or prov["command"] is None
    assert prov["search_space"] == {"silence_threshold_s": [1.0, 2.0], "hangover_s": [0.1]}
    assert prov["constraints"] == ["inappropriate_rate<=1"] and prov["split"] == "validation"


def test_sweep_draws_its_curves_on_validation_by_default():
    from haru_sim.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["sweep"]).split == "validation"
    assert parser.parse_args(["evaluate", "--agents", "reactive"]).split == "test"
