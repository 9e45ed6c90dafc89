"""Scoring of a mediation episode: the same code scores every policy.

An episode is a :class:`EpisodeTimeline`: the recording's voice activity, what the robot's gaze
was physically on, and the interventions it made, all on one time base (``frame_rate`` Hz,
frame ``i`` covering ``[i / rate, (i + 1) / rate)``). :func:`score_episode` returns an
:class:`EpisodeScores`; :data:`METRICS` describes each of its metrics (kind, numerator and
denominator of the pooled ratios, direction, unit). What the people did is read through one
object, :class:`GroundTruth` (voice activity, onsets, floor, expected gaze, opportunities), and
one function judges an intervention, :func:`judge_intervention`: the scorer, the environment's
reward and the video's colours all call it. The definitions (see docs/scoring.md; parameters in
:class:`ScoringConfig`):

- **Floor holder** from :mod:`haru_sim.mediation.floor` (pauses filled, backchannels never take
  the floor, the floor passes at the new speaker's onset).
- **Expected gaze**: the floor holder; in the anticipation window before a floor transfer both
  the holder and the next speaker count as right. The window starts ``anticipation_s`` before
  the earlier of the previous holder's last speech end and the new onset, and ends at the onset.
- **Gaze correctness**: share of frames, among those where someone holds the floor, in which the
  gaze is on an expected person (looking at the group or elsewhere is not on anybody).
- **Shift gaze latency**: for each floor transfer, the time from the new holder's onset to the
  gaze arriving on them; negative means it arrived before the onset (anticipation). A gaze
  already on them when the anticipation window opens counts as arriving at that start. A gaze
  that was on them through the whole previous turn (from the previous transfer's onset, or
  the episode's start, to this onset) never moved for the shift: it is an *unmoved* shift,
  counted apart (``unmoved_shifts``), with no latency, and is left out of the share within
  300 ms (a gaze that never leaves one person would otherwise score half the shifts as
  anticipated). One that was on them at the window's start but left before the onset
  arrives when it returns. If the gaze never reaches them before the next transfer, the shift
  has no latency and counts as not within 300 ms. Reported: the median over the moved shifts and the share of the moved
  shifts (``moved_shifts = shifts - unmoved_shifts``) within ``quick_shift_s`` (300 ms).
- **False gaze shifts per minute**: the gaze moved onto a person who does not hold the floor
  then and does not take it within ``false_shift_horizon_s`` (2 s).
- **Interventions** last ``intervention_s``. *Inappropriate*: started while someone speaks (the
  holder, or a listener's backchannel), or someone starts speaking while the robot speaks (a
  collision: the robot cut into a pause that was a hold, or into the gap before a shift).
  *Opportunities*: a mutual silence that lasts at least ``opportunity_silence_s``, or a mutual
  silence of at least ``dominance_gap_s`` while one person has had at least
  ``dominance_share`` of the speech in the last ``dominance_window_s``. Both count the
  recording's speech before the window too (``GroundTruth.history``), so a window that starts
  mid-dialogue does not make its first pause a dominance opportunity. *Appropriate*: not
  inappropriate, started inside an opportunity's silence, addressed to the less talkative
  person (speech so far since the dialogue's start; for a dominance opportunity, the
  non-dominant one). *Missed
  opportunity*: one in which no appropriate intervention started. *Intervention latency*: from
  the silence's start to the robot's onset, for appropriate interventions.

**Closed loop** (the people respond to the robot, ``haru_sim.env.response``), the timeline
carries a :class:`ClosedLoopRecord`: the recording's voice activity from the window start,
the clock map and the people's responses (:class:`~haru_sim.mediation.outcomes.ResponseEvent`).
Gaze metrics read the simulated conversation (``EpisodeTimeline.va``). Each intervention is
judged by the same :func:`judge_intervention`, with the responses during it and the recording
at its mapped recording time (``Intervention.recording_s``): a barge-in (someone speaking at
its start) is inappropriate (``speaking_at_start`` / ``backchannel_at_start``); a collision
(an onset too soon after the robot started to be held back) is inappropriate
(``collision``); someone other than the addressee pre-empted (they were about to speak and
had to wait) is inappropriate (``pre_empted``; the prompt is also misaddressed); the
addressee pre-empted is the prompt working, not a fault; otherwise an intervention started
while the recording is in an opportunity's silence is appropriate when addressed as above.
The opportunities are the recording's whose silence the episode reached (a played span
overlaps it). The closed-loop outcomes (:func:`~haru_sim.mediation.outcomes.
closed_loop_outcomes`: pre-empted onsets, barge-ins, robot overlap, prompts answered,
participation balance against the same window open loop) join the scores; open loop their
counts are 0 and the balance is the recording's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property
from typing import Any, Literal

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.floor import (
    NOBODY,
    FloorConfig,
    backchannel_frames,
    floor_holder,
    floor_transfers,
    ipus,
)
from haru_sim.mediation.outcomes import ResponseEvent, closed_loop_outcomes, participation_balance

SPEAKER_NAMES = ("A", "B")

#: The version of the scores' definitions: this module, :mod:`haru_sim.mediation.floor` and
#: :mod:`haru_sim.mediation.outcomes`. It is part of every evaluation record's key
#: (``haru_sim.evaluation.spec``), so a resumed ``haru-sim evaluate`` or ``tune`` re-runs the
#: episodes an older definition scored instead of mixing them into a table. Bump it by hand
#: with any change that can alter a score; an edit that cannot (a comment, a refactor) keeps
#: it, so finished runs survive it. ``tests/mediation/test_scoring_version.py`` pins the
#: sources' hash to the version, so an edit cannot pass the tests without that decision.
SCORING_VERSION = 1


@dataclass(frozen=True)
class ScoringConfig:
    anticipation_s: float = 0.5
    quick_shift_s: float = 0.3
    false_shift_horizon_s: float = 2.0
    intervention_s: float = 1.0
    opportunity_silence_s: float = 2.5
    dominance_gap_s: float = 1.0
    dominance_window_s: float = 60.0
    dominance_share: float = 0.7
    backchannel_max_s: float = 1.0
    backchannel_isolation_s: float = 1.0


@dataclass(frozen=True)
class Intervention:
    """The robot speaking from ``start`` (seconds) for ``ScoringConfig.intervention_s``,
    addressed to speaker 0 (A) or 1 (B). ``recording_s`` (closed loop): the recording time at
    its start, seconds since the window start (None open loop, where it equals ``start``)."""

    start: float
    addressee: int
    recording_s: float | None = None


@dataclass
class ClosedLoopRecord:
    """What a closed-loop episode adds to its timeline.

    Attributes:
        recording_va: ``(m, 2)`` the recording's voice activity from the window start, at the
            timeline's frame rate (as far as the episode could reach: skips jump ahead).
        events: the people's responses to the robot, in order (episode seconds).
        spans: the clock map, ``(t0, t1, r0, r1, kind)``: episode ``[t0, t1)`` plays
            recording ``[r0, r1)`` (kind "play") or holds it at ``r0`` ("hold"); recording
            times in seconds since the window start.
        skips: recording spans jumped over, ``(t, r0, r1, reason, speaker)``, same units.
    """

    recording_va: np.ndarray
    events: list[ResponseEvent] = field(default_factory=list)
    spans: list[tuple[float, float, float, float, str]] = field(default_factory=list)
    skips: list[tuple[float, float, float, str, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.recording_va = np.asarray(self.recording_va) > 0.5
        if self.recording_va.ndim != 2 or self.recording_va.shape[1] != 2:
            raise ConfigError(f"recording_va must be (m, 2), got {self.recording_va.shape}")

    def reached(self, start: float, end: float) -> bool:
        """Whether a played span overlaps recording ``[start, end)``."""
        return any(kind == "play" and max(r0, start) < min(r1, end) - 1e-9
                   for _, _, r0, r1, kind in self.spans)


@dataclass
class EpisodeTimeline:
    """What happened in one episode, on one time base.

    Attributes:
        va: ``(n, 2)`` voice activity of A and B (0/1).
        gaze: ``(n,)`` who the gaze was on per frame: 0 = A, 1 = B, -1 = nobody.
        interventions: the robot's interventions.
        frame_rate: frames per second of ``va`` and ``gaze``.
        head_travel: total absolute motion of the robot's joints in radians (metres for slides
            are not included), or None if unknown.
        history_va: ``(h, 2)`` the recording's voice activity before the window (see
            :class:`GroundTruth`), or None: the opportunities then see no speech before it.
    """

    va: np.ndarray
    gaze: np.ndarray
    interventions: list[Intervention] = field(default_factory=list)
    frame_rate: float = 20.0
    head_travel: float | None = None
    closed_loop: ClosedLoopRecord | None = None
    history_va: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.va = np.asarray(self.va) > 0.5
        self.gaze = np.asarray(self.gaze, dtype=np.int8)
        if self.va.ndim != 2 or self.va.shape[1] != 2:
            raise ConfigError(f"va must be (n, 2), got {self.va.shape}")
        if self.gaze.shape != (len(self.va),):
            raise ConfigError(f"gaze must be ({len(self.va)},), got {self.gaze.shape}")
        for i in self.interventions:
            if i.addressee not in (0, 1):
                raise ConfigError(f"intervention addressee must be 0 or 1, got {i.addressee}")


@dataclass(frozen=True)
class Opportunity:
    """A mediation opportunity: the silence ``[start, end)`` seconds; ``kind`` is
    "long_silence" or "dominance"; ``addressee`` the person to draw in."""

    start: float
    end: float
    kind: str
    addressee: int


# --- the ground truth ---------------------------------------------------------------------------
class GroundTruth:
    """What the people did in an episode at one frame rate, and what follows from it.

    The one object through which the scorer, the judge, the environment's reward and the
    video read the conversation: the voice activity ``va`` ``(n, 2)`` (bool) and, derived once
    on first use, its onsets, the floor holder, the backchannel frames, the expected gaze and
    the mediation opportunities. Frame ``i`` covers ``[i / frame_rate, (i + 1) / frame_rate)``.

    ``history`` ``(h, 2)``: the recording's voice activity before frame 0 (the dialogue from
    its start to the window's), at the same rate. The opportunities read it: a dominance share
    and "the less talkative person" count the speech before the window too, so a window that
    starts in the middle of a dialogue does not see everyone as silent so far. Nothing else
    reads it (the floor, onsets and gaze are the window's).
    """

    def __init__(self, va: np.ndarray, frame_rate: float, config: ScoringConfig | None = None,
                 *, history: np.ndarray | None = None):
        self.va = np.asarray(va) > 0.5
        if self.va.ndim != 2 or self.va.shape[1] != 2:
            raise ConfigError(f"va must be (n, 2), got {self.va.shape}")
        self.frame_rate = float(frame_rate)
        self.config = config or ScoringConfig()
        self.history = _history(history)

    @property
    def n(self) -> int:
        return len(self.va)

    def frame(self, seconds: float) -> int:
        """The frame a time (seconds since the window start) falls on, as the scorer rounds."""
        return int(round(seconds * self.frame_rate))

    @property
    def intervention_frames(self) -> int:
        """How many frames an intervention lasts."""
        return int(round(self.config.intervention_s * self.frame_rate))

    @cached_property
    def floor_config(self) -> FloorConfig:
        return _floor_config(self.config, self.frame_rate)

    @cached_property
    def onsets(self) -> np.ndarray:
        """``(n, 2)`` bool: a person starts speaking at this frame (never at frame 0)."""
        out = np.zeros(self.va.shape, dtype=bool)
        out[1:] = self.va[1:] & ~self.va[:-1]
        return out

    @cached_property
    def holder(self) -> np.ndarray:
        """``(n,)`` the floor holder per frame (:func:`haru_sim.mediation.floor.floor_holder`)."""
        return floor_holder(self.va, self.floor_config)

    @cached_property
    def backchannels(self) -> np.ndarray:
        """``(n, 2)`` bool: frames of IPUs that are backchannels (they never take the floor)."""
        return backchannel_frames(self.va, self.floor_config)

    @cached_property
    def expected(self) -> np.ndarray:
        """``(n, 2)`` bool: whether looking at A / B is right at each frame."""
        return expected_gaze(self.va, self.frame_rate, self.config)

    @cached_property
    def opportunities(self) -> list[Opportunity]:
        return opportunities(self.va, self.frame_rate, self.config, history=self.history)


def _history(history: np.ndarray | None) -> np.ndarray:
    """The frames before the window as ``(h, 2)`` bool (none: ``(0, 2)``)."""
    if history is None:
        return np.zeros((0, 2), dtype=bool)
    h = np.asarray(history) > 0.5
    if h.ndim != 2 or h.shape[1] != 2:
        raise ConfigError(f"history must be (h, 2), got {h.shape}")
    return h


# --- the judge ----------------------------------------------------------------------------------
APPROPRIATE, INAPPROPRIATE, NEITHER = "appropriate", "inappropriate", "neither"
Outcome = Literal["appropriate", "inappropriate", "neither"]
#: Why an intervention got its outcome.
REASONS: dict[str, str] = {
    "speaking_at_start": "someone holding or taking a turn speaks when the robot starts",
    "backchannel_at_start": "only a listener's backchannel is heard when the robot starts",
    "collision": "someone starts speaking while the robot speaks",
    "pre_empted": "closed loop: someone other than the addressee was about to speak and had "
                  "to wait for the robot (the prompt is also misaddressed)",
    "addressed_quieter": "started in an opportunity's silence, addressed to the person to draw in",
    "wrong_addressee": "started in an opportunity's silence, addressed to the other person",
    "no_opportunity": "started in a silence that is no mediation opportunity",
    "outside_window": "started outside the episode",
}


@dataclass(frozen=True)
class Verdict:
    """The judgement of one intervention.

    Attributes:
        outcome: "appropriate", "inappropriate" or "neither".
        reason: a key of :data:`REASONS`.
        frame: the frame it started on.
        opportunity: index into ``GroundTruth.opportunities`` of the opportunity whose silence
            it started in (None: none, or it was inappropriate).
        covers: True for the first appropriate intervention of its opportunity (only that
            one covers it: recall, latency and the reward count it); set by
            :class:`InterventionJudge`.
    """

    outcome: Outcome
    reason: str
    frame: int
    opportunity: int | None = None
    covers: bool = False


def judge_intervention(intervention: Intervention, truth: GroundTruth, *,
                       known_frames: int | None = None,
                       events: list[ResponseEvent] | None = None) -> Verdict | None:
    """Judge one intervention against what the people did.

    ``known_frames``: how many frames of ``truth`` have happened (None: all of them, the
    scorer's case). An intervention with speech at its start is judged as soon as its first
    frame is known; otherwise its verdict is known once its ``intervention_s`` has passed (or
    the episode ended), and until then this returns None. Frames ``f + 1 .. f + L - 1`` are
    its collision window (``f`` its first frame, ``L = truth.intervention_frames``).

    Closed loop (``events`` given: the people's responses so far): ``truth`` is the
    recording's ground truth from the window start, read at ``intervention.recording_s``;
    ``known_frames`` counts episode frames. The rules are in the module docstring.
    """
    if events is not None:
        return _judge_closed_loop(intervention, truth, events, known_frames)
    n = truth.n
    known = n if known_frames is None else min(int(known_frames), n)
    f = truth.frame(intervention.start)
    if not 0 <= f < n:
        return Verdict(NEITHER, "outside_window", f)
    if known <= f:
        return None
    speaking = truth.va[f]
    if speaking.any():
        only_backchannel = bool((truth.backchannels[f] | ~speaking).all())
        return Verdict(INAPPROPRIATE,
                       "backchannel_at_start" if only_backchannel else "speaking_at_start", f)
    end = min(n, f + truth.intervention_frames)
    if known < end:
        return None
    if truth.onsets[f + 1:end].any():
        return Verdict(INAPPROPRIATE, "collision", f)
    for j, o in enumerate(truth.opportunities):
        if o.start <= intervention.start < o.end:
            if intervention.addressee == o.addressee:
                return Verdict(APPROPRIATE, "addressed_quieter", f, j)
            return Verdict(NEITHER, "wrong_addressee", f, j)
    return Verdict(NEITHER, "no_opportunity", f)


_EPS = 1e-6


def _judge_closed_loop(iv: Intervention, recording: GroundTruth, events: list[ResponseEvent],
                       known_frames: int | None) -> Verdict | None:
    """:func:`judge_intervention` in closed loop (module docstring)."""
    if iv.recording_s is None:
        raise ConfigError("closed-loop judging needs Intervention.recording_s (the recording "
                          "time at the intervention's start)")
    rate = recording.frame_rate
    f = int(round(iv.start * rate))
    rf = recording.frame(iv.recording_s)
    if f < 0 or not 0 <= rf < recording.n:
        return Verdict(NEITHER, "outside_window", f)
    known_s = np.inf if known_frames is None else known_frames / rate
    if known_s < iv.start + _EPS:
        return None
    barge = [e.speaker for e in events if e.kind == "barge_in" and abs(e.t - iv.start) < _EPS]
    if barge:
        only_backchannel = all(recording.backchannels[rf, k] for k in barge)
        return Verdict(INAPPROPRIATE,
                       "backchannel_at_start" if only_backchannel else "speaking_at_start", f)
    end = iv.start + recording.config.intervention_s
    if known_s < end - _EPS:
        return None
    during = [e for e in events if iv.start - _EPS <= e.t < end - _EPS]
    if any(e.kind == "collision" for e in during):
        return Verdict(INAPPROPRIATE, "collision", f)
    # The other person held back (pre-empted during the prompt, or the prompt settled as
    # misaddressed at its end): the robot took a turn that was theirs.
    if (any(e.kind == "pre_empted" and e.speaker != iv.addressee for e in during)
            or any(e.kind == "misaddressed" and iv.start + _EPS < e.t <= end + _EPS
                   for e in events)):
        return Verdict(INAPPROPRIATE, "pre_empted", f)
    for j, o in enumerate(recording.opportunities):
        if o.start <= iv.recording_s < o.end:
            if iv.addressee == o.addressee:
                return Verdict(APPROPRIATE, "addressed_quieter", f, j)
            return Verdict(NEITHER, "wrong_addressee", f, j)
    return Verdict(NEITHER, "no_opportunity", f)


class InterventionJudge:
    """:func:`judge_intervention` over an episode's interventions in the order they started,
    remembering which opportunities are covered (``Verdict.covers``). ``events``: closed
    loop, the people's responses (a list that may grow as the episode goes on); ``truth`` is
    then the recording's."""

    def __init__(self, truth: GroundTruth, events: list[ResponseEvent] | None = None):
        self.truth = truth
        self.events = events
        self.covered: set[int] = set()

    def judge(self, intervention: Intervention, *, known_frames: int | None = None
              ) -> Verdict | None:
        verdict = judge_intervention(intervention, self.truth, known_frames=known_frames,
                                     events=self.events)
        if verdict is not None and verdict.outcome == APPROPRIATE:
            first = verdict.opportunity not in self.covered
            self.covered.add(verdict.opportunity)
            verdict = replace(verdict, covers=first)
        return verdict


def judge_all(interventions: list[Intervention], truth: GroundTruth,
              events: list[ResponseEvent] | None = None) -> list[Verdict]:
    """The verdict of every intervention of a finished episode, in order (``events``: closed
    loop, with ``truth`` the recording's)."""
    judge = InterventionJudge(truth, events)
    return [judge.judge(iv) for iv in interventions]  # type: ignore[misc]


# --- the metric table ---------------------------------------------------------------------------
MetricKind = Literal["mean", "ratio", "count"]


@dataclass(frozen=True)
class MetricSpec:
    """One metric of :class:`EpisodeScores`.

    ``kind``: "mean" (a per-episode value, averaged over episodes), "count" (events per
    episode, averaged too) or "ratio" (pooled over episodes as ``sum(numerator) /
    sum(denominator)``, both :class:`EpisodeScores` fields). ``higher_is_better`` is None for
    bookkeeping figures that are neither good nor bad.
    """

    name: str
    kind: MetricKind
    numerator: str | None = None
    denominator: str | None = None
    higher_is_better: bool | None = None
    unit: str = ""
    description: str = ""
    #: The values the metric can take (None: from the unit: a share is in [0, 1], anything
    #: else >= 0). Reports clip interval ends to it: a bootstrap end outside it says only
    #: that the interval is wide, not that the value could be there.
    value_range: tuple[float, float] | None = None

    @property
    def bounds(self) -> tuple[float, float]:
        if self.value_range is not None:
            return self.value_range
        return (0.0, 1.0) if self.unit == "share" else (0.0, math.inf)

    def __post_init__(self) -> None:
        if (self.kind == "ratio") != (self.numerator is not None and self.denominator is not None):
            raise ValueError(f"metric {self.name}: a ratio needs a numerator and a denominator, "
                             "nothing else has them")

    def parts(self, scores: Mapping[str, Any]) -> tuple[float, float]:
        """``(numerator, denominator)`` of a ratio metric in one episode's scores. Records
        written before the numerator was a field of its own give ``ratio * denominator``."""
        if self.kind != "ratio":
            raise ConfigError(f"metric {self.name!r} is a {self.kind}, not a ratio")
        den = float(scores[self.denominator])
        num = scores.get(self.numerator)
        if num is None:
            value = scores.get(self.name)
            num = 0.0 if value is None else float(value) * den
        return float(num), den


#: Every metric of EpisodeScores, in table order.
METRICS: tuple[MetricSpec, ...] = (
    MetricSpec("gaze_correctness", "mean", higher_is_better=True, unit="share",
               description="share of the frames with a floor holder in which the gaze is on "
                           "an expected person"),
    MetricSpec("shift_latency_median_s", "mean", higher_is_better=False, unit="s",
               value_range=(-math.inf, math.inf),
               description="median time from a new floor holder's onset to the gaze arriving "
                           "on them (negative: before the onset)"),
    MetricSpec("shift_within_quick", "ratio", "quick_shifts", "moved_shifts", True, "share",
               "floor transfers the gaze moved for and reached within quick_shift_s of the "
               "onset"),
    MetricSpec("unmoved_share", "ratio", "unmoved_shifts", "shifts", None, "share",
               "floor transfers the gaze was on the new holder for through the whole "
               "previous turn (no latency: not anticipation)"),
    MetricSpec("false_gaze_shifts_per_min", "mean", higher_is_better=False, unit="1/min",
               description="gaze arrivals on someone who neither holds nor soon takes the "
                           "floor"),
    MetricSpec("interventions", "count", unit="count",
               description="interventions the robot started"),
    MetricSpec("inappropriate", "count", higher_is_better=False, unit="count",
               description="interventions with speech at their start or a collision"),
    MetricSpec("inappropriate_rate", "ratio", "inappropriate", "interventions", False, "share",
               "inappropriate interventions among all"),
    MetricSpec("collisions", "count", higher_is_better=False, unit="count",
               description="inappropriate interventions into silence that someone broke "
                           "while the robot spoke"),
    MetricSpec("appropriate", "count", higher_is_better=True, unit="count",
               description="interventions in an opportunity, addressed to the person to draw "
                           "in, without a collision"),
    MetricSpec("opportunities", "count", unit="count",
               description="mediation opportunities in the episode"),
    MetricSpec("covered_opportunities", "count", higher_is_better=True, unit="count",
               description="opportunities with at least one appropriate intervention"),
    MetricSpec("missed_opportunities", "count", higher_is_better=False, unit="count",
               description="opportunities with no appropriate intervention"),
    MetricSpec("mediation_recall", "ratio", "covered_opportunities", "opportunities", True,
               "share", "opportunities covered by an appropriate intervention"),
    MetricSpec("intervention_latency_median_s", "mean", higher_is_better=False, unit="s",
               description="median time from an opportunity's silence start to the robot's "
                           "first appropriate intervention in it"),
    MetricSpec("head_travel_per_min", "mean", higher_is_better=False, unit="rad/min",
               description="hinge-joint travel of the robot's head"),
    MetricSpec("shifts", "count", unit="count", description="floor transfers (not the first "
                                                              "speech)"),
    MetricSpec("quick_shifts", "count", higher_is_better=True, unit="count",
               description="floor transfers the gaze moved for and reached within "
                           "quick_shift_s"),
    MetricSpec("moved_shifts", "count", unit="count",
               description="floor transfers the gaze was not already on the new holder for"),
    MetricSpec("unmoved_shifts", "count", unit="count",
               description="floor transfers the gaze was on the new holder for through the "
                           "whole previous turn (reported apart, no latency)"),
    MetricSpec("duration_s", "mean", unit="s", description="episode length"),
    # Closed loop (0, or the recording's balance, open loop); see docs/scoring.md.
    MetricSpec("pre_empted_onsets", "count", higher_is_better=False, unit="count",
               description="closed loop: onsets a person held back because the robot spoke"),
    MetricSpec("pre_empted_wait_s", "mean", higher_is_better=False, unit="s",
               description="closed loop: total seconds people waited for the robot"),
    MetricSpec("barge_ins", "count", higher_is_better=False, unit="count",
               description="closed loop: the robot started while someone spoke (per person)"),
    MetricSpec("collisions_closed_loop", "count", higher_is_better=False, unit="count",
               description="closed loop: onsets during the robot's speech too soon after its "
                           "start to be held back"),
    MetricSpec("robot_overlap_s", "mean", higher_is_better=False, unit="s",
               description="closed loop: seconds in which the robot and a person spoke at once"),
    MetricSpec("prompts", "count", unit="count",
               description="closed loop: interventions that addressed someone in a mutual "
                           "silence"),
    MetricSpec("prompts_answered", "count", higher_is_better=True, unit="count",
               description="closed loop: prompts the addressee answered"),
    MetricSpec("answer_rate", "ratio", "prompts_answered", "prompts", True, "share",
               "closed loop: prompts answered among prompts"),
    MetricSpec("answer_latency_median_s", "mean", higher_is_better=False, unit="s",
               description="closed loop: median time from the robot's end to the answer"),
    MetricSpec("misaddressed_prompts", "count", higher_is_better=False, unit="count",
               description="closed loop: prompts while the other person was about to speak"),
    MetricSpec("prompts_not_answered", "count", higher_is_better=False, unit="count",
               description="closed loop: prompts declined or with nothing of the addressee's "
                           "within the horizon"),
    MetricSpec("balance", "mean", higher_is_better=True, unit="share",
               description="the quieter person's share of the speech over the episode (closed "
                           "loop: the simulated conversation)"),
    MetricSpec("balance_open_loop", "mean", unit="share",
               description="the quieter person's share in the same window of the recording"),
    MetricSpec("balance_change", "mean", higher_is_better=True, unit="share",
               value_range=(-0.5, 0.5),
               description="balance minus balance_open_loop: what the robot moved"),
)
METRIC_NAMES: tuple[str, ...] = tuple(m.name for m in METRICS)
_METRIC_BY_NAME = {m.name: m for m in METRICS}


def metric(name: str) -> MetricSpec:
    """The :class:`MetricSpec` of ``name``."""
    try:
        return _METRIC_BY_NAME[name]
    except KeyError:
        raise ConfigError(f"unknown metric {name!r}; metrics: {', '.join(METRIC_NAMES)}") from None


@dataclass
class EpisodeScores:
    """Every metric of one episode (None where there was nothing to measure); each field but
    ``shift_latencies_s`` is described in :data:`METRICS`."""

    duration_s: float
    gaze_correctness: float | None
    shifts: int
    shift_latency_median_s: float | None
    shift_within_quick: float | None
    quick_shifts: int
    moved_shifts: int
    unmoved_shifts: int
    unmoved_share: float | None
    false_gaze_shifts_per_min: float
    interventions: int
    inappropriate: int
    inappropriate_rate: float | None
    collisions: int
    appropriate: int
    opportunities: int
    covered_opportunities: int
    missed_opportunities: int
    mediation_recall: float | None
    intervention_latency_median_s: float | None
    head_travel_per_min: float | None
    # Closed loop (haru_sim.mediation.outcomes.ClosedLoopOutcomes); open loop 0 / the
    # recording's balance.
    pre_empted_onsets: int = 0
    pre_empted_wait_s: float = 0.0
    barge_ins: int = 0
    collisions_closed_loop: int = 0
    robot_overlap_s: float = 0.0
    prompts: int = 0
    prompts_answered: int = 0
    answer_rate: float | None = None
    answer_latency_median_s: float | None = None
    misaddressed_prompts: int = 0
    prompts_not_answered: int = 0
    balance: float | None = None
    balance_open_loop: float | None = None
    balance_change: float | None = None
    shift_latencies_s: list[float | None] = field(default_factory=list, repr=False)

    def as_dict(self) -> dict:
        return asdict(self)


#: EpisodeScores fields that are per-event lists, not metrics.
NON_METRIC_FIELDS: tuple[str, ...] = ("shift_latencies_s",)


def expected_gaze(va: np.ndarray, frame_rate: float, config: ScoringConfig | None = None) -> np.ndarray:
    """``(n, 2)`` bool: whether looking at A / B is right at each frame."""
    cfg = config or ScoringConfig()
    fcfg = _floor_config(cfg, frame_rate)
    va = np.asarray(va) > 0.5
    holder = floor_holder(va, fcfg)
    ok = np.zeros((len(va), 2), dtype=bool)
    for spk in (0, 1):
        ok[:, spk] = holder == spk
    for start, onset, to in _anticipation_windows(va, frame_rate, cfg):
        ok[start:onset, to] = True
    return ok


def _floor_config(cfg: ScoringConfig, frame_rate: float) -> FloorConfig:
    return FloorConfig(frame_rate=frame_rate, backchannel_max_s=cfg.backchannel_max_s,
                       backchannel_isolation_s=cfg.backchannel_isolation_s)


def _anticipation_windows(va: np.ndarray, frame_rate: float, cfg: ScoringConfig):
    """``(window start frame, onset frame, new holder)`` for every floor transfer."""
    out = []
    for t in floor_transfers(va, _floor_config(cfg, frame_rate)):
        if t.kind == "first":
            continue
        prev_active = np.flatnonzero(va[:t.frame + 1, t.source])
        prev_end = int(prev_active[-1]) + 1 if len(prev_active) else t.frame
        start = max(0, min(prev_end, t.frame) - int(round(cfg.anticipation_s * frame_rate)))
        out.append((start, t.frame, t.to))
    return out


def opportunities(va: np.ndarray, frame_rate: float, config: ScoringConfig | None = None, *,
                  history: np.ndarray | None = None) -> list[Opportunity]:
    """Mediation opportunities in a recording's voice activity (times from ``va``'s frame 0).

    ``history``: the voice activity before frame 0 (see :class:`GroundTruth`); the speech so
    far and the dominance window count it. A silence must start inside ``va`` (at frame 0
    only if the history's last frame has speech) and end inside it: one running into the
    window from before, or out of it at the end, has no known start or end."""
    cfg = config or ScoringConfig()
    past = _history(history)
    h = len(past)
    full = np.concatenate([past, np.asarray(va) > 0.5])
    silent = ~full.any(axis=1)
    spoken = np.cumsum(full, axis=0)  # frames of speech so far, per speaker
    window = int(round(cfg.dominance_window_s * frame_rate))
    found = []
    for s, e in ipus(silent):
        if s == 0 or s < h or e == len(full):
            # Before the first speech, begun before the window, or after the last speech:
            # not a silence inside talk whose start and end the episode holds.
            continue
        length = (e - s) / frame_rate
        start, end = (s - h) / frame_rate, (e - h) / frame_rate
        so_far = spoken[s - 1]
        quieter = int(np.argmin(so_far)) if so_far[0] != so_far[1] else 0
        if length >= cfg.opportunity_silence_s:
            found.append(Opportunity(start, end, "long_silence", quieter))
            continue
        if length >= cfg.dominance_gap_s:
            lo = max(0, s - window)
            recent = spoken[s - 1] - (spoken[lo - 1] if lo > 0 else 0)
            total = recent.sum()
            if total > 0 and recent.max() / total >= cfg.dominance_share:
                found.append(Opportunity(start, end, "dominance", int(np.argmin(recent))))
    return found


def score_episode(timeline: EpisodeTimeline, config: ScoringConfig | None = None, *,
                  truth: GroundTruth | None = None,
                  recording: GroundTruth | None = None) -> EpisodeScores:
    """Score one episode. ``truth``: the :class:`GroundTruth` of ``timeline.va`` when the
    caller has it already (its derived arrays are then not computed again); ``recording``:
    closed loop, the same for ``timeline.closed_loop.recording_va``."""
    cfg = config or ScoringConfig()
    if truth is None:
        truth = GroundTruth(timeline.va, timeline.frame_rate, cfg, history=timeline.history_va)
    elif (truth.va.shape != timeline.va.shape or truth.frame_rate != timeline.frame_rate
          or truth.config != cfg):
        raise ConfigError("score_episode: the ground truth given is not the timeline's")
    gaze, rate = timeline.gaze, timeline.frame_rate
    n = truth.n
    minutes = n / rate / 60.0
    holder = truth.holder
    ok = truth.expected

    # Gaze correctness over the frames where someone holds the floor.
    held = holder != NOBODY
    on_expected = np.zeros(n, dtype=bool)
    for spk in (0, 1):
        on_expected |= (gaze == spk) & ok[:, spk]
    correctness = float(on_expected[held].mean()) if held.any() else None

    # Shift gaze latency.
    windows = _anticipation_windows(truth.va, rate, cfg)
    latencies: list[float | None] = []
    unmoved = 0
    for k, (start, onset, to) in enumerate(windows):
        since = windows[k - 1][1] if k > 0 else 0  # the previous transfer's onset
        if onset > since and (gaze[since:onset] == to).all():
            unmoved += 1  # on them through the whole previous turn: it never moved for this
            latencies.append(None)
            continue
        end = windows[k + 1][1] if k + 1 < len(windows) else n
        left = np.flatnonzero(gaze[start:onset] != to)
        if gaze[start] == to and len(left):  # there at the start, left: count its return
            start += int(left[0])
        on = np.flatnonzero(gaze[start:end] == to)
        latencies.append(None if len(on) == 0 else (start + int(on[0]) - onset) / rate)
    found = [x for x in latencies if x is not None]
    median_latency = float(np.median(found)) if found else None
    quick_shifts = sum(1 for x in found if x <= cfg.quick_shift_s)
    moved = len(latencies) - unmoved
    quick = (quick_shifts / moved) if moved else None

    # False gaze shifts: arrivals on someone who neither holds nor soon takes the floor.
    horizon = int(round(cfg.false_shift_horizon_s * rate))
    arrivals = np.flatnonzero((gaze[1:] != gaze[:-1]) & (gaze[1:] >= 0)) + 1
    false_shifts = 0
    for t in arrivals:
        person = gaze[t]
        if holder[t] == person:
            continue
        if not (holder[t:min(n, t + horizon + 1)] == person).any():
            false_shifts += 1

    # Interventions and opportunities, each intervention by the judge.
    cl = timeline.closed_loop
    if cl is None:
        judged_on, events = truth, None
        opps = truth.opportunities
        reached = set(range(len(opps)))
    else:
        judged_on = (recording if recording is not None
                     else GroundTruth(cl.recording_va, rate, cfg, history=timeline.history_va))
        events = cl.events
        opps = judged_on.opportunities
        reached = {j for j, o in enumerate(opps) if cl.reached(o.start, o.end)}
    inappropriate = collisions = appropriate = covered = 0
    barged = 0
    latencies_iv = []
    for iv, verdict in zip(timeline.interventions,
                           judge_all(timeline.interventions, judged_on, events), strict=True):
        barged += verdict.reason in ("speaking_at_start", "backchannel_at_start")
        if verdict.outcome == INAPPROPRIATE:
            inappropriate += 1
            collisions += verdict.reason == "collision"
        elif verdict.outcome == APPROPRIATE:
            appropriate += 1
            if verdict.covers and verdict.opportunity in reached:
                covered += 1
                start_s = iv.start if iv.recording_s is None else iv.recording_s
                latencies_iv.append(start_s - opps[verdict.opportunity].start)
    n_iv = len(timeline.interventions)
    n_opps = len(reached)
    if cl is None:
        balance = participation_balance(truth.va)
        outcomes = {"balance": balance, "balance_open_loop": balance,
                    "balance_change": None if balance is None else 0.0}
    else:
        robot = np.zeros(n, bool)
        for iv in timeline.interventions:
            f = int(round(iv.start * rate))
            robot[max(f, 0):max(f + truth.intervention_frames, 0)] = True
        open_va = np.zeros((n, 2), bool)
        m = min(n, len(cl.recording_va))
        open_va[:m] = cl.recording_va[:m]
        outcomes = closed_loop_outcomes(cl.events, va=truth.va, va_open_loop=open_va,
                                        robot_speaking=robot, frame_rate=rate,
                                        prompts=n_iv - barged).as_dict()
    return EpisodeScores(
        duration_s=n / rate,
        gaze_correctness=correctness,
        shifts=len(latencies),
        shift_latency_median_s=median_latency,
        shift_within_quick=quick,
        false_gaze_shifts_per_min=false_shifts / minutes if minutes > 0 else 0.0,
        interventions=n_iv,
        inappropriate=inappropriate,
        inappropriate_rate=inappropriate / n_iv if n_iv else None,
        collisions=collisions,
        appropriate=appropriate,
        opportunities=n_opps,
        missed_opportunities=n_opps - covered,
        mediation_recall=covered / n_opps if n_opps else None,
        intervention_latency_median_s=float(np.median(latencies_iv)) if latencies_iv else None,
        head_travel_per_min=(timeline.head_travel / minutes
                             if timeline.head_travel is not None and minutes > 0 else None),
        quick_shifts=quick_shifts,
        moved_shifts=moved,
        unmoved_shifts=unmoved,
        unmoved_share=unmoved / len(latencies) if latencies else None,
        covered_opportunities=covered,
        shift_latencies_s=latencies,
        **outcomes,
    )
