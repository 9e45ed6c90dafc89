"""Scoring of a mediation episode: the same code scores every policy.

An episode is a :class:`EpisodeTimeline`: the recording's voice activity, what the robot's gaze
was physically on, and the interventions it made, all on one time base (``frame_rate`` Hz,
frame ``i`` covering ``[i / rate, (i + 1) / rate)``). :func:`score_episode` returns an
:class:`EpisodeScores`. The definitions (DESIGN.md, "Scoring"; parameters in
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
  already on them at the start of the anticipation window counts as arriving at that start.
  If the gaze never reaches them before the next transfer, the shift has no latency and counts
  as not within 300 ms. Reported: the median and the share within ``quick_shift_s`` (300 ms).
- **False gaze shifts per minute**: the gaze moved onto a person who does not hold the floor
  then and does not take it within ``false_shift_horizon_s`` (2 s).
- **Interventions** last ``intervention_s``. *Inappropriate*: started while someone speaks (the
  holder, or a listener's backchannel), or someone starts speaking while the robot speaks (a
  collision: the robot cut into a pause that was a hold, or into the gap before a shift).
  *Opportunities*: a mutual silence that lasts at least ``opportunity_silence_s``, or a mutual
  silence of at least ``dominance_gap_s`` while one person has had at least
  ``dominance_share`` of the speech in the last ``dominance_window_s``. *Appropriate*: not
  inappropriate, started inside an opportunity's silence, addressed to the less talkative
  person (speech so far; for a dominance opportunity, the non-dominant one). *Missed
  opportunity*: one in which no appropriate intervention started. *Intervention latency*: from
  the silence's start to the robot's onset, for appropriate interventions.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.floor import NOBODY, FloorConfig, floor_holder, floor_transfers, ipus

SPEAKER_NAMES = ("A", "B")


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
    addressed to speaker 0 (A) or 1 (B)."""

    start: float
    addressee: int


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
    """

    va: np.ndarray
    gaze: np.ndarray
    interventions: list[Intervention] = field(default_factory=list)
    frame_rate: float = 20.0
    head_travel: float | None = None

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


@dataclass
class EpisodeScores:
    """Every metric of one episode (None where there was nothing to measure)."""

    duration_s: float
    gaze_correctness: float | None
    shifts: int
    shift_latency_median_s: float | None
    shift_within_quick: float | None
    false_gaze_shifts_per_min: float
    interventions: int
    inappropriate: int
    inappropriate_rate: float | None
    collisions: int
    appropriate: int
    opportunities: int
    missed_opportunities: int
    mediation_recall: float | None
    intervention_latency_median_s: float | None
    head_travel_per_min: float | None
    shift_latencies_s: list[float | None] = field(default_factory=list, repr=False)

    def as_dict(self) -> dict:
        return asdict(self)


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


def opportunities(va: np.ndarray, frame_rate: float, config: ScoringConfig | None = None) -> list[Opportunity]:
    """Mediation opportunities in a recording's voice activity."""
    cfg = config or ScoringConfig()
    va = np.asarray(va) > 0.5
    silent = ~va.any(axis=1)
    spoken = np.cumsum(va, axis=0)  # frames of speech so far, per speaker
    window = int(round(cfg.dominance_window_s * frame_rate))
    found = []
    for s, e in ipus(silent):
        if s == 0 or e == len(va):
            continue  # before the first or after the last speech: not a silence inside talk
        length = (e - s) / frame_rate
        so_far = spoken[s - 1]
        quieter = int(np.argmin(so_far)) if so_far[0] != so_far[1] else 0
        if length >= cfg.opportunity_silence_s:
            found.append(Opportunity(s / frame_rate, e / frame_rate, "long_silence", quieter))
            continue
        if length >= cfg.dominance_gap_s:
            lo = max(0, s - window)
            recent = spoken[s - 1] - (spoken[lo - 1] if lo > 0 else 0)
            total = recent.sum()
            if total > 0 and recent.max() / total >= cfg.dominance_share:
                found.append(Opportunity(s / frame_rate, e / frame_rate, "dominance",
                                         int(np.argmin(recent))))
    return found


def score_episode(timeline: EpisodeTimeline, config: ScoringConfig | None = None) -> EpisodeScores:
    cfg = config or ScoringConfig()
    va, gaze, rate = timeline.va, timeline.gaze, timeline.frame_rate
    n = len(va)
    minutes = n / rate / 60.0
    fcfg = _floor_config(cfg, rate)
    holder = floor_holder(va, fcfg)
    ok = expected_gaze(va, rate, cfg)

    # Gaze correctness over the frames where someone holds the floor.
    held = holder != NOBODY
    on_expected = np.zeros(n, dtype=bool)
    for spk in (0, 1):
        on_expected |= (gaze == spk) & ok[:, spk]
    correctness = float(on_expected[held].mean()) if held.any() else None

    # Shift gaze latency.
    windows = _anticipation_windows(va, rate, cfg)
    latencies: list[float | None] = []
    for k, (start, onset, to) in enumerate(windows):
        end = windows[k + 1][1] if k + 1 < len(windows) else n
        on = np.flatnonzero(gaze[start:end] == to)
        latencies.append(None if len(on) == 0 else (start + int(on[0]) - onset) / rate)
    found = [x for x in latencies if x is not None]
    median_latency = float(np.median(found)) if found else None
    quick = (sum(1 for x in found if x <= cfg.quick_shift_s) / len(latencies)) if latencies else None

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

    # Interventions and opportunities.
    opps = opportunities(va, rate, cfg)
    length = int(round(cfg.intervention_s * rate))
    onsets = np.zeros((n, 2), dtype=bool)
    onsets[1:] = va[1:] & ~va[:-1]
    inappropriate = collisions = appropriate = 0
    covered = set()
    latencies_iv = []
    for iv in timeline.interventions:
        f = int(round(iv.start * rate))
        if not 0 <= f < n:
            continue
        speaking = bool(va[f].any())
        collision = bool(onsets[f + 1:min(n, f + length)].any())
        if speaking or collision:
            inappropriate += 1
            collisions += int(collision and not speaking)
            continue
        for j, o in enumerate(opps):
            if o.start <= iv.start < o.end:
                if iv.addressee == o.addressee:
                    appropriate += 1
                    if j not in covered:
                        covered.add(j)
                        latencies_iv.append(iv.start - o.start)
                break
    n_iv = len(timeline.interventions)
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
        opportunities=len(opps),
        missed_opportunities=len(opps) - len(covered),
        mediation_recall=len(covered) / len(opps) if opps else None,
        intervention_latency_median_s=float(np.median(latencies_iv)) if latencies_iv else None,
        head_travel_per_min=(timeline.head_travel / minutes
                             if timeline.head_travel is not None and minutes > 0 else None),
        shift_latencies_s=latencies,
    )

