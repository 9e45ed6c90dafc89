"""The task of ``haru_sim/Mediation-v0``: what the robot perceives, is rewarded for and is scored
on, given what its body sensed (dm_control's "Task"; no MuJoCo here).

Per episode :class:`MediationTask` holds

- the **ground truth**, one :class:`~haru_sim.mediation.scoring.GroundTruth` (what the people
  did in the window at the control rate: voice activity, onsets, floor, expected gaze,
  opportunities); the reward, the judge and the scorer read the conversation through it and
  nothing else;
- the **perception** (:mod:`haru_sim.env.perception`) and the causal **interaction
  statistics** of what it perceives (:mod:`haru_sim.env.interaction`);
- the robot's **interventions**, each judged by
  :class:`~haru_sim.mediation.scoring.InterventionJudge` (the scorer's judge) as soon as its
  outcome is known;
- the **reward terms** (contract ``REWARD_TERMS``), the **observation** assembled by name
  through :mod:`haru_sim.mediation.contract`, and the episode's **scores**.

Each control step the environment calls :meth:`MediationTask.begin_step` with the commanded
gaze target and intervention (before the physics moves), then :meth:`MediationTask.end_step`
with what the physics sensed at the end of the period (:class:`Sensed`), then
:meth:`MediationTask.observation`.

**Open loop** (``response: open_loop``) one clock runs: step ``k`` covers ``[k dt, (k + 1) dt)``
of the window, and frame ``k`` of the ground truth is that step.

**Closed loop** (``response: closed_loop``, the default) the people respond to the robot
(:mod:`haru_sim.env.response`): at reset a
:class:`~haru_sim.env.response.ClosedLoopConversation` is built from the dialogue's
voice-activity segments, and each step an accepted intervention is told to it
(``robot_says``) before it advances to the end of the step. Two clocks run, episode time and
recording time; the ground truth given to :meth:`MediationTask.reset` is then the
**recording's**, from the window start to the dialogue's end (so that skips ahead stay
covered). What reads what:

- the **scores** read the simulated conversation (its voice activity, frames at least half
  active) and judge interventions with the responses and the recording at their mapped time
  (:func:`haru_sim.mediation.scoring.judge_intervention`): exact;
- the per-step **gaze reward** reads the recording's expected gaze at the recording time the
  step starts at: an approximation, since the expected gaze also depends on who speaks next,
  which in closed loop is not known yet (the scores use the simulated conversation);
- **perception** rows (precomputed, va_only, calibrated) and the interaction statistics over
  them are read at the mapped recording frame (see :class:`MediationTask`); the oracle and
  live perception compute theirs in episode time from the simulated conversation.

**Privileged look-ahead** (:class:`Lookahead`, ``MediationTask.lookahead``; the environment's
reset info carries it as ``info["lookahead"]``): for reference policies that may read the
answers (the ceiling), what the scorer will read if the robot says nothing more, and the
judge's verdict on a prompt started now. Nothing is computed unless a policy asks, so ordinary
steps cost nothing.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from haru_sim.dialogue.model import segments_to_frames
from haru_sim.env.config import EnvConfig
from haru_sim.env.interaction import (
    InteractionConfig,
    InteractionTracker,
    history_frames,
    interaction_stats,
)
from haru_sim.env.perception import Episode, Perception, future_without_robot
from haru_sim.env.response import ClosedLoopConversation
from haru_sim.env.reward import EpisodeReward
from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import (
    GAZE_TARGETS,
    INTERACTION_BLOCK,
    NEUTRAL_STATS,
    OBS_BLOCKS,
    REWARD_TERMS,
    ROBOT_BLOCK,
    SINCE_CLIP_S,
    addressee_of,
)
from haru_sim.mediation.scoring import (
    APPROPRIATE,
    ClosedLoopRecord,
    EpisodeScores,
    EpisodeTimeline,
    GroundTruth,
    Intervention,
    InterventionJudge,
    ScoringConfig,
    Verdict,
    judge_intervention,
    score_episode,
)

# Where the task writes inside the blocks (by name, once).
_N_INTERACTION, _N_ROBOT = len(INTERACTION_BLOCK), len(ROBOT_BLOCK)
_N_STATS = len(NEUTRAL_STATS)
_STATS_HIGH = INTERACTION_BLOCK.high_array()[:_N_STATS]
_SINCE = INTERACTION_BLOCK.index("seconds_since_last_intervention")
_ROBOT_SPEAKING = INTERACTION_BLOCK.index("robot_speaking")
_GAZE_ON = ROBOT_BLOCK.slice("gaze_on")
_TARGET_COLUMNS = [ROBOT_BLOCK.index(f"gaze_target_{t}") for t in GAZE_TARGETS]
#: The robot block's joint columns (joint names), in block order: what ``Sensed.joints`` holds.
OBSERVED_JOINTS: tuple[str, ...] = tuple(
    c for c in ROBOT_BLOCK.columns if not c.startswith(("gaze_on_", "gaze_target_")))
_JOINT_COLUMNS = slice(ROBOT_BLOCK.index(OBSERVED_JOINTS[0]),
                       ROBOT_BLOCK.index(OBSERVED_JOINTS[-1]) + 1)
if ROBOT_BLOCK.columns[_JOINT_COLUMNS] != OBSERVED_JOINTS:  # one slice writes them all
    raise ImportError(f"the robot block's joint columns {OBSERVED_JOINTS} are not adjacent")


def clip_stats(stats: np.ndarray) -> np.ndarray:
    """Interaction statistics clipped to the observation bounds."""
    return np.minimum(stats, _STATS_HIGH)


@dataclass(slots=True)
class Sensed:
    """What the robot's body sensed at the end of a control step (or at reset).

    Attributes:
        looked_at: whom the gaze ray is on: -1 nobody, 0 = A, 1 = B.
        faces_in_view: whether face A / face B is inside the eye camera's view.
        head_travel: radians the head's hinge joints travelled during the step.
        joints: the :data:`OBSERVED_JOINTS`, each over its largest absolute range, in [-1, 1].
    """

    looked_at: int
    faces_in_view: tuple[bool, bool]
    head_travel: float = 0.0
    joints: np.ndarray = field(default_factory=lambda: np.zeros(len(OBSERVED_JOINTS)))


def window_truth(episode: Episode, n_steps: int, control_hz: float,
                 scoring: ScoringConfig) -> GroundTruth:
    """The ground truth of a replayed window: its voice activity at the control rate, padded
    with silence to ``n_steps`` frames."""
    d = episode.dialogue
    va = d.window(episode.start_s, episode.start_s + episode.duration_s).va_frames(control_hz)
    out = np.zeros((n_steps, 2), np.float32)
    out[:min(n_steps, len(va))] = va[:n_steps]
    return GroundTruth(out, control_hz, scoring, history=history_va(episode, control_hz))


def recording_truth(episode: Episode, n_steps: int, control_hz: float,
                    scoring: ScoringConfig) -> GroundTruth:
    """Closed loop: the ground truth of the recording from the window start to the dialogue's
    end (skips jump ahead of the window), then ``n_steps`` frames of silence: recording time
    never runs further than that in ``n_steps`` steps."""
    d = episode.dialogue
    va = d.window(episode.start_s, d.duration).va_frames(control_hz)
    m = len(va) + n_steps
    out = np.zeros((m, 2), np.float32)
    out[:len(va)] = va[:m]
    return GroundTruth(out, control_hz, scoring, history=history_va(episode, control_hz))


def history_va(episode: Episode, control_hz: float) -> np.ndarray:
    """The recording's voice activity before the window (the scorer's speech so far)."""
    return episode.dialogue.window(0.0, episode.start_s).va_frames(control_hz)


class Lookahead:
    """Privileged, read-only view of the episode ahead, for reference policies (the ceiling):
    what the scorer and the judge will read, computed on request from the task's own state.

    - :meth:`truth`: the :class:`~haru_sim.mediation.scoring.GroundTruth` the scorer's gaze
      metrics will read (the episode's frames, with the speech before the window), if the robot
      starts no further utterance from now on. Open loop it is the window's (the robot changes
      nothing). Closed loop it is the simulated conversation's: what happened so far, then the
      response rules run on (:func:`haru_sim.env.perception.future_without_robot`, the
      machinery the closed-loop oracle perception reads, with a copy of the conversation's
      random generator). It is recomputed after each new intervention and otherwise cached.
    - :meth:`prompt_verdict`: the judge's verdict
      (:func:`~haru_sim.mediation.scoring.judge_intervention`) on a prompt to ``addressee``
      started at the coming step. Closed loop the prompt is tried on a copy of the
      conversation, run on until its consequences are logged (its utterance, the longest
      response gap, a step), so barge-ins, collisions and pre-emptions are those the episode
      would see; ``covers`` says whether its opportunity is not yet covered.

    Exact for every perception but ``live``: only live perception draws from the episode's
    random generator during the episode, so with it a copy's response gaps can differ from the
    ones the conversation will draw (the verdicts do not depend on them).
    """

    def __init__(self, task: MediationTask):
        self._task: MediationTask | None = task
        self._cache: tuple[int, GroundTruth] | None = None

    def reset(self) -> None:
        self._cache = None

    # A look-ahead reads the live task, so it does not cross a process boundary: pickled (as
    # Gymnasium's AsyncVectorEnv and SB3's SubprocVecEnv do with every info) it arrives
    # detached, and reading it there raises instead of answering about a copy of the episode.
    def __getstate__(self) -> dict:
        return {"_task": None, "_cache": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    def _live_task(self) -> MediationTask:
        if self._task is None:
            raise ConfigError("this look-ahead was pickled (sent to another process, e.g. by an "
                              "AsyncVectorEnv) and is detached from its episode: read "
                              "info['lookahead'] in the process that runs the environment")
        return self._task

    @property
    def step(self) -> int:
        """The coming control step (a frame of :meth:`truth`)."""
        return self._live_task().step_index

    @property
    def recording_s(self) -> float:
        """Where the recording is at the coming step, seconds since the window start (the
        time base of the reset info's ``truth`` and its opportunities)."""
        task = self._live_task()
        return task.recording_time - task.episode.start_s

    def truth(self) -> GroundTruth:
        """The scorer's ground truth of the episode if the robot says nothing more (class doc)."""
        task = self._live_task()
        conv = task.conversation
        if conv is None:
            return task.truth
        made = len(task.interventions)
        if self._cache is not None and self._cache[0] == made:
            return self._cache[1]
        rate, n = task.truth.frame_rate, task.n
        segs = future_without_robot(conv, n / rate)
        va = np.stack([segments_to_frames(s, n, rate) for s in segs], axis=1)
        truth = GroundTruth(va, rate, task.scoring, history=task.truth.history)
        self._cache = (made, truth)
        return truth

    def prompt_verdict(self, addressee: int) -> Verdict | None:
        """The verdict on a prompt to ``addressee`` (0 = A, 1 = B) started at the coming step;
        None when it would be ignored (the robot still speaks) or the episode has ended."""
        import copy

        task = self._live_task()
        if task.episode is None or task.done or task.robot_speaking():
            return None
        t0, conv = task.time, task.conversation
        if conv is None:
            verdict = judge_intervention(Intervention(t0, int(addressee)), task.truth)
        else:
            iv = Intervention(t0, int(addressee), recording_s=conv.r - task.episode.start_s)
            sim = copy.deepcopy(conv)
            sim.robot_says(task.scoring.intervention_s, int(addressee))
            sim.advance(t0 + task.scoring.intervention_s + sim.config.gap_max_s + task.dt)
            verdict = judge_intervention(iv, task.truth, events=sim.events)
        if verdict is not None and verdict.outcome == APPROPRIATE:
            verdict = replace(verdict, covers=verdict.opportunity not in task.judge.covered)
        return verdict


@dataclass(slots=True)
class StepOutcome:
    """The task's part of one ``env.step``: reward terms, whether the window ended, info."""

    terms: dict[str, float]
    truncated: bool
    info: dict[str, Any]

    @property
    def reward(self) -> float:
        return float(sum(self.terms.values()))


class MediationTask:
    """Ground truth, perception, interaction statistics, interventions, reward, observation and
    scoring of one episode at a time (see the module docstring). Imports no MuJoCo: the
    reward and the judge can be driven from hand-made timelines and :class:`Sensed` values.

    Closed loop, the perception is reset on the recording from the window start to the
    dialogue's end and the row observed after perception frame ``j`` (episode time) is the
    row of the recording frame at the mapped recording time of ``j``. This approximates what a
    model would output on the simulated conversation: during a hold the row of the moment
    before the held onset repeats (the recording there is a mutual silence, as the simulated
    conversation is), after a skip the rows continue from the recording's state after it
    (their history, and the latency FIFO, are the recording's, not the simulated one's). The
    oracle is handed the conversation (``Perception.follow``) and reads the simulated future
    assuming the robot says nothing more (``haru_sim.env.perception.OraclePerception``). The
    interaction statistics are computed causally over the rows as observed.
    """

    def __init__(self, config: EnvConfig, perception: Perception,
                 scoring: ScoringConfig | None = None):
        self.config = config
        self.scoring = scoring or config.scoring_config()
        self.perception = perception
        self.dt = config.dt
        self.episode: Episode | None = None
        self.truth: GroundTruth | None = None
        #: Privileged view of the episode ahead (reference policies only; see Lookahead).
        self.lookahead = Lookahead(self)

    # -- an episode ------------------------------------------------------------------------------
    def reset(self, episode: Episode, truth: GroundTruth, rng: np.random.Generator,
              sensed: Sensed, *, gaze_target: int = GAZE_TARGETS.index("group"),
              n_steps: int | None = None) -> None:
        """Start ``episode`` (``n_steps`` control steps, default ``truth.n``) with the robot as
        ``sensed``. Closed loop, ``truth`` is the recording's (:func:`recording_truth`)."""
        self.episode, self.truth = episode, truth
        self.n = truth.n if n_steps is None else int(n_steps)
        self.conversation: ClosedLoopConversation | None = None
        if self.config.closed_loop:
            d = episode.dialogue
            self.conversation = ClosedLoopConversation(
                d.va, start_s=episode.start_s, recording_end_s=d.duration,
                config=self.config.response_config(), rng=rng)
        conv = self.conversation
        self.judge = InterventionJudge(truth, None if conv is None else conv.events)
        self.reward = EpisodeReward.of_config(self.config, truth, self.n)  # env/reward.py
        self._step_r = episode.start_s  # recording time at the current step's start
        self._step_held = False
        p = self.perception
        seen = episode if conv is None else Episode(episode.dialogue, episode.start_s,
                                                    truth.n * self.dt)
        p.reset(seen, rng)
        if conv is not None:
            p.follow(conv)  # the oracle reads the simulated future (env/perception.py)
        if conv is not None and not p.offline:  # live: it hears the simulated conversation
            p.clock = lambda t: (lambda r, held: (r - episode.start_s, held))(*conv.clock_at(t))
            p.robot_audio = self._robot_voice
        hz = p.frame_hz
        # Python ints: every step does scalar arithmetic with them (numpy scalars cost more).
        self._frames_done = np.floor((np.arange(self.n + 1) * self.dt) * hz
                                     + 1e-9).astype(np.int64).tolist()
        icfg = InteractionConfig(frame_rate=hz)
        past = history_frames(episode.dialogue, episode.start_s, hz)  # speech before the window
        if p.offline and conv is None:
            self._stats = clip_stats(interaction_stats(p.rows[:, :2], icfg, history=past))
            self._tracker = None
        else:
            self._stats = np.zeros((p.n_frames(episode), _N_STATS), np.float32)
            self._tracker = InteractionTracker(icfg)
            self._tracker.prime(past)
            self._tracked = 0
            # Closed loop, offline rows: each row's perceived activity as ints, once (two flat
            # lists: a list per row would wake the garbage collector, which then walks the heap).
            self._active = (None if p.offline is False else
                            tuple((p.rows[:, k] >= 0.5).astype(np.int64).tolist() for k in (0, 1)))
        self._last_row = (-1, 0)  # (episode frame, row) last mapped
        self.step_index = 0
        self.interventions: list[Intervention] = []
        self._pending: list[Intervention] = []
        self._speaking_until = -math.inf
        self._gaze = np.full(self.n, -1, np.int8)
        self._head_travel = 0.0
        self._target = gaze_target
        self._sensed = sensed
        self._terms = dict.fromkeys(REWARD_TERMS, 0.0)
        self._ignored = False
        self.lookahead.reset()

    @property
    def time(self) -> float:
        """Seconds since the window start."""
        return self.step_index * self.dt

    @property
    def done(self) -> bool:
        return self.step_index >= self.n

    def robot_speaking(self) -> bool:
        return self.time < self._speaking_until - 1e-9

    @property
    def recording_time(self) -> float:
        """Where the recording is now (seconds since the dialogue's start)."""
        if self.conversation is not None:
            return self.conversation.r
        return self.episode.start_s + self.time

    def people_step(self) -> tuple[int, bool]:
        """The recording step whose pose the people show in the current step, and whether
        they are held (silent, mouths closed)."""
        return (int(round((self._step_r - self.episode.start_s) / self.dt)), self._step_held)

    def _robot_voice(self, first: int, stop: int) -> np.ndarray:
        """The robot's voice in episode samples ``[first, stop)`` at 16 kHz as the people's
        microphones hear it (``robot_self_noise_db`` below its level): live perception's
        robot self-noise."""
        from haru_sim.dialogue.model import AUDIO_RATE
        from haru_sim.env.robot_voice import robot_utterance

        out = np.zeros(stop - first, np.float32)
        length = self.scoring.intervention_s
        for iv in reversed(self.interventions):
            s0 = int(round(iv.start * AUDIO_RATE))
            if s0 >= stop:
                continue
            voice = robot_utterance(iv.addressee, length)
            if s0 + len(voice) <= first:
                break  # earlier ones ended before too
            a, b = max(first, s0), min(stop, s0 + len(voice))
            out[a - first:b - first] += voice[a - s0:b - s0]
        return out * np.float32(10.0 ** (self.config.robot_self_noise_db / 20.0))

    def _row(self, frame: int) -> int:
        """The perception row shown for episode perception frame ``frame`` (closed loop with
        offline perception: the recording frame at its mapped recording time; live perception
        computes its rows in episode order)."""
        if self.conversation is None or not self.perception.offline:
            return frame
        if self._last_row[0] == frame:  # the tracker has just mapped it
            return self._last_row[1]
        return self._rows(frame, frame + 1)[0]

    def _rows(self, first: int, stop: int) -> list[int]:
        """:meth:`_row` of the frames ``first .. stop - 1`` (closed loop)."""
        hz, r0 = self.perception.frame_hz, self.episode.start_s
        last = len(self.perception.rows) - 1
        conv = self.conversation
        span = conv.spans[-1] if conv.spans else None
        if (span is not None and span.t0 <= first / hz and stop / hz <= span.t1 + 1e-9
                and (stop - 1) / hz < conv.t - 1e-9):  # the usual case: one span, no jump
            if span.kind == "hold":
                i = min(max(int(math.floor((span.r0 - r0) * hz + 1e-6)), 0), last)
                return [i] * (stop - first)
            shift = int(math.floor((span.r0 - span.t0 - r0) * hz + 1e-6))  # whole frames
            if first + shift >= 0 and stop - 1 + shift <= last:
                return list(range(first + shift, stop + shift))
            return [min(max(j + shift, 0), last) for j in range(first, stop)]
        at = conv.recording_time
        return [min(max(int(math.floor((at(j / hz) - r0) * hz + 1e-6)), 0), last)
                for j in range(first, stop)]

    # -- a step ----------------------------------------------------------------------------------
    def begin_step(self, gaze_target: int, intervention: int) -> bool:
        """The action of the coming step: the commanded gaze target (-1 in joint mode) and the
        intervention (contract encoding: 0 none, 1 address A, 2 address B). Returns whether an
        intervention was ignored because the robot is still speaking."""
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        if self.done:
            raise RuntimeError("the episode has ended (truncated): call reset()")
        self._terms = terms = dict.fromkeys(REWARD_TERMS, 0.0)
        self._target = gaze_target
        self._ignored = False
        conv = self.conversation
        if conv is not None:
            self._step_r, self._step_held = conv.r, conv.holding
        ignored = self._intervene(intervention, terms)
        if conv is not None:  # the people respond; the step's end is now known
            conv.advance((self.step_index + 1) * self.dt)
        return ignored

    def _intervene(self, intervention: int, terms: dict[str, float]) -> bool:
        if not intervention:
            return False
        t0 = self.time
        if t0 < self._speaking_until - 1e-9:
            self._ignored = True
            return True
        conv = self.conversation
        addressee = addressee_of(intervention)
        iv = Intervention(start=t0, addressee=addressee,
                          recording_s=None if conv is None else conv.r - self.episode.start_s)
        self.interventions.append(iv)
        self._speaking_until = t0 + self.scoring.intervention_s
        if conv is not None:
            conv.robot_says(self.scoring.intervention_s, addressee)
        # The frames up to this step's are known: speech at the start is judged at once.
        verdict = self.judge.judge(iv, known_frames=self.step_index + 1)
        if verdict is None:
            self._pending.append(iv)  # known when its intervention_s has passed
        else:
            self._reward(verdict, terms)
        return False

    def end_step(self, sensed: Sensed) -> StepOutcome:
        """What the physics sensed at the end of the step: perception, statistics, reward."""
        k, terms = self.step_index, self._terms
        self._sensed = sensed
        gaze = sensed.looked_at
        self._gaze[k] = gaze
        self._head_travel += sensed.head_travel
        self.step_index = k + 1
        self.perceive(sensed.faces_in_view)
        self.reward.step(terms, self.reward_frame(k), gaze, sensed.head_travel)
        if self._pending:
            self._settle(terms)
        truncated = self.step_index >= self.n
        info: dict[str, Any] = {"reward_terms": terms, "time": self.step_index * self.dt,
                                "looked_at": gaze, "robot_speaking": self.robot_speaking(),
                                "intervention_ignored": self._ignored,
                                "dialogue_id": self.episode.dialogue.id,
                                "recording_time": self.recording_time}
        if truncated:
            info.update(self.final_info())
        return StepOutcome(terms, truncated, info)

    def perceive(self, faces_in_view: tuple[bool, bool]) -> None:
        """The perception frames completed by the step just counted (``step_index``), and the
        interaction statistics over them."""
        done = self._frames_done[self.step_index]
        self.perception.advance(done, faces_in_view)
        if self._tracker is not None:  # raw rows here; clipped when observed
            rows, stats, update = self.perception.rows, self._stats, self._tracker.update
            stop = min(done, len(stats))
            if self.conversation is None or not self.perception.offline:
                for j in range(self._tracked, stop):
                    stats[j] = update(rows[j, :2])
            elif self._tracked < stop:  # only the last frame's row is ever observed
                add, (active_a, active_b) = self._tracker.add, self._active
                mapped = self._rows(self._tracked, stop)
                for i in mapped:
                    add(active_a[i], active_b[i])
                stats[stop - 1] = self._tracker.row()
                self._last_row = (stop - 1, mapped[-1])
            self._tracked = max(self._tracked, stop)

    def reward_frame(self, k: int) -> int:
        """The ground-truth frame step ``k``'s gaze reward reads: open loop ``k``, closed loop
        the recording's frame at the recording time the step started at."""
        if self.conversation is None:
            return k
        return min(self.truth.frame(self._step_r - self.episode.start_s), self.truth.n - 1)

    def final_info(self) -> dict[str, Any]:
        """What the last step's ``info`` adds: ``timeline``, ``episode_scores`` and the clock
        map (:meth:`clock_map`)."""
        timeline = self.timeline()
        return {"timeline": timeline, "episode_scores": self.scores(timeline).as_dict(),
                **self.clock_map()}

    def clock_map(self) -> dict[str, list[dict[str, Any]]]:
        """``{"spans", "skips", "response_events"}`` of the episode so far (recording times in
        seconds since the dialogue's start; open loop one ``play`` span and nothing else)."""
        if self.conversation is None:
            t, r0 = self.time, self.episode.start_s
            return {"spans": [{"t0": 0.0, "t1": t, "r0": r0, "r1": r0 + t, "kind": "play"}],
                    "skips": [], "response_events": []}
        c = self.conversation
        return {"spans": [dict(t0=s.t0, t1=s.t1, r0=s.r0, r1=s.r1, kind=s.kind) for s in c.spans],
                "skips": [dict(t=s.t, r0=s.r0, r1=s.r1, reason=s.reason, speaker=s.speaker)
                          for s in c.skips],
                "response_events": [dict(t=e.t, kind=e.kind, speaker=e.speaker, value=e.value)
                                    for e in c.events]}

    def _settle(self, terms: dict[str, float]) -> None:
        """Reward the interventions whose verdict is now known (the judge's, in start order).
        A pending one (no speech at its start) is known once its frames have passed, or at
        the episode's end (closed loop: the judge is then told everything has happened, as
        the scorer's is)."""
        keep = []
        last = self.step_index >= self.n
        known = None if last and self.conversation is not None else self.step_index
        span = self.truth.intervention_frames
        for iv in self._pending:
            if not last and self.step_index < int(round(iv.start / self.dt)) + span:
                keep.append(iv)  # still speaking: not known yet (skip the judge's work)
                continue
            verdict = self.judge.judge(iv, known_frames=known)
            if verdict is None:
                keep.append(iv)
            else:
                self._reward(verdict, terms)
        self._pending = keep

    def _reward(self, verdict: Verdict, terms: dict[str, float]) -> None:
        """An inappropriate intervention costs; only the one covering an opportunity earns."""
        self.reward.verdict(terms, verdict)

    # -- observation -----------------------------------------------------------------------------
    def observation_blocks(self) -> tuple[np.ndarray, ...]:
        """The observation blocks in contract ``OBS_BLOCKS`` order (float32; the "vap" one may
        be the perception's own row: copy before writing to it)."""
        t = self.step_index * self.dt
        vap, stats = self.perceived()
        interaction = np.empty(_N_INTERACTION, np.float32)
        interaction[:_N_STATS] = stats
        interaction[_SINCE] = (SINCE_CLIP_S if not self.interventions
                               else min(t - self.interventions[-1].start, SINCE_CLIP_S))
        interaction[_ROBOT_SPEAKING] = t < self._speaking_until - 1e-9
        sensed = self._sensed
        quality = self.perception.quality(t, sensed.faces_in_view)
        robot = np.zeros(_N_ROBOT, np.float32)
        if sensed.looked_at >= 0:
            robot[_GAZE_ON.start + sensed.looked_at] = 1.0
        robot[_JOINT_COLUMNS] = sensed.joints
        if self._target >= 0:
            robot[_TARGET_COLUMNS[self._target]] = 1.0
        return vap, interaction, quality, robot

    def perceived(self) -> tuple[np.ndarray, np.ndarray]:
        """The observation's perception row (the "vap" block, maybe the perception's own row)
        and the interaction statistics (clipped) after ``step_index`` steps."""
        done = self._frames_done[self.step_index]
        vap = self.perception.observe(done if done <= 0 else self._row(done - 1) + 1)
        stats = self._stats[min(done, len(self._stats)) - 1] if done > 0 else NEUTRAL_STATS
        if self._tracker is not None and done > 0:
            stats = clip_stats(stats)
        return vap, stats

    def observation(self) -> OrderedDict[str, np.ndarray]:
        """The observation blocks by name (contract ``OBS_BLOCKS`` order, float32 copies)."""
        blocks = self.observation_blocks()
        return OrderedDict(zip(OBS_BLOCKS, (blocks[0].astype(np.float32), *blocks[1:]),
                               strict=True))

    def flat_observation(self) -> np.ndarray:
        """The flat observation (the blocks concatenated, contract ``flat_index`` order)."""
        return np.concatenate(self.observation_blocks()).astype(np.float32, copy=False)

    # -- scoring ---------------------------------------------------------------------------------
    def timeline(self) -> EpisodeTimeline:
        """The episode so far, as the scorer reads it (closed loop: the simulated
        conversation's voice activity, with a :class:`ClosedLoopRecord`)."""
        conv, rate = self.conversation, self.truth.frame_rate
        if conv is None:
            return EpisodeTimeline(va=self.truth.va, gaze=self._gaze.copy(),
                                   interventions=list(self.interventions),
                                   frame_rate=rate, head_travel=self._head_travel,
                                   history_va=self.truth.history)
        r0 = self.episode.start_s
        record = ClosedLoopRecord(
            recording_va=self.truth.va, events=list(conv.events),
            spans=[(s.t0, s.t1, s.r0 - r0, s.r1 - r0, s.kind) for s in conv.spans],
            skips=[(s.t, s.r0 - r0, s.r1 - r0, s.reason, s.speaker) for s in conv.skips])
        return EpisodeTimeline(va=conv.va_frames(rate, self.n), gaze=self._gaze.copy(),
                               interventions=list(self.interventions), frame_rate=rate,
                               head_travel=self._head_travel, closed_loop=record,
                               history_va=self.truth.history)

    def scores(self, timeline: EpisodeTimeline | None = None) -> EpisodeScores:
        timeline = timeline or self.timeline()
        if self.conversation is None:
            return score_episode(timeline, self.scoring, truth=self.truth)
        return score_episode(timeline, self.scoring, recording=self.truth)
