"""Bad input to evaluate, sweep and video: a typed error naming the option or file and the
problem, before any episode runs; a failing episode named (agent, dialogue, seed) with the
worker's error while the finished episodes stay in the results file."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from haru_sim.cli import main
from haru_sim.errors import ConfigError
from haru_sim.evaluation.evaluate import RESULTS, EpisodesFailed, evaluate, read_results, run_specs
from haru_sim.evaluation.results import repair_tail
from haru_sim.evaluation.spec import EpisodeSpec, ResolvedSpec
from haru_sim.evaluation.sweep import sweep


def _common(c: dict, out) -> list[str]:
    args = ["--corpus", c["root"], "--split", "train", "--no-progress", "--out", str(out)]
    for k, v in c["overrides"].items():
        args += ["--set", f"{k}={v}"]
    return args


def _usage_error(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def _error(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


# --- evaluate / sweep options ------------------------------------------------------------------

@pytest.mark.parametrize("value", ["-1", "0", "1.5", "two"])
def test_max_dialogues_must_be_a_positive_integer(value, corpus3, tmp_path, capsys):
    err = _usage_error(["evaluate", "--agents", "reactive", *_common(corpus3, tmp_path),
                        "--max-dialogues", value], capsys)
    assert f"argument --max-dialogues: expects a positive integer, got '{value}'" in err
    assert not (tmp_path / RESULTS).exists()


@pytest.mark.parametrize("value", [-1, 0, 1.5, True, "2"])
def test_max_dialogues_through_the_api(value, corpus3, tmp_path):
    with pytest.raises(ConfigError, match="max_dialogues must be a positive integer"):
        evaluate(["reactive"], corpus=corpus3["root"], split="train", seeds=(0,),
                 out_dir=tmp_path, overrides=corpus3["overrides"], max_dialogues=value,
                 progress=False)


@pytest.mark.parametrize(("seeds", "message"), [
    ("a,b", "--seeds expects comma-separated non-negative integers, got 'a,b'"),
    ("1.5", "--seeds expects comma-separated non-negative integers, got '1.5'"),
    (",", "--seeds expects comma-separated non-negative integers, got ','"),
    ("-1", "--seeds expects non-negative integers, got '-1'"),
    ("0,0", "--seeds names [0] more than once, got '0,0'"),
])
def test_bad_seeds(seeds, message, corpus3, tmp_path, capsys):
    err = _error(["evaluate", "--agents", "reactive", *_common(corpus3, tmp_path),
                  "--seeds", seeds], capsys)
    assert message in err


def test_seeds_through_the_api(corpus3, tmp_path):
    kw = dict(corpus=corpus3["root"], split="train", out_dir=tmp_path, progress=False,
              overrides=corpus3["overrides"])
    with pytest.raises(ConfigError, match=r"seeds: seeds must be non-negative integers, got \[-2\]"):
        evaluate(["reactive"], seeds=(0, -2), **kw)
    with pytest.raises(ConfigError, match=r"seed\(s\) \[1\] given more than once"):
        evaluate(["reactive"], seeds=(1, 1), **kw)
    with pytest.raises(ConfigError, match="no seeds given"):
        evaluate(["reactive"], seeds=(), **kw)


def test_baseline_must_be_evaluated(corpus3, tmp_path, capsys):
    err = _error(["evaluate", "--agents", "reactive,mmvap", "--baseline", "oracle",
                  *_common(corpus3, tmp_path)], capsys)
    assert ("--baseline 'oracle' is not one of the evaluated agents ['reactive', 'mmvap'] "
            "(--agents)") in err
    with pytest.raises(ConfigError, match="baseline 'oracle' is not one of the evaluated agents"):
        evaluate(["reactive"], corpus=corpus3["root"], split="train", seeds=(0,),
                 out_dir=tmp_path, overrides=corpus3["overrides"], baseline="oracle",
                 progress=False)
    assert not (tmp_path / RESULTS).exists()


def test_without_reactive_the_default_baseline_gives_no_differences(corpus3, tmp_path):
    result = evaluate(["mmvap", "oracle"], corpus=corpus3["root"], split="train", seeds=(0,),
                      out_dir=tmp_path, overrides=corpus3["overrides"], max_dialogues=1,
                      progress=False, n_boot=50)
    assert all(r.diff is None for r in result.rows)


def test_unknown_agents_and_presets(corpus3, tmp_path, capsys):
    err = _error(["evaluate", "--agents", "reactive,nobody", *_common(corpus3, tmp_path)], capsys)
    assert "--agents: unknown agent 'nobody'; presets: [" in err
    assert "--agents names no agent, got ','" in _error(
        ["evaluate", "--agents", ",", *_common(corpus3, tmp_path)], capsys)
    err = _error(["evaluate", "--agents", str(tmp_path / "missing.yaml"),
                  *_common(corpus3, tmp_path)], capsys)
    assert f"--agents: {tmp_path / 'missing.yaml'}: agent preset not found" in err
    err = _error(["evaluate", "--agents", "reactive", "--preset", "nonesuch",
                  *_common(corpus3, tmp_path)], capsys)
    assert "unknown environment preset 'nonesuch'" in err
    err = _error(["sweep", "--mediator", "nobody", *_common(corpus3, tmp_path)], capsys)
    assert "--mediator: unknown agent 'nobody'" in err
    err = _error(["sweep", "--reactive", "reactive,mmvap", *_common(corpus3, tmp_path)], capsys)
    assert "--reactive takes one agent, got 'reactive,mmvap'" in err


@pytest.mark.parametrize(("option", "value", "message"), [
    ("--latencies", "0,abc", "--latencies expects comma-separated numbers, got '0,abc'"),
    ("--latencies", "nan", "--latencies expects comma-separated finite non-negative numbers, "
                           "got 'nan'"),
    ("--reactive-thresholds", "-1", "--reactive-thresholds expects comma-separated finite "
                                    "non-negative numbers, got '-1'"),
])
def test_bad_sweep_values(option, value, message, corpus3, tmp_path, capsys):
    assert message in _error(["sweep", *_common(corpus3, tmp_path), option, value], capsys)


def test_sweep_api_checks_its_values(corpus3, tmp_path):
    with pytest.raises(ConfigError, match=r"latencies: values must be finite non-negative"):
        sweep(corpus=corpus3["root"], split="train", out_dir=tmp_path, latencies=(-0.1,),
              overrides=corpus3["overrides"], progress=False)
    with pytest.raises(ConfigError, match="max_dialogues must be a positive integer"):
        sweep(corpus=corpus3["root"], split="train", out_dir=tmp_path, max_dialogues=0,
              overrides=corpus3["overrides"], progress=False)


def test_workers_must_be_positive(corpus3, tmp_path, capsys):
    err = _usage_error(["evaluate", "--agents", "reactive", "--workers", "0",
                        *_common(corpus3, tmp_path)], capsys)
    assert "argument --workers: expects a positive integer, got '0'" in err


# --- an episode that fails in a worker -------------------------------------------------------

def test_bad_session_under_two_workers_is_named_and_the_rest_is_kept(broken_copy, tmp_path,
                                                                    capsys):
    c = broken_copy
    argv = ["evaluate", "--agents", "reactive,mmvap", "--seeds", "0", "--workers", "2",
            "--max-windows", "1", *_common(c, tmp_path)]
    err = _error(argv, capsys)
    assert "2 of 6 episode(s) failed; 4 finished and are in" in err
    for agent in ("reactive", "mmvap"):
        assert (f"{agent} on tiny-1 (seed 0, from 0 s): RecordingError: {c['bad']}: not valid "
                "JSON") in err
    assert "BrokenProcessPool" not in err
    done = read_results(tmp_path / RESULTS)
    assert sorted((r["agent"], r["dialogue_id"]) for r in done.values()) == [
        ("mmvap", "tiny-0"), ("mmvap", "tiny-2"), ("reactive", "tiny-0"), ("reactive", "tiny-2")]
    # Fixed, the rerun runs only the two failed episodes.
    shutil.copy(Path(c["original_root"]) / "tiny-1" / "va.json", c["bad"])
    assert main(argv) == 0
    assert len(read_results(tmp_path / RESULTS)) == 6
    assert len((tmp_path / RESULTS).read_text().splitlines()) == 6  # nothing ran twice


def test_bad_session_on_ray_is_named_too(broken_copy, tmp_path):
    from haru_sim.evaluation.engine import RayEngine, ray_available

    if not ray_available():
        pytest.skip("ray not installed (pip install 'haru-sim[ray]')")
    c = broken_copy
    specs = [EpisodeSpec(agent="reactive", dialogue_id=d, corpus=c["root"], split="train",
                         env_overrides=c["overrides"]) for d in c["ids"]]
    engine = RayEngine(local_mode=True, init_kwargs={"num_cpus": 2})
    with pytest.raises(EpisodesFailed) as exc:
        run_specs(specs, tmp_path / RESULTS, workers=2, progress=False, engine=engine)
    [failure] = exc.value.failures
    assert failure.line().startswith(f"reactive on tiny-1 (seed 0): RecordingError: {c['bad']}: "
                                     "not valid JSON")
    assert len(read_results(tmp_path / RESULTS)) == 2


def test_config_error_in_a_worker_is_named(corpus3, tmp_path, capsys):
    bad_agent = tmp_path / "bad_env.yaml"
    bad_agent.write_text("policy: reactive\nenv:\n  perception: telepathy\n")
    err = _error(["evaluate", "--agents", f"reactive,{bad_agent}", "--seeds", "0",
                  "--workers", "2", "--max-dialogues", "2", "--max-windows", "1",
                  *_common(corpus3, tmp_path / "o")],
                 capsys)
    assert "2 of 4 episode(s) failed; 2 finished" in err
    assert "bad_env on tiny-0 (seed 0, from 0 s): ConfigError: " in err
    assert "telepathy" in err
    assert len(read_results(tmp_path / "o" / RESULTS)) == 2


def test_an_unexpected_error_is_reported_with_its_worker_traceback(tmp_path):
    specs = [EpisodeSpec(agent="reactive", dialogue_id=f"d{i}") for i in range(3)]
    with pytest.raises(EpisodesFailed) as exc:
        run_specs(specs, tmp_path / RESULTS, progress=False, episode_fn=_fails_on_d1)
    text = str(exc.value)
    assert "1 of 3 episode(s) failed; 2 finished" in text
    assert "reactive on d1 (seed 0): ZeroDivisionError: division by zero" in text
    assert "worker traceback of reactive on d1 (seed 0)" in text and "_fails_on_d1" in text
    assert len(read_results(tmp_path / RESULTS)) == 2
    import pickle

    again = pickle.loads(pickle.dumps(exc.value))  # it may cross a process boundary itself
    assert str(again) == text and again.failures == exc.value.failures


def _fails_on_d1(spec: ResolvedSpec) -> dict:
    if spec.dialogue_id == "d1":
        return {"x": 1 / 0}
    return {"key": spec.key, "agent": spec.agent.name, "scores": {}}


# --- the results file ------------------------------------------------------------------------

def _fake(spec: ResolvedSpec) -> dict:
    RAN.append(spec.dialogue_id)
    return {"key": spec.key, "agent": spec.agent.name, "dialogue_id": spec.dialogue_id,
            "scores": {}}


RAN: list[str] = []


def test_a_complete_last_line_without_newline_is_kept(tmp_path):
    path = tmp_path / RESULTS
    specs = [EpisodeSpec(agent="reactive", dialogue_id=f"d{i}") for i in range(3)]
    RAN.clear()
    run_specs(specs[:2], path, progress=False, episode_fn=_fake)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))  # killed between the record and "\n"
    assert len(read_results(path)) == 2
    RAN.clear()
    recs = run_specs(specs, path, progress=False, episode_fn=_fake)
    assert RAN == ["d2"] and len(recs) == 3  # d1's record was kept, not cut and rerun
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and [json.loads(x)["dialogue_id"] for x in lines] == ["d0", "d1", "d2"]


def test_a_partial_last_line_is_cut(tmp_path):
    path = tmp_path / RESULTS
    specs = [EpisodeSpec(agent="reactive", dialogue_id=f"d{i}") for i in range(3)]
    RAN.clear()
    run_specs(specs[:2], path, progress=False, episode_fn=_fake)
    data = path.read_bytes()
    path.write_bytes(data[:-15])  # the second record half written
    assert len(read_results(path)) == 1
    RAN.clear()
    recs = run_specs(specs, path, progress=False, episode_fn=_fake)
    assert RAN == ["d1", "d2"] and len(recs) == 3
    assert all(json.loads(x) for x in path.read_text().splitlines())
    # A line that is valid JSON but not a record is cut as well.
    path.write_text(path.read_text() + "[1, 2]")
    repair_tail(path)
    assert path.read_text().endswith("}\n") and len(read_results(path)) == 3


# --- video options -----------------------------------------------------------------------------

@pytest.mark.parametrize(("args", "message"), [
    (["--fps", "0"], "argument --fps: expects a positive number, got '0'"),
    (["--seconds", "-1"], "argument --seconds: expects a non-negative number, got '-1'"),
    (["--start", "nan"], "argument --start: expects a non-negative number, got 'nan'"),
    (["--width", "0"], "argument --width: expects a positive integer, got '0'"),
    (["--seed", "-3"], "argument --seed: expects a non-negative integer, got '-3'"),
    (["--window", "-2"], "argument --window: expects a positive number, got '-2'"),
])
def test_video_number_options(args, message, tmp_path, capsys):
    err = _usage_error(["video", "--out", str(tmp_path / "v.mp4"), *args], capsys)
    assert message in err


def test_video_options_checked_before_rendering(corpus3, tmp_path, capsys):
    base = ["video", "--corpus", corpus3["root"], "--split", "train", "--set",
            f"annotations={corpus3['annotations']}", "--seconds", "2", "--no-progress"]
    err = _error([*base, "--out", str(tmp_path / "v.avi")], capsys)
    assert f"--out {tmp_path / 'v.avi'}: unsupported video type '.avi'; use .mp4 or .webm" in err
    err = _error([*base, "--out", str(tmp_path / "v.mp4"), "--compare", "reactive,nobody"],
                 capsys)
    assert "--compare: unknown agent 'nobody'" in err
    err = _error([*base, "--out", str(tmp_path / "v.mp4"), "--still", "1", "x.jpg"], capsys)
    assert "--still expects SECONDS (a non-negative number) and a .png file, got 1 x.jpg" in err
    err = _error([*base, "--out", str(tmp_path / "v.mp4"), "--still", "5", "s.png"], capsys)
    assert "--still: still at 5.0 s is outside the video, whose frames are at 0 .. 1.96 s" in err
    err = _error([*base, "--out", str(tmp_path / "v.mp4"), "--width", "321"], capsys)
    assert "--width/--height: panel size must be positive and even, got 321x360" in err
    assert not (tmp_path / "v.mp4").exists()
    err = _error(["video", "timeline", "--agent", "nobody", "--out", str(tmp_path / "t.png")],
                 capsys)
    assert "--agent: unknown agent 'nobody'" in err


def _dies_on_d1(spec: ResolvedSpec) -> dict:
    import os
    import time

    if spec.dialogue_id == "d1":
        time.sleep(0.5)  # let the other worker finish its first episode
        os._exit(3)  # a crash no exception handler sees
    return {"key": spec.key, "agent": spec.agent.name, "scores": {}}


def test_a_worker_that_dies_is_reported_and_finished_episodes_kept(tmp_path):
    specs = [EpisodeSpec(agent="reactive", dialogue_id=f"d{i}") for i in range(2)]
    with pytest.raises(EpisodesFailed) as exc:
        run_specs(specs, tmp_path / RESULTS, workers=2, progress=False, episode_fn=_dies_on_d1)
    text = str(exc.value)
    assert "failed (a worker process died)" in text
    assert "reactive on d1 (seed 0): WorkerDied: a worker process died" in text
    # d0 finished before d1's worker died: its record is in the file, d1 is the one failure.
    assert len(read_results(tmp_path / RESULTS)) == 1
    assert [f.label for f in exc.value.failures] == ["reactive on d1 (seed 0)"]
