"""Render an episode of an agent on a dialogue as a video, with the dialogue's sound.

Every frame is a panel per agent: the scene camera with the robot's eye camera inset at the
top centre (:func:`haru_sim.robot.composite.scene_with_eye_inset`) and the timeline strip
underneath (:mod:`haru_sim.video.timeline`). With several agents (``--compare``), their panels
stand side by side, each from its own environment on the same dialogue window and seed.

Clocks: the environment steps at its control rate (20 Hz by default) and the video runs at its
own (25 fps). The frame at video time ``t`` shows the environment as it is after the latest
control step that has ended by ``t``, i.e. after ``floor(t * control_hz)`` steps; a step's
physics is never split. ``seconds * fps`` frames are written (the window length; the last
frame is at ``(frames - 1) / fps``), and the episode is then stepped to its end for the scores.

Memory: frames go to the encoder as they are drawn; only the per-step timeline record
(a few numbers per control step) and the audio chunk being copied are held. The episode's
audio window is copied to a temporary WAV in 10 s chunks and muxed in when the video closes
(speaker A on the left channel, B on the right).

Closed loop (the people respond to the robot), the sound is the episode's: the recording
re-timed by the clock map (held spans silent, skipped recording cut) with the robot's spoken
prompts (espeak-ng, :mod:`haru_sim.env.robot_voice`) on both channels at full level, written
once the first agent's episode has ended (the clock map is known only then; the episode's
audio is then held in memory).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.env.task import window_truth
from haru_sim.errors import ConfigError
from haru_sim.evaluation.runner import EpisodeRunner, Step
from haru_sim.evaluation.spec import EpisodeSpec, ResolvedSpec
from haru_sim.mediation.contract import NO_INTERVENTION, addressee_of
from haru_sim.mediation.scoring import Intervention
from haru_sim.policies.base import Policy
from haru_sim.robot.composite import scene_with_eye_inset
from haru_sim.video.encoder import VideoWriter, check_video_path, write_wav
from haru_sim.video.timeline import EpisodeRecord, StripRenderer

_AUDIO_CHUNK_S = 10.0
_INSET_FRACTION = 0.2  # smaller than the default 0.25: the strip leaves a wide, low scene


def strip_height(height: int) -> int:
    """Pixels of the timeline strip in a panel ``height`` tall (even, at least 72)."""
    return max(72, int(height * 0.3)) // 2 * 2


def eye_inset_box(width: int, height: int) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)`` of the eye camera inset inside a panel (the layout of
    ``scene_with_eye_inset``, which draws it, at this module's ``inset_fraction``)."""
    iw = max(8, int(width * _INSET_FRACTION)) // 2 * 2
    ih = max(6, iw * 3 // 4) // 2 * 2
    x0 = (width - iw) // 2
    return x0, 2, x0 + iw, 2 + ih


@dataclass
class VideoResult:
    """What :func:`render_video` wrote: the file, its frames, and each agent's scores."""

    path: Path
    frames: int
    fps: float
    size: tuple[int, int]
    duration_s: float
    has_audio: bool
    records: list[EpisodeRecord] = field(repr=False, default_factory=list)
    scores: dict[str, dict[str, Any]] = field(default_factory=dict)


class AgentEpisode:
    """One agent stepping through one dialogue window, recording an :class:`EpisodeRecord`.

    ``agent`` is None (the spec's agent preset) or a ready
    :class:`~haru_sim.policies.base.Policy` (run with the environment as ``spec`` gives it).
    The episode is an :class:`~haru_sim.evaluation.runner.EpisodeRunner`, the evaluation's
    own loop, so a video's scores are the evaluation's for the same spec.
    """

    def __init__(self, spec: EpisodeSpec | ResolvedSpec, *, start_s: float | None = None,
                 agent: Policy | None = None):
        self.runner = EpisodeRunner(spec, policy=agent, start_s=start_s)
        self.spec, self.name = self.runner.spec, self.runner.name
        self._renderer = None
        try:
            episode = self.runner.episode
            self.start_s = float(episode.start_s)
            rate = self.runner.control_hz
            scoring = _scoring_config(self.runner.env)
            # The window's voice activity at the control rate, as the env derives it at reset
            # (the strip shows what is ahead of the playhead, so it is needed before stepping).
            truth = window_truth(episode, int(round(episode.duration_s * rate)), rate, scoring)
            self.record = EpisodeRecord(truth.va.astype(np.float32), rate, start_s=self.start_s,
                                        scoring=scoring, history=truth.history,
                                        label=f"{self.name} on {self.spec.dialogue_id}")
        except BaseException:
            self.runner.close()
            raise
        self._result: dict[str, Any] | None = None

    @property
    def env(self):
        return self.runner.env

    @property
    def dialogue(self):
        return self.runner.episode.dialogue

    @property
    def rate(self) -> float:
        return self.record.rate

    @property
    def steps(self) -> int:
        return self.record.steps

    @property
    def done(self) -> bool:
        return self.runner.done

    def _record_step(self, step: Step) -> None:
        iv = None
        if int(step.action[1]) != NO_INTERVENTION and not step.info.get("intervention_ignored"):
            iv = Intervention(start=step.index / self.rate,
                              addressee=addressee_of(int(step.action[1])))
        self.record.record(step.index, np.asarray(step.observation["vap"], np.float32),
                           int(step.info["looked_at"]), iv)
        task = self.runner.env.unwrapped.task
        if task.conversation is not None:  # closed loop: the simulated conversation so far
            self.record.follow(task.timeline())

    def step(self) -> None:
        """One control step: the policy acts on the current observation, the env advances."""
        self._record_step(self.runner.step())

    def advance_to(self, t: float) -> None:
        """Step until the latest control step that has ended by episode time ``t``."""
        target = min(self.record.n, int(np.floor(t * self.rate + 1e-9)))
        while self.steps < target and not self.done:
            self.step()

    def finish(self) -> dict[str, Any]:
        """Step to the end of the window; the episode's scores."""
        if self._result is None:
            self._result = self.runner.run(self._record_step)
        return self._result["scores"]

    def panel(self, width: int, height: int, strip: StripRenderer, t: float) -> np.ndarray:
        """The scene with the eye inset and a caption, and the strip under it."""
        if self._renderer is None:
            from haru_sim.robot.render import SceneRenderer

            self._renderer = SceneRenderer(_scene(self.runner.env))
        scene_h = height - strip.height
        looked = self.record.gaze[self.steps - 1] if self.steps else -1
        who = {0: "A", 1: "B"}.get(int(looked), "nobody")
        label = f"{self.name}  {self.start_s + t:6.1f} s  gaze: {who}"
        speaking = [iv for iv in self.record.interventions
                    if iv.start <= t < iv.start + self.record.scoring.intervention_s]
        if speaking:
            label += f"  speaking to {'AB'[speaking[-1].addressee]}"
        frame = np.empty((height, width, 3), np.uint8)
        frame[:scene_h] = scene_with_eye_inset(self._renderer, width=width, height=scene_h,
                                               inset_fraction=_INSET_FRACTION, label=label)
        strip.draw(frame[scene_h:], self.record, t)
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.runner.close()


# The two things a video needs beyond the Gymnasium API and ``env.episode``: the scorer's
# settings (for the strip's verdict colours) and the MuJoCo scene (to draw it).
def _scoring_config(env):
    return env.unwrapped.scoring_config


def _scene(env):
    return env.unwrapped.physics.scene


def _save_png(frame: np.ndarray, path: str | Path) -> None:
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), frame[:, :, ::-1]):  # RGB -> OpenCV's BGR
        raise ConfigError(f"{path}: could not write the PNG")


def _window_overrides(overrides: dict[str, Any] | None, seconds: float | None) -> dict[str, Any]:
    """The env overrides with the window length: None keeps the preset's ``episode_seconds``,
    0 means the whole dialogue."""
    out = dict(overrides or {})
    if seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
        raise ConfigError(f"seconds must be a non-negative number (0: the whole dialogue), got "
                          f"{seconds!r}", field="seconds")
    if seconds is not None:
        out["episode_seconds"] = None if seconds <= 0 else float(seconds)
    return out


def _write_audio_window(episode: AgentEpisode, path: Path, seconds: float) -> bool:
    """Copy the episode's audio window to a WAV in chunks; False when the dialogue has none."""
    audio = getattr(episode.dialogue, "audio", None)
    if audio is None:
        return False
    start = episode.start_s

    def chunks():
        t = 0.0
        while t < seconds - 1e-9:
            end = min(seconds, t + _AUDIO_CHUNK_S)
            yield audio.read(start + t, start + end)
            t = end

    write_wav(path, chunks(), int(getattr(audio, "sample_rate", 16000)))
    return True


def _write_closed_loop_audio(episode: AgentEpisode, path: Path, seconds: float) -> bool:
    """Closed loop: the first agent's episode audio (re-timed recording plus the robot's
    voice, :func:`haru_sim.env.robot_voice.episode_audio`); False when there is none."""
    from haru_sim.dialogue.model import AUDIO_RATE
    from haru_sim.env.robot_voice import episode_audio, mix_robot

    task = episode.env.unwrapped.task
    audio = getattr(episode.dialogue, "audio", None)
    if task.conversation is None or audio is None:
        return False
    if int(getattr(audio, "sample_rate", AUDIO_RATE)) != AUDIO_RATE:
        raise ConfigError(f"closed-loop video audio needs {AUDIO_RATE} Hz recordings; "
                          f"{episode.dialogue.id} has {audio.sample_rate} Hz")
    conv, length = task.conversation, task.scoring.intervention_s
    utterances = [(iv.start, length, iv.addressee) for iv in task.interventions]
    people, robot = episode_audio(audio.read, conv.spans, utterances, seconds,
                                  conv.recording_end_s)
    write_wav(path, [mix_robot(people, robot, 0.0)], AUDIO_RATE)
    return True


def render_video(
    agents: Sequence[str | Policy],
    dialogue_id: str,
    out: str | Path,
    *,
    preset: str = "default",
    corpus: str | None = None,
    split: str = "test",
    seconds: float | None = 30.0,
    start_s: float | None = 0.0,
    seed: int = 0,
    width: int = 640,
    height: int = 360,
    fps: float = 25.0,
    overrides: dict[str, Any] | None = None,
    audio: bool = True,
    window_s: float = 16.0,
    progress: bool = True,
    still: tuple[float, str | Path] | None = None,
    on_frame: Callable[[int], None] | None = None,
) -> VideoResult:
    """Render ``agents`` (one, or several side by side) on ``dialogue_id`` to ``out``.

    ``width`` x ``height`` is one agent's panel; the video is ``len(agents) * width`` wide.
    ``seconds`` is the window length (None: the preset's ``episode_seconds``; 0: the whole
    dialogue), ``start_s`` its start in the recording (None: drawn by the env from the seed).
    ``still=(t, png)`` also saves the frame at episode time ``t`` as a lossless PNG. ``.mp4`` gives H.264 with
    AAC audio, ``.webm`` VP9 with Opus.
    """
    if not agents:
        raise ConfigError("render_video needs at least one agent")
    check_video_path(out)
    if not (math.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps must be a positive number, got {fps!r}", field="fps")
    if not (math.isfinite(window_s) and window_s > 0):
        raise ConfigError(f"window_s must be a positive number of seconds, got {window_s!r}",
                          field="window_s")
    if width <= 0 or height <= 0 or width % 2 or height % 2:
        raise ConfigError(f"panel size must be positive and even, got {width}x{height}",
                          field="size")
    if height - strip_height(height) < 48:
        raise ConfigError(f"height {height} leaves no room for the scene above the timeline; "
                          "use at least 128", field="size")
    env_over = _window_overrides(overrides, seconds)
    episodes: list[AgentEpisode] = []
    try:
        for a in agents:
            name = a if isinstance(a, str) else getattr(a, "name", "policy")
            spec = EpisodeSpec(agent=name, dialogue_id=dialogue_id, seed=seed, preset=preset,
                               corpus=corpus, split=split, env_overrides=env_over)
            episodes.append(AgentEpisode(spec, start_s=start_s,
                                         agent=None if isinstance(a, str) else a))
        first = episodes[0]
        length = first.record.duration
        n_frames = int(np.floor(length * fps + 1e-9))
        if still is not None and not 0.0 <= still[0] <= (n_frames - 1) / fps + 1e-9:
            raise ConfigError(f"still at {still[0]} s is outside the video, whose frames are at "
                              f"0 .. {(n_frames - 1) / fps:.2f} s", field="still")
        strip = StripRenderer(width, strip_height(height), window_s=window_s)
        size = (width * len(episodes), height)
        still_frame = -1 if still is None else min(n_frames - 1, int(round(still[0] * fps)))
        with tempfile.TemporaryDirectory(prefix="haru_video_") as tmp:
            wav = Path(tmp) / "audio.wav"
            has_audio = audio and _write_audio_window(first, wav, length)
            frames = range(n_frames)
            if progress:
                from tqdm import tqdm

                frames = tqdm(frames, desc=f"video {Path(out).name}", unit="frame")
            with VideoWriter(out, fps=fps, size=size, audio=wav if has_audio else None) as w:
                for j in frames:
                    t = j / fps
                    panels = []
                    for ep in episodes:
                        ep.advance_to(t)
                        panels.append(ep.panel(width, height, strip, t))
                    frame = panels[0] if len(panels) == 1 else np.concatenate(panels, axis=1)
                    w.write(frame)
                    if still is not None and j == still_frame:
                        _save_png(frame, still[1])
                    if on_frame is not None:
                        on_frame(j)
                if has_audio and first.env.unwrapped.task.conversation is not None:
                    first.finish()  # the clock map is complete: the closed-loop sound
                    _write_closed_loop_audio(first, wav, length)
            written = w.frames
        scores = {}
        for ep in episodes:
            key = ep.name if ep.name not in scores else f"{ep.name}#{len(scores)}"
            scores[key] = ep.finish()
        return VideoResult(path=Path(out), frames=written, fps=fps, size=size,
                           duration_s=written / fps, has_audio=has_audio,
                           records=[ep.record for ep in episodes], scores=scores)
    finally:
        for ep in episodes:
            ep.close()


def run_record(agent: str | Policy, dialogue_id: str, *, preset: str = "default",
               corpus: str | None = None, split: str = "test", seconds: float | None = None,
               start_s: float | None = 0.0, seed: int = 0,
               overrides: dict[str, Any] | None = None) -> tuple[EpisodeRecord, dict[str, Any]]:
    """Run one episode without rendering; its record (for
    :func:`haru_sim.video.timeline.plot_timeline`) and scores. ``seconds`` as in
    :func:`render_video`."""
    name = agent if isinstance(agent, str) else getattr(agent, "name", "policy")
    spec = EpisodeSpec(agent=name, dialogue_id=dialogue_id, seed=seed, preset=preset,
                       corpus=corpus, split=split,
                       env_overrides=_window_overrides(overrides, seconds))
    ep = AgentEpisode(spec, start_s=start_s, agent=None if isinstance(agent, str) else agent)
    try:
        scores = ep.finish()
        return ep.record, scores
    finally:
        ep.close()
