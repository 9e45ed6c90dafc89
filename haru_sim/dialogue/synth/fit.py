"""Fit the turn-taking process (:class:`~haru_sim.dialogue.synth.timing.TimingConfig`) to
Switchboard train, the one real source of human turn-taking timing the project has.

What is fitted (:data:`FIT_PARAMETERS`): the knobs that set turn length and the long-silence
rate, the two figures the earlier hand-set defaults got wrong (turns 3.3 s against 10.9 s,
KS 0.38; about 40 long mutual silences per hour against 3.3): the IPUs per turn, the median
length of the IPUs after a turn's first one (their spread is the first IPU's), the weight and
width of the offset mixture's wide component (its right tail makes most of the long silences)
and the share of planned long silences. The offset core, the pauses, the first IPU and the
backchannels keep their earlier fit.

How: timing-only samples (no speech; :func:`timing_sample`, the same ``sample_timeline`` as the
corpus, with fixed seeds so that every candidate sees the same random numbers), measured with
the definitions of :mod:`haru_sim.dialogue.stats`, scored by :func:`objective`:

    KS(offsets)^2 + KS(pauses)^2 + 0.25 KS(IPUs)^2 + KS(turns)^2
        + (0.2 log2((r + 0.5) / (r_swb + 0.5)))^2 + 100 sum_k max(0, KS_k - cap_k)^2

with ``r`` the long silences (>= 2.5 s) per hour and caps (:data:`KS_CAPS`) of 0.10 on turns
and offsets, 0.08 on pauses. Squares, so that no distribution is given up for another (a plain
sum let a first fit buy turn lengths with 57 % overlapped transfers); caps, because the two
pull against each other: Switchboard has 10 floor-transfer offsets over 2.5 s an hour but only
3.3 long mutual silences (most long gaps hold a short IPU of one speaker, which the process
does not plant), so the synthetic offsets' tail must be thinner than Switchboard's to match
the silence rate, and the turns longer. Two stages: a grid (``ipus_per_turn`` 4-6, the later
IPUs' median, the wide offset component's scale; the later IPUs' spread the first IPU's)
picks a start, then Nelder-Mead (scipy) refines every fitted parameter,
mapped to unbounded coordinates (log for positive ones, logit for shares). The fit is then
checked on fresh seeds. ``haru-sim corpus fit-timing`` runs it and prints the fitted
values, which are the defaults of ``TimingConfig`` (the test suite checks that those defaults
still meet the targets: turn-length KS <= 0.15, the long-silence rate within a factor of two).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from haru_sim.dialogue.stats import TimingSample, ks_distances, summary
from haru_sim.dialogue.synth.timing import TimingConfig, sample_timeline
from haru_sim.errors import ConfigError

#: The fitted knobs and how each is mapped to an unbounded coordinate ("log": positive,
#: "logit": a share in (0, 1), "id": any real).
FIT_PARAMETERS: dict[str, str] = {
    "ipus_per_turn": "log1m",  # >= 1: log(x - 1)
    "later_ipu_mu": "id",
    "offset_wide_p": "logit",
    "offset_wide_scale": "log",
    "long_silence_p": "logit",
}
DIALOGUE_S = 180.0  # the corpus's 3-minute sessions
GRID_IPUS_PER_TURN = (4.0, 5.0, 6.0)
GRID_LATER_IPU_MU = (-0.1, 0.1)
GRID_WIDE_SCALE = (0.5, 0.6, 0.7)
LONG_SILENCE_WEIGHT = 0.2
#: KS distances the fit may not trade away for the long-silence rate (a steep penalty above).
KS_CAPS = {"turns": 0.10, "offsets": 0.10, "pauses": 0.08}
CAP_WEIGHT = 100.0


def timing_sample(cfg: TimingConfig, hours: float, seed: int) -> TimingSample:
    """Timing measurements of ``hours`` of timing-only 3-minute dialogues (seeded)."""
    rng = np.random.default_rng(seed)
    s = TimingSample()
    for _ in range(max(1, int(round(hours * 3600 / DIALOGUE_S)))):
        tl = sample_timeline(cfg, DIALOGUE_S, rng)
        s.add(*tl.va(), DIALOGUE_S)
    return s


def long_silence_term(rate: float, ref_rate: float) -> float:
    """Distance of the long-silence rate from the reference's, in octaves (0.5/h smoothing)."""
    return float(abs(np.log2((rate + 0.5) / (ref_rate + 0.5))))


def objective(sample: TimingSample, ref: TimingSample, ref_long_silences_per_h: float) -> float:
    """The fit's loss of one sample against Switchboard train (module docstring)."""
    ks = ks_distances(sample, ref)
    rate = sample.long_silences / max(sample.hours, 1e-9)
    loss = ks["offsets"] ** 2 + ks["pauses"] ** 2 + 0.25 * ks["ipus"] ** 2 + ks["turns"] ** 2
    loss += (LONG_SILENCE_WEIGHT * long_silence_term(rate, ref_long_silences_per_h)) ** 2
    loss += CAP_WEIGHT * sum(max(0.0, ks[k] - cap) ** 2 for k, cap in KS_CAPS.items())
    return float(loss)


def _to_free(name: str, v: float) -> float:
    kind = FIT_PARAMETERS[name]
    if kind == "log":
        return float(np.log(v))
    if kind == "log1m":
        return float(np.log(max(v - 1.0, 1e-6)))
    if kind == "logit":
        v = float(np.clip(v, 1e-4, 1 - 1e-4))
        return float(np.log(v / (1 - v)))
    return float(v)


def _from_free(name: str, x: float) -> float:
    kind = FIT_PARAMETERS[name]
    if kind == "log":
        return float(np.exp(x))
    if kind == "log1m":
        return float(1.0 + np.exp(x))
    if kind == "logit":
        return float(1 / (1 + np.exp(-x)))
    return float(x)


@dataclass
class TimingCheck:
    """A config measured on fresh seeds against Switchboard train."""

    seed: int
    hours: float
    ks: dict[str, float]
    turn_mean_s: float
    turn_median_s: float
    long_silences_per_h: float
    ipu_median_s: float
    overlap_share: float
    offset_peak_ms: float


@dataclass
class TimingFit:
    """The result of :func:`fit_timing`."""

    config: TimingConfig
    start: TimingConfig
    loss: float
    start_loss: float
    evaluations: int
    hours: float
    seed: int
    ref_turn_mean_s: float
    ref_long_silences_per_h: float
    checks: list[TimingCheck] = field(default_factory=list)

    def fitted(self) -> dict[str, float]:
        """The parameters that differ from the start (the fitted ones and the later IPUs'
        spread), rounded as they go into the defaults."""
        keys = [*FIT_PARAMETERS, "later_ipu_sigma"]
        return {k: round(getattr(self.config, k), 3) for k in keys}


def check_timing(cfg: TimingConfig, ref: TimingSample, hours: float, seed: int) -> TimingCheck:
    s = timing_sample(cfg, hours, seed)
    m = summary(s)
    return TimingCheck(seed=seed, hours=hours, ks=ks_distances(s, ref),
                       turn_mean_s=m["turn_mean_s"], turn_median_s=m["turn_median_s"],
                       long_silences_per_h=m["long_silences_per_h"],
                       ipu_median_s=m["ipu_median_s"], overlap_share=m["overlap_share"],
                       offset_peak_ms=m["offset_peak_ms"])


def fit_timing(ref: TimingSample, start: TimingConfig | None = None, *, hours: float = 5.0,
               seed: int = 0, max_evals: int = 100, check_seeds: tuple[int, ...] = (1, 2, 3),
               check_hours: float = 5.0, progress=None) -> TimingFit:
    """Fit :data:`FIT_PARAMETERS` of ``start`` (default: the mediation-rich timing, the earlier
    hand-set turn lengths) to the Switchboard sample ``ref``; ``progress(i, loss)`` after each
    candidate. Deterministic given ``seed``."""
    from scipy.optimize import minimize

    from haru_sim.dialogue.synth.timing import timing_preset

    if not (0 < hours <= 100 and 0 < check_hours <= 100):
        raise ConfigError(f"hours must be in (0, 100], got {hours} / {check_hours}")
    if max_evals < 1:
        raise ConfigError(f"max_evals must be >= 1, got {max_evals}")
    if not ref.turns or ref.hours <= 0:
        raise ConfigError("the reference sample has no turns (is it a Switchboard split?)")
    start = start or timing_preset("mediation_rich")
    ref_rate = ref.long_silences / ref.hours
    names = list(FIT_PARAMETERS)
    evals = [0]

    template = [start]  # the fields not fitted; stage 1 sets later_ipu_sigma

    def config_of(x: np.ndarray) -> TimingConfig:
        return replace(template[0], **{n: _from_free(n, v) for n, v in zip(names, x, strict=True)})

    def loss(x: np.ndarray) -> float:
        cfg = config_of(x)
        try:
            cfg.validate()
        except ConfigError:
            return 10.0
        value = objective(timing_sample(cfg, hours, seed), ref, ref_rate)
        evals[0] += 1
        if progress is not None:
            progress(evals[0], value)
        return value

    start_loss = loss(np.array([_to_free(n, getattr(start, n)) for n in names]))
    # Stage 1: the turn length and the planned long silences, with later IPUs drawn like the
    # first (the hand-set ones are short, which long turns would make the bulk of the IPUs).
    template[0] = replace(start, later_ipu_mu=start.ipu_mu, later_ipu_sigma=start.ipu_sigma)
    grid = [replace(template[0], ipus_per_turn=k, later_ipu_mu=mu, offset_wide_scale=w,
                    long_silence_p=0.001)
            for k in GRID_IPUS_PER_TURN for mu in GRID_LATER_IPU_MU for w in GRID_WIDE_SCALE]
    x_grid = [np.array([_to_free(n, getattr(c, n)) for n in names]) for c in grid]
    x0 = min(x_grid, key=loss)
    # Stage 2: a first simplex of +-0.3 per coordinate (1 for the shares' log-odds) around it.
    steps = np.array([1.0 if FIT_PARAMETERS[n] == "logit" else 0.3 for n in names])
    simplex = np.vstack([x0] + [x0 + steps[i] * np.eye(len(x0))[i] for i in range(len(x0))])
    res = minimize(loss, x0, method="Nelder-Mead",
                   options={"maxfev": max_evals, "initial_simplex": simplex, "xatol": 1e-3,
                            "fatol": 1e-4})
    best = config_of(res.x)
    best = replace(best, **{k: round(getattr(best, k), 3) for k in FIT_PARAMETERS})
    fit = TimingFit(config=best, start=start, loss=float(res.fun), start_loss=start_loss,
                    evaluations=evals[0], hours=hours, seed=seed,
                    ref_turn_mean_s=float(np.mean(ref.turns)), ref_long_silences_per_h=ref_rate)
    fit.checks = [check_timing(best, ref, check_hours, s) for s in check_seeds]
    return fit


def format_fit(fit: TimingFit) -> str:
    """What ``haru-sim corpus fit-timing`` prints."""
    lines = [f"Timing fit to Switchboard train: {fit.evaluations} candidates, {fit.hours:g} h "
             f"timing-only samples (seed {fit.seed}); loss {fit.start_loss:.3f} -> {fit.loss:.3f}",
             "", f"{'parameter':<22}{'start':>10}{'fitted':>10}"]
    for k, v in fit.fitted().items():
        lines.append(f"{k:<22}{getattr(fit.start, k):>10.3f}{v:>10.3f}")
    lines += ["", f"check on fresh seeds ({fit.checks[0].hours:g} h each) against Switchboard "
              f"train (turn mean {fit.ref_turn_mean_s:.1f} s, long silences "
              f"{fit.ref_long_silences_per_h:.1f}/h):" if fit.checks else "",
              f"{'seed':>5}{'KS turns':>10}{'KS offs':>9}{'KS pauses':>10}{'KS IPUs':>9}"
              f"{'turn mean':>11}{'median':>8}{'long sil/h':>12}{'IPU med':>9}{'overlap':>9}"
              f"{'peak ms':>9}"]
    for c in fit.checks:
        lines.append(f"{c.seed:>5}{c.ks['turns']:>10.3f}{c.ks['offsets']:>9.3f}"
                     f"{c.ks['pauses']:>10.3f}{c.ks['ipus']:>9.3f}{c.turn_mean_s:>11.2f}"
                     f"{c.turn_median_s:>8.2f}{c.long_silences_per_h:>12.1f}"
                     f"{c.ipu_median_s:>9.2f}{c.overlap_share:>9.1%}{c.offset_peak_ms:>9.0f}")
    lines += ["", "as TimingConfig fields: " + ", ".join(f"{k}={v}" for k, v in fit.fitted().items())]
    return "\n".join(lines)


def fit_as_dict(fit: TimingFit) -> dict:
    return {"fitted": fit.fitted(), "loss": fit.loss, "start_loss": fit.start_loss,
            "evaluations": fit.evaluations, "hours": fit.hours, "seed": fit.seed,
            "start": {k: getattr(fit.start, k) for k in FIT_PARAMETERS},
            "config": asdict(fit.config),
            "checks": [asdict(c) for c in fit.checks]}
