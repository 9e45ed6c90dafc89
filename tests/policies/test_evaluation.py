"""Bootstrap, paired differences, report writers, resumable evaluation, and an end-to-end
evaluation with the real environment on a tiny synthetic corpus."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from haru_sim.evaluation.bootstrap import (
    bootstrap_mean,
    bootstrap_ratio,
    paired_difference,
    paired_ratio_difference,
)
from haru_sim.evaluation.evaluate import RESULTS, evaluate, read_results, run_specs
from haru_sim.evaluation.report import METRICS, summarize, to_markdown, write_tables
from haru_sim.evaluation.spec import EpisodeSpec, ResolvedSpec

# --- bootstrap ------------------------------------------------------------------------------


def test_bootstrap_mean_known_data():
    rng = np.random.default_rng(0)
    x = rng.normal(2.0, 1.0, size=400)
    e = bootstrap_mean(list(x), seed=1)
    assert e.value == pytest.approx(x.mean())
    se = x.std(ddof=1) / np.sqrt(len(x))
    # With 400 dialogues the BCa interval of a mean is about mean +- 1.96 SE.
    assert e.low == pytest.approx(x.mean() - 1.96 * se, abs=0.3 * se)
    assert e.high == pytest.approx(x.mean() + 1.96 * se, abs=0.3 * se)
    assert e.n == 400
    assert bootstrap_mean(list(x), seed=1) == e  # seeded


def test_bootstrap_edge_cases():
    assert bootstrap_mean([]).value is None
    assert bootstrap_mean([None, float("nan")]).n == 0
    one = bootstrap_mean([3.0, None])
    # Fewer than 3 dialogues: the value, no interval (documented fallback).
    assert (one.value, one.low, one.high, one.n, one.method) == (3.0, None, None, 1, "too_few")
    two = bootstrap_mean([1.0, 2.0])
    assert (two.value, two.low, two.high, two.method) == (1.5, None, None, "too_few")
    const = bootstrap_mean([1.0] * 10)
    assert const.low == const.high == 1.0 and const.method == "constant"
    e = bootstrap_mean([0.1, 0.5, 0.9, 0.4])
    assert e.method == "bca" and e.low < e.value < e.high


def test_bootstrap_ratio_pools_over_dialogues():
    # 1/10 and 9/10 pooled = 10/20; the mean of the ratios would be 0.5 too, so use unequal dens.
    e = bootstrap_ratio([1, 9, 2], [2, 10, 5])
    assert e.value == pytest.approx(12 / 17)
    assert e.low <= e.value <= e.high and e.n == 3
    assert bootstrap_ratio([0, 0], [0, 0]).value is None
    # Resamples of only zero-denominator dialogues are undefined: no crash, an interval.
    z = bootstrap_ratio([0, 1, 0, 2], [0, 2, 1, 3])
    assert z.n == 3 and z.low is not None and z.low <= z.value <= z.high
    assert bootstrap_ratio([1, 9], [2, 10]).low is None  # 2 dialogues: no interval


def test_paired_difference_cancels_dialogue_effects():
    rng = np.random.default_rng(0)
    base = {f"d{i}": float(v) for i, v in enumerate(rng.normal(0, 10, 50))}  # huge spread
    agent = {k: v + 1.0 + rng.normal(0, 0.1) for k, v in base.items()}
    agent["only_agent"] = 100.0  # not paired: ignored
    d = paired_difference(agent, base, seed=0)
    assert d.n == 50
    assert d.value == pytest.approx(1.0, abs=0.05)
    assert 0.9 < d.low < 1.0 < d.high < 1.1
    # Unpaired, the interval of the difference of means would be enormous.
    assert bootstrap_mean(list(base.values())).high - bootstrap_mean(list(base.values())).low > 3


def test_paired_ratio_difference():
    a = {"x": (1, 10), "y": (1, 10), "z": (1, 10)}
    b = {"x": (5, 10), "y": (3, 10), "z": (4, 10)}
    d = paired_ratio_difference(a, b)
    assert d.value == pytest.approx(0.1 - 0.4)
    # Every resample lies in [-0.4, -0.2]; the small-sample widening may reach past it.
    assert d.low <= -0.35 and -0.25 <= d.high and d.low < d.high
    assert paired_ratio_difference({"x": (1, 10)}, {"x": (5, 10)}).low is None


# --- reports --------------------------------------------------------------------------------

def _scores(i: float, gaze: float) -> dict:
    return {"duration_s": 60.0, "gaze_correctness": gaze, "shifts": 10,
            "shift_latency_median_s": 0.5 - gaze, "shift_within_quick": gaze,
            "false_gaze_shifts_per_min": 1.0, "interventions": 4, "inappropriate": int(4 * (1 - gaze)),
            "inappropriate_rate": 1 - gaze, "collisions": 0, "appropriate": 1, "opportunities": 2,
            "missed_opportunities": 1, "mediation_recall": 0.5,
            "intervention_latency_median_s": 1.0 + i, "head_travel_per_min": None,
            "shift_latencies_s": [0.1]}


def _records() -> list[dict]:
    recs = []
    for d in range(6):
        for seed in (0, 1):
            recs.append({"key": f"r{d}{seed}", "agent": "reactive", "dialogue_id": f"d{d}",
                         "seed": seed, "scores": _scores(d, 0.5 + 0.02 * d)})
            recs.append({"key": f"m{d}{seed}", "agent": "mmvap", "dialogue_id": f"d{d}",
                         "seed": seed, "scores": _scores(d, 0.75 + 0.02 * d)})
    return recs


def test_summarize_and_writers(tmp_path):
    rows = summarize(_records(), ["reactive", "mmvap"], n_boot=200)
    by = {(r.agent, r.metric): r for r in rows}
    assert {r.metric for r in rows} == set(METRICS)
    g = by[("mmvap", "gaze_correctness")]
    assert g.n == 6 and g.diff == pytest.approx(0.25) and g.diff_low == pytest.approx(0.25)
    assert by[("reactive", "gaze_correctness")].diff is None
    assert by[("mmvap", "head_travel_per_min")].mean is None
    paths = write_tables(rows, tmp_path, meta={"preset": "default", "split": "test"})
    md = paths["markdown"].read_text()
    assert "| metric | reactive | mmvap | mmvap - reactive |" in md
    assert "+0.250 [0.250, 0.250]" in md
    with paths["csv"].open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 2 * len(METRICS)
    assert {"agent", "metric", "mean", "low", "high", "diff", "diff_low", "diff_high"} <= set(table[0])
    data = json.loads(paths["json"].read_text())
    assert data["meta"]["preset"] == "default" and len(data["rows"]) == 2 * len(METRICS)
    assert "mmvap" in to_markdown(rows)


# --- resumable runs -------------------------------------------------------------------------

CALLS: list[str] = []


def fake_episode(spec: ResolvedSpec) -> dict:
    CALLS.append(spec.key)
    return {"key": spec.key, "agent": spec.agent.name, "dialogue_id": spec.dialogue_id,
            "seed": spec.seed, "tag": spec.spec.tag, "scores": _scores(spec.seed, 0.6)}


def test_evaluate_resumes_without_rerunning(tmp_path):
    CALLS.clear()
    kw = dict(out_dir=tmp_path, seeds=(0, 1), episode_fn=fake_episode, dialogues=["d0", "d1"],
              progress=False, n_boot=100, windows="drawn")
    r1 = evaluate(["reactive", "mmvap"], **kw)
    assert len(CALLS) == 8 and len(r1.records) == 8
    assert len(read_results(tmp_path / RESULTS)) == 8
    CALLS.clear()
    r2 = evaluate(["reactive", "mmvap"], **kw)
    assert CALLS == []  # nothing new ran
    assert [r["key"] for r in r2.records] == [r["key"] for r in r1.records]
    # A new seed runs only its own episodes; a changed agent parameter is a new key.
    evaluate(["reactive", "mmvap"], **{**kw, "seeds": (0, 1, 2)})
    assert len(CALLS) == 4
    spec = EpisodeSpec(agent="reactive", dialogue_id="d0")
    assert spec.key() != EpisodeSpec(agent="reactive", dialogue_id="d0",
                                     agent_params={"hangover_s": 0.1}).key()


def test_the_tuned_baseline_is_the_default_one(tmp_path):
    kw = dict(seeds=(0,), episode_fn=fake_episode, dialogues=["d0", "d1", "d2"],
              progress=False, n_boot=50, windows="drawn")
    r = evaluate(["reactive", "reactive_tuned", "mmvap"], out_dir=tmp_path / "a", **kw)
    assert r.baseline == "reactive_tuned"
    assert all(row.n_paired == 3 for row in r.rows
               if row.agent != "reactive_tuned" and row.metric == "gaze_correctness")
    assert evaluate(["reactive", "mmvap"], out_dir=tmp_path / "b", **kw).baseline == "reactive"


def test_run_specs_survives_a_half_written_line(tmp_path):
    CALLS.clear()
    path = tmp_path / RESULTS
    specs = [EpisodeSpec(agent="reactive", dialogue_id=f"d{i}") for i in range(3)]
    run_specs(specs[:2], path, progress=False, episode_fn=fake_episode)
    with path.open("a") as fh:
        fh.write('{"key": "trunc')  # killed mid-write
    CALLS.clear()
    recs = run_specs(specs, path, progress=False, episode_fn=fake_episode)
    assert len(CALLS) == 1 and len(recs) == 3
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and all(json.loads(x)["key"] for x in lines)


# --- end to end with the real environment ---------------------------------------------------

@pytest.fixture(scope="module")
def tiny_corpus(tmp_path_factory):
    pytest.importorskip("haru_sim.env.mediation_env")
    from haru_sim.dialogue.synth import SynthConfig, synthesize_corpus

    root = tmp_path_factory.mktemp("corpus")
    synthesize_corpus(root, 2.0, seed=3, config=SynthConfig(dialogue_minutes=0.5), workers=1,
                      progress=False)
    return root


def test_evaluate_end_to_end(tiny_corpus, tmp_path):
    agents = ["reactive", "mmvap", "oracle", "random"]
    overrides = {"perception": "oracle", "episode_seconds": 20.0, "physics": "kinematic",
                 "motor_rate_hz": 20.0}
    result = evaluate(agents, corpus=str(tiny_corpus), split="train", seeds=(0, 1),
                      out_dir=tmp_path, overrides=overrides, progress=False, n_boot=200)
    assert len(result.records) == 4 * 2 * 2  # agents x dialogues x seeds
    rows = {(r.agent, r.metric): r for r in result.rows}
    assert set(rows) == {(a, m) for a in agents for m in METRICS}
    assert rows[("mmvap", "duration_s")].mean == pytest.approx(20.0)
    assert rows[("mmvap", "gaze_correctness")].mean is not None
    assert rows[("mmvap", "gaze_correctness")].n_paired == 2
    md = result.paths["markdown"].read_text()
    for a in agents:
        assert a in md
    for m in METRICS:
        assert f"| {m} |" in md
    # Same seed, same scores; a rerun runs nothing and gives the same table.
    again = evaluate(agents, corpus=str(tiny_corpus), split="train", seeds=(0, 1),
                     out_dir=tmp_path, overrides=overrides, progress=False, n_boot=200)
    assert again.paths["markdown"].read_text() == md


def test_cli_evaluate_and_sweep(tiny_corpus, tmp_path):
    from haru_sim.cli import main

    common = ["--corpus", str(tiny_corpus), "--split", "train", "--seeds", "0", "--no-progress",
              "--set", "perception=oracle", "--set", "episode_seconds=10",
              "--set", "physics=kinematic", "--set", "motor_rate_hz=20"]
    # Two spawn workers: the pool path (policies and envs built inside each worker).
    assert main(["evaluate", "--agents", "reactive,mmvap", "--out", str(tmp_path / "ev"),
                 "--workers", "2", *common]) == 0
    lines = (tmp_path / "ev" / "results.jsonl").read_text().splitlines()
    assert len(lines) == 2 * 2 * 3  # agents x dialogues x the disjoint 10 s windows of 30 s
    for name in ("summary.md", "summary.csv", "summary.json", "results.jsonl"):
        assert (tmp_path / "ev" / name).is_file()
    assert main(["sweep", "--out", str(tmp_path / "sw"), "--reactive-thresholds", "1,2",
                 "--mediator-thresholds", "1", "--latencies", "0,0.5",
                 "--family", "last_speaker:silence_threshold_s=1.5", *common]) == 0
    for name in ("tradeoff.png", "tradeoff.csv", "latency.png", "latency.csv",
                 "recall_curves.csv", "recall_curves.png", "matched_recall.csv",
                 "matched_recall.md"):
        assert (tmp_path / "sw" / name).stat().st_size > 0
    with (tmp_path / "sw" / "tradeoff.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 4
    with (tmp_path / "sw" / "recall_curves.csv").open() as fh:
        curve = list(csv.DictReader(fh))
    assert [(r["agent"], float(r["threshold"])) for r in curve] == [
        ("reactive", 1.0), ("reactive", 2.0), ("mmvap", 1.0), ("last_speaker", 1.5)]
    assert all(float(r["opportunities"]) >= float(r["covered_opportunities"]) for r in curve)
    # Bad input: one clear error, exit status 2.
    assert main(["evaluate", "--agents", "reactive", "--out", str(tmp_path / "bad"), *common,
                 "--set", "no_such_param=1"]) == 2
    assert main(["evaluate", "--agents", "nobody", "--out", str(tmp_path / "bad"), *common]) == 2


def test_sweep_mediator_parameters():
    from haru_sim.errors import ConfigError
    from haru_sim.evaluation.sweep import _mediator_params

    p = _mediator_params("mmvap", "silence_s", 2.0)
    assert p == {"silence_s": 2.0, "dominance_silence_s": pytest.approx(1.0)}  # 0.6 / 1.2 kept
    assert _mediator_params("mmvap", "quiet_max_p_now", 0.8) == {"quiet_max_p_now": 0.8}
    assert _mediator_params("mmvap", "quiet_min_p_silence", 0.7) == {"quiet_min_p_silence": 0.7}
    with pytest.raises(ConfigError, match="valid"):
        _mediator_params("mmvap", "hangover_s", 0.1)
    with pytest.raises(ConfigError, match="no silence_s"):
        _mediator_params("reactive", "silence_s", 1.0)
