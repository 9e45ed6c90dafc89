"""Calibrated perception: MM-VAP outputs of a chosen quality, simulated from the true future.

This is a **simulation of a predictor, not a predictor**. It reads the true future voice activity
of a dialogue (50 Hz frames) and degrades it into the arrays a trained MM-VAP produces
(:func:`haru_sim.vap.evaluate.model_outputs`): ``va_probs (T, 2)`` and the 256-state projection
distribution ``vap_probs (T, 256)``. ``p_now``, ``p_future``, ``p_bc`` and the zero-shot events
then follow by the project's own code (:mod:`haru_sim.vap.zero_shot`, :mod:`haru_sim.vap.metrics`),
so a mediator can be run behind "a perception as good as backbone X reports" on real human
timing (see docs/vap_events.md for the events and metrics).

The noise model (:class:`NoiseModel`), per frame ``t`` and speaker ``s``
-------------------------------------------------------------------------
1. **Limited lead time.** The simulated predictor sees the true future only up to
   ``lead_time`` seconds ahead: frames ``t + 1 .. t + L`` (``L = round(lead_time * 50)``) and
   never later ones (nor frames past the end of the recording). Each of the codebook's 8 bins
   (2 speakers x 0.2/0.4/0.6/0.8 s, :mod:`haru_sim.vap.codebook`) is active when at least half
   its frames are; a bin whose frames all lie within the lead is known exactly, a bin partly
   beyond it is decided where the known frames already settle it, and otherwise active with the
   **history guess**: ``r[t, s]``, an exponential moving average (time constant
   ``history_time``) of the speaker's past and present activity, i.e. "whoever has been talking
   goes on". With ``lead_time = 0`` every bin is the history guess, which depends on frames
   ``<= t`` only: no foresight.
2. **Temporal blur.** The bin probabilities are smoothed over time by a causal exponential
   moving average (time constant ``blur_time``): the predictor reacts late and smears onsets.
   Causal, so it reads nothing beyond what step 1 read.
3. **Per-frame noise.** Independent AR(1) Gaussian noise per bin (unit variance, correlation
   time ``noise_time``) scaled by ``noise_sd`` is added in logit space (probabilities first
   clipped to ``[1e-4, 1 - 1e-4]``; skipped when ``noise_sd = 0``). It is what makes events
   misclassified: correlated over a few hundred milliseconds, it does not average away over an
   event region.
4. **Per-call variability.** Each dialogue draws its own quality: with ``z ~ N(0, 1)`` per call
   and ``c = exp(call_sd * z - call_sd**2 / 2)`` (mean 1), the call's ``noise_sd`` is multiplied
   by ``c`` and, where ``c > 1``, its lead time divided by ``c``: a hard call is both noisier and
   less far-sighted (no call sees beyond ``lead_time``). The spread also smooths the steps a hard
   lead time makes (a bin is either seen or guessed).
5. **State confusion.** Each bin is flipped with probability ``confusion`` (in ``[0, 0.5]``):
   the true state's mass is spread over the states that differ from it in some bins, the
   closest (one flipped bin) most. At ``confusion = 0.5`` every bin is a coin toss: the uniform
   distribution, chance exactly.
6. **The 256 states** are the product of the 8 bin probabilities (bins independent given the
   frame). With every knob at its perfect value (:meth:`NoiseModel.perfect`) the distribution
   is the one-hot of the true projection state, the oracle
   (:func:`haru_sim.vap.codebook.labels_from_va`) on every frame that has a full 2 s future.
7. **VA head.** ``va_probs`` is the current frame's true activity with AR(1) logit noise
   ``va_noise_sd`` (same clipping and correlation time); exact when ``va_noise_sd = 0``.

All randomness comes from the ``numpy.random.Generator`` passed in: the same seed gives the same
arrays. ``quality`` in ``[0, 1]`` maps to all knobs at once (:func:`ladder`: 0 = chance, 1 = the
oracle; ``calibration: ladder:<q>`` in an env config, :func:`resolve_calibration`). :func:`fit` searches that quality plus one noise scale for the near bins (0-1, read by
S/H and BC-pred) and one for the far bins (2-3, read by S-pred) on Switchboard train calls so
that the event scores, with thresholds tuned on those calls, match a target table; the result is
stored as JSON (:class:`CalibratedPoint`) with the target's source, and :func:`main` is the
command line (``python -m haru_sim.vap.calibrated fit|table|list``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from haru_sim.dialogue.model import Dialogue
from haru_sim.errors import ConfigError
from haru_sim.paths import ASSETS_DIR
from haru_sim.vap.codebook import DEFAULT_FRAME_RATE, ProjectionCodebook, as_binary_va
from haru_sim.vap.events import EventConfig, Events, extract_events
from haru_sim.vap.metrics import EventResult, evaluate, tune_threshold
from haru_sim.vap.probabilities import SILENCE_BINS
from haru_sim.vap.zero_shot import EVENT_SCORE, EventScores

#: Where the fitted points ship.
CALIBRATED_DIR = ASSETS_DIR / "mmvap" / "calibrated"  # a checkout's or the wheel's package data
#: The events a target table may name and the fit matches.
FIT_EVENTS: tuple[str, ...] = ("S/H", "S-pred", "BC-pred")
_CLIP = 1e-4  # probabilities are clipped to [1e-4, 1 - 1e-4] before logit noise
_N_BINS = 4


# ---- the knobs -------------------------------------------------------------------------------
@dataclass(frozen=True)
class NoiseModel:
    """The knobs of the simulated predictor (module docstring, steps 1-7). Seconds throughout.

    Per-bin-group scales: ``near_scale`` multiplies ``noise_sd`` for bins 0-1 (the next 0.6 s,
    read by S/H and BC-pred) and ``far_scale`` for bins 2-3 (0.6-2 s, read by S-pred).
    """

    lead_time: float = 2.0  # foresight: true future frames seen, s (2.0 = the whole horizon)
    history_time: float = 1.0  # EMA time constant of the history guess beyond the lead, s
    blur_time: float = 0.0  # causal EMA time constant smoothing the bin probabilities, s
    noise_sd: float = 0.0  # logit-space AR(1) noise per bin
    noise_time: float = 0.3  # correlation time of that noise, s
    near_scale: float = 1.0  # noise multiplier for bins 0-1
    far_scale: float = 1.0  # noise multiplier for bins 2-3
    call_sd: float = 0.0  # per-call log-normal spread of the noise (quality drawn per dialogue)
    confusion: float = 0.0  # probability that a bin is flipped, 0..0.5
    va_noise_sd: float = 0.0  # logit-space AR(1) noise on va_probs

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"NoiseModel.{f.name} must be a finite number >= 0, got {value!r}",
                                  field=f.name)
        if self.confusion > 0.5:
            raise ConfigError(f"NoiseModel.confusion must be in [0, 0.5], got {self.confusion}",
                              field="confusion")
        for name in ("history_time", "noise_time"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"NoiseModel.{name} must be > 0 seconds", field=name)

    @classmethod
    def perfect(cls) -> NoiseModel:
        """Every knob at its perfect value: the oracle's one-hot distribution."""
        return cls()

    @classmethod
    def from_dict(cls, data: Mapping[str, object], source: str = "noise model") -> NoiseModel:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"{source}: unknown NoiseModel fields {unknown}; valid: {sorted(known)}",
                              source=source)
        try:
            return cls(**{k: float(v) for k, v in data.items()})  # type: ignore[arg-type]
        except (TypeError, ValueError) as e:
            if isinstance(e, ConfigError):
                raise ConfigError(f"{source}: {e}", source=source, field=e.field) from None
            raise ConfigError(f"{source}: bad NoiseModel value ({e})", source=source) from None


# The ladder's worst values (quality 0); quality 1 is NoiseModel.perfect().
_LADDER_MAX = {"blur_time": 0.3, "call_sd": 0.4, "va_noise_sd": 3.0}
_LADDER_NOISE_CAP = 1000.0


def ladder(quality: float) -> NoiseModel:
    """The one-parameter family from chance (0) to the oracle (1).

    ``lead_time = 1 + q`` s, ``blur_time = 0.3 (1 - q)`` s,
    ``noise_sd = 8 ((1 - q) / q) ** 0.9`` (capped at 1000; the power spreads S/H roughly evenly
    from 0.5 to 1 over ``q`` on Switchboard),
    ``call_sd = 0.4 (1 - q)``, ``confusion = 0.5 (1 - q)**2``, ``va_noise_sd = 3 (1 - q)``: every
    knob moves towards its perfect value as ``q`` grows, so event scores rise with ``q``; at
    ``q = 0`` the bins are coin tosses (chance exactly). The lead time only spans 1-2 s here
    because it acts in steps (S-pred needs about 1 s of foresight at all); vary
    ``NoiseModel.lead_time`` itself to study foresight or latency.
    """
    q = float(quality)
    if not 0.0 <= q <= 1.0 or not math.isfinite(q):
        raise ConfigError(f"quality must be in [0, 1], got {quality!r}", field="quality")
    bad = 1.0 - q
    return NoiseModel(
        lead_time=1.0 + q,
        blur_time=_LADDER_MAX["blur_time"] * bad,
        noise_sd=_LADDER_NOISE_CAP if q == 0 else min(_LADDER_NOISE_CAP, 8.0 * (bad / q) ** 0.9),
        call_sd=_LADDER_MAX["call_sd"] * bad,
        confusion=0.5 * bad**2,
        va_noise_sd=_LADDER_MAX["va_noise_sd"] * bad,
    )


# ---- the simulation --------------------------------------------------------------------------
@dataclass(frozen=True)
class NoiseDraw:
    """The random numbers of one dialogue, drawn once so that knobs can be varied on the same
    draw (the fit compares settings on common random numbers)."""

    bins: np.ndarray  # (T, 2, n_bins) standard normal innovations for the bin noise
    va: np.ndarray  # (T, 2) standard normal innovations for the VA-head noise
    call_z: float  # the dialogue's quality draw

    @classmethod
    def draw(cls, n_frames: int, rng: np.random.Generator, n_bins: int = _N_BINS) -> NoiseDraw:
        return cls(bins=rng.standard_normal((n_frames, 2, n_bins)),
                   va=rng.standard_normal((n_frames, 2)), call_z=float(rng.standard_normal()))


def _ar1(innovations: np.ndarray, correlation_frames: float) -> np.ndarray:
    """Unit-variance AR(1) along axis 0 from standard normal innovations, started stationary."""
    rho = math.exp(-1.0 / max(correlation_frames, 1e-9))
    x = innovations * math.sqrt(1.0 - rho * rho)
    x[0] = innovations[0]
    return lfilter([1.0], [1.0, -rho], x, axis=0)


def _ema(x: np.ndarray, time_frames: float) -> np.ndarray:
    """Causal exponential moving average along axis 0 (starts at ``x[0]``)."""
    if time_frames <= 0:
        return x
    a = math.exp(-1.0 / time_frames)
    y, _ = lfilter([1.0 - a], [1.0, -a], x, axis=0, zi=(a * x[:1]).reshape((1,) + x.shape[1:]))
    return y


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, _CLIP, 1.0 - _CLIP)
    return np.log(p) - np.log1p(-p)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def bin_probabilities(va: np.ndarray, model: NoiseModel, draw: NoiseDraw,
                      codebook: ProjectionCodebook | None = None) -> np.ndarray:
    """``(T, 2, n_bins)`` P(speaker active in bin) of the simulated predictor (steps 1-5)."""
    cb = codebook or ProjectionCodebook()
    active = as_binary_va(va)
    if active.ndim != 2:
        raise ValueError(f"voice activity must be (n_frames, 2), got shape {active.shape}")
    n = len(active)
    if draw.bins.shape != (n, 2, cb.n_bins):
        raise ValueError(f"noise draw of shape {draw.bins.shape} for {n} frames and {cb.n_bins} bins")
    fr = cb.frame_rate
    call = math.exp(model.call_sd * draw.call_z - model.call_sd**2 / 2)  # > 1: a worse call
    lead = int(round(model.lead_time / max(call, 1.0) * fr))  # lead_time is a bound
    csum = np.zeros((n + 1, 2), dtype=np.int64)
    np.cumsum(active, axis=0, out=csum[1:])
    history = _ema(active.astype(np.float64), model.history_time * fr)  # (T, 2), frames <= t
    t = np.arange(n)
    probs = np.empty((n, 2, cb.n_bins))
    for b, (off, width) in enumerate(zip(cb.bin_offsets, cb.bin_frames, strict=True)):
        lo = t + 1 + off
        # Known frames: inside the lead and inside the recording.
        hi_known = np.minimum(np.minimum(lo + width, t + 1 + lead), n)
        lo_c = np.minimum(lo, n)
        n_known = np.maximum(hi_known - lo_c, 0)
        known_active = csum[np.maximum(hi_known, lo_c)] - csum[lo_c]  # (T, 2)
        need = math.ceil(cb.threshold * width)
        unknown = (width - n_known)[:, None]
        settled_on = known_active >= need
        settled_off = known_active + unknown < need
        probs[:, :, b] = np.where(settled_on, 1.0, np.where(settled_off, 0.0, history))
    probs = _ema(probs, model.blur_time * fr)
    if model.noise_sd > 0:
        scale = model.noise_sd * call
        per_bin = np.array([model.near_scale if b < 2 else model.far_scale for b in range(cb.n_bins)])
        noise = _ar1(draw.bins, model.noise_time * fr) * (scale * per_bin)
        probs = _sigmoid(_logit(probs) + noise)
    if model.confusion > 0:
        probs = model.confusion + (1.0 - 2.0 * model.confusion) * probs
    return probs


def va_probabilities(va: np.ndarray, model: NoiseModel, draw: NoiseDraw,
                     frame_rate: float = DEFAULT_FRAME_RATE) -> np.ndarray:
    """``(T, 2)`` float32 VA-head output: the true current activity with logit noise (step 7)."""
    active = as_binary_va(va).astype(np.float64)
    if model.va_noise_sd <= 0:
        return active.astype(np.float32)
    noise = _ar1(draw.va, model.noise_time * frame_rate) * model.va_noise_sd
    return _sigmoid(_logit(active) + noise).astype(np.float32)


def states_from_bins(probs: np.ndarray) -> np.ndarray:
    """``(T, 4**n_bins)`` product distribution from ``(T, 2, n_bins)`` bin probabilities, in the
    codebook's state order (A in the low bits, bin 0 least significant)."""
    n, _, n_bins = probs.shape
    per_speaker = []
    for s in (0, 1):
        dist = np.ones((n, 1))
        for b in range(n_bins):  # bit b: index = old + 2**b * bit
            p = probs[:, s, b : b + 1]
            dist = np.concatenate([dist * (1.0 - p), dist * p], axis=1)
        per_speaker.append(dist)
    joint = per_speaker[1][:, :, None] * per_speaker[0][:, None, :]  # index = 16 * B + A
    return joint.reshape(n, -1)


def frame_scores_from_bins(probs: np.ndarray) -> dict[str, np.ndarray]:
    """``{"p_now", "p_future", "p_bc"}`` ``(T, 2)`` and ``"p_silence"`` ``(T,)`` of the product
    distribution, computed from the bin marginals directly (equal to
    :func:`haru_sim.vap.zero_shot.frame_scores` of :func:`states_from_bins`, without the 256
    states): bins are independent given the frame, so P(nobody in the first ``SILENCE_BINS``
    bins) is the product of their ``1 - p``."""
    def share(bins: tuple[int, int]) -> np.ndarray:
        out = np.zeros((len(probs), 2))
        pa = probs[:, 0, list(bins)]
        pb = probs[:, 1, list(bins)]
        for combo in range(16):  # the 4 bits (A bins, B bins) of this group
            bits = [(combo >> i) & 1 for i in range(4)]
            w = np.ones(len(probs))
            for i, bit in enumerate(bits):
                p = (pa if i < 2 else pb)[:, i % 2]
                w = w * (p if bit else 1.0 - p)
            na, nb = bits[0] + bits[1], bits[2] + bits[3]
            sa = 0.5 if na + nb == 0 else na / (na + nb)
            out[:, 0] += w * sa
            out[:, 1] += w * (1.0 - sa)
        return out

    near_any = 1.0 - (1.0 - probs[:, :, 0]) * (1.0 - probs[:, :, 1])
    far_none = (1.0 - probs[:, :, 2]) * (1.0 - probs[:, :, 3])
    silent = np.prod(1.0 - probs[:, :, :SILENCE_BINS], axis=(1, 2))
    return {"p_now": share((0, 1)), "p_future": share((2, 3)), "p_bc": near_any * far_none,
            "p_silence": silent}


def calibrated_outputs(va: np.ndarray, model: NoiseModel, rng: np.random.Generator, *,
                       codebook: ProjectionCodebook | None = None) -> dict[str, np.ndarray]:
    """``{"va_probs": (T, 2), "vap_probs": (T, 256)}`` float32, like ``model_outputs`` of a
    trained MM-VAP, for one dialogue's true voice activity ``va`` ``(T, 2)``."""
    cb = codebook or ProjectionCodebook()
    draw = NoiseDraw.draw(len(va), rng, cb.n_bins)
    probs = bin_probabilities(va, model, draw, cb)
    return {"va_probs": va_probabilities(va, model, draw, cb.frame_rate),
            "vap_probs": states_from_bins(probs).astype(np.float32)}


def dialogue_outputs(dialogue: Dialogue, model: NoiseModel, rng: np.random.Generator,
                     frame_rate: float = DEFAULT_FRAME_RATE) -> dict[str, np.ndarray]:
    """:func:`calibrated_outputs` on a dialogue's own voice activity frames."""
    return calibrated_outputs(dialogue.va_frames(frame_rate), model, rng,
                              codebook=ProjectionCodebook(frame_rate))


# ---- scoring many calls on common random numbers ---------------------------------------------
@dataclass(frozen=True)
class _Regions:
    """One event type's regions of one call as arrays, for vectorised region means."""

    start: np.ndarray
    end: np.ndarray
    speaker: np.ndarray
    label: np.ndarray

    @classmethod
    def of(cls, regions) -> _Regions:
        a = np.array([(r.start, r.end, r.speaker, r.label) for r in regions], dtype=np.int64).reshape(-1, 4)
        return cls(a[:, 0], a[:, 1], a[:, 2], a[:, 3])

    def mean_scores(self, per_frame: np.ndarray) -> EventScores:
        """Same as :func:`~haru_sim.vap.zero_shot.region_scores` (``reduce="mean"``)."""
        if len(self.start) == 0:
            return EventScores(np.zeros(0), np.zeros(0, dtype=np.int64))
        csum = np.zeros((len(per_frame) + 1, 2))
        np.cumsum(per_frame, axis=0, out=csum[1:])
        total = csum[self.end, self.speaker] - csum[self.start, self.speaker]
        return EventScores(total / (self.end - self.start), self.label.copy())


@dataclass
class CallSet:
    """Calls prepared for scoring: voice activity, events and one noise draw each."""

    va: list[np.ndarray]
    events: list[Events]
    draws: list[NoiseDraw]
    ids: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._regions = [{n: _Regions.of(r) for n, r in ev.by_name().items() if n in FIT_EVENTS}
                         for ev in self.events]

    @classmethod
    def build(cls, vas: Sequence[np.ndarray], rng: np.random.Generator,
              event_config: EventConfig | None = None, ids: Sequence[str] | None = None) -> CallSet:
        cfg = event_config or EventConfig()
        vas = [as_binary_va(v) for v in vas]
        return cls(va=vas, events=[extract_events(v, cfg) for v in vas],
                   draws=[NoiseDraw.draw(len(v), rng) for v in vas],
                   ids=list(ids) if ids is not None else [str(i) for i in range(len(vas))])

    def __len__(self) -> int:
        return len(self.va)

    def hours(self, frame_rate: float = DEFAULT_FRAME_RATE) -> float:
        return sum(len(v) for v in self.va) / frame_rate / 3600.0

    def per_call_scores(self, model: NoiseModel, names: Iterable[str] = FIT_EVENTS
                        ) -> list[dict[str, EventScores]]:
        """Zero-shot scores of ``names`` (of :data:`FIT_EVENTS`), one dict per call."""
        names = list(names)
        out = []
        for va, regions, draw in zip(self.va, self._regions, self.draws, strict=True):
            per_frame = frame_scores_from_bins(bin_probabilities(va, model, draw))
            out.append({n: regions[n].mean_scores(per_frame[EVENT_SCORE[n]]) for n in names})
        return out

    def scores(self, model: NoiseModel, names: Iterable[str] = FIT_EVENTS) -> dict[str, EventScores]:
        """Zero-shot scores of ``names`` pooled over the calls."""
        return _pool(self.per_call_scores(model, names))


def _pool(per_call: Sequence[Mapping[str, EventScores]]) -> dict[str, EventScores]:
    names = list(per_call[0]) if per_call else []
    return {n: EventScores.concat(c[n] for c in per_call) for n in names}


def tune_and_score(fit_scores: Mapping[str, EventScores], report_scores: Mapping[str, EventScores]
                   ) -> dict[str, EventResult]:
    """Thresholds tuned on ``fit_scores`` (weighted F1), applied unchanged to ``report_scores``."""
    out = {}
    for name, rep in report_scores.items():
        fit = fit_scores.get(name)
        if fit is None or len(fit) == 0 or len(rep) == 0:
            continue
        out[name] = evaluate(rep.scores, rep.labels, tune_threshold(fit.scores, fit.labels))
    return out


# ---- targets ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """A table row to match: event -> score under ``metric`` (``f1_weighted`` or
    ``balanced_accuracy``), with where the numbers come from."""

    name: str
    scores: dict[str, float]
    source: str
    metric: str = "f1_weighted"
    note: str = ""


_PAPER = ("the MM-VAP mediator paper (IEEE RO-MAN 2026 workshop), table of zero-shot event F1 on "
          "real data; see docs/references.md")
_BC_NOTE = ("BC-pred is not fitted: the paper's BC-pred F1 ({bc}) does not say its class balance, "
            "and under this project's metric (weighted F1, every negative kept) a predictor that "
            "never fires already scores above 0.9, so the paper's figure is not a point on this "
            "scale; the achieved BC-pred is reported, not matched")

#: The MM-VAP mediator paper's reported rows (docs/references.md).
PAPER_TARGETS: dict[str, Target] = {
    "noxi_cpc_3dresnet": Target("noxi_cpc_3dresnet", {"S/H": 0.64, "S-pred": 0.65},
                                f"{_PAPER}: row NoXi, CPC + 3D-ResNet", note=_BC_NOTE.format(bc=0.33)),
    "noxi_talknet": Target("noxi_talknet", {"S/H": 0.94, "S-pred": 0.91},
                           f"{_PAPER}: row NoXi, TalkNet", note=_BC_NOTE.format(bc=0.42)),
    "noxi_whisperflamingo": Target("noxi_whisperflamingo", {"S/H": 0.97, "S-pred": 0.97},
                                   f"{_PAPER}: row NoXi, Whisper-Flamingo", note=_BC_NOTE.format(bc=0.45)),
    "noxij_talknet": Target("noxij_talknet", {"S/H": 0.85, "S-pred": 0.89},
                            f"{_PAPER}: row NoXi+J (all sessions), TalkNet", note=_BC_NOTE.format(bc=0.62)),
    "haru_edr_whisperflamingo": Target(
        "haru_edr_whisperflamingo", {"S/H": 0.885, "S-pred": 0.91},
        f"{_PAPER}: row Haru EDR, Whisper-Flamingo (Hold 0.92, Shift 0.85, S-pred 0.91)",
        note=("the paper gives Hold and Shift F1 separately; the S/H target is their mean, the "
              "weighted F1 of classes of equal support, as this project's S/H subsamples holds "
              "to the number of shifts; no BC-pred figure")),
}


def target_names() -> list[str]:
    return sorted(PAPER_TARGETS)


def get_target(name: str) -> Target:
    """The named target, or a ConfigError listing the valid names."""
    try:
        return PAPER_TARGETS[name]
    except KeyError:
        raise ConfigError(f"unknown calibration target {name!r}; valid targets: {', '.join(target_names())}",
                          field="target") from None


# ---- fitted points ---------------------------------------------------------------------------
@dataclass
class CalibratedPoint:
    """A fitted (or ladder) noise model with its target, source and achieved scores."""

    name: str
    model: NoiseModel
    quality: float
    target: dict[str, float]
    source: str
    metric: str = "f1_weighted"
    note: str = ""
    achieved_fit: dict[str, float] = field(default_factory=dict)  # on the fitting calls
    achieved_val: dict[str, float] = field(default_factory=dict)  # on the validation calls
    balanced_accuracy_val: dict[str, float] = field(default_factory=dict)  # the same, other metric
    thresholds: dict[str, float] = field(default_factory=dict)  # tuned on the fitting calls
    fit_calls: dict[str, object] = field(default_factory=dict)  # corpus, split, calls, hours, seed
    val_calls: dict[str, object] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        d = asdict(self)
        d["model"] = asdict(self.model)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, object], source: str = "calibrated point") -> CalibratedPoint:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        missing = sorted({"name", "model", "quality", "target", "source"} - set(data))
        if unknown or missing:
            raise ConfigError(f"{source}: unknown fields {unknown}, missing fields {missing}", source=source)
        if not isinstance(data["model"], Mapping):
            raise ConfigError(f"{source}: 'model' must be a mapping of NoiseModel fields", source=source)
        d = dict(data)
        d["model"] = NoiseModel.from_dict(data["model"], source)  # type: ignore[arg-type]
        return cls(**d)  # type: ignore[arg-type]

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2, sort_keys=False) + "\n", encoding="utf-8")
        return path

    @classmethod
    def load(cls, path: str | Path) -> CalibratedPoint:
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{path}: calibrated point not found", source=path) from None
        except json.JSONDecodeError as e:
            raise ConfigError(f"{path}: not JSON ({e})", source=path) from None
        if not isinstance(data, Mapping):
            raise ConfigError(f"{path}: expected a JSON object", source=path)
        return cls.from_dict(data, str(path))


#: ``calibration: ladder:<q>`` names the quality ladder at any ``q`` in [0, 1] (not only the
#: shipped 0.1 steps).
LADDER_PREFIX = "ladder:"


def ladder_point(quality: float) -> CalibratedPoint:
    """The quality ladder at ``quality`` as a point (``name`` ``ladder:<q>``, no target, no
    fitted figures: measure them with :func:`report_point`)."""
    model = ladder(quality)  # checks the range
    q = float(quality)
    return CalibratedPoint(name=f"{LADDER_PREFIX}{q:g}", model=model, quality=q, target={},
                           source="the quality ladder (haru_sim.vap.calibrated.ladder), not a fit")


def parse_ladder(text: str, option: str = "calibration") -> float | None:
    """``q`` of ``"ladder:<q>"``; None for any other text (a point's name or a file). A ladder
    text whose value is not a number in [0, 1] is a ConfigError naming ``option``."""
    text = str(text).strip()
    if not text.startswith(LADDER_PREFIX):
        return None
    value = text[len(LADDER_PREFIX):].strip()
    try:
        q = float(value)
    except ValueError:
        q = math.nan
    if not math.isfinite(q) or not 0.0 <= q <= 1.0:
        raise ConfigError(f"{option} {text!r}: the ladder's quality must be a number in [0, 1] "
                          "(0 = chance, 1 = the oracle), e.g. ladder:0.6", field=option)
    return q


def resolve_calibration(spec: str | Path, option: str = "calibration") -> CalibratedPoint:
    """The point a ``calibration`` setting names: ``ladder:<q>`` (:func:`ladder_point`), a JSON
    file (``*.json``) or a shipped point's name (:func:`load_point`)."""
    q = parse_ladder(str(spec), option)
    if q is not None:
        return ladder_point(q)
    text = str(spec)
    return CalibratedPoint.load(text) if text.endswith(".json") else load_point(text)


def load_point(name: str, directory: str | Path | None = None) -> CalibratedPoint:
    """A shipped point by name (``<dir>/<name>.json``); a ConfigError lists those present."""
    folder = Path(directory) if directory is not None else CALIBRATED_DIR
    path = folder / f"{name}.json"
    if not path.is_file():
        present = sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else []
        raise ConfigError(f"no calibrated point {name!r} in {folder}; present: {', '.join(present) or 'none'}",
                          source=folder)
    return CalibratedPoint.load(path)


# ---- fitting ---------------------------------------------------------------------------------
def _metric(results: Mapping[str, EventResult], metric: str) -> dict[str, float]:
    return {n: float(getattr(r, metric)) for n, r in results.items()}


def cross_fit_scores(calls: CallSet, model: NoiseModel, metric: str = "f1_weighted",
                     names: Sequence[str] = FIT_EVENTS) -> dict[str, float]:
    """Out-of-sample event scores on the fitting calls: thresholds tuned on the even calls score
    the odd ones and the other way round; the mean of the two. (Tuning and scoring on the same
    calls would flatter a weak predictor: the best of many cuts fits that sample's noise.)"""
    per_call = calls.per_call_scores(model, names)
    halves = [_pool(per_call[0::2]), _pool(per_call[1::2])]
    if len(per_call) < 2:
        halves = [halves[0], halves[0]]
    a = _metric(tune_and_score(halves[0], halves[1]), metric)
    b = _metric(tune_and_score(halves[1], halves[0]), metric)
    return {n: 0.5 * (a[n] + b[n]) for n in a if n in b}


def _bisect(f, target: float, lo: float, hi: float, increasing: bool, iters: int) -> float:
    """``x`` in ``[lo, hi]`` with ``f(x)`` closest to ``target`` for a monotone ``f``."""
    best_x, best_err = lo, math.inf
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        value = f(mid)
        err = abs(value - target)
        if err < best_err:
            best_x, best_err = mid, err
        if (value < target) == increasing:
            lo = mid
        else:
            hi = mid
    return best_x


@dataclass(frozen=True)
class FitResult:
    model: NoiseModel
    quality: float
    achieved: dict[str, float]


def fit(target: Target, calls: CallSet, *, iters: int = 8, rounds: int = 1,
        log=None) -> FitResult:
    """Search the knobs so that the event scores on ``calls`` (:func:`cross_fit_scores`: thresholds
    tuned on half the calls, scored on the other half) match ``target``.

    1. ``quality``: the lowest quality of the :func:`ladder` (by bisection) at which every
       targeted event reaches its target (lead time, blur, call spread, confusion, VA noise and
       the noise level all follow from it). Adding noise can always lower a score; only the
       ladder's foresight can raise it, so the quality is set by the most demanding event;
    2. then ``near_scale`` (S/H) and ``far_scale`` (S-pred) by bisection in log space, each
       score falling as its scale grows (both usually end at 1 or above). S/H reads only bins
       0-1 and S-pred only bins 2-3, so the two scales do not interact and one round
       (``rounds``) is enough.

    A target above what the oracle reaches (S-pred on Switchboard tops out near 0.99) ends at
    quality 1 and is reported as achieved, not matched.
    """
    names = [n for n in FIT_EVENTS if n in target.scores]
    if not names:
        raise ConfigError(f"target {target.name!r} names none of the fitted events {FIT_EVENTS}")

    def reaches(q: float) -> bool:
        s = cross_fit_scores(calls, ladder(q), target.metric, names)
        return all(s[n] >= target.scores[n] for n in names)

    lo, hi = 0.0, 1.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if reaches(mid):
            hi = mid
        else:
            lo = mid
    q = hi
    model = ladder(q)
    if log:
        log(f"  quality {q:.4f}")
    scale_of = {"S/H": "near_scale", "S-pred": "far_scale"}
    for _ in range(rounds):
        for event, knob in scale_of.items():
            if event not in target.scores or model.noise_sd == 0:
                continue

            def at(log_scale: float, knob=knob, event=event, base=model) -> float:
                m = replace(base, **{knob: math.exp(log_scale)})
                return cross_fit_scores(calls, m, target.metric, [event])[event]

            ls = _bisect(at, target.scores[event], math.log(0.5), math.log(20.0),
                         increasing=False, iters=iters)
            model = replace(model, **{knob: math.exp(ls)})
            if log:
                log(f"  {knob} {math.exp(ls):.4f}")
    achieved = cross_fit_scores(calls, model, target.metric, FIT_EVENTS)
    return FitResult(model=model, quality=q, achieved=achieved)


# ---- corpora ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class CallSelection:
    """Which Switchboard calls: ``split``, every ``stride``-th call up to ``limit`` calls."""

    split: str
    limit: int | None = None
    stride: int = 1
    seed: int = 0

    def describe(self, calls: CallSet) -> dict[str, object]:
        return {"corpus": "switchboard", "split": self.split, "limit": self.limit, "stride": self.stride,
                "calls": len(calls), "hours": round(calls.hours(), 2), "noise_seed": self.seed}


def load_calls(selection: CallSelection, event_config: EventConfig | None = None) -> CallSet:
    """The selected Switchboard calls with their events and noise draws (seeded)."""
    from haru_sim.dialogue.switchboard import load_swb_split

    if selection.stride < 1:
        raise ConfigError(f"stride must be >= 1, got {selection.stride}", field="stride")
    picked: list[Dialogue] = []
    for i, d in enumerate(load_swb_split(selection.split)):
        if i % selection.stride == 0:
            picked.append(d)
            if selection.limit is not None and len(picked) >= selection.limit:
                break
    rng = np.random.default_rng(selection.seed)
    return CallSet.build([d.va_frames(DEFAULT_FRAME_RATE) for d in picked], rng, event_config,
                         [d.id for d in picked])


def report_point(point: CalibratedPoint, fit_calls: CallSet, val_calls: CallSet) -> CalibratedPoint:
    """Fill ``thresholds`` (tuned on the fitting calls) and ``achieved_val`` (those thresholds on
    the validation calls)."""
    fit_s = fit_calls.scores(point.model)
    val_s = val_calls.scores(point.model)
    val = tune_and_score(fit_s, val_s)
    point.thresholds = {n: r.threshold for n, r in val.items()}
    point.achieved_val = _metric(val, point.metric)
    point.balanced_accuracy_val = _metric(val, "balanced_accuracy")
    return point


# ---- command line ----------------------------------------------------------------------------
DEFAULT_FIT = CallSelection("train", limit=160, stride=8, seed=0)
DEFAULT_VAL = CallSelection("val", limit=None, stride=1, seed=1)
LADDER_QUALITIES: tuple[float, ...] = tuple(round(0.1 * i, 1) for i in range(11))


def _fmt(d: Mapping[str, float], names: Sequence[str]) -> str:
    return " ".join(f"{d[n]:.3f}" if n in d else "  -  " for n in names)


def format_table(points: Sequence[CalibratedPoint]) -> str:
    """Markdown: target vs achieved (validation calls) per point, S/H, S-pred, BC-pred; the
    balanced accuracy in brackets where stored."""
    lines = ["| point | metric | " + " | ".join(f"{n} target | {n} val" for n in FIT_EVENTS) + " | max abs error |",
             "|---|---|" + "---|---|" * len(FIT_EVENTS) + "---|"]
    for p in points:
        cells, errs = [], []
        for n in FIT_EVENTS:
            t, a = p.target.get(n), p.achieved_val.get(n)
            cells.append("-" if t is None else f"{t:.3f}")
            ba = p.balanced_accuracy_val.get(n)
            cells.append("-" if a is None else f"{a:.3f}" + ("" if ba is None else f" ({ba:.3f})"))
            if t is not None and a is not None:
                errs.append(abs(t - a))
        lines.append(f"| {p.name} | {p.metric} | " + " | ".join(cells) + f" | {max(errs):.3f} |"
                     if errs else f"| {p.name} | {p.metric} | " + " | ".join(cells) + " | - |")
    return "\n".join(lines)


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m haru_sim.vap.calibrated",
                                     description="Calibrated perception: fit and report MM-VAP outputs of a target quality.")
    sub = parser.add_subparsers(dest="command", required=True)

    def selection_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--fit-calls", type=int, default=DEFAULT_FIT.limit, help="train calls used for fitting")
        p.add_argument("--fit-stride", type=int, default=DEFAULT_FIT.stride, help="take every N-th train call")
        p.add_argument("--val-calls", type=int, default=None, help="validation calls (default all)")
        p.add_argument("--seed", type=int, default=0, help="noise seed (validation uses seed + 1)")
        p.add_argument("--out", type=Path, default=CALIBRATED_DIR, help="folder of the JSON points")

    f = sub.add_parser("fit", help="fit one target (or all, or the quality ladder) and write its JSON")
    f.add_argument("--target", action="append", required=True,
                   help=f"target name ({', '.join(target_names())}), 'all', or 'ladder'")
    f.add_argument("--iters", type=int, default=8, help="bisection steps per knob")
    selection_args(f)
    t = sub.add_parser("table", help="print target vs achieved on the validation calls for the stored points")
    t.add_argument("--dir", type=Path, default=CALIBRATED_DIR)
    t.add_argument("--recompute", action="store_true",
                   help="re-run the stored models on the calls instead of printing the stored figures")
    t.add_argument("--save", action="store_true", help="with --recompute: write the figures back")
    t.add_argument("names", nargs="*", help="points to show (default: every JSON in --dir)")
    selection_args(t)
    sub.add_parser("list", help="list the targets and their sources")
    return parser


def _selections(args) -> tuple[CallSelection, CallSelection]:
    return (CallSelection("train", args.fit_calls, args.fit_stride, args.seed),
            CallSelection("val", args.val_calls, 1, args.seed + 1))


def main(argv: Sequence[str] | None = None) -> int:
    args = _build_parser().parse_args(argv)
    if args.command == "list":
        for name in target_names():
            t = PAPER_TARGETS[name]
            print(f"{name}: {t.scores} ({t.metric}) -- {t.source}")
        print(f"ladder: qualities {', '.join(map(str, LADDER_QUALITIES))} (chance to the oracle)")
        return 0
    fit_sel, val_sel = _selections(args)
    if args.command == "fit":
        wanted: list[str] = []
        for name in args.target:
            wanted += target_names() if name == "all" else [name]
        for name in wanted:  # fail before loading anything
            if name != "ladder":
                get_target(name)
        t0 = time.time()
        fit_calls, val_calls = load_calls(fit_sel), load_calls(val_sel)
        print(f"fitting calls: {fit_sel.describe(fit_calls)}; validation calls: {val_sel.describe(val_calls)} "
              f"({time.time() - t0:.0f} s to load)", file=sys.stderr)
        points = []
        for name in wanted:
            if name == "ladder":
                for q in LADDER_QUALITIES:
                    p = CalibratedPoint(name=f"quality_{q:.1f}", model=ladder(q), quality=q, target={},
                                        source="the quality ladder (haru_sim.vap.calibrated.ladder), not a fit")
                    p.achieved_fit = cross_fit_scores(fit_calls, p.model, p.metric, FIT_EVENTS)
                    points.append(p)
            else:
                target = get_target(name)
                print(f"fit {name} -> {target.scores}", file=sys.stderr)
                res = fit(target, fit_calls, iters=args.iters, log=lambda m: print(m, file=sys.stderr))
                points.append(CalibratedPoint(name=name, model=res.model, quality=res.quality,
                                              target=dict(target.scores), source=target.source,
                                              metric=target.metric, note=target.note,
                                              achieved_fit=res.achieved))
        for p in points:
            report_point(p, fit_calls, val_calls)
            p.fit_calls, p.val_calls = fit_sel.describe(fit_calls), val_sel.describe(val_calls)
            p.save(args.out / f"{p.name}.json")
        print(format_table(points))
        print(f"({time.time() - t0:.0f} s)", file=sys.stderr)
        return 0
    # table
    folder = args.dir
    names = args.names or (sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else [])
    if not names:
        raise ConfigError(f"no calibrated points in {folder}", source=folder)
    points = [load_point(n, folder) for n in names]
    if args.recompute:
        fit_calls, val_calls = load_calls(fit_sel), load_calls(val_sel)
        points = [report_point(p, fit_calls, val_calls) for p in points]
        if args.save:
            for p in points:
                p.save(folder / f"{p.name}.json")
    print(format_table(points))
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
