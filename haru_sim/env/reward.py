"""The reward of ``haru_sim/Mediation-v0``: its terms, their weights and their scales.

The reward is a training signal, not the evaluation (the scores are, see docs/scoring.md). Its
terms are the contract's ``REWARD_TERMS``; each has a weight, an :class:`~haru_sim.env.config.
EnvConfig` field ``reward_*``, and a scale that does not depend on the control rate:

=====================  ===========================  =============================================
term                   weight (default)             scale
=====================  ===========================  =============================================
``gaze``               ``reward_gaze`` (1.0)        per second with the gaze on a person the
                                                    scorer expects (at 20 Hz: 0.05 a step)
``gaze`` (baseline)    ``reward_gaze_baseline``     the credit above is taken relative to the
                       (0.0)                        recording: ``reward_gaze`` x (on expected -
                                                    b x share of the window in which that person
                                                    is expected); with b = 1 ANY static gaze
                                                    earns exactly zero over the window, only
                                                    following the floor earns
``gaze`` (shift)       ``reward_gaze_shift`` (0.0)  once per floor transfer whose new holder the
                                                    gaze moves onto in time: within the scorer's
                                                    anticipation window before the onset or up
                                                    to ``quick_shift_s`` after it (the shift
                                                    metric's "reached within 300 ms"); a gaze
                                                    already there earns nothing, so it cannot
                                                    be farmed by staying still
``gaze`` (false shift) ``reward_false_shift`` (0.0) per arrival of the gaze on a person who does
                                                    not hold the floor then and does not take it
                                                    within ``false_shift_horizon_s`` (the
                                                    scorer's false gaze shift): negative, so the
                                                    shift term cannot be farmed by jitter either
``appropriate``        ``reward_appropriate`` (1)   per intervention the judge finds
                                                    appropriate that covers its opportunity
``inappropriate``      ``reward_inappropriate``     per intervention the judge finds
                       (-1)                         inappropriate (closed loop: barge-in,
                                                    collision, pre-empted)
``head_motion``        ``reward_head_motion``       per radian of hinge-joint travel
                       (-0.01)
=====================  ===========================  =============================================

The judge is the scorer's (:class:`~haru_sim.mediation.scoring.InterventionJudge`, closed loop
as the task runs it); this module only prices its verdicts. The defaults reproduce the reward
of earlier versions exactly (``reward_gaze_baseline``, ``reward_gaze_shift`` and
``reward_false_shift`` 0); the RL baselines' hyperparameter files (``agents/rl/*.yml``) switch
them on.

The per-step functions (:func:`gaze_reward`, :func:`shift_reward`, :func:`false_shift_reward`,
:func:`head_motion_reward`,
:func:`verdict_reward`) take NumPy arrays as well as scalars, so a vectorised env prices a batch
of steps with the same code; :class:`GazeReference` holds an episode's arrays (built once per
episode from its :class:`~haru_sim.mediation.scoring.GroundTruth`) and :class:`EpisodeReward`
is what :class:`~haru_sim.env.task.MediationTask` calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from haru_sim.mediation.scoring import (
    APPROPRIATE,
    INAPPROPRIATE,
    GroundTruth,
    Verdict,
    _anticipation_windows,
)


@dataclass(frozen=True)
class RewardWeights:
    """The reward weights (the ``reward_*`` fields of EnvConfig; see the module table)."""

    gaze: float = 1.0
    gaze_baseline: float = 0.0
    gaze_shift: float = 0.0
    false_shift: float = 0.0
    appropriate: float = 1.0
    inappropriate: float = -1.0
    head_motion: float = -0.01

    @classmethod
    def of(cls, config: Any) -> RewardWeights:
        """The weights of an :class:`~haru_sim.env.config.EnvConfig`."""
        return cls(gaze=config.reward_gaze, gaze_baseline=config.reward_gaze_baseline,
                   gaze_shift=config.reward_gaze_shift, false_shift=config.reward_false_shift,
                   appropriate=config.reward_appropriate,
                   inappropriate=config.reward_inappropriate,
                   head_motion=config.reward_head_motion)


# --- per-step terms (scalars or arrays) -------------------------------------------------------
def _pick(rows: np.ndarray, person: np.ndarray) -> np.ndarray:
    """``rows[..., person]`` where ``person >= 0``, else 0."""
    rows, person = np.asarray(rows), np.asarray(person)
    idx = np.clip(person, 0, 1)[..., None]
    return np.where(person >= 0, np.take_along_axis(rows, idx, axis=-1)[..., 0], 0)


def gaze_reward(looked_at: Any, expected: Any, baseline: Any, weights: RewardWeights,
                dt: float) -> np.ndarray:
    """The tracking part of the ``gaze`` term for steps of ``dt`` seconds.

    ``looked_at`` (...,) whom the gaze is on (-1 nobody, 0 A, 1 B); ``expected`` (..., 2) bool,
    the scorer's expected gaze at the step's frame; ``baseline`` (..., 2) the share of the
    window in which A / B is expected (:attr:`GazeReference.baseline`)."""
    on = _pick(expected, looked_at).astype(np.float64)
    share = _pick(baseline, looked_at).astype(np.float64)
    return weights.gaze * dt * (on - weights.gaze_baseline * share)


def shift_reward(arrived_on: Any, shift_target: Any, weights: RewardWeights) -> np.ndarray:
    """The shift part of the ``gaze`` term: ``reward_gaze_shift`` where the gaze has just moved
    onto ``arrived_on`` (-1: it did not move onto anyone) and that is the ``shift_target`` of
    an unclaimed floor transfer at this frame (-1: none)."""
    arrived_on, shift_target = np.asarray(arrived_on), np.asarray(shift_target)
    return weights.gaze_shift * ((arrived_on >= 0) & (arrived_on == shift_target))


def false_shift_reward(arrived_on: Any, false_arrival: Any, weights: RewardWeights
                       ) -> np.ndarray:
    """``reward_false_shift`` where the gaze has just moved onto ``arrived_on`` (-1: no
    arrival) and ``false_arrival`` (..., 2), the frame's :attr:`GazeReference.false_arrival`,
    says that person neither holds the floor nor takes it within the horizon."""
    return weights.false_shift * _pick(false_arrival, arrived_on).astype(np.float64)


def head_motion_reward(head_travel: Any, weights: RewardWeights) -> np.ndarray:
    """The ``head_motion`` term of a step whose hinge joints travelled ``head_travel`` rad."""
    return weights.head_motion * np.asarray(head_travel, dtype=np.float64)


def verdict_reward(verdict: Verdict, weights: RewardWeights) -> tuple[str, float] | None:
    """``(term, value)`` of a judged intervention, or None when it earns nothing: an
    inappropriate one costs; only the appropriate one covering its opportunity earns."""
    if verdict.outcome == INAPPROPRIATE:
        return "inappropriate", weights.inappropriate
    if verdict.outcome == APPROPRIATE and verdict.covers:
        return "appropriate", weights.appropriate
    return None


# --- one episode --------------------------------------------------------------------------------
@dataclass(frozen=True)
class GazeReference:
    """What the gaze terms of one episode read, as arrays over the ground truth's frames.

    Attributes:
        expected: ``(m, 2)`` bool, the scorer's expected gaze.
        baseline: ``(2,)`` the share of the window's ``n`` frames in which A / B is expected.
        shift_target: ``(m,)`` the new holder of the floor transfer whose timing window
            (anticipation window before the onset, up to ``quick_shift_s`` after) holds the
            frame, else -1.
        shift_index: ``(m,)`` which transfer that is (-1: none), so each is paid once.
        false_arrival: ``(m, 2)`` bool, an arrival on A / B at the frame is a false gaze shift
            (that person does not hold the floor and does not take it within the scorer's
            ``false_shift_horizon_s``); all False when not asked for.
    """

    expected: np.ndarray
    baseline: np.ndarray
    shift_target: np.ndarray
    shift_index: np.ndarray
    false_arrival: np.ndarray

    @classmethod
    def of_truth(cls, truth: GroundTruth, n: int | None = None, shifts: bool = True,
                 false_shifts: bool = True) -> GazeReference:
        """The reference of ``truth``; ``n``: the window's frames (closed loop the ground
        truth runs on to the dialogue's end; the baseline is the window's); ``shifts=False``
        / ``false_shifts=False`` leave the transfer / false-arrival arrays empty (no such term
        to price)."""
        expected = truth.expected
        n = truth.n if n is None else max(1, min(int(n), truth.n))
        baseline = expected[:n].mean(axis=0)
        target = np.full(truth.n, -1, np.int8)
        index = np.full(truth.n, -1, np.int32)
        cfg = truth.config
        late = int(round(cfg.quick_shift_s * truth.frame_rate))
        windows = _anticipation_windows(truth.va, truth.frame_rate, cfg) if shifts else []
        for k, (start, onset, to) in enumerate(windows):
            stop = min(truth.n, onset + late + 1)
            target[start:stop], index[start:stop] = to, k
        false_arrival = np.zeros((truth.n, 2), bool)
        if false_shifts:
            horizon = int(round(cfg.false_shift_horizon_s * truth.frame_rate))
            for person in (0, 1):
                holds = (truth.holder == person).astype(np.int64)
                # frames t .. t + horizon in which the person holds the floor (a window sum)
                ahead = np.concatenate([np.cumsum(holds[::-1])[::-1], [0]])
                stop = np.minimum(np.arange(truth.n) + horizon + 1, truth.n)
                false_arrival[:, person] = (ahead[:truth.n] - ahead[stop]) == 0
        return cls(expected, baseline, target, index, false_arrival)


class EpisodeReward:
    """The reward of one episode as the task steps it: the gaze terms read the ground truth at
    the step's frame (closed loop: the recording's, at the mapped recording frame), the
    interventions' verdicts come from the task's judge."""

    def __init__(self, weights: RewardWeights, truth: GroundTruth, n_steps: int, dt: float):
        self.weights, self.dt = weights, float(dt)
        self.ref = GazeReference.of_truth(truth, n_steps, shifts=weights.gaze_shift != 0,
                                          false_shifts=weights.false_shift != 0)
        self._previous = -1
        self._claimed: set[int] = set()

    @classmethod
    def of_config(cls, config: Any, truth: GroundTruth, n_steps: int) -> EpisodeReward:
        return cls(RewardWeights.of(config), truth, n_steps, config.dt)

    def step(self, terms: dict[str, float], frame: int, looked_at: int,
             head_travel: float) -> None:
        """Set the ``gaze`` and ``head_motion`` terms of a step whose gaze ended on
        ``looked_at``, priced at ground-truth frame ``frame``."""
        ref, w = self.ref, self.weights
        # gaze_reward for one step, in scalars (the env's hot path; tests check they agree)
        gaze = (w.gaze * self.dt * (float(ref.expected[frame, looked_at])
                                    - w.gaze_baseline * float(ref.baseline[looked_at]))
                if looked_at >= 0 else 0.0)
        arrived = looked_at if looked_at != self._previous else -1
        self._previous = looked_at
        k = int(ref.shift_index[frame])
        if w.gaze_shift and arrived >= 0 and k >= 0 and k not in self._claimed:
            bonus = float(shift_reward(arrived, ref.shift_target[frame], w))
            if bonus:
                self._claimed.add(k)
                gaze += bonus
        if w.false_shift and arrived >= 0 and ref.false_arrival[frame, arrived]:
            gaze += w.false_shift
        terms["gaze"] = gaze
        terms["head_motion"] = float(head_motion_reward(head_travel, w))

    def verdict(self, terms: dict[str, float], verdict: Verdict) -> None:
        """Add a judged intervention's reward to its term."""
        priced = verdict_reward(verdict, self.weights)
        if priced is not None:
            terms[priced[0]] += priced[1]
