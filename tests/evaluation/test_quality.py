"""``haru-sim quality``: the curve runner on a tiny corpus (two ladder points, one dialogue),
its CSV, the tuned presets and their provenance, resuming without running an episode again, and
the errors of bad options. Short kinematic episodes: seconds."""

from __future__ import annotations

import csv
import dataclasses

import pytest
import yaml

from haru_sim.cli import main as cli_main
from haru_sim.errors import ConfigError
from haru_sim.evaluation import quality as Q
from haru_sim.evaluation.report import METRICS
from tests.evaluation.conftest import FAST


def _config(corpus3, tmp_path, **kw) -> Q.QualityConfig:
    base = dict(
        preset="default", corpus=corpus3["root"], split="train", dialogues=1,
        overrides=dict(corpus3["overrides"]), qualities=(0.0, 1.0), backbones=(),
        marked_backbones=(), markers=False, latencies=(), mediator="mmvap",
        baseline="reactive", tune_preset="default", tune_corpus=corpus3["root"],
        tune_split="train", tune_dialogues=1, mediator_grid={"shift_threshold": (0.7, 0.9)},
        event_train_calls=1, agents_dir=str(tmp_path / "agents"), n_boot=50)
    base.update(kw)
    return Q.QualityConfig(**base)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_curve_runner_writes_the_csv_and_the_tuned_presets(corpus3, tmp_path):
    cfg = _config(corpus3, tmp_path)
    res = Q.run_quality(cfg, tmp_path / "out", progress=False, command="haru-sim quality ...")
    rows = _rows(res.paths["curve_csv"])
    assert list(rows[0]) == list(Q.CSV_COLUMNS)
    assert {r["point"] for r in rows} == {"ladder:0", "ladder:1"}
    assert len(rows) == 2 * len(METRICS)  # every metric of the scorer at every point
    gaze = {r["point"]: r for r in rows if r["metric"] == "gaze_correctness"}
    for r in gaze.values():
        assert float(r["mediator"]) - float(r["baseline"]) == pytest.approx(float(r["diff"]))
        assert r["n_dialogues"] == "1" and r["baseline_preset"] == "reactive"
    assert float(gaze["ladder:1"]["S/H"]) >= float(gaze["ladder:0"]["S/H"])
    # A tuned preset per point, tuned on the train calls under that point's perception.
    for q in ("0", "1"):
        preset = yaml.safe_load((tmp_path / "agents" / f"mmvap_ladder_{q}.yaml").read_text())
        prov = preset["provenance"]
        assert prov["split"] == "train" and prov["env_overrides"]["calibration"] == f"ladder:{q}"
        assert prov["search_space"] == {"shift_threshold": [0.7, 0.9]}
        assert prov["selection"] == Q.NO_PROMPT_RULE
        assert gaze[f"ladder:{q}"]["mediator_preset"].endswith(f"mmvap_ladder_{q}.yaml")
    md = res.paths["curve_md"].read_text()
    assert "## Answer" in md and "haru-sim quality ..." in md
    assert res.paths["curve_png"].stat().st_size > 0
    assert "latency_csv" not in res.paths  # no latencies: no map


def test_a_rerun_resumes_without_running_an_episode(corpus3, tmp_path):
    cfg = _config(corpus3, tmp_path, qualities=(1.0,), mediator_grid={"hangover_s": (0.2,)})
    first = Q.run_quality(cfg, tmp_path / "out", progress=False)
    before = first.paths["curve_csv"].read_text()

    def no_episodes(spec):
        raise AssertionError(f"{spec.label} ran again")

    again = Q.run_quality(cfg, tmp_path / "out", progress=False, episode_fn=no_episodes)
    assert again.paths["curve_csv"].read_text() == before
    # A changed grid is a different preset: it is tuned again (and here that needs episodes).
    changed = dataclasses.replace(cfg, mediator_grid={"hangover_s": (0.1,)})
    with pytest.raises(Exception, match="ran again"):
        Q.run_quality(changed, tmp_path / "out", progress=False, episode_fn=no_episodes)


def test_the_map_runs_a_latency_with_retuned_agents(corpus3, tmp_path):
    cfg = _config(corpus3, tmp_path, qualities=(1.0,), mediator_grid={"hangover_s": (0.2,)},
                  map_mediator_grid={"shift_threshold": (0.7,)},
                  baseline_grid={"silence_threshold_s": (1.0,)}, latencies=(0.5,),
                  map_qualities=(1.0,), map_dialogues=1)
    res = Q.run_quality(cfg, tmp_path / "out", progress=False)
    rows = _rows(res.paths["latency_csv"])
    assert {(r["point"], r["perception_latency_s"]) for r in rows} == {("ladder:1", "0.0"),
                                                                      ("ladder:1", "0.5")}
    late = [r for r in rows if r["perception_latency_s"] == "0.5"][0]
    assert late["baseline_preset"].endswith("reactive_lat0.5.yaml")
    assert late["mediator_preset"].endswith("mmvap_ladder_1_lat0.5.yaml")
    assert "| ladder:1" in res.paths["latency_md"].read_text()


def test_no_prompt_trials_count_as_no_inappropriate_prompts():
    from haru_sim.evaluation.tune import parse_objective

    obj = parse_objective("gaze_correctness + mediation_recall - inappropriate_rate")
    silent = {"gaze_correctness": 0.9, "mediation_recall": 0.0, "inappropriate_rate": None}
    counts = {"mediation_recall": [0.0, 3.0], "inappropriate_rate": [0.0, 0.0]}
    assert obj.value(silent) is None  # tune leaves it undefined
    assert Q.objective_value(obj, silent, counts) == pytest.approx(0.9)
    # a rate that is missing although there were interventions stays undefined
    assert Q.objective_value(obj, silent, {**counts, "inappropriate_rate": [1.0, 2.0]}) is None


def test_verdicts_follow_the_metric_direction():
    assert Q.verdict("gaze_correctness", 0.02, 0.01, 0.03) == "better"
    assert Q.verdict("inappropriate_rate", 0.02, 0.01, 0.03) == "worse"
    assert Q.verdict("false_gaze_shifts_per_min", -1.0, -1.5, -0.5) == "better"
    assert Q.verdict("gaze_correctness", 0.01, -0.01, 0.03) == "no difference"
    assert Q.verdict("gaze_correctness", 0.01, None, None) == "-"


@pytest.mark.parametrize("change, match", [
    ({"qualities": (1.5,)}, "qualities must be numbers in"),
    ({"qualities": ()}, "qualities names no ladder value"),
    ({"map_qualities": (0.5, 0.5)}, "map_qualities names a value twice"),
    ({"latencies": (0.0,)}, "latencies must be seconds > 0"),
    ({"tune_split": "test"}, "never reads the test split"),
    ({"backbones": ("nope",)}, "no calibrated point 'nope'"),
    ({"overrides": {**FAST, "perception": "oracle"}}, "set by the quality run itself"),
    ({"dialogues": 0}, "dialogues must be a positive integer"),
])
def test_bad_options_are_config_errors(corpus3, tmp_path, change, match):
    with pytest.raises(ConfigError, match=match):
        _config(corpus3, tmp_path, **change).check()


def test_the_command_line_names_a_bad_option(capsys):
    assert cli_main(["quality", "--qualities", "0.2,1.7", "--no-progress"]) == 2
    assert "qualities must be numbers in [0, 1]" in capsys.readouterr().err
    assert cli_main(["quality", "--latencies", "abc"]) == 2
    assert "--latencies expects comma-separated numbers" in capsys.readouterr().err

