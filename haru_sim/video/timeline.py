"""The episode timeline: what the video's strip and the timeline PNG show, and how they draw it.

:class:`EpisodeRecord` holds one episode at the control rate (``rate`` Hz; step ``k`` covers
``[k / rate, (k + 1) / rate)`` seconds after the window start, the scorer's convention):

- from the recording, known at reset: both people's voice activity, the expected gaze target
  (:func:`haru_sim.mediation.scoring.expected_gaze`) and the mediation opportunities, read
  through the scorer's :class:`~haru_sim.mediation.scoring.GroundTruth` with the speech
  before the window (``history``), so a window starting mid-dialogue shows the scorer's
  opportunities (a dominance share and "the less talkative person" count that speech);
- recorded as the episode runs: the perceived ``p_future`` and ``p_bc`` that the policy saw
  when it chose step ``k``'s action, the events detected from them, where the gaze physically
  was at the end of step ``k`` (the env's ``info["looked_at"]``), and the interventions it
  started.

Rows, top to bottom (:data:`ROWS`): voice activity of A and of B; ``p_future`` of A and B (0..1;
they sum to one); detected events (upper half: a predicted shift to a person, i.e. their
``p_future`` at least :attr:`EventThresholds.shift` while they are not perceived speaking and
were not the last perceived speaker; lower half: a predicted backchannel, ``p_bc`` at least
:attr:`EventThresholds.backchannel`), all from the perception alone; the expected gaze (upper
half A, lower half B: in the anticipation window before a shift both count); the actual gaze (grey: on
nobody); the robot's interventions (green appropriate, red inappropriate, grey neither, by the
scorer's judge, :meth:`EpisodeRecord.verdicts`) over the opportunities (yellow outlines).

Closed loop (the people respond to the robot), :meth:`EpisodeRecord.follow` replaces the
voice activity by the simulated conversation's as the episode runs (ahead of the playhead the
strip shows the recording as if it played on, dimmed: the future is not known) and the robot
row also shows the clock map: held spans (everybody waits for the robot; a violet band along
the row's foot) and skips (recording jumped over at an answer or a stop; a magenta tick).

:class:`StripRenderer` draws a scrolling window of the rows onto a video frame with OpenCV
(numpy column sampling: well under a millisecond per frame); right of the playhead only the
recording's rows are drawn, dimmed, since the robot's side is not known yet.
:func:`plot_timeline` draws the whole episode with matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import VAP_BLOCK
from haru_sim.mediation.scoring import (
    APPROPRIATE,
    INAPPROPRIATE,
    NEITHER,
    ClosedLoopRecord,
    EpisodeTimeline,
    GroundTruth,
    Intervention,
    Opportunity,
    ScoringConfig,
    judge_all,
)

# Colours (RGB) match the people's shirts in the scene (assets/haru/scene.xml).
COLOR_A = (51, 115, 179)
COLOR_B = (184, 77, 64)
COLOR_NOBODY = (110, 110, 110)
COLOR_APPROPRIATE = (60, 180, 75)
COLOR_INAPPROPRIATE = (230, 40, 40)
COLOR_NEUTRAL = (150, 150, 150)
COLOR_OPPORTUNITY = (240, 200, 40)
COLOR_HELD = (150, 90, 220)
COLOR_SKIP = (230, 60, 200)
BACKGROUND = (28, 28, 32)
ROWS: tuple[str, ...] = ("A voice", "B voice", "p_future", "events", "expected", "gaze", "robot")
VERDICT_COLORS = {APPROPRIATE: COLOR_APPROPRIATE, INAPPROPRIATE: COLOR_INAPPROPRIATE,
                  NEITHER: COLOR_NEUTRAL}
_VA_PROB = VAP_BLOCK.slice("va_prob")
_P_FUTURE = VAP_BLOCK.slice("p_future")
_P_BC = VAP_BLOCK.slice("p_bc")


@dataclass(frozen=True)
class EventThresholds:
    """When the strip marks a detected event: a predicted shift at ``p_future >= shift``, a
    predicted backchannel at ``p_bc >= backchannel``. :func:`mediator_thresholds` gives the
    MM-VAP mediator preset's."""

    shift: float
    backchannel: float


@lru_cache(maxsize=1)
def mediator_thresholds() -> EventThresholds:
    """The thresholds of the ``mmvap`` agent preset (its ``shift_threshold`` and
    ``bc_threshold``), read once."""
    from haru_sim.policies import load_agent

    cfg = load_agent("mmvap").config()
    return EventThresholds(shift=float(cfg.shift_threshold), backchannel=float(cfg.bc_threshold))


@dataclass
class EpisodeRecord:
    """One episode at the control rate; see the module docstring for what each field means.

    ``gaze`` is -2 for steps not run yet; ``p_future`` / ``p_bc`` are NaN there.
    """

    va: np.ndarray
    rate: float
    start_s: float = 0.0
    scoring: ScoringConfig = field(default_factory=ScoringConfig)
    label: str = ""
    thresholds: EventThresholds = field(default_factory=mediator_thresholds)
    truth: GroundTruth | None = None  # built from va and history when not given
    #: ``(h, 2)`` the recording's voice activity before the window (the scorer's
    #: ``GroundTruth.history``); taken from ``truth`` when that is given.
    history: np.ndarray | None = None
    expected: np.ndarray = field(init=False)
    opportunities: list[Opportunity] = field(init=False)
    p_future: np.ndarray = field(init=False)
    p_bc: np.ndarray = field(init=False)
    gaze: np.ndarray = field(init=False)
    shift_pred: np.ndarray = field(init=False)
    bc_pred: np.ndarray = field(init=False)
    interventions: list[Intervention] = field(default_factory=list, init=False)
    steps: int = field(default=0, init=False)
    closed_loop: ClosedLoopRecord | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if self.truth is None:
            self.truth = GroundTruth(self.va, self.rate, self.scoring, history=self.history)
        elif self.truth.va.shape != np.shape(self.va) or self.truth.frame_rate != self.rate:
            raise ConfigError("EpisodeRecord: the ground truth given is not this episode's")
        self.history = self.truth.history
        self.va = self.truth.va
        n = len(self.va)
        self.expected = self.truth.expected
        self.opportunities = self.truth.opportunities
        self.p_future = np.full((n, 2), np.nan, np.float32)
        self.p_bc = np.full((n, 2), np.nan, np.float32)
        self.gaze = np.full(n, -2, np.int8)
        self.shift_pred = np.zeros((n, 2), bool)
        self.bc_pred = np.zeros((n, 2), bool)
        self._last_speaker = -1  # the last person perceived speaking

    @classmethod
    def from_truth(cls, truth: GroundTruth, *, start_s: float = 0.0, label: str = "",
                   thresholds: EventThresholds | None = None) -> EpisodeRecord:
        """The record of an episode whose ground truth is known (e.g. ``env.unwrapped.task.
        truth`` after a reset), sharing its derived arrays instead of computing them again."""
        record = cls(truth.va, truth.frame_rate, start_s=start_s, scoring=truth.config,
                     label=label, thresholds=thresholds or mediator_thresholds(), truth=truth)
        return record

    @property
    def n(self) -> int:
        return len(self.va)

    @property
    def duration(self) -> float:
        return self.n / self.rate

    def record(self, k: int, vap: np.ndarray, looked_at: int,
               intervention: Intervention | None = None) -> None:
        """Step ``k``: the observation's "vap" block the policy acted on, the gaze after it."""
        vap = np.asarray(vap, dtype=np.float32).reshape(-1)
        speaking = vap[_VA_PROB] >= 0.5
        if speaking.sum() == 1:
            self._last_speaker = int(np.argmax(speaking))
        p_future, p_bc = vap[_P_FUTURE], vap[_P_BC]
        self.p_future[k] = p_future
        self.p_bc[k] = p_bc
        th = self.thresholds
        for spk in (0, 1):
            self.shift_pred[k, spk] = (p_future[spk] >= th.shift and not speaking[spk]
                                       and self._last_speaker != spk)
            self.bc_pred[k, spk] = p_bc[spk] >= th.backchannel
        self.gaze[k] = looked_at
        if intervention is not None:
            self.interventions.append(intervention)
        self.steps = max(self.steps, k + 1)

    def follow(self, timeline: EpisodeTimeline) -> None:
        """Closed loop: adopt the environment's timeline so far (``task.timeline()``): its
        simulated voice activity for the steps run (the recording ahead of them), its
        interventions (with their recording times) and its clock map."""
        if timeline.closed_loop is None or len(timeline.va) != self.n:
            raise ConfigError("EpisodeRecord.follow needs a closed-loop timeline of this episode")
        cl = timeline.closed_loop
        va = cl.recording_va[:self.n].copy() if self.steps == 0 else self.va.copy()
        va[:self.steps] = timeline.va[:self.steps]
        if self.steps >= self.n:
            va = timeline.va
        self.truth = GroundTruth(va, self.rate, self.scoring, history=self.history)
        self.va, self.expected = self.truth.va, self.truth.expected
        self.opportunities = self.truth.opportunities  # drawn in episode time
        self.interventions = list(timeline.interventions)
        self.closed_loop = cl
        self._recording = None

    def timeline(self) -> EpisodeTimeline:
        """What the scorer reads (steps not run count as gaze on nobody)."""
        return EpisodeTimeline(va=self.va, gaze=np.maximum(self.gaze, -1),
                               interventions=list(self.interventions), frame_rate=self.rate,
                               closed_loop=self.closed_loop, history_va=self.history)

    def held_spans(self) -> list[tuple[float, float]]:
        """Closed loop: episode ``(t0, t1)`` in which the recording was held."""
        cl = self.closed_loop
        return [] if cl is None else [(t0, t1) for t0, t1, _, _, kind in cl.spans
                                      if kind == "hold"]

    def skip_times(self) -> list[float]:
        """Closed loop: episode times at which recording was skipped."""
        return [] if self.closed_loop is None else [s[0] for s in self.closed_loop.skips]

    def verdicts(self) -> list[str]:
        """Per intervention "appropriate", "inappropriate" or "neither": the outcome
        :func:`haru_sim.mediation.scoring.judge_intervention` gives (the scorer's judge;
        closed loop with the people's responses, on the recording)."""
        cl = self.closed_loop
        if cl is None:
            return [v.outcome for v in judge_all(self.interventions, self.truth)]
        if getattr(self, "_recording", None) is None:
            self._recording = GroundTruth(cl.recording_va, self.rate, self.scoring,
                                          history=self.history)
        return [v.outcome for v in judge_all(self.interventions, self._recording, cl.events)]


def _row_layout(height: int, axis_h: int) -> list[tuple[int, int]]:
    """``(top, bottom)`` pixel rows of each of ROWS inside a strip of ``height``."""
    usable = height - axis_h
    edges = np.linspace(0, usable, len(ROWS) + 1).round().astype(int)
    return [(int(edges[i]), int(edges[i + 1])) for i in range(len(ROWS))]


class StripRenderer:
    """Draws the timeline strip (a scrolling window of ``window_s`` seconds, the playhead at
    ``past_fraction`` of it) into an RGB array region, in place."""

    def __init__(self, width: int, height: int, *, window_s: float = 16.0,
                 past_fraction: float = 0.7):
        self.width, self.height = int(width), int(height)
        self.window_s = float(window_s)
        self.past_fraction = float(past_fraction)
        self.font_scale = max(0.25, min(0.4, self.height / 300))
        self.label_w = max(30, int(round(self.width * 0.09)))
        self.axis_h = max(8, int(round(self.height * 0.12)))
        self.rows = _row_layout(self.height, self.axis_h)
        self.plot_w = self.width - self.label_w
        self.pps = self.plot_w / self.window_s  # pixels per second
        self._labels = self._draw_labels()

    def _draw_labels(self) -> np.ndarray:
        """The static label column, drawn once."""
        img = np.empty((self.height, self.label_w, 3), np.uint8)
        img[:] = BACKGROUND
        for name, (top, bottom) in zip(ROWS, self.rows, strict=True):
            y = (top + bottom) // 2 + int(4 * self.font_scale / 0.4)
            cv2.putText(img, name, (2, y), cv2.FONT_HERSHEY_SIMPLEX, self.font_scale,
                        (220, 220, 220), 1, cv2.LINE_AA)
        return img

    def draw(self, out: np.ndarray, record: EpisodeRecord, t: float) -> None:
        """Draw the strip for episode time ``t`` (seconds since the window start) into ``out``
        (``height`` x ``width`` x 3 uint8)."""
        out[:, :self.label_w] = self._labels
        plot = out[:, self.label_w:]
        plot[:] = BACKGROUND
        t_lo = t - self.past_fraction * self.window_s
        # The time of every pixel column, and the control step it falls in (-1: none).
        times = t_lo + (np.arange(self.plot_w) + 0.5) / self.pps
        steps = np.floor(times * record.rate + 1e-9).astype(np.int64)
        inside = (steps >= 0) & (steps < record.n)
        k = np.where(inside, steps, 0)
        known = inside & (steps < record.steps) & (times <= t + 1e-9)
        rows = dict(zip(ROWS, self.rows, strict=True))

        def fill(row: str, mask: np.ndarray, color, half: int = 0) -> None:
            top, bottom = rows[row]
            if half:  # 1 = upper half, 2 = lower half
                mid = (top + bottom) // 2
                top, bottom = (top, mid) if half == 1 else (mid, bottom)
            cols = np.flatnonzero(mask)
            if len(cols):
                plot[top + 1:bottom, cols] = color

        va = record.va[k]
        fill("A voice", inside & va[:, 0], COLOR_A)
        fill("B voice", inside & va[:, 1], COLOR_B)
        exp = record.expected[k]
        fill("expected", inside & exp[:, 0], COLOR_A, half=1)
        fill("expected", inside & exp[:, 1], COLOR_B, half=2)
        gaze = record.gaze[k]
        fill("gaze", known & (gaze == 0), COLOR_A)
        fill("gaze", known & (gaze == 1), COLOR_B)
        fill("gaze", known & (gaze == -1), COLOR_NOBODY)
        shift, bc = record.shift_pred[k], record.bc_pred[k]
        for spk, color in ((0, COLOR_A), (1, COLOR_B)):
            fill("events", known & shift[:, spk], color, half=1)
            fill("events", known & bc[:, spk], color, half=2)
        self._draw_p_future(plot, rows["p_future"], record, k, known)
        self._draw_robot(plot, rows["robot"], record, t_lo, t)
        self._draw_axis(plot, record, t_lo)

        # The future: dim what is drawn there (only the recording's rows are), mark the playhead.
        x_play = int(round(self.past_fraction * self.plot_w))
        future = plot[:self.height - self.axis_h, x_play:]
        future[:] = (future.astype(np.uint16) * 3 // 5).astype(np.uint8)
        cv2.line(plot, (x_play, 0), (x_play, self.height - 1), (255, 255, 255), 1)

    def _x(self, time: float, t_lo: float) -> int:
        return int(round((time - t_lo) * self.pps))

    def _draw_p_future(self, plot, row, record, k, known) -> None:
        top, bottom = row
        mid = (top + bottom) // 2
        cv2.line(plot, (0, mid), (self.plot_w - 1, mid), (70, 70, 70), 1)
        cols = np.flatnonzero(known)
        if len(cols) < 2:
            return
        for spk, color in ((0, COLOR_A), (1, COLOR_B)):
            p = np.nan_to_num(record.p_future[k[cols], spk], nan=0.5)
            ys = bottom - 1 - p * (bottom - top - 2)
            pts = np.stack([cols, ys], axis=1).round().astype(np.int32)
            cv2.polylines(plot, [pts], False, color, 1, cv2.LINE_AA)

    def _draw_robot(self, plot, row, record, t_lo, t) -> None:
        top, bottom = row
        t_hi = t_lo + self.window_s
        for o in record.opportunities:
            if o.end >= t_lo and o.start <= t_hi:
                cv2.rectangle(plot, (self._x(o.start, t_lo), top + 1),
                              (self._x(o.end, t_lo), bottom - 1), COLOR_OPPORTUNITY, 1)
        for t0, t1 in record.held_spans():
            if t0 <= t and t1 >= t_lo:
                cv2.rectangle(plot, (self._x(t0, t_lo), bottom - 3),
                              (self._x(min(t1, t), t_lo), bottom - 1), COLOR_HELD, -1)
        for ts in record.skip_times():
            if t_lo <= ts <= t:
                x = self._x(ts, t_lo)
                cv2.line(plot, (x, top), (x, bottom - 1), COLOR_SKIP, 1)
        length = record.scoring.intervention_s
        for iv, verdict in zip(record.interventions, record.verdicts(), strict=True):
            if iv.start > t or iv.start + length < t_lo:
                continue
            x0, x1 = self._x(iv.start, t_lo), self._x(min(iv.start + length, t), t_lo)
            cv2.rectangle(plot, (x0, top + 2), (max(x0 + 1, x1), bottom - 2),
                          VERDICT_COLORS[verdict], -1)
            cv2.putText(plot, "AB"[iv.addressee], (x0 + 2, bottom - 3), cv2.FONT_HERSHEY_SIMPLEX,
                        self.font_scale, (255, 255, 255), 1, cv2.LINE_AA)

    def _draw_axis(self, plot, record, t_lo) -> None:
        """Ticks every 2 s in recording time (the project's one clock)."""
        y = self.height - self.axis_h
        cv2.line(plot, (0, y), (self.plot_w - 1, y), (90, 90, 90), 1)
        step = 2.0 if self.window_s <= 30 else 10.0
        first = math.ceil((record.start_s + t_lo) / step) * step
        for tick in np.arange(first, record.start_s + t_lo + self.window_s, step):
            x = self._x(tick - record.start_s, t_lo)
            cv2.line(plot, (x, y), (x, y + 2), (160, 160, 160), 1)
            cv2.putText(plot, f"{tick:g}", (x + 2, self.height - 2), cv2.FONT_HERSHEY_SIMPLEX,
                        self.font_scale * 0.9, (160, 160, 160), 1, cv2.LINE_AA)


def plot_timeline(record: EpisodeRecord, path: str | Path, *, title: str | None = None) -> Path:
    """A PNG of the whole episode: the strip's rows, with the recording's time on the x axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    n, rate, t0 = record.n, record.rate, record.start_s
    t = t0 + np.arange(n) / rate
    width = min(40.0, max(8.0, record.duration / 6.0))
    fig, ax = plt.subplots(figsize=(width, 4.2))
    ax.set_facecolor("white")
    c = {k: np.array(v) / 255 for k, v in
         {"A": COLOR_A, "B": COLOR_B, "none": COLOR_NOBODY, "opp": COLOR_OPPORTUNITY}.items()}
    # Rows from the top (y = len(ROWS) - 1 - i); each band is 0.8 high.
    ys = {name: len(ROWS) - 1 - i for i, name in enumerate(ROWS)}

    def band(mask: np.ndarray, row: str, color, lo: float = 0.1, hi: float = 0.9) -> None:
        y = ys[row]
        ax.fill_between(t, y + lo, y + hi, where=mask, step="post", color=color, linewidth=0)

    band(record.va[:, 0], "A voice", c["A"])
    band(record.va[:, 1], "B voice", c["B"])
    band(record.expected[:, 0], "expected", c["A"], 0.5, 0.9)
    band(record.expected[:, 1], "expected", c["B"], 0.1, 0.5)
    band(record.gaze == 0, "gaze", c["A"])
    band(record.gaze == 1, "gaze", c["B"])
    band(record.gaze == -1, "gaze", c["none"])
    shift, bc = record.shift_pred, record.bc_pred
    for spk, key in ((0, "A"), (1, "B")):
        band(shift[:, spk], "events", c[key], 0.5, 0.9)
        band(bc[:, spk], "events", c[key], 0.1, 0.5)
    y = ys["p_future"]
    ax.axhline(y + 0.5, color="0.8", linewidth=0.5)
    ax.plot(t, y + 0.1 + 0.8 * record.p_future[:, 0], color=c["A"], linewidth=0.8)
    ax.plot(t, y + 0.1 + 0.8 * record.p_future[:, 1], color=c["B"], linewidth=0.8)
    y = ys["robot"]
    for o in record.opportunities:
        ax.add_patch(Rectangle((t0 + o.start, y + 0.05), o.end - o.start, 0.9, fill=False,
                               edgecolor=c["opp"], linewidth=1.2))
    for iv, verdict in zip(record.interventions, record.verdicts(), strict=True):
        ax.add_patch(Rectangle((t0 + iv.start, y + 0.15), record.scoring.intervention_s, 0.7,
                               color=np.array(VERDICT_COLORS[verdict]) / 255))
        ax.text(t0 + iv.start + 0.05, y + 0.3, "AB"[iv.addressee], fontsize=7, color="white")
    for h0, h1 in record.held_spans():
        ax.add_patch(Rectangle((t0 + h0, y + 0.02), h1 - h0, 0.1,
                               color=np.array(COLOR_HELD) / 255))
    for ts in record.skip_times():
        ax.plot([t0 + ts, t0 + ts], [y, y + 0.9], color=np.array(COLOR_SKIP) / 255, linewidth=1)
    ax.set_yticks([ys[r] + 0.5 for r in ROWS], ROWS)
    ax.set_ylim(0, len(ROWS))
    ax.set_xlim(t0, t0 + record.duration)
    ax.set_xlabel("seconds from the recording's start" if record.closed_loop is None else
                  "episode seconds, from the window's start in the recording")
    legend = [Patch(color=c["A"], label="A"), Patch(color=c["B"], label="B"),
              Patch(color=c["none"], label="gaze on nobody"),
              Patch(color=np.array(COLOR_APPROPRIATE) / 255, label="appropriate"),
              Patch(color=np.array(COLOR_INAPPROPRIATE) / 255, label="inappropriate"),
              Patch(facecolor="none", edgecolor=c["opp"], label="opportunity")]
    if record.closed_loop is not None:
        legend += [Patch(color=np.array(COLOR_HELD) / 255, label="held (waiting)"),
                   Patch(color=np.array(COLOR_SKIP) / 255, label="skipped")]
    ax.legend(handles=legend, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=8,
              fontsize=8, frameon=False)
    ax.set_title(title or record.label or "episode timeline", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
