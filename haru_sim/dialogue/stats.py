"""Turn-taking statistics of a corpus, side by side with Switchboard and the published figures.

Definitions (the same on both sides; they reproduce the figures in ``haru_sim/data/swb/README.md``):

- Voice activity: per speaker, segments merged into inter-pausal units (IPUs) across silences
  under 180 ms (Heldner & Edlund 2010). For Switchboard, voice activity is the non-bracketed
  words plus ``[laughter]`` (noise, vocalised noise and ``[laughter-word]`` tokens are not).
- Floor: walk all IPUs in onset order. The floor goes to the first speaker with an IPU longer
  than 1 s; it passes (a floor transfer) when the other speaker starts an IPU longer than 1 s.
- Floor-transfer offset: the new IPU's onset minus the latest end of the previous holder's
  IPUs so far (negative = overlap). Its peak is the mode of a kernel density estimate
  (100 ms bandwidth) over +-2 s.
- Same-speaker pause: onset of a holder's IPU minus the latest end of that holder's IPUs, while
  the floor stays with them, counted when under 3 s.
- Turn: from the IPU that took the floor to the end of the holder's last IPU before the next
  transfer (the last turn of a dialogue is not counted).
- Backchannel (voice activity rule, as in VAP): an IPU of at most 1 s by the speaker who does
  not hold the floor, with at least 1 s of that speaker's silence before and after it, and the
  holder active within 0.5 s of it. Counted per hour of dialogue (both speakers together).
  Corpora with ground-truth events also report their labelled ``backchannel`` events (planted
  ones for the synthetic corpus, SWDA ``b`` acts for Switchboard val).
- Long mutual silence: a stretch of at least 2.5 s with neither speaker active.

Distances: two-sample Kolmogorov-Smirnov statistic (:func:`scipy.stats.ks_2samp`) per
distribution against Switchboard train.

Switchboard train on these definitions (1,283 calls, 133.4 h): offset median 161 ms,
quartiles -265/+633 ms, 38.4 % overlapped; IPU median 1.29 s, mean 1.79 s; pause median
508 ms; turn mean 10.9 s (median 5.6 s); backchannels (rule) 257/h, median 0.43 s; long
silences 3.3/h. Switchboard val: offset median 148 ms, 39.7 % overlapped; SWDA backchannel
acts 279/h, median 0.40 s (the rule finds 271/h). The offset peak (kernel mode) is 150 ms on
train, 140 ms on val (a 50 ms histogram's mode is 175 ms, the README's figure).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import ks_2samp

from haru_sim.errors import RecordingError

IPU_MERGE_GAP = 0.18
FLOOR_MIN_IPU = 1.0
PAUSE_MAX = 3.0
BC_MAX = 1.0
BC_CLEAR = 1.0
LONG_SILENCE = 2.5
#: The default synthetic timing's fit target: turn lengths within this KS of Switchboard train.
TURN_KS_TARGET = 0.15

def _default_swb() -> Path:
    from haru_sim.dialogue.switchboard import swb_root

    return swb_root() / "train.jsonl.gz"


DEFAULT_SWB = _default_swb()

#: Published figures (sources in docs/references.md) shown beside the measurements.
PUBLISHED = {
    "offset_peak_ms": "~200 (Stivers 2009)",
    "offset_q1_ms": "SWB -263",
    "offset_q3_ms": "SWB +634",
    "offset_median_ms": "SWB 163; CANDOR +80",
    "overlap_share": "large share (SWB 38 %)",
    "ipu_median_s": "SWB 1.29",
    "pause_median_ms": "SWB 508; typical 250-500",
    "turn_mean_s": "SWB 10.9; ~2 in many corpora",
    "backchannels_per_h": "SWDA 279, CANDOR ~1000",
    "bc_median_s": "SWDA 0.40",
    "planted_bc_per_h": "SWDA 279, CANDOR ~1000",
    "long_silences_per_h": "SWB 3.3; 4 s feels very long",
}


def merge_ipus(segments: np.ndarray, min_gap: float = IPU_MERGE_GAP) -> np.ndarray:
    """Sort segments and merge those separated by less than ``min_gap`` seconds: ``(n, 2)``."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2)
    if len(seg) == 0:
        return seg
    seg = seg[np.argsort(seg[:, 0], kind="stable")]
    out = [list(seg[0])]
    for s, e in seg[1:]:
        if s - out[-1][1] < min_gap:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    return np.asarray(out)


@dataclass
class TimingSample:
    """Pooled timing measurements of a set of dialogues (seconds)."""

    offsets: list[float] = field(default_factory=list)
    pauses: list[float] = field(default_factory=list)
    ipus: list[float] = field(default_factory=list)
    turns: list[float] = field(default_factory=list)
    backchannels: list[float] = field(default_factory=list)
    long_silences: int = 0
    hours: float = 0.0
    dialogues: int = 0
    #: Durations of ground-truth ``backchannel`` events (None where the corpus has no events).
    planted_backchannels: list[float] | None = None

    def add(self, va_a: np.ndarray, va_b: np.ndarray, duration: float) -> None:
        """Measure one dialogue's voice activity (segments per speaker) and pool it."""
        units = (merge_ipus(va_a), merge_ipus(va_b))
        self.hours += duration / 3600.0
        self.dialogues += 1
        for u in units:
            self.ipus.extend((u[:, 1] - u[:, 0]).tolist())
        order = sorted(
            (float(s), float(e), k) for k, u in enumerate(units) for s, e in u
        )
        holder: int | None = None
        last: list[float | None] = [None, None]
        turn_start = 0.0
        for s, e, k in order:
            if holder is None:
                if e - s > FLOOR_MIN_IPU:
                    holder, turn_start = k, s
            elif k != holder and e - s > FLOOR_MIN_IPU:
                prev_end = last[holder]
                if prev_end is not None:
                    self.offsets.append(s - prev_end)
                    self.turns.append(prev_end - turn_start)
                holder, turn_start = k, s
            elif k == holder and last[k] is not None and s - last[k] < PAUSE_MAX:
                self.pauses.append(s - last[k])
            last[k] = e if last[k] is None else max(last[k], e)
        for k in (0, 1):
            own, other = units[k], units[1 - k]
            for i, (s, e) in enumerate(own):
                if e - s > BC_MAX:
                    continue
                before = s - own[i - 1, 1] if i > 0 else np.inf
                after = own[i + 1, 0] - e if i + 1 < len(own) else np.inf
                if before < BC_CLEAR or after < BC_CLEAR:
                    continue
                if np.any((other[:, 0] < e + 0.5) & (other[:, 1] > s - 0.5)):
                    self.backchannels.append(float(e - s))
        self.long_silences += _count_long_silences(units, duration)


def _count_long_silences(units: tuple[np.ndarray, np.ndarray], duration: float) -> int:
    both = merge_ipus(np.concatenate(units), min_gap=0.0)
    if len(both) == 0:
        return 0
    gaps = np.diff(np.concatenate([[0.0], both.ravel(), [duration]]))[::2]
    return int(np.sum(gaps[1:-1] >= LONG_SILENCE))  # inner silences only


def switchboard_sample(path: str | Path | None = None, limit: int | None = None) -> TimingSample:
    """Timing measurements of a Switchboard split file (default: ``train.jsonl.gz`` under
    :func:`~haru_sim.dialogue.switchboard.swb_root`), read with the shared reader
    :func:`~haru_sim.dialogue.switchboard.read_swb_jsonl` (same voice-activity definition).
    For the val split, its SWDA ``b`` acts are the sample's ``planted_backchannels``."""
    from haru_sim.dialogue.switchboard import read_swb_jsonl

    path = Path(path) if path is not None else DEFAULT_SWB
    if not path.exists():
        raise RecordingError(path, "Switchboard timing file not found")
    return dialogue_sample(read_swb_jsonl(path, limit=limit))


def dialogue_sample(dialogues: Iterable) -> TimingSample:
    """Timing measurements of :class:`~haru_sim.dialogue.model.Dialogue` objects (a Corpus
    iterates them); planted backchannel events are collected when any dialogue has events."""
    sample = TimingSample()
    planted: list[float] = []
    any_events = False
    for d in dialogues:
        sample.add(d.va[0], d.va[1], d.duration)
        if d.events:
            any_events = True
            planted.extend(e.end - e.start for e in d.events if e.kind == "backchannel")
    if any_events:
        sample.planted_backchannels = planted
    return sample


def summary(s: TimingSample) -> dict[str, float]:
    """The headline numbers of a sample."""
    off = np.asarray(s.offsets)
    h = max(s.hours, 1e-9)
    out = {
        "hours": s.hours,
        "dialogues": float(s.dialogues),
        "transfers": float(len(off)),
        "offset_peak_ms": 1000 * offset_peak(off) if len(off) else np.nan,
        "offset_median_ms": 1000 * float(np.median(off)) if len(off) else np.nan,
        "offset_q1_ms": 1000 * float(np.percentile(off, 25)) if len(off) else np.nan,
        "offset_q3_ms": 1000 * float(np.percentile(off, 75)) if len(off) else np.nan,
        "overlap_share": float(np.mean(off < 0)) if len(off) else np.nan,
        "pause_median_ms": 1000 * _median(s.pauses),
        "ipu_median_s": _median(s.ipus),
        "ipu_mean_s": _mean(s.ipus),
        "turn_mean_s": _mean(s.turns),
        "turn_median_s": _median(s.turns),
        "backchannels_per_h": len(s.backchannels) / h,
        "bc_median_s": _median(s.backchannels),
        "long_silences_per_h": s.long_silences / h,
    }
    if s.planted_backchannels is not None:
        out["planted_bc_per_h"] = len(s.planted_backchannels) / h
        out["planted_bc_median_s"] = _median(s.planted_backchannels)
    return out


def offset_peak(offsets: np.ndarray, bandwidth: float = 0.1, span: float = 2.0) -> float:
    """Mode of the offset density: a Gaussian kernel estimate (bandwidth 100 ms) on a 5 ms grid
    over +-2 s. A raw 50 ms histogram's mode jumps around the flat top; this one is stable."""
    x = np.asarray(offsets, dtype=np.float64)
    x = x[np.abs(x) < span + 4 * bandwidth]
    grid = np.arange(-span, span + 1e-9, 0.005)
    hist, edges = np.histogram(x, bins=np.append(grid - 0.0025, grid[-1] + 0.0025))
    k = np.exp(-0.5 * (np.arange(-4 * bandwidth, 4 * bandwidth + 1e-9, 0.005) / bandwidth) ** 2)
    dens = np.convolve(hist, k, mode="same")
    return float(grid[np.argmax(dens)])


def ks_distances(s: TimingSample, ref: TimingSample) -> dict[str, float]:
    """Two-sample KS statistic per distribution (offsets, pauses, IPUs, turns, backchannels)."""
    out = {}
    for name in ("offsets", "pauses", "ipus", "turns", "backchannels"):
        a, b = getattr(s, name), getattr(ref, name)
        out[name] = float(ks_2samp(a, b).statistic) if len(a) and len(b) else np.nan
    return out


def _median(x) -> float:
    return float(np.median(x)) if len(x) else float("nan")


def _mean(x) -> float:
    return float(np.mean(x)) if len(x) else float("nan")


_ROWS = [
    ("hours", "hours", "{:.2f}"),
    ("dialogues", "dialogues", "{:.0f}"),
    ("transfers", "floor transfers", "{:.0f}"),
    ("offset_peak_ms", "offset peak (ms)", "{:.0f}"),
    ("offset_median_ms", "offset median (ms)", "{:.0f}"),
    ("offset_q1_ms", "offset Q1 (ms)", "{:.0f}"),
    ("offset_q3_ms", "offset Q3 (ms)", "{:.0f}"),
    ("overlap_share", "overlapped transfers", "{:.1%}"),
    ("pause_median_ms", "pause median (ms)", "{:.0f}"),
    ("ipu_median_s", "IPU median (s)", "{:.2f}"),
    ("ipu_mean_s", "IPU mean (s)", "{:.2f}"),
    ("turn_mean_s", "turn mean (s)", "{:.2f}"),
    ("turn_median_s", "turn median (s)", "{:.2f}"),
    ("backchannels_per_h", "backchannels/h (rule)", "{:.0f}"),
    ("bc_median_s", "backchannel median (s)", "{:.2f}"),
    ("planted_bc_per_h", "backchannels/h (labelled)", "{:.0f}"),
    ("planted_bc_median_s", "labelled bc median (s)", "{:.2f}"),
    ("long_silences_per_h", "long silences >=2.5 s /h", "{:.1f}"),
]


def format_table(corpus: TimingSample, ref: TimingSample | None = None,
                 val: TimingSample | None = None) -> str:
    """A readable table: the corpus, Switchboard train (``ref``), optionally Switchboard val
    (``val``, whose "planted" backchannels are its SWDA ``b`` acts), the published figures;
    then the KS distances to ``ref``."""
    cols = [("corpus", summary(corpus))]
    if ref is not None:
        cols.append(("swb train", summary(ref)))
    if val is not None:
        cols.append(("swb val", summary(val)))

    def fmt(d: dict, key: str, f: str) -> str:
        v = d.get(key)
        return "-" if v is None or (isinstance(v, float) and np.isnan(v)) else f.format(v)

    head = f"{'statistic':<28}" + "".join(f"{name:>12}" for name, _ in cols) + "   published"
    lines = [head, "-" * (len(head) + 20)]
    for key, label, f in _ROWS:
        if not any(key in d for _, d in cols):
            continue
        cells = "".join(f"{fmt(d, key, f):>12}" for _, d in cols)
        lines.append(f"{label:<28}{cells}   {PUBLISHED.get(key, '')}")
    if ref is not None:
        ks = ks_distances(corpus, ref)
        lines.append("")
        lines.append("KS distance vs Switchboard train (two-sample)")
        for name, v in ks.items():
            lines.append(f"  {name:<26}{v:>12.3f}")
        # The two figures the default timing is fitted to (haru_sim/dialogue/synth/fit.py).
        rate, ref_rate = cols[0][1]["long_silences_per_h"], cols[1][1]["long_silences_per_h"]
        lines += ["", f"turn length KS vs Switchboard train: {ks['turns']:.3f} (the default "
                      f"timing's target: <= {TURN_KS_TARGET:g})",
                  f"long silences >= {LONG_SILENCE:g} s per hour: {rate:.1f} (Switchboard "
                  f"train {ref_rate:.1f}, {corpus.long_silences} in {corpus.hours:.2f} h)"]
    return "\n".join(lines)
