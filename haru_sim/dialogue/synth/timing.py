"""A seeded turn-taking process: who speaks when, as a sequence of inter-pausal units (IPUs).

The process walks turn by turn. A turn is a run of IPUs by the floor holder separated by
same-speaker pauses (holds); it ends in a floor transfer (shift) to the other speaker whose
onset is the previous holder's last end plus a floor-transfer offset (negative = overlap), or
in an interruption (the listener starts inside the holder's IPU and the holder stops soon
after), or in a long mutual silence (a mediation opportunity). While one speaker holds the
floor, the other produces backchannels, each isolated by at least 1 s of their own silence (so
the VAP backchannel rule finds them). A dominance knob gives one speaker longer turns.

Durations go through a ``realize(speaker, kind, target_s, intonation)`` callback that returns
the duration actually produced (synthesised speech rarely matches a target exactly); the next
onset is placed from the realised end, so offsets and pauses are exact whatever the speech.
Without a callback the targets are used as they are (timing-only sampling, for fitting).

Distributions: IPU and backchannel lengths are log-normal; pauses are 180 ms plus a gamma
(shorter pauses would merge IPUs); offsets are a two-component logistic mixture (a core and a wide
component for the heavy tails Switchboard has); overlaps deeper than the holder's last IPU are
redrawn, which moves the measured distribution up by ~0.15 s from the planned one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from haru_sim.dialogue.model import Event
from haru_sim.errors import ConfigError

#: realize(speaker, kind, target_s, intonation) -> (actual_s, payload)
Realize = Callable[[int, str, float, str], tuple[float, Any]]


@dataclass
class TimingConfig:
    """Knobs of the turn-taking process (seconds unless named otherwise).

    Defaults fitted to Switchboard train (1,283 calls) with the definitions of
    :mod:`haru_sim.dialogue.stats`, in two fits. The first set the offsets, pauses, first IPUs
    and backchannels: timing-only samples (4 h per candidate, fixed seed), Nelder-Mead then a
    random local search on KS(offsets) + KS(pauses) + 0.5 KS(IPUs) plus a penalty on the offset
    peak's distance from Switchboard's; the backchannel placement density was scaled until the
    planted rate matched ``backchannels_per_hour`` in the full pipeline. Its turns were set by
    hand to the 1-4 s most corpora show (3.2 s; Switchboard's average 10.9 s, KS 0.38), which
    gave about 40 long mutual silences an hour (Switchboard 3.3): that timing is kept as the
    named preset ``mediation_rich`` (:data:`MEDIATION_RICH`, :func:`timing_preset`).

    The second (``haru-sim corpus fit-timing``, :mod:`haru_sim.dialogue.synth.fit`: 5 h per
    candidate, seed 0, a grid then Nelder-Mead, 5 parameters) fitted the turn length and the
    long-silence rate: ``ipus_per_turn`` 1.7 -> 4.064, ``later_ipu_mu`` -0.70 -> 0.172 and
    ``later_ipu_sigma`` 0.90 -> 0.85 (later IPUs as long as Switchboard's, not short tails),
    ``offset_wide_p`` 0.69 -> 0.703, ``offset_wide_scale`` 0.81 -> 0.595 (a thinner offset
    tail: most long silences were late floor transfers), ``long_silence_p`` 0.01 -> 0.001;
    then ``backchannels_per_hour`` 300 -> 110, since on the longer turns 300 planted about 600
    backchannels an hour (110: about 290; the check below is with 300, and with 110 a 5 h
    sample has KS turns 0.069, offsets 0.107, IPUs 0.088 and 6.0 long silences an hour).
    Check on fresh 5 h samples (seeds 1-3) against Switchboard train: KS turns 0.065-0.077
    (turn mean 8.6-8.9 s, median 6.0-6.4 s; Switchboard 10.9 / 5.6 s), long silences 4.0-5.0
    an hour (Switchboard 3.3), KS offsets 0.089-0.091, pauses 0.024-0.031, IPUs 0.126-0.130
    (IPU median 0.96 s; Switchboard 1.29 s), 45-46 % of transfers overlapped (Switchboard 38 %),
    offset peak 65-115 ms (Switchboard 150 ms). The offsets are a little worse than the first
    fit's (KS 0.023-0.037, 36-37 % overlapped): Switchboard has 10 offsets over 2.5 s an hour
    but most hold a short IPU of one speaker and are no mutual silence, which this process does
    not plant, so its offset tail is thinner than Switchboard's to match the silence rate.
    """

    # Floor-transfer offset: logistic(loc, scale) with prob 1 - wide_p, else logistic(wide_loc, wide_scale).
    offset_loc: float = 0.06
    offset_scale: float = 0.20
    offset_wide_p: float = 0.703
    offset_wide_loc: float = -0.41
    offset_wide_scale: float = 0.595
    # Same-speaker pause = 0.18 + gamma(pause_shape, pause_scale), kept under 2.9 s.
    pause_shape: float = 1.16
    pause_scale: float = 0.375
    # IPU length: lognormal(mu, sigma) clipped to [ipu_min, ipu_max]. The IPU that takes the floor
    # uses (ipu_mu, ipu_sigma), redrawn until longer than ``first_ipu_min`` (else no floor transfer
    # is measured); later IPUs of a turn use (later_ipu_mu, later_ipu_sigma).
    ipu_mu: float = -0.10
    ipu_sigma: float = 0.85
    later_ipu_mu: float = 0.172
    later_ipu_sigma: float = 0.85
    ipu_min: float = 0.25
    ipu_max: float = 8.0
    first_ipu_min: float = 1.05
    # Mean IPUs per turn (1 + geometric).
    ipus_per_turn: float = 4.064
    # Backchannels: the placement rate, per hour of dialogue. The placement density assumes the
    # mediation-rich timing's share of eligible listening time (21 %), where 300 plants about
    # 300/h; the fitted timing's long turns leave about twice as much, so 300 planted 595/h on
    # it and 110 plants about 290/h (timing-only, 5 h), the targets being SWDA val's 279 labels
    # an hour and SWB train's VAP-rule count of 258/h (CANDOR ~1,000/h is the knob's other end); length lognormal, median exp(-0.89) = 0.41 s
    # and sigma 0.40: SWDA val b acts have median 0.40 s, the VAP-rule ones in SWB train 0.43 s
    # with quartiles 0.33 / 0.56 s.
    backchannels_per_hour: float = 110.0
    bc_mu: float = -0.89
    bc_sigma: float = 0.40
    bc_max: float = 0.9
    # Share of transfers that are interruptions / long mutual silences; questions among turn ends.
    interruption_p: float = 0.05
    interruption_overlap: tuple[float, float] = (0.2, 0.6)
    long_silence_p: float = 0.001
    long_silence_range: tuple[float, float] = (2.5, 6.0)
    question_p: float = 0.15
    # Dominance of A, 0.5 = balanced: A's turns get 2*dominance times the extra IPUs and IPUs
    # (2*dominance)**0.7 times as long; B the same with 1 - dominance.
    dominance: float = 0.5
    start_silence: float = 0.5

    def validate(self) -> None:
        for name in ("interruption_p", "long_silence_p", "question_p", "offset_wide_p"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {v}")
        if not 0.05 <= self.dominance <= 0.95:
            raise ConfigError(f"dominance must be in [0.05, 0.95], got {self.dominance}")
        # Upper bounds keep a typo from planning millions of units (NaN fails every check).
        if not 0 <= self.backchannels_per_hour <= 3600:
            raise ConfigError(f"backchannels_per_hour must be in [0, 3600], got {self.backchannels_per_hour}")
        if not 1 <= self.ipus_per_turn <= 100:
            raise ConfigError(f"ipus_per_turn must be in [1, 100], got {self.ipus_per_turn}")


#: The mediation-rich timing: the hand-set turn lengths of the corpora made before the
#: Switchboard fit (``corpora/synth60``, the shipped models' training corpus, the demo's
#: evaluation corpora). Short turns (about 3.2 s, 1.7 IPUs) and a heavy offset tail give about
#: three times Switchboard's floor transfers per hour and about 40 long mutual silences per
#: hour (Switchboard 3.3): many events for a mediator to act on. Only these fields differ from
#: the Switchboard-fitted defaults.
MEDIATION_RICH: dict[str, float] = {
    "ipus_per_turn": 1.7,
    "later_ipu_mu": -0.70,
    "later_ipu_sigma": 0.90,
    "offset_wide_p": 0.69,
    "offset_wide_scale": 0.81,
    "long_silence_p": 0.01,
    "backchannels_per_hour": 300.0,
}
#: Named timings: ``switchboard`` (the defaults, fitted to Switchboard train) and
#: ``mediation_rich`` (:data:`MEDIATION_RICH`).
TIMING_PRESETS: tuple[str, ...] = ("switchboard", "mediation_rich")


def timing_preset(name: str) -> TimingConfig:
    """The :class:`TimingConfig` of a named timing (:data:`TIMING_PRESETS`)."""
    if name == "switchboard":
        return TimingConfig()
    if name == "mediation_rich":
        return replace(TimingConfig(), **MEDIATION_RICH)
    raise ConfigError(f"unknown timing preset {name!r}; valid: {', '.join(TIMING_PRESETS)}")


@dataclass
class Unit:
    """One planned-and-realised stretch of speech. ``kind`` is "ipu" or "backchannel";
    ``intonation`` is "continuing" (a hold follows), "falling" (turn end), "rising" (question)
    or "backchannel"; ``realized`` is the length produced, and ``end - start`` is shorter than
    it when an interruption cut the unit off; ``payload`` is what ``realize`` returned."""

    speaker: int
    start: float
    end: float
    kind: str
    intonation: str
    payload: Any = None
    realized: float = 0.0


@dataclass
class Timeline:
    duration: float
    units: list[Unit] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)

    def va(self) -> tuple[np.ndarray, np.ndarray]:
        """Voice activity segments per speaker (sorted)."""
        out = []
        for k in (0, 1):
            seg = sorted((u.start, u.end) for u in self.units if u.speaker == k)
            out.append(np.asarray(seg, dtype=np.float64).reshape(-1, 2))
        return out[0], out[1]


_SPK = ("A", "B")


def _logistic(rng: np.random.Generator, loc: float, scale: float) -> float:
    u = rng.uniform(1e-6, 1 - 1e-6)
    return loc + scale * float(np.log(u / (1 - u)))


def sample_timeline(
    cfg: TimingConfig, duration: float, rng: np.random.Generator, realize: Realize | None = None
) -> Timeline:
    """Sample a dialogue's timeline of about ``duration`` seconds (the last turn ends before it)."""
    cfg.validate()
    if realize is None:
        def realize(spk, kind, target, inton):  # noqa: ANN001 - timing only
            return target, None
    tl = Timeline(duration=duration)
    holder = 0 if rng.random() < cfg.dominance else 1
    t = cfg.start_silence
    last_end = [0.0, 0.0]  # latest end of each speaker's speech
    # Backchannel placements per second of eligible listening (1 s clear of the listener's own
    # speech): eligible time is about 21 % of a dialogue, found by comparing planted rates with
    # backchannels_per_hour on 30-minute full-pipeline corpora.
    bc_density = cfg.backchannels_per_hour / 3600.0 / 0.21

    def draw_ipu(first: bool) -> float:
        mu, sigma = (cfg.ipu_mu, cfg.ipu_sigma) if first else (cfg.later_ipu_mu, cfg.later_ipu_sigma)
        # Dominance also lengthens the dominant speaker's IPUs (factor 1 when balanced).
        scale = (2 * (cfg.dominance if holder == 0 else 1 - cfg.dominance)) ** 0.7
        for _ in range(1000):
            d = float(np.clip(scale * np.exp(rng.normal(mu, sigma)), cfg.ipu_min, cfg.ipu_max))
            if not first or d > cfg.first_ipu_min:
                return d
        return cfg.first_ipu_min + 0.1

    while True:
        share = cfg.dominance if holder == 0 else 1 - cfg.dominance
        mean_extra = max(0.0, (cfg.ipus_per_turn - 1) * 2 * share)
        n = 1 + (rng.geometric(1 / (1 + mean_extra)) - 1 if mean_extra > 0 else 0)
        turn_units: list[Unit] = []
        turn_start = t
        for i in range(n):
            final = i == n - 1
            question = final and rng.random() < cfg.question_p
            inton = "rising" if question else ("falling" if final else "continuing")
            target = draw_ipu(first=i == 0)
            actual, payload = realize(holder, "ipu", target, inton)
            u = Unit(holder, t, t + actual, "ipu", inton, payload, actual)
            turn_units.append(u)
            if question:
                tl.events.append(Event("question", u.start, u.end, _SPK[holder]))
            if not final:
                pause = min(0.18 + float(rng.gamma(cfg.pause_shape, cfg.pause_scale)), 2.9)
                tl.events.append(Event("hold", u.end, u.end + pause, _SPK[holder]))
                t = u.end + pause
        if turn_units[-1].end > duration - 1.0:
            # Do not let the dialogue end inside a turn: drop the turn if it runs over.
            if turn_units[0].start < duration - 1.0 and turn_units[-1].end <= duration:
                tl.units.extend(turn_units)
            else:
                # ... and the transfer into it (its region ends at this turn's onset).
                tl.events = [e for e in tl.events if e.start < turn_start and not (
                    e.kind in ("shift", "long_silence") and e.end >= turn_start - 1e-9)]
            break
        tl.units.extend(turn_units)
        last = turn_units[-1]
        nxt = 1 - holder
        r = rng.random()
        onset = last.start + rng.uniform(0.35, 0.7) * (last.end - last.start)
        if (r < cfg.interruption_p and last.end - last.start > 1.0 and not question
                and onset > last_end[nxt] + 0.2):
            cut = onset + rng.uniform(*cfg.interruption_overlap)
            if cut < last.end:
                last.end = cut
                last.intonation = "continuing"  # cut mid-utterance: no turn-final fall
            tl.events.append(Event("interruption", onset, last.end, _SPK[nxt]))
        elif cfg.interruption_p <= r < cfg.interruption_p + cfg.long_silence_p:
            onset = last.end + rng.uniform(*cfg.long_silence_range)
            tl.events.append(Event("long_silence", last.end, onset, None))
        else:
            # The new onset must come after the start of the holder's last IPU (else onset order,
            # and so the measured offset, change): redraw overlaps deeper than that IPU allows.
            floor_t = max(last.start + 0.3, last_end[nxt] + 0.2)
            for _ in range(50):
                off = (_logistic(rng, cfg.offset_wide_loc, cfg.offset_wide_scale)
                       if rng.random() < cfg.offset_wide_p
                       else _logistic(rng, cfg.offset_loc, cfg.offset_scale))
                if last.end + off >= floor_t:
                    break
            onset = max(last.end + off, floor_t)
        onset = max(onset, last_end[nxt] + 0.2)
        lo, hi = sorted((last.end, onset))
        tl.events.append(Event("shift", lo, hi, _SPK[nxt]))
        # Backchannels by the listener during this turn, clear of their own speech by 1 s.
        _place_backchannels(cfg, rng, tl, turn_units, nxt, last_end[nxt], onset, bc_density, realize)
        last_end[holder] = max(last_end[holder], last.end)
        holder, t = nxt, onset
    tl.units.sort(key=lambda u: u.start)
    tl.events.sort(key=lambda e: e.start)
    return tl


def _place_backchannels(cfg, rng, tl, turn_units, listener, listener_free, next_onset, density, realize):
    lo = max(turn_units[0].start, listener_free + 1.0)
    hi = min(turn_units[-1].end, next_onset - 1.0)
    if hi - lo < 0.3 or cfg.backchannels_per_hour <= 0:
        return
    n = rng.poisson(density * (hi - lo))
    if n == 0:
        return
    pos = np.sort(rng.uniform(lo, hi, size=n))
    # Prefer the holder's pause and IPU ends, where people backchannel.
    ends = np.array([u.end for u in turn_units])
    t_prev = -np.inf
    for p in pos:
        if rng.random() < 0.6:
            near = ends[np.argmin(np.abs(ends - p))]
            p = near + rng.uniform(-0.3, 0.2)
        target = float(np.clip(np.exp(rng.normal(cfg.bc_mu, cfg.bc_sigma)), 0.15, cfg.bc_max))
        if p < lo or p < t_prev + 1.0:
            continue
        actual, payload = realize(listener, "backchannel", target, "backchannel")
        actual = min(actual, cfg.bc_max)
        if p + actual > hi:
            continue
        tl.units.append(Unit(listener, p, p + actual, "backchannel", "backchannel", payload, actual))
        tl.events.append(Event("backchannel", p, p + actual, _SPK[listener]))
        t_prev = p + actual
