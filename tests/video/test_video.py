"""Episode videos: decode what was written (frames, duration, audio, content), the eye-camera
inset, compare mode, the timeline strip and PNG, and the evaluation plots.

Tiny corpora (tests/env/conftest.py's helpers), short windows and small frames keep this fast.
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from haru_sim.cli import main
from haru_sim.evaluation.runner import EpisodeSpec
from haru_sim.mediation.scoring import score_episode
from haru_sim.video.encoder import ffmpeg_exe
from haru_sim.video.episode import (
    AgentEpisode,
    eye_inset_box,
    render_video,
    run_record,
    strip_height,
)
from haru_sim.video.timeline import EpisodeRecord, StripRenderer

pytestmark = pytest.mark.render

AUDIO_RATE = 16000


def _env_helpers():
    """tests/env/conftest.py's corpus builders (pytest's importlib mode has no tests package)."""
    path = Path(__file__).resolve().parents[1] / "env" / "conftest.py"
    spec = importlib.util.spec_from_file_location("_video_tiny_corpus", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    helpers = _env_helpers()
    root = tmp_path_factory.mktemp("video_corpus")
    c = helpers.write_tiny_corpus(root / "corpus", n=2)
    ann = helpers.write_fake_annotations(c, root / "annotations")
    return {"root": c.root, "annotations": ann, "ids": list(c.sessions), "corpus": c}


def _overrides(corpus) -> dict:
    return {"annotations": str(corpus["annotations"])}


class LookAt:
    """Always looks at one person, never intervenes."""

    def __init__(self, who: int):
        self.who = who
        self.name = f"look_{'AB'[who]}"

    def reset(self, seed=None) -> None:
        pass

    def act(self, obs, info):
        return np.array([self.who, 0])


class Prompter:
    """Looks at A and addresses B every 2 s: many interventions, some in speech."""

    name = "prompter"

    def reset(self, seed=None) -> None:
        self.k = 0

    def act(self, obs, info):
        self.k += 1
        return np.array([0, 2 if self.k % 40 == 0 else 0])


# --- decoding helpers ---------------------------------------------------------------------------

def _frames(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame[:, :, ::-1])  # BGR -> RGB
    cap.release()
    return frames


def _probe(path: Path) -> tuple[float, str]:
    """(container duration in s, the stream lines) from ``ffmpeg -i``."""
    out = subprocess.run([ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True,
                         text=True).stderr
    h, m, s = re.search(r"Duration: (\d+):(\d+):([\d.]+)", out).groups()
    return int(h) * 3600 + int(m) * 60 + float(s), "\n".join(
        line for line in out.splitlines() if "Stream #" in line)


def _audio(path: Path) -> np.ndarray:
    """The audio stream decoded to (2, n) float at 16 kHz."""
    raw = subprocess.run([ffmpeg_exe(), "-v", "error", "-i", str(path), "-map", "0:a:0", "-f",
                          "s16le", "-ac", "2", "-ar", str(AUDIO_RATE), "-"],
                         capture_output=True, check=True).stdout
    return np.frombuffer(raw, "<i2").reshape(-1, 2).T.astype(np.float32) / 32767.0


# --- tests --------------------------------------------------------------------------------------

def test_cli_video_has_the_frames_duration_and_audio_of_the_window(corpus, tmp_path, capsys):
    out, still = tmp_path / "episode.mp4", tmp_path / "still.png"
    did = corpus["ids"][0]
    assert main(["video", "--agent", "mmvap", "--corpus", str(corpus["root"]), "--set",
                 f"annotations={corpus['annotations']}", "--dialogue", did, "--seconds", "3",
                 "--start", "2", "--width", "320", "--height", "180", "--out", str(out),
                 "--still", "1.5", str(still), "--no-progress"]) == 0
    assert "75 frames" in capsys.readouterr().out
    frames = _frames(out)
    assert len(frames) == 75  # 3 s at 25 fps
    assert frames[0].shape == (180, 320, 3)
    assert min(f.mean() for f in frames) > 20  # never a black frame
    duration, streams = _probe(out)
    assert abs(duration - 3.0) < 0.06
    assert "h264" in streams and "aac" in streams
    audio = _audio(out)
    assert abs(audio.shape[1] / AUDIO_RATE - 3.0) < 0.05
    # It is the dialogue's window (A left, B right): the loudness per channel matches.
    original = corpus["corpus"][did].audio.read(2.0, 5.0)
    rms = lambda x: float(np.sqrt(np.mean(x.astype(np.float64) ** 2)))  # noqa: E731
    for ch in (0, 1):
        assert rms(audio[ch]) == pytest.approx(rms(original[ch]), rel=0.25)
    image = cv2.imread(str(still))
    assert image.shape == (180, 320, 3) and image.std() > 10


def test_compare_webm_has_both_panels_and_the_inset_shows_who_is_looked_at(corpus, tmp_path):
    from haru_sim.robot.render import SceneRenderer
    from haru_sim.robot.robot import HaruRobot

    width, height = 320, 180
    out = tmp_path / "compare.webm"
    result = render_video([LookAt(0), LookAt(1)], corpus["ids"][0], out,
                          corpus=str(corpus["root"]), overrides=_overrides(corpus), seconds=2.0,
                          start_s=0.0, width=width, height=height, progress=False)
    assert result.frames == 50 and result.size == (2 * width, height) and result.has_audio
    frames = _frames(out)
    assert len(frames) == 50 and frames[-1].shape == (height, 2 * width, 3)
    duration, streams = _probe(out)
    assert abs(duration - 2.0) < 0.06 and "vp9" in streams and "opus" in streams
    assert abs(_audio(out).shape[1] / AUDIO_RATE - 2.0) < 0.06

    # The eye camera looking at A and at B, rendered directly, at the inset's size.
    x0, y0, x1, y1 = eye_inset_box(width, height)
    refs = {}
    for who in ("A", "B"):
        robot = HaruRobot()
        robot.look_at(who)
        robot.advance(1.5)
        with SceneRenderer(robot.scene) as r:
            refs[who] = r.render("eye", width=x1 - x0, height=y1 - y0).astype(float)
    last = frames[-1].astype(float)
    for panel, who, other in ((0, "A", "B"), (1, "B", "A")):
        # Skip the inset's caption in its top rows; the rest is the eye camera's image.
        inset = last[y0 + 16:y1, panel * width + x0:panel * width + x1]
        err_right = np.abs(inset - refs[who][16:]).mean()
        err_wrong = np.abs(inset - refs[other][16:]).mean()
        assert err_right < 0.6 * err_wrong, (panel, err_right, err_wrong)
    # The two panels show different robots' views, so they differ.
    assert np.abs(last[:, :width] - last[:, width:]).mean() > 3


def test_frames_take_the_state_of_the_latest_control_step(corpus):
    spec = EpisodeSpec(agent="reactive", dialogue_id=corpus["ids"][1],
                       corpus=str(corpus["root"]),
                       env_overrides={**_overrides(corpus), "episode_seconds": 2.0})
    ep = AgentEpisode(spec, start_s=1.0)
    try:
        for t, steps in ((0.0, 0), (0.04, 0), (0.08, 1), (0.1, 2), (1.0, 20), (1.96, 39)):
            ep.advance_to(t)
            assert ep.steps == steps, t
        scores = ep.finish()
        assert ep.steps == 40 and scores["duration_s"] == pytest.approx(2.0)
    finally:
        ep.close()


def test_a_videos_episode_is_the_evaluations(corpus):
    """The video steps the evaluation's own runner: same spec, same scores and key."""
    from haru_sim.evaluation.runner import run_episode

    spec = EpisodeSpec(agent="mmvap", dialogue_id=corpus["ids"][0], corpus=str(corpus["root"]),
                       seed=3, env_overrides={**_overrides(corpus), "episode_seconds": 4.0})
    ep = AgentEpisode(spec)
    try:
        ep.advance_to(1.0)  # part by frames, the rest at once
        scores = ep.finish()
        assert ep.steps == 80 and ep.spec.key == spec.key()
    finally:
        ep.close()
    assert scores == run_episode(spec)["scores"]


def test_record_agrees_with_the_scorer(corpus):
    record, scores = run_record(Prompter(), corpus["ids"][0], corpus=str(corpus["root"]),
                                overrides=_overrides(corpus), seconds=0)
    assert record.steps == record.n == 24 * 20
    mine = score_episode(record.timeline(), record.scoring).as_dict()
    for key in ("gaze_correctness", "interventions", "inappropriate", "appropriate",
                "shift_latency_median_s", "opportunities"):
        assert mine[key] == scores[key], key
    verdicts = record.verdicts()
    assert len(verdicts) == scores["interventions"] > 0
    assert verdicts.count("inappropriate") == scores["inappropriate"]
    assert verdicts.count("appropriate") == scores["appropriate"]


def _mid_dialogue(rate: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """A window whose 1.5 s pause is a dominance opportunity only counting the speech before
    it: in the window B speaks 0-2 s and A 2.5-6 s (A 64 % of it, under the 70 % share); before
    the window A spoke 20 s and B 1 s."""
    history = np.zeros((int(30 * rate), 2), np.float32)
    history[int(2 * rate):int(22 * rate), 0] = 1
    history[int(25 * rate):int(26 * rate), 1] = 1
    va = np.zeros((int(12 * rate), 2), np.float32)
    va[:int(2 * rate), 1] = 1
    va[int(2.5 * rate):int(6 * rate), 0] = 1
    va[int(7.5 * rate):int(11 * rate), 0] = 1
    return va, history


def test_a_window_starting_mid_dialogue_shows_the_scorers_opportunities():
    from haru_sim.mediation.scoring import EpisodeTimeline, GroundTruth

    va, history = _mid_dialogue()
    scorer = GroundTruth(va, 20.0, history=history).opportunities
    assert [o.kind for o in scorer] == ["dominance"] and scorer[0].addressee == 1
    assert GroundTruth(va, 20.0).opportunities == []  # the window alone has none
    record = EpisodeRecord(va, 20.0, history=history)
    assert record.opportunities == scorer
    gaze = np.zeros(len(va), np.int8)
    record.gaze[:] = gaze
    timeline = record.timeline()
    assert timeline.history_va.shape == history.shape
    ref = score_episode(EpisodeTimeline(va, gaze, history_va=history))
    assert score_episode(timeline).opportunities == ref.opportunities == 1


def test_the_videos_record_carries_the_speech_before_its_window(corpus):
    spec = EpisodeSpec(agent="reactive", dialogue_id=corpus["ids"][0],
                       corpus=str(corpus["root"]),
                       env_overrides={**_overrides(corpus), "episode_seconds": 8.0,
                                      "response": "open_loop"})  # the truth is the window's
    ep = AgentEpisode(spec, start_s=6.0)
    try:
        task_truth = ep.env.unwrapped.task.truth
        assert len(ep.record.history) == 6 * 20 and ep.record.history.any()
        np.testing.assert_array_equal(ep.record.history, task_truth.history)
        scores = ep.finish()
        assert ep.record.opportunities == task_truth.opportunities
        assert len(ep.record.opportunities) == scores["opportunities"] > 0
    finally:
        ep.close()


def test_timeline_png_and_strip(corpus, tmp_path):
    out = tmp_path / "t.png"
    assert main(["video", "timeline", "--agent", "reactive", "--corpus", str(corpus["root"]),
                 "--set", f"annotations={corpus['annotations']}", "--dialogue",
                 corpus["ids"][0], "--seconds", "8", "--out", str(out)]) == 0
    image = cv2.imread(str(out))
    assert image is not None and image.shape[1] > 400 and image.std() > 10

    record = EpisodeRecord(np.tile([[1, 0]] * 20 + [[0, 1]] * 20, (3, 1)), 20.0)
    for k in range(60):
        record.record(k, np.array([1, 0, .6, .4, .8, .2, 0, .6]), 0)
    strip = StripRenderer(320, strip_height(180))
    canvas = np.zeros((strip.height, 320, 3), np.uint8)
    t0 = time.perf_counter()
    for _ in range(50):
        strip.draw(canvas, record, 3.0)
    assert (time.perf_counter() - t0) / 50 < 0.01  # a small part of a 40 ms frame
    x_play = strip.label_w + int(round(strip.past_fraction * strip.plot_w))
    assert (canvas[:, x_play] == 255).all()  # the playhead
    assert canvas[:, strip.label_w:x_play].std() > 10  # something drawn before it


def test_video_plots_from_evaluation_and_sweep_folders(tmp_path, capsys):
    from haru_sim.evaluation.report import summarize, write_tables

    records = []
    for agent, gc in (("reactive", 0.7), ("mmvap", 0.8)):
        for d in range(3):
            scores = {"gaze_correctness": gc + 0.01 * d, "shift_latency_median_s": 0.1,
                      "shift_within_quick": 0.5, "false_gaze_shifts_per_min": 1.0,
                      "interventions": 2, "inappropriate": d % 2, "collisions": 0,
                      "appropriate": 1, "opportunities": 2, "missed_opportunities": 1,
                      "intervention_latency_median_s": 1.0, "head_travel_per_min": 20.0,
                      "shifts": 4, "duration_s": 60.0, "inappropriate_rate": 0.5,
                      "mediation_recall": 0.5}
            records.append({"agent": agent, "dialogue_id": f"d{d}", "seed": 0, "scores": scores})
    write_tables(summarize(records, n_boot=50), tmp_path, meta={"preset": "default",
                                                                "baseline": "reactive"})
    (tmp_path / "results.jsonl").write_text("\n".join(json.dumps(r) for r in records))
    (tmp_path / "tradeoff.csv").write_text(
        "agent,param,threshold,intervention_latency_s,inappropriate_rate\n"
        "reactive,silence_threshold_s,1,1.2,0.5\nreactive,silence_threshold_s,2,2.1,0.3\n")
    assert main(["video", "plots", str(tmp_path), "--out", str(tmp_path / "plots")]) == 0
    for name in ("metrics", "differences", "per_dialogue", "tradeoff"):
        image = cv2.imread(str(tmp_path / "plots" / f"{name}.png"))
        assert image is not None and image.std() > 5, name
    assert main(["video", "plots", str(tmp_path / "nothing")]) == 2  # a clear error, no traceback


def test_render_mode_rgb_array_works_with_gymnasiums_record_video(corpus, tmp_path):
    import cv2
    import gymnasium as gym
    from gymnasium.wrappers import RecordVideo

    import haru_sim

    gym.register_envs(haru_sim)
    env = gym.make("haru_sim/Mediation-v0", preset="default", corpus=str(corpus["root"]),
                   annotations=str(corpus["annotations"]), episode_seconds=2.0,
                   render_mode="rgb_array", render_width=160, render_height=96)
    assert env.metadata["render_fps"] == 20
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda i: True, disable_logger=True)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps, done = steps + 1, terminated or truncated
    env.close()
    files = list(tmp_path.glob("*.mp4"))
    assert len(files) == 1
    cap = cv2.VideoCapture(str(files[0]))
    frames = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames += 1
    # RecordVideo records the frame after reset and one per step (2 s at 20 Hz = 40 steps).
    assert steps == 40
    assert steps <= frames <= steps + 1, frames


def test_closed_loop_record_and_audio_follow_the_simulated_conversation(corpus, tmp_path):
    """Closed loop: the record shows the simulated conversation and the clock map, its
    verdicts are the scorer's, and the sound is the re-timed recording plus the robot."""
    import wave

    from haru_sim.video.episode import _write_closed_loop_audio

    spec = EpisodeSpec(agent="prompter", dialogue_id=corpus["ids"][0], corpus=str(corpus["root"]),
                       seed=0, env_overrides={**_overrides(corpus), "episode_seconds": 12.0,
                                              "response": "closed_loop"})
    ep = AgentEpisode(spec, start_s=0.0, agent=Prompter())
    try:
        scores = ep.finish()
        record, task = ep.record, ep.env.unwrapped.task
        assert record.closed_loop is not None and task.conversation is not None
        np.testing.assert_array_equal(record.va, task.timeline().va)  # the simulated one
        assert record.held_spans() == [(s.t0, s.t1) for s in task.conversation.spans
                                       if s.kind == "hold"] and record.held_spans()
        verdicts = record.verdicts()
        assert verdicts.count("inappropriate") == scores["inappropriate"]
        assert verdicts.count("appropriate") == scores["appropriate"]
        mine = score_episode(record.timeline(), record.scoring).as_dict()
        mine.pop("head_travel_per_min")  # the record does not keep the head's travel
        assert mine == {k: v for k, v in scores.items() if k != "head_travel_per_min"}
        wav = tmp_path / "a.wav"
        assert _write_closed_loop_audio(ep, wav, record.duration)
        with wave.open(str(wav)) as w:
            rate = w.getframerate()
            pcm = np.frombuffer(w.readframes(w.getnframes()), np.int16).reshape(-1, 2)
        assert len(pcm) == int(round(record.duration * rate))
        conv = task.conversation
        for s in conv.spans:  # held spans: only the robot can be heard
            if s.kind == "hold" and s.t1 - s.t0 > 0.1:
                quiet = [iv for iv in task.interventions
                         if not (iv.start < s.t1 and iv.start + 1.0 > s.t0)]
                if len(quiet) == len(task.interventions):
                    assert np.abs(pcm[int(s.t0 * rate):int(s.t1 * rate)]).max() == 0
        first = task.interventions[0]
        voice = pcm[int(first.start * rate):int((first.start + 1.0) * rate)]
        assert np.abs(voice).max() > 300  # the robot's prompt is in the sound
    finally:
        ep.close()
