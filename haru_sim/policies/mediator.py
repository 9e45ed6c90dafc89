"""The MM-VAP mediator: predictive gaze and mediation from turn-taking predictions, scripted
(the robot interface this simulator reproduces; see docs/design.md).

Inputs (the contract's observation): the VA head's ``va_prob``, ``p_now`` and ``p_future``
(each pair sums to 1; 0.5 / 0.5 means "nobody predicted"), ``p_bc`` (backchannel prediction),
``p_silence`` (the probability that nobody speaks in the next 1.2 s),
the interaction statistics and the input quality. The rules, in the order they are applied
each control step (every threshold is a field of :class:`MediatorConfig`, documented in
``agents/mmvap.yaml``):

1. **Degradation** ``d`` in [0, 1]: the worst of (a) ``face_weight`` if the face being looked
   at is not visible (or, when the gaze is on nobody, neither face is: the other person's face
   is often outside the eye camera's view, which is no degradation), (b) how far the worse
   channel's SNR is below ``snr_good_db`` (0 at ``snr_good_db``, 1 at ``snr_bad_db``) times
   ``snr_weight`` (an SNR of exactly 0 on both channels is the env's "no audio", ignored when
   ``ignore_zero_snr``), (c) the perception latency over ``latency_bad_s`` times
   ``latency_weight``; averaged exponentially over ``degradation_tau_s`` so that per-frame face
   dropout gives steady caution. Degraded input makes the policy conservative:
   the shift and overlap thresholds rise by ``threshold_margin * d``, the backchannel threshold
   falls by it, the "nobody will speak" bounds ``quiet_max_p_now`` / ``quiet_max_p_future``
   tighten by it (never below 0.5), ``quiet_min_p_silence`` rises by it (never above 1),
   and the silences required before prompting grow by ``silence_extra_s * d``.
2. **Floor holder** (the policy's own estimate): the first person voice-active
   (``va_prob > va_threshold``) for ``hangover_s`` takes the floor. The listener takes it when
   their run lasts ``hangover_s`` while the holder is silent (a shift), or while the holder
   speaks with ``p_future`` of the listener >= the overlap threshold (taking the floor in
   overlap). A listener run that starts within ``bc_memory_s`` of ``p_bc`` >= the backchannel
   threshold is a backchannel and never takes the floor, unless it outlasts ``bc_max_s``.
3. **Gaze**: Hold -> the holder. Shift / S-pred: when ``p_future`` of the listener (in a
   mutual silence: the larger of their ``p_future`` and ``p_now``, the Shift event's score)
   stays >= the shift threshold for ``shift_confirm_s`` (and no backchannel is predicted for
   them), the gaze
   moves to the listener before their voice activity changes; it returns to the holder if that
   prediction falls below ``shift_release`` while the holder keeps talking (a hold after all).
   Overlap -> the one taking or contesting the floor (listener active with ``p_future`` >= the
   overlap threshold). Backchannel -> the floor configuration is kept. Nobody holds the floor
   (before the first speech) -> the group. Balanced participation -> keep following the
   speaker.
4. **Intervention** (mediation): in a mutual silence (nobody voice-active), when nobody is
   predicted to speak (``p_silence >= quiet_min_p_silence``: the model's own probability that
   the next 1.2 s, enough for a 1 s prompt, stay silent; and ``max(p_now) <= quiet_max_p_now``
   and ``max(p_future) <= quiet_max_p_future``, shares in which 0.5 / 0.5 is a silent
   prediction as much as a "both") and no backchannel is predicted,
   after ``silence_s`` of silence -- or only ``dominance_silence_s`` when one person has at least
   ``dominance_share`` of the speaking time (imbalance) or, if ``dominance_acquisition_ratio`` is
   set, that many times the other's floor acquisitions (repeated dominance) -- the policy
   prompts the less talkative person. ``orient_lead_s`` before that it orients the gaze to them
   (orient, then prompt). With ``fallback_silence_s`` set, a silence that long (plus the
   degradation extra) is prompted into unless the model is confident that someone is about to
   speak (``max(p_now, p_future) > fallback_max_p``) or predicts a backchannel: a floor under
   the recall when the model is uninformative in silences (the
   env's history heuristic without a model keeps ``p_future`` on the last speaker). While the
   robot speaks the gaze stays on them if
   ``gaze_on_addressee_while_prompting``. At most one prompt per silence, none while the robot
   speaks, and at least ``min_seconds_between_interventions`` apart.

**Ablation.** With ``blank_predictions`` the policy reads ``p_now``, ``p_future`` and
``p_bc`` as the contract's neutral row (``NEUTRAL_VAP_ROW``: 0.5 / 0.5, no backchannel) whatever
the perception says, and ignores ``p_silence``: what the rules alone give
(``agents/mmvap_blank.yaml``). Then no shift is ever predicted, overlaps never move the gaze
before the floor changes, no backchannel is announced, and every silence is "quiet".
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import (
    ADDRESS_A,
    CLEAN_SNR_DB,
    GAZE_GROUP,
    INTERACTION_BLOCK,
    NEUTRAL_VAP_ROW,
    NO_INTERVENTION,
    QUALITY_BLOCK,
    ROBOT_BLOCK,
    SPEAKERS,
    VAP_BLOCK,
    action,
    as_obs_dict,
)
from haru_sim.policies.base import Clock
from haru_sim.policies.reactive import less_talkative

_EPS = 1e-6  # observations are float32: 0.9 s of silence may read as 0.8999999

# The columns read, by name (resolved once: act runs every control step).
_VA, _P_NOW = VAP_BLOCK.slice("va_prob"), VAP_BLOCK.slice("p_now")
_P_FUTURE, _P_BC = VAP_BLOCK.slice("p_future"), VAP_BLOCK.slice("p_bc")
_P_SILENCE = VAP_BLOCK.index("p_silence")
_SHARE = INTERACTION_BLOCK.slice("speaking_share")
_ACQUISITIONS = INTERACTION_BLOCK.slice("floor_acquisitions_per_min")
_SILENCE = INTERACTION_BLOCK.index("current_mutual_silence_s")
_ROBOT_SPEAKING = INTERACTION_BLOCK.index("robot_speaking")
_FACES = QUALITY_BLOCK.slice("face_visible")
_SNR = [QUALITY_BLOCK.index(f"audio_snr_{s}_db_60") for s in SPEAKERS]
_LATENCY = QUALITY_BLOCK.index("perception_latency_s")
_GAZE_ON = ROBOT_BLOCK.slice("gaze_on")
# The neutral predictions the ablation reads instead of the perception's.
_NEUTRAL = NEUTRAL_VAP_ROW.astype(np.float64)
_NEUTRAL_P_NOW, _NEUTRAL_P_FUTURE, _NEUTRAL_P_BC = _NEUTRAL[_P_NOW], _NEUTRAL[_P_FUTURE], _NEUTRAL[_P_BC]


@dataclass(frozen=True)
class MediatorConfig:
    # Voice activity and the floor.
    va_threshold: float = 0.5
    hangover_s: float = 0.2
    # Floor prediction.
    shift_threshold: float = 0.7
    shift_confirm_s: float = 0.1
    shift_release: float = 0.5
    overlap_threshold: float = 0.6
    # Backchannels.
    bc_threshold: float = 0.5
    bc_memory_s: float = 0.5
    bc_max_s: float = 1.0
    # Mediation.
    quiet_max_p_now: float = 0.6
    quiet_max_p_future: float = 0.9
    quiet_min_p_silence: float = 0.5
    silence_s: float = 1.2
    dominance_share: float = 0.7
    dominance_silence_s: float = 0.6
    dominance_acquisition_ratio: float | None = None
    fallback_silence_s: float | None = None
    fallback_max_p: float = 0.9
    min_seconds_between_interventions: float = 5.0
    orient_lead_s: float = 0.3
    gaze_on_addressee_while_prompting: bool = True
    # Degraded input.
    face_weight: float = 0.5
    snr_weight: float = 1.0
    latency_weight: float = 1.0
    snr_good_db: float = 20.0
    snr_bad_db: float = 0.0
    latency_bad_s: float = 0.5
    threshold_margin: float = 0.15
    silence_extra_s: float = 1.0
    degradation_tau_s: float = 1.0
    ignore_zero_snr: bool = True
    # Ablation: read p_now / p_future / p_bc as the neutral row (the rules without predictions).
    blank_predictions: bool = False
    # Control period, used only when info carries no "time".
    dt_s: float = 0.05

    def __post_init__(self) -> None:
        probs = ("va_threshold", "shift_threshold", "shift_release", "overlap_threshold",
                 "bc_threshold", "quiet_max_p_now", "quiet_max_p_future", "quiet_min_p_silence",
                 "dominance_share", "fallback_max_p")
        for name in probs:
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {v}")
        if self.shift_release > self.shift_threshold:
            raise ConfigError(f"shift_release ({self.shift_release}) must be <= shift_threshold "
                              f"({self.shift_threshold})")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name not in probs and isinstance(v, float) and f.name != "snr_bad_db" and v < 0:
                raise ConfigError(f"{f.name} must be >= 0, got {v}")
        if self.snr_good_db <= self.snr_bad_db:
            raise ConfigError(f"snr_good_db ({self.snr_good_db}) must exceed snr_bad_db ({self.snr_bad_db})")
        if self.latency_bad_s <= 0 or self.dt_s <= 0:
            raise ConfigError("latency_bad_s and dt_s must be > 0")
        if self.dominance_acquisition_ratio is not None and self.dominance_acquisition_ratio < 1:
            raise ConfigError(f"dominance_acquisition_ratio must be >= 1 or null, got "
                              f"{self.dominance_acquisition_ratio}")


@dataclass(frozen=True)
class Thresholds:
    """The thresholds in force at one step, after degradation."""

    degradation: float
    shift: float
    overlap: float
    bc: float
    quiet_max_p_now: float
    quiet_max_p_future: float
    quiet_min_p_silence: float
    silence_s: float
    dominance_silence_s: float


def degradation(cfg: MediatorConfig, quality: np.ndarray, robot: np.ndarray) -> float:
    """Degradation of one observation (its ``quality`` and ``robot`` blocks): 0 = clean input,
    1 = as degraded as the config cares about (see the module doc)."""
    visible = quality[_FACES] > 0.5
    on = robot[_GAZE_ON] > 0.5
    if on.any():
        face = float(not visible[on].all())  # the face being looked at is missing
    else:
        face = float(not visible.any())  # in transit or at the group: at least one face
    snr_obs = quality[_SNR]
    if cfg.ignore_zero_snr and np.all(snr_obs == 0.0):
        snr = 0.0  # the env reports 0 when the perception has no audio at all (va_only, swb)
    else:
        snr_db = float(np.min(snr_obs)) * CLEAN_SNR_DB
        snr = float(np.clip((cfg.snr_good_db - snr_db) / (cfg.snr_good_db - cfg.snr_bad_db), 0.0, 1.0))
    latency = float(np.clip(quality[_LATENCY] / cfg.latency_bad_s, 0.0, 1.0))
    return float(np.clip(max(cfg.face_weight * face, cfg.snr_weight * snr,
                             cfg.latency_weight * latency), 0.0, 1.0))


def thresholds(cfg: MediatorConfig, d: float) -> Thresholds:
    m = cfg.threshold_margin * d
    return Thresholds(
        degradation=d,
        shift=min(0.99, cfg.shift_threshold + m),
        overlap=min(0.99, cfg.overlap_threshold + m),
        bc=max(0.01, cfg.bc_threshold - m),
        # 0.5 / 0.5 is "nobody predicted": the bound never goes below it.
        quiet_max_p_now=max(0.5, cfg.quiet_max_p_now - m),
        quiet_max_p_future=max(0.5, cfg.quiet_max_p_future - m),
        quiet_min_p_silence=min(1.0, cfg.quiet_min_p_silence + m),
        silence_s=cfg.silence_s + cfg.silence_extra_s * d,
        dominance_silence_s=cfg.dominance_silence_s + cfg.silence_extra_s * d,
    )


class MediatorPolicy:
    name = "mmvap"

    def __init__(self, config: MediatorConfig | None = None):
        self.config = config or MediatorConfig()
        self.clock = Clock(self.config.dt_s)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.clock.reset()
        self.gaze = GAZE_GROUP
        self.holder: int | None = None
        self.last: Thresholds | None = None  # thresholds of the last step, for inspection
        self._active_since: list[float | None] = [None, None]
        self._bc_run = [False, False]
        self._bc_expected_until = [-np.inf, -np.inf]
        self._shift_since: float | None = None
        self._predicted = False
        self._last_intervention: float | None = None
        self._intervened_this_silence = False
        self._addressee: int | None = None
        self._degradation: float | None = None
        self._t_prev: float | None = None

    # -- helpers ---------------------------------------------------------------------------

    def _update_runs(self, t: float, active: list[bool], p_bc: np.ndarray, th: Thresholds) -> None:
        cfg = self.config
        for s in (0, 1):
            if p_bc[s] >= th.bc:
                self._bc_expected_until[s] = t + cfg.bc_memory_s
            if not active[s]:
                self._active_since[s] = None
                self._bc_run[s] = False
                continue
            if self._active_since[s] is None:
                self._active_since[s] = t
                # A listener run announced by BC-pred is a backchannel.
                self._bc_run[s] = self.holder is not None and s != self.holder and (
                    t <= self._bc_expected_until[s])
            elif self._bc_run[s] and t - self._active_since[s] > cfg.bc_max_s:
                self._bc_run[s] = False  # too long for a backchannel: a real turn

    def _smoothed_degradation(self, t: float, d: float) -> float:
        """Exponential average over ``degradation_tau_s``: per-frame face dropout should make the
        policy steadily cautious, not flicker its thresholds. Starts at the first value."""
        if self._degradation is None or self.config.degradation_tau_s <= 0:
            self._degradation = d
        else:
            dt = max(0.0, t - (self._t_prev if self._t_prev is not None else t))
            a = 1.0 - np.exp(-dt / self.config.degradation_tau_s)
            self._degradation += a * (d - self._degradation)
        self._t_prev = t
        return self._degradation

    def _settled(self, s: int, t: float) -> bool:
        since = self._active_since[s]
        return since is not None and t - since >= self.config.hangover_s - 1e-9

    def _update_holder(self, t: float, active: list[bool], p_future: np.ndarray, th: Thresholds) -> None:
        if self.holder is None:
            settled = [self._settled(s, t) for s in (0, 1)]
            if any(settled):
                self.holder = int(np.argmax(settled)) if settled[0] != settled[1] else \
                    int(np.argmin([self._active_since[0], self._active_since[1]]))
            return
        other = 1 - self.holder
        if not self._settled(other, t) or self._bc_run[other]:
            return
        if not active[self.holder] or p_future[other] >= th.overlap:
            self.holder = other
            self._predicted = False
            self._shift_since = None

    # -- the step --------------------------------------------------------------------------

    def act(self, obs: Mapping[str, Any] | np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        cfg = self.config
        o = as_obs_dict(obs)
        t = self.clock.tick(info)
        vap, inter = o["vap"], o["interaction"]
        va, p_now, p_future, p_bc = vap[_VA], vap[_P_NOW], vap[_P_FUTURE], vap[_P_BC]
        p_silence = float(vap[_P_SILENCE])
        if cfg.blank_predictions:
            p_now, p_future, p_bc = _NEUTRAL_P_NOW, _NEUTRAL_P_FUTURE, _NEUTRAL_P_BC
            p_silence = 1.0  # the rules alone: no prediction says anyone will speak
        d = degradation(cfg, o["quality"], o["robot"])
        th = thresholds(cfg, self._smoothed_degradation(t, d))
        self.last = th
        active = [bool(va[0] > cfg.va_threshold), bool(va[1] > cfg.va_threshold)]

        self._update_runs(t, active, p_bc, th)
        self._update_holder(t, active, p_future, th)

        # Gaze from the floor.
        if self.holder is None:
            gaze = GAZE_GROUP
        else:
            holder, other = self.holder, 1 - self.holder
            gaze = holder
            bc_other = self._bc_run[other] or p_bc[other] >= th.bc
            # S-pred reads p_future; in a mutual silence the Shift event's p_now counts too
            # (the listener is due within 0.6 s).
            shift_score = p_future[other] if any(active) else max(p_future[other], p_now[other])
            if active[other] and active[holder] and not bc_other and p_future[other] >= th.overlap:
                gaze = other  # overlap: to the one taking or contesting the floor
            elif not bc_other and shift_score >= th.shift:
                if self._shift_since is None:
                    self._shift_since = t
                if t - self._shift_since >= cfg.shift_confirm_s - 1e-9:
                    self._predicted = True
            else:
                self._shift_since = None
                if self._predicted and (shift_score < cfg.shift_release or bc_other):
                    self._predicted = False  # the predicted shift did not come: a hold
            if self._predicted:
                gaze = other

        # Mediation.
        silence = float(inter[_SILENCE])
        robot_speaking = inter[_ROBOT_SPEAKING] > 0.5
        if silence <= 0 or any(active):
            self._intervened_this_silence = False
        share = inter[_SHARE]
        addressee = less_talkative(share)
        dominant = share.max() >= cfg.dominance_share
        if cfg.dominance_acquisition_ratio is not None:
            lo, hi = sorted(inter[_ACQUISITIONS])
            dominant = dominant or (hi > 0 and hi >= cfg.dominance_acquisition_ratio * lo)
        needed = th.dominance_silence_s if dominant else th.silence_s
        quiet = (p_silence >= th.quiet_min_p_silence - _EPS
                 and p_now.max() <= th.quiet_max_p_now + _EPS
                 and p_future.max() <= th.quiet_max_p_future + _EPS and p_bc.max() < th.bc)
        spaced = (self._last_intervention is None
                  or t - self._last_intervention >= cfg.min_seconds_between_interventions)
        confident = max(p_now.max(), p_future.max()) > cfg.fallback_max_p
        if cfg.fallback_silence_s is not None and not quiet and not confident and p_bc.max() < th.bc:
            # A silence this long is an opportunity whatever the (maybe uninformative) model says.
            fallback = cfg.fallback_silence_s + cfg.silence_extra_s * th.degradation
            if silence >= fallback - cfg.orient_lead_s - _EPS:
                quiet, needed = True, fallback
        can_prompt = (silence > 0 and not any(active) and not robot_speaking and quiet and spaced
                      and not self._intervened_this_silence and self.holder is not None)
        intervention = NO_INTERVENTION
        if can_prompt and silence >= needed - cfg.orient_lead_s - _EPS:
            gaze = addressee  # orient to the less talkative person before prompting
            if silence >= needed - _EPS:
                intervention = ADDRESS_A + addressee
                self._last_intervention = t
                self._intervened_this_silence = True
                self._addressee = addressee
        if robot_speaking and self._addressee is not None and cfg.gaze_on_addressee_while_prompting:
            gaze = self._addressee
        elif not robot_speaking and intervention == NO_INTERVENTION:
            self._addressee = None  # the prompt is over: back to following the floor

        self.gaze = gaze
        return action(gaze, intervention)
