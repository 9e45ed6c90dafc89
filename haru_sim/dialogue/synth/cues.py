"""Turn-taking cues planted in the synthetic corpus, each with a strength knob in [0, 1].

- Intonation (audio): every IPU is synthesised with the same neutral clause ending (","), then
  the F0 of its last ``tail_s`` seconds is reshaped with the WORLD vocoder (``pyworld``), a
  log-linear ramp to ``1 - 0.4 s`` for turn-final IPUs, ``1 + 0.1 s`` for turn-internal ones (a
  hold follows) and ``1 + 0.7 s`` for questions. At s = 0 all three are processed identically
  (factor 1), so the vocoder leaves no cue of its own. Measured (mean F0 of the last 150 ms of
  voicing over the IPU's median F0, 40 random sentences per voice): at s = 1, falling /
  continuing / rising = 0.66 / 0.95 / 1.23 (voice A) and 0.69 / 0.93 / 1.16 (voice B); at s = 0
  all 0.92 (A) and 0.83 (B). espeak's own "." / "," / "?" gave 0.81 / 0.92 / 0.95 (A) and
  0.78 / 0.84 / 0.88 (B).
- Inhalation (audio): with probability s, an audible breath (band-passed noise, 0.25-0.45 s,
  about -32 dBFS RMS) in the next speaker's channel ending 100-250 ms before they take the
  floor (onset 200-600 ms before), only where that channel is silent. It is not voice activity.
- Pre-turn mouth opening (face): the next speaker's ``mouth_open`` ramps up to ``0.35 * s``
  over the 200-600 ms before their onset.
- Gaze (face): outside the cue, a speaker looks at the partner 35 % of the time and a listener
  75 % (dwells of 0.4-2 s). With probability s per turn ending in a shift, the speaker looks at
  the partner from 0.8 s before the turn end until the later of that end and the partner's
  onset (at most 1 s after the end).
- Nods (face): with probability s, a backchanneller nods: a damped 2.5 Hz pitch oscillation of
  0.12 rad starting 0.1 s before the backchannel.

Cue tracks (per speaker, 25 fps, the face representation until rendered crops exist):
``mouth_open`` (0..1, speech envelope of the speaker's channel plus pre-turn opening),
``head_pose`` (yaw, pitch, roll in radians; yaw 0 faces the partner, positive yaw turns to the
person's left, positive pitch is head down, so a nod is a positive pitch excursion),
``gaze_at_partner`` (0/1).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.signal import butter, sosfilt

from haru_sim.dialogue.model import AUDIO_RATE, FACE_FPS, CueTrack
from haru_sim.errors import ConfigError

_INTONATION_TARGET = {"falling": -0.4, "continuing": 0.1, "rising": 0.7}


@dataclass
class CueConfig:
    """Strength of each cue in [0, 1] (0 = absent, 1 = always and at full size)."""

    intonation: float = 1.0
    inhalation: float = 0.5
    mouth: float = 1.0
    gaze: float = 1.0
    nod: float = 1.0
    tail_s: float = 0.5
    gaze_window: float = 0.8

    def validate(self) -> None:
        for name in ("intonation", "inhalation", "mouth", "gaze", "nod"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"cue strength {name} must be in [0, 1], got {v}")


#: The cue knobs one overall strength scales (:func:`scaled_cues`).
SCALED_CUES = ("intonation", "inhalation", "mouth", "gaze", "nod")


def scaled_cues(strength: float, base: CueConfig | None = None) -> CueConfig:
    """Every cue knob of ``base`` (default: the full-strength defaults) times ``strength`` in
    [0, 1]: 1 gives ``base`` (intonation, mouth, gaze and nod 1, inhalation 0.5), 0 a corpus
    with no planted cue (the voice activity alone says who will speak). The difficulty knob of
    the synthetic corpus (``corpus synth --cue-strength``)."""
    base = base or CueConfig()
    if not 0.0 <= strength <= 1.0:  # NaN fails too
        raise ConfigError(f"cue strength must be in [0, 1], got {strength}")
    return replace(base, **{k: getattr(base, k) * strength for k in SCALED_CUES})


def _pyworld():
    """Import pyworld (WORLD vocoder). pyworld 0.3.5's ``__init__`` reads its version through
    ``pkg_resources``, which setuptools 81+ no longer ships: where it is missing, a two-line
    stand-in backed by :mod:`importlib.metadata` is registered first (and its deprecation
    warning is silenced where it exists)."""
    import sys
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            import pkg_resources  # noqa: F401
    except ImportError:
        import importlib.metadata as md
        import types

        shim = types.ModuleType("pkg_resources")
        shim.get_distribution = lambda name: types.SimpleNamespace(version=md.version(name))  # type: ignore[attr-defined]
        sys.modules["pkg_resources"] = shim
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import pyworld
    return pyworld


def shape_intonation(x: np.ndarray, intonation: str, strength: float, tail_s: float = 0.5,
                     sr: int = AUDIO_RATE) -> np.ndarray:
    """Reshape the F0 of the last ``tail_s`` seconds of ``x`` (WORLD analysis/resynthesis of
    the tail plus 100 ms of context, crossfaded over 30 ms); returns a new array, same length."""
    pw = _pyworld()
    target = 1.0 + strength * _INTONATION_TARGET.get(intonation, 0.0)
    n_tail = int((tail_s + 0.1) * sr)
    if len(x) < int(0.25 * sr):
        return x.copy()
    i0 = max(0, len(x) - n_tail)
    seg = x[i0:].astype(np.float64)
    fp = 5.0
    f0, t = pw.dio(seg, sr, f0_floor=40.0, f0_ceil=500.0, frame_period=fp)
    f0 = pw.stonemask(seg, f0, t, sr)
    sp = pw.cheaptrick(seg, f0, t, sr)
    ap = pw.d4c(seg, f0, t, sr)
    # Ramp from 1 at the tail's start to the target factor at the end (log-linear).
    tt = t - t[-1] + tail_s
    ramp = np.clip(tt / tail_s, 0.0, 1.0)
    f0 = f0 * np.exp(ramp * np.log(target))
    y = pw.synthesize(f0, sp, ap, sr, frame_period=fp)
    y = np.resize(y, len(seg)) if len(y) < len(seg) else y[: len(seg)]
    out = x.astype(np.float32).copy()
    fade = min(int(0.03 * sr), len(seg))
    w = np.linspace(0.0, 1.0, fade)
    out[i0:i0 + fade] = (1 - w) * seg[:fade] + w * y[:fade]
    out[i0 + fade:] = y[fade:]
    return np.clip(out, -1.0, 1.0).astype(np.float32)


def final_f0_ratio(x: np.ndarray, sr: int = AUDIO_RATE, last_s: float = 0.15) -> float:
    """Mean F0 of the last ``last_s`` seconds of voicing over the median F0 of the whole
    utterance (WORLD DIO + StoneMask); NaN when fewer than 5 voiced frames."""
    pw = _pyworld()
    xd = np.asarray(x, dtype=np.float64)
    f0, t = pw.dio(xd, sr, f0_floor=40.0, f0_ceil=500.0, frame_period=5.0)
    f0 = pw.stonemask(xd, f0, t, sr)
    voiced = f0[f0 > 0]
    if len(voiced) < 5:
        return float("nan")
    k = max(1, int(last_s / 0.005))
    return float(np.mean(voiced[-k:]) / np.median(voiced))


def inhalation(rng: np.random.Generator, sr: int = AUDIO_RATE) -> np.ndarray:
    """An audible in-breath: band-passed (500-3,000 Hz) noise, 0.25-0.45 s, rise-fall envelope."""
    n = int(rng.uniform(0.25, 0.45) * sr)
    sos = butter(2, [500, 3000], btype="band", fs=sr, output="sos")
    noise = sosfilt(sos, rng.standard_normal(n)).astype(np.float32)
    env = np.sin(np.linspace(0, np.pi, n)) ** 1.5
    y = noise * env
    rms = np.sqrt(np.mean(y**2)) + 1e-12
    return (y * (10 ** (-32 / 20)) / rms).astype(np.float32)


def mouth_envelope(x: np.ndarray, n_frames: int, sr: int = AUDIO_RATE, fps: int = FACE_FPS) -> np.ndarray:
    """Mouth opening 0..1 from a channel's RMS envelope per face frame (-50 dBFS -> 0,
    -14 dBFS -> 1, square-root compressed, lightly smoothed)."""
    hop = sr // fps
    m = min(len(x) // hop, n_frames)
    rms = np.zeros(n_frames, dtype=np.float64)
    if m:
        rms[:m] = np.sqrt(np.mean(x[: m * hop].reshape(m, hop).astype(np.float64) ** 2, axis=1))
    db = 20 * np.log10(rms + 1e-9)
    v = np.clip((db + 50.0) / 36.0, 0.0, 1.0) ** 0.5
    return np.convolve(v, [0.25, 0.5, 0.25], mode="same")


def face_cues(timeline, channels: np.ndarray | None, cfg: CueConfig, rng: np.random.Generator,
              pre_turn: list[tuple[int, float, float]]) -> tuple[dict[str, CueTrack], dict[str, CueTrack]]:
    """Cue tracks per speaker at 25 fps from a timing :class:`Timeline`, the ``(2, n)`` audio
    (None: the envelope is a flat 0.6 inside voice activity) and the pre-turn windows
    ``(speaker, start, onset)``."""
    fps = FACE_FPS
    n = int(round(timeline.duration * fps))
    tgrid = (np.arange(n) + 0.5) / fps
    va = timeline.va()
    active = [np.zeros(n, bool), np.zeros(n, bool)]
    for k in (0, 1):
        for s, e in va[k]:
            active[k][int(s * fps):int(np.ceil(e * fps))] = True
    out: list[dict[str, CueTrack]] = [{}, {}]
    # Who holds the floor at each frame (from "shift" events: the floor passes at the onset).
    holder = np.zeros(n, np.int8)
    first = next((u.speaker for u in timeline.units if u.kind == "ipu"), 0)
    holder[:] = first
    for e in timeline.events:
        if e.kind == "shift":
            onset = e.end if _is_gap(e, va) else e.start
            holder[int(onset * fps):] = 0 if e.speaker == "A" else 1
    turn_ends = [(u.speaker, u.end) for u in timeline.units if u.kind == "ipu" and u.intonation in ("falling", "rising")]
    for k in (0, 1):
        mouth = (mouth_envelope(channels[k], n) if channels is not None
                 else np.where(active[k], 0.6, 0.0))
        for spk, s, onset in pre_turn:
            if spk != k or cfg.mouth <= 0:
                continue
            i0, i1 = int(s * fps), int(onset * fps)
            if i1 > i0:
                ramp = np.linspace(0.0, 0.35 * cfg.mouth, i1 - i0)
                mouth[i0:i1] = np.maximum(mouth[i0:i1], ramp[: len(mouth[i0:i1])])
        # Gaze: a telegraph process whose "at partner" probability depends on the role.
        gaze = np.zeros(n, np.float32)
        i = 0
        while i < n:
            dwell = int(rng.uniform(0.4, 2.0) * fps)
            p = 0.35 if holder[min(i, n - 1)] == k else 0.75
            gaze[i:i + dwell] = float(rng.random() < p)
            i += dwell
        for spk, end in turn_ends:
            if spk == k and rng.random() < cfg.gaze:
                nxt_on = _next_onset(va[1 - k], end)
                stop = max(end, min(nxt_on, end + 1.0))  # to the end of own speech, and the partner's onset
                gaze[max(0, int((end - cfg.gaze_window) * fps)):int(stop * fps) + 1] = 1.0
        # Head: yaw 0 toward the partner, averted otherwise; low-pass so it moves like a head.
        yaw_target = np.where(gaze > 0, 0.0, 0.0)
        i = 0
        while i < n:
            j = i
            while j < n and gaze[j] == gaze[i]:
                j += 1
            if gaze[i] == 0:
                yaw_target[i:j] = rng.choice([-1, 1]) * rng.uniform(0.25, 0.6)
            i = j
        yaw = _lowpass(yaw_target, 0.15, fps)
        pitch = 0.03 * _lowpass(rng.standard_normal(n), 0.8, fps) * 3
        roll = 0.02 * _lowpass(rng.standard_normal(n), 1.0, fps) * 3
        for u in timeline.units:
            if u.speaker == k and u.kind == "backchannel" and rng.random() < cfg.nod:
                i0 = max(0, int((u.start - 0.1) * fps))
                m = min(n - i0, int(0.8 * fps))
                tt = np.arange(m) / fps
                pitch[i0:i0 + m] += 0.12 * np.sin(2 * np.pi * 2.5 * tt) * np.exp(-tt / 0.35) * (tt < 0.8)
        out[k]["mouth_open"] = CueTrack("mouth_open", fps, mouth.astype(np.float32), ("open",))
        out[k]["head_pose"] = CueTrack("head_pose", fps, np.stack([yaw, pitch, roll], 1), ("yaw", "pitch", "roll"))
        out[k]["gaze_at_partner"] = CueTrack("gaze_at_partner", fps, gaze, ("at_partner",))
    del tgrid
    return out[0], out[1]


def _is_gap(e, va) -> bool:
    spk = 0 if e.speaker == "A" else 1
    return bool(np.any(np.abs(va[spk][:, 0] - e.end) < 1e-6)) if len(va[spk]) else True


def _next_onset(seg: np.ndarray, t: float) -> float:
    later = seg[seg[:, 0] >= t - 2.0]
    later = later[later[:, 1] > t - 0.01] if len(later) else later
    return float(later[0, 0]) if len(later) else t


def _lowpass(x: np.ndarray, tau: float, fps: float) -> np.ndarray:
    a = np.exp(-1.0 / (tau * fps))
    y = np.empty_like(np.asarray(x, dtype=np.float64))
    acc = float(x[0]) if len(x) else 0.0
    for i, v in enumerate(x):
        acc = a * acc + (1 - a) * v
        y[i] = acc
    return y
