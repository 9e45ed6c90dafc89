"""What the robot perceives of the conversation: the observation's "vap" block per frame.

Five modes behind one interface (:class:`Perception`), each producing, for every perception
frame ``t`` (``frame_hz``, 50 Hz unless a model or annotation file says otherwise), the row
the contract's ``VAP_BLOCK.columns`` (:mod:`haru_sim.mediation.contract`: ``va_prob_A,
va_prob_B, p_now_A, p_now_B, p_future_A, p_future_B, p_bc_A, p_bc_B, p_silence``).
``p_silence`` is the probability that nobody speaks in the first ``P_SILENCE_BINS`` (3)
projection bins, the next 1.2 s (:func:`haru_sim.vap.probabilities.p_silence`); every mode
produces it (the model modes from the 256-state distribution, the oracle 0 / 1 from the true
future, calibrated from its simulated bin probabilities, the heuristic as stated below):

- ``"precomputed"``: read from the ``<id>.npz`` that ``haru_sim.vap.evaluate.annotate`` wrote
  (keys: the contract's ``ANNOTATION_KEYS``; the file's ``ANNOTATION_RATE_KEY`` (``frame_hz``)
  sets the perception frame rate, 50 Hz when absent). The model saw every face and clean audio when the file was made, so gaze-dependent missing faces,
  ``audio_snr_db``, ``face_dropout`` and ``av_desync_s`` do NOT change these numbers; they are
  still reported in the "quality" block. Fast: the episode is indexing only. A file written
  before ``p_silence`` joined the contract (or with another ``P_SILENCE_BINS``) is a
  ``ConfigError`` naming it and the command that re-annotates.
- ``"live"``: an MM-VAP model (``model``: a file for ``haru_sim.vap.model.load_model``, or an
  ``MMVAP``) run frame by frame through ``haru_sim.vap.streaming.StreamingMMVAP`` as the
  episode advances. Its input is degraded as the scenario says: white Gaussian noise added to
  each channel at ``audio_snr_db`` relative to that channel's speech RMS (over its voice-active
  frames in the episode), faces delayed by ``av_desync_s`` (the face frame shown at time t is
  the one recorded at t - desync), each face frame dropped with probability ``face_dropout``
  (drawn per episode face frame: the frame shown at episode frame k is dropped when the
  quality block reports face k dropped, whichever recording frame the clock maps it to),
  and a face outside the robot's eye camera view (``haru_sim.robot.gaze.face_in_eye_view``,
  evaluated at the control step in which the frame arrives) masked. ``p_bc`` is
  ``haru_sim.vap.zero_shot.p_bc`` of the predicted distribution. Closed loop (the task sets
  :attr:`LivePerception.clock` and :attr:`LivePerception.robot_audio`), the model hears and sees
  the simulated conversation as it happens: each frame's audio, voice activity and face frames
  are the recording's at the frame's mapped recording time; in a held span the audio is
  silence (plus the room noise at ``audio_snr_db``), the voice activity 0 and the faces the held
  moment's; and the robot's own voice is added to both channels (robot self-noise).
- ``"oracle"``: the TRUE future. At frame t the projection state is read from the recording's
  voice activity in the 2 s after t (``haru_sim.vap.codebook.ProjectionCodebook.project`` over the
  whole dialogue, so a window's last 2 s see the real future after the window; only past the
  recording's end is the future taken as silence). ``p_now`` / ``p_future`` are
  ``haru_sim.vap.probabilities.p_now`` / ``p_future`` of that one-hot state, ``p_bc`` the
  backchannel-state mask of ``haru_sim.vap.zero_shot.bc_state_mask`` (0 or 1), ``p_silence``
  1 exactly when the state is silent for both in its first three bins, ``va_prob`` the true
  current activity. Closed loop the oracle is online and reads the *simulated* future instead:
  see :class:`OraclePerception` and :func:`future_without_robot`.
- ``"va_only"``: from voice activity alone. With ``model`` (an MM-VAP "va" variant, e.g. the
  Switchboard model) its outputs over the dialogue's true voice activity (the model is causal,
  so one offline pass equals streaming), run once per dialogue and model: the rows are cached
  in process and on disk (:class:`DialogueRowCache`, keyed by the model file's and the
  dialogue's digests), so a dialogue's later episodes (each in a fresh env, as the evaluation
  makes them) only index them. Without a model, a fixed history heuristic, exactly:
  ``va_prob`` = the current frame's true activity; ``p_now`` = exponential moving averages of
  each person's activity with time constant 0.3 s, normalised over the two (0.5 / 0.5 when the
  sum is below 1e-3); ``p_future`` the same with time constant 1.5 s; ``p_bc`` = 0;
  ``p_silence`` = the product over the two of ``1 -`` their 0.3 s average (near 1 once both
  have been silent for about a second).
- ``"calibrated"``: a simulated predictor of a chosen quality (``calibration``: a fitted point
  of ``assets/mmvap/calibrated/``, e.g. one of the MM-VAP paper's rows or the quality ladder,
  or ``ladder:<q>``, the ladder at any quality ``q`` in [0, 1];
  :class:`CalibratedPerception`, :mod:`haru_sim.vap.calibrated`), its noise drawn per episode
  from the env's generator. It answers "how good must perception be?" without a trained model.

Closed loop (the people respond to the robot, ``haru_sim.env.response``), the offline modes
(precomputed, va_only, calibrated) are reset on the recording from the window start to the
dialogue's end, and the task reads the row of the recording frame at each frame's mapped
recording time (see ``haru_sim.env.task.MediationTask``). The oracle is not mapped: the task
hands it the simulated conversation (:meth:`Perception.follow`) and at the end of each control
step it computes the rows of the frames completed in that step from the simulated
conversation in episode time, each frame's 2 s future being what the people will do if the
robot starts nothing more after that step's start (an utterance under way runs to its end, a
held person resumes after their drawn gap, a prompt is answered by the response rules; the
gaps are those the conversation will draw). It is exact as long as the robot does nothing
more; a later prompt changes the future it saw.

Latency is a FIFO of ``d = round(perception_latency_s * frame_hz)`` frames between the
perception and the observation (:class:`DelayLine`): the row observed at frame t is the one
computed at frame ``t - d`` (the contract's ``NEUTRAL_VAP_ROW`` before the FIFO has filled). For the modes
whose rows are known at reset, running the FIFO over the rows is the same as shifting them by d
frames, which is what is done (the tests check that the two agree).

"quality" (:meth:`Perception.quality`, the contract's ``QUALITY_BLOCK``): ``face_visible_A/B``
(inside the eye camera view now and the current face frame not dropped),
``audio_snr_A/B_db_60`` (the SNR over ``CLEAN_SNR_DB`` = 60 dB: clean = 1.0, no audio at all =
0.0; clipped to [-1, 1]) and ``perception_latency_s``.
"""

from __future__ import annotations

import math
import weakref
from collections import OrderedDict, deque
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.dialogue.model import Dialogue
from haru_sim.errors import ConfigError, RecordingError
from haru_sim.mediation.contract import (
    ANNOTATION_KEYS,
    ANNOTATION_RATE_KEY,
    CLEAN_SNR_DB,
    NEUTRAL_VAP_ROW,
    P_SILENCE_BINS,
    QUALITY_BLOCK,
    VAP_BLOCK,
    vap_row_block,
)

FACE_FPS = 25.0
DEFAULT_FRAME_HZ = 50.0  # an annotation file without ANNOTATION_RATE_KEY
# Where the quality values go (by name, once).
_FACE_A, _FACE_B = QUALITY_BLOCK.index("face_visible_A"), QUALITY_BLOCK.index("face_visible_B")
_SNR_A, _SNR_B = QUALITY_BLOCK.index("audio_snr_A_db_60"), QUALITY_BLOCK.index("audio_snr_B_db_60")
_LATENCY = QUALITY_BLOCK.index("perception_latency_s")
_N_QUALITY = len(QUALITY_BLOCK)

_CACHE_SIZE = 4


@dataclass
class Episode:
    """The part of a dialogue an episode replays: frames ``[start, start + n)`` at
    ``frame_hz`` of ``dialogue`` (never windowed: the oracle needs the future after it)."""

    dialogue: Dialogue
    start_s: float
    duration_s: float


class DelayLine:
    """A FIFO of ``delay`` rows: ``push(row)`` returns the row pushed ``delay`` pushes ago."""

    def __init__(self, delay: int, fill: np.ndarray = NEUTRAL_VAP_ROW):
        self.delay = int(delay)
        self._fill = np.asarray(fill, dtype=np.float32)
        self._queue: deque[np.ndarray] = deque()

    def reset(self) -> None:
        self._queue.clear()

    def push(self, row: np.ndarray) -> np.ndarray:
        self._queue.append(np.asarray(row, dtype=np.float32))
        if len(self._queue) > self.delay:
            return self._queue.popleft()
        return self._fill


def delay_rows(rows: np.ndarray, delay: int, fill: np.ndarray = NEUTRAL_VAP_ROW) -> np.ndarray:
    """What a :class:`DelayLine` of ``delay`` outputs for ``rows`` pushed in order."""
    if delay <= 0:
        return rows
    out = np.empty_like(rows)
    out[:delay] = fill
    out[delay:] = rows[:-delay] if len(rows) > delay else rows[:0]
    return out[: len(rows)]


class _LRU(OrderedDict):
    def __init__(self, size: int = _CACHE_SIZE):
        super().__init__()
        self.size = size

    def get_or(self, key, make):
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = self[key] = make()
        while len(self) > self.size:
            self.popitem(last=False)
        return value


# ---- the per-dialogue cache of model outputs -------------------------------------------------
#: ``"memory"``: keep the model modes' per-dialogue rows in process only (no files written).
PERCEPTION_CACHE_ENV = "HARU_SIM_PERCEPTION_CACHE"
#: Bumped when the rows a model gives a dialogue change meaning (a new column, another
#: computation), so that no older file is read as a newer one.
ROWS_CACHE_VERSION = 1


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes (a model file: its identity in the cache)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def dialogue_digest(dialogue: Dialogue) -> str:
    """SHA-256 of what a VA-only model reads of a dialogue: its id, duration and voice activity."""
    import hashlib

    h = hashlib.sha256(f"{dialogue.id}\0{dialogue.duration!r}".encode())
    for seg in dialogue.va:
        h.update(np.ascontiguousarray(seg, np.float64).tobytes())
        h.update(b"\0")
    return h.hexdigest()


class DialogueRowCache:
    """The VAP rows a model gives each whole dialogue, so that only a dialogue's first episode
    runs the model (the evaluation builds a fresh environment for every episode).

    Two levels: an in-process LRU of ``size`` dialogues shared by every environment of the
    process, and, for models loaded from a file, one ``.npz`` per (model file digest,
    dialogue digest) under ``<cache_root>/perception/`` (:func:`haru_sim.paths.cache_root`;
    ``$HARU_SIM_PERCEPTION_CACHE=memory`` turns the files off), shared by processes and runs.
    A file is written atomically and read only when its stored key matches; an unreadable one
    is recomputed. Keys include :data:`ROWS_CACHE_VERSION` and ``P_SILENCE_BINS``.
    """

    def __init__(self, size: int = 32):
        self.memory = _LRU(size)

    def forget(self, model_key: str) -> None:
        """Drop the in-process rows of ``model_key`` (a model object that no longer exists)."""
        for key in [k for k in self.memory if k[1] == model_key]:
            del self.memory[key]

    def folder(self) -> Path | None:
        import os

        if os.environ.get(PERCEPTION_CACHE_ENV, "").strip().lower() == "memory":
            return None
        from haru_sim.paths import cache_root

        return cache_root() / "perception"

    def get(self, mode: str, model_key: str, dialogue: Dialogue, make) -> np.ndarray:
        """The rows of ``dialogue`` under ``model_key`` (``"file:<sha256>"`` for a model file:
        cached on disk too; anything else in process only), made by ``make()`` on a miss."""
        key = (f"{mode}-v{ROWS_CACHE_VERSION}-s{P_SILENCE_BINS}", model_key,
               dialogue_digest(dialogue))
        return self.memory.get_or(key, lambda: self._disk(key, make))

    def _disk(self, key: tuple[str, str, str], make) -> np.ndarray:
        folder = self.folder()
        if folder is None or not key[1].startswith("file:"):
            return make()
        import os
        import re

        stem = key[0] + "-" + key[1][5:21]
        path = folder / stem / (re.sub(r"[^A-Za-z0-9._@-]", "_", key[2][:24]) + ".npz")
        stored = "|".join(key)
        if path.is_file():
            try:
                with np.load(path) as z:
                    if str(z["key"]) == stored:
                        return z["rows"]
            except (OSError, ValueError, KeyError, EOFError):
                pass  # unreadable or foreign: recompute and replace it
        rows = make()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            with tmp.open("wb") as fh:
                np.savez_compressed(fh, rows=rows, key=np.array(stored))
            os.replace(tmp, path)
        except OSError:
            pass  # a read-only cache folder: the rows are still right, only not kept
        return rows


#: Shared by every environment of the process.
MODEL_ROWS = DialogueRowCache()


class Perception:
    """Base class: per-frame rows, the latency FIFO and the quality block.

    The environment calls :meth:`reset` at the start of an episode, :meth:`advance` after each
    control step with the number of perception frames completed so far and which faces the eye
    camera sees, and :meth:`observe` for the delayed row of the last completed frame.
    """

    mode = "base"
    #: True when the rows are known at reset (so the interaction statistics can be too).
    offline = True

    def __init__(self, *, latency_s: float = 0.0, audio_snr_db: float | None = None,
                 face_dropout: float = 0.0, av_desync_s: float = 0.0):
        self.latency_s = float(latency_s)
        self.audio_snr_db = audio_snr_db
        self.face_dropout = float(face_dropout)
        self.av_desync_s = float(av_desync_s)
        self.frame_hz = DEFAULT_FRAME_HZ
        self.rows = np.zeros((0, len(VAP_BLOCK)), np.float32)
        self._face_drop = np.zeros((0, 2), bool)
        self._has_audio = True

    @property
    def delay_frames(self) -> int:
        return int(round(self.latency_s * self.frame_hz))

    def n_frames(self, episode: Episode) -> int:
        return int(round(episode.duration_s * self.frame_hz))

    def start_frame(self, episode: Episode) -> int:
        return int(round(episode.start_s * self.frame_hz))

    def reset(self, episode: Episode, rng: np.random.Generator) -> None:
        """Prepare an episode; ``rows`` holds the (delayed) rows once they are known."""
        self._has_audio = episode.dialogue.audio is not None
        n_face = int(np.ceil(episode.duration_s * FACE_FPS)) + 1
        # Drawn in every mode (so the random stream does not depend on the mode).
        self._face_drop = rng.random((n_face, 2)) < self.face_dropout
        rows = self._compute_rows(episode, rng)
        if rows is not None:  # clipped once here: the observation space is [0, 1]
            self.rows = np.clip(delay_rows(rows, self.delay_frames), 0.0, 1.0)

    def _compute_rows(self, episode: Episode, rng: np.random.Generator) -> np.ndarray | None:
        raise NotImplementedError

    def follow(self, conversation: Any) -> None:
        """Closed loop: the task hands over the simulated conversation
        (:class:`~haru_sim.env.response.ClosedLoopConversation`) after :meth:`reset`. The
        modes whose rows the task maps through the clock (precomputed, va_only, calibrated)
        ignore it; the oracle reads its future (:class:`OraclePerception`)."""

    def advance(self, frames_done: int, faces_visible: tuple[bool, bool]) -> None:
        """Process the frames up to ``frames_done`` (exclusive). Offline modes: nothing to do."""

    def observe(self, frames_done: int) -> np.ndarray:
        return self.rows[frames_done - 1] if frames_done > 0 else NEUTRAL_VAP_ROW

    def face_dropped(self, t: float) -> tuple[bool, bool]:
        """Whether the face frame on show at time ``t`` (the last completed one) is dropped."""
        k = min(max(int(t * FACE_FPS + 1e-9) - 1, 0), len(self._face_drop) - 1)
        return bool(self._face_drop[k, 0]), bool(self._face_drop[k, 1])

    def quality(self, t: float, in_view: tuple[bool, bool]) -> np.ndarray:
        dropped = self.face_dropped(t)
        if not self._has_audio:
            snr = 0.0
        else:
            snr = CLEAN_SNR_DB if self.audio_snr_db is None else min(self.audio_snr_db, CLEAN_SNR_DB)
            snr = min(max(snr / CLEAN_SNR_DB, -1.0), 1.0)
        values = [0.0] * _N_QUALITY  # a list, then one array: cheaper per step
        values[_FACE_A] = in_view[0] and not dropped[0]
        values[_FACE_B] = in_view[1] and not dropped[1]
        values[_SNR_A] = values[_SNR_B] = snr
        values[_LATENCY] = self.latency_s
        return np.array(values, dtype=np.float32)


# ---- precomputed ---------------------------------------------------------------------------
class PrecomputedPerception(Perception):
    mode = "precomputed"

    def __init__(self, annotations: str | Path, **kw: Any):
        super().__init__(**kw)
        self.annotations = Path(annotations)
        if not self.annotations.is_dir():
            raise ConfigError(f"{self.annotations}: annotation folder not found; write it with "
                              "`haru-sim vap annotate --corpus DIR --model M --out DIR`")
        self._cache = _LRU()

    def _load(self, dialogue_id: str) -> tuple[np.ndarray, float]:
        from haru_sim.vap.evaluate import REANNOTATE_HINT, annotation_path, stale_annotation

        path = annotation_path(self.annotations, dialogue_id)
        if not path.is_file():
            raise RecordingError(path, f"no annotation for dialogue {dialogue_id!r} (run "
                                 "`haru-sim vap annotate` on this corpus)")
        problem = stale_annotation(path)
        if problem is not None and not problem.startswith("unreadable"):
            raise ConfigError(f"{path}: stale annotation file: {problem}; {REANNOTATE_HINT} "
                              f"(DIR = {self.annotations})", source=path)
        try:
            with np.load(path) as z:
                rows = vap_row_block({k: z[k] for k in ANNOTATION_KEYS})
                hz = (float(z[ANNOTATION_RATE_KEY]) if ANNOTATION_RATE_KEY in z.files
                      else DEFAULT_FRAME_HZ)
        except (OSError, ValueError) as exc:
            raise RecordingError(path, f"unreadable annotation ({exc})") from exc
        return rows, hz

    def _compute_rows(self, episode: Episode, rng: np.random.Generator) -> np.ndarray:
        rows, hz = self._cache.get_or(episode.dialogue.id, lambda: self._load(episode.dialogue.id))
        self.frame_hz = hz
        f0, n = self.start_frame(episode), self.n_frames(episode)
        out = np.repeat(NEUTRAL_VAP_ROW[None], n, axis=0)
        have = max(0, min(n, len(rows) - f0))
        out[:have] = rows[f0:f0 + have]
        return out


# ---- oracle --------------------------------------------------------------------------------
def _state_tables() -> dict[str, np.ndarray]:
    """p_now, p_future, p_bc ``(256, 2)`` and p_silence ``(256,)`` of every one-hot state."""
    import torch

    from haru_sim.vap.probabilities import p_future, p_now, p_silence
    from haru_sim.vap.zero_shot import bc_state_mask

    eye = torch.eye(256, dtype=torch.float64)
    return {"p_now": p_now(eye).numpy().astype(np.float32),
            "p_future": p_future(eye).numpy().astype(np.float32),
            "p_bc": bc_state_mask(256).T.numpy().astype(np.float32),
            "p_silence": p_silence(eye).numpy().astype(np.float32)}


def oracle_rows(va: np.ndarray, n: int, frame_hz: float,
                tables: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    """The oracle's ``(n, 9)`` rows of frames ``0 .. n - 1`` of ``va`` ``(m, 2)``: frame ``t``
    reads its one-hot projection state from ``va[t + 1 : t + 1 + horizon]``; frames of ``va``
    missing at the end are silence."""
    from haru_sim.vap.codebook import ProjectionCodebook, encode_states

    tables = tables if tables is not None else _state_tables()
    cb = ProjectionCodebook(frame_hz)
    seg = np.zeros((n + cb.horizon + 1, 2), np.float32)
    have = min(len(seg), len(va))
    seg[:have] = va[:have]
    bins, _ = cb.project(seg)
    states = encode_states(bins[:n])
    return vap_row_block({"va_prob": seg[:n], **{k: v[states] for k, v in tables.items()}})


def future_without_robot(conversation: Any, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """Episode-time voice activity segments ``(n, 2)`` per speaker of ``conversation`` (a
    :class:`~haru_sim.env.response.ClosedLoopConversation`) from its start to ``t_end``,
    assuming the robot starts no further utterance after the conversation's present
    (``conversation.t``): what happened so far, then its rules run on (an utterance under way
    ends, a held person resumes after the response gap, a prompt is answered) with a copy of its
    random generator, so the copy draws the gaps, answers and stops the conversation itself
    will draw next. When nobody is held and the robot is silent the rules have nothing to do:
    the recording plays on from the present recording time, computed without a copy."""
    import copy

    conv = conversation
    if t_end <= conv.t:
        return conv.sim_segments(0), conv.sim_segments(1)
    if conv.holding or conv.robot_speaking:
        sim = copy.deepcopy(conv)
        sim.advance(t_end)
        return sim.sim_segments(0), sim.sim_segments(1)
    # The recording from r on, shifted to episode time, up to the dialogue's end.
    out = []
    r0, r1 = conv.r, min(conv.r + (t_end - conv.t), conv.recording_end_s)
    for k in (0, 1):
        seg = conv.segments[k]
        future = np.clip(seg[(seg[:, 1] > r0) & (seg[:, 0] < r1)], r0, r1) - r0 + conv.t
        out.append(np.concatenate([conv.sim_segments(k), future[future[:, 1] > future[:, 0]]]))
    return out[0], out[1]


class OraclePerception(Perception):
    """The true future (module docstring). Open loop the rows are computed at reset from the
    recording. Closed loop (the task calls :meth:`follow` with the simulated conversation) it
    is online: after each control step the rows of the frames just completed are computed from
    the simulated conversation in episode time, each frame's future being
    :func:`future_without_robot` at the step's end, i.e. what the people will do if the robot
    says nothing more (it is wrong by what the robot does later: a prompt it starts changes the
    future the oracle saw). During a hold the oracle therefore sees the silence and the held
    person's resumption after their gap, not the recording's onset."""

    mode = "oracle"

    def __init__(self, **kw: Any):
        super().__init__(**kw)
        self._tables = _state_tables()
        self._conversation = None

    def _compute_rows(self, episode: Episode, rng: np.random.Generator) -> np.ndarray:
        self.offline = True
        self._conversation = None
        va = episode.dialogue.va_frames(self.frame_hz)
        f0, n = self.start_frame(episode), self.n_frames(episode)
        # Frames past the recording's end are silence (the conversation is over).
        return oracle_rows(va[f0:], n, self.frame_hz, self._tables)

    def follow(self, conversation: Any) -> None:
        """Closed loop: read the future from ``conversation`` (a fresh
        :class:`~haru_sim.env.response.ClosedLoopConversation` at episode time 0) instead of
        the recording; the rows are then filled as the episode advances."""
        self._conversation = conversation
        self.offline = False  # the task then asks for rows in episode order
        self.rows = np.repeat(NEUTRAL_VAP_ROW[None], len(self.rows), axis=0)
        self._fifo = DelayLine(self.delay_frames)
        self._done = 0
        self._played = (None, 0, np.zeros((0, len(VAP_BLOCK)), np.float32))

    def advance(self, frames_done: int, faces_visible: tuple[bool, bool]) -> None:
        conv = self._conversation
        stop = min(frames_done, len(self.rows))
        if conv is None or self._done >= stop:
            return
        hz, first = self.frame_hz, self._done
        # The usual case: the recording plays, nobody is held and the robot is silent. Then
        # every frame inside the current play span has a window that is the recording shifted
        # by the span's offset (past and future alike), rows computed in batches of seconds.
        span = conv.spans[-1] if conv.spans else None
        plain = (span is not None and span.kind == "play" and not conv.holding
                 and not conv.robot_speaking)
        split = stop if not plain else min(max(first, int(math.ceil(span.t0 * hz - 1e-6))), stop)
        rows = []
        if split > first:
            rows.append(self._simulated_rows(first, split))
        if split < stop:
            rows.append(self._played_rows(split, stop, span.r0 - span.t0))
        for j, row in enumerate(np.concatenate(rows), start=first):
            self.rows[j] = self._fifo.push(row)
        self._done = stop

    def _simulated_rows(self, first: int, stop: int) -> np.ndarray:
        """Rows of frames ``first .. stop - 1`` from :func:`future_without_robot` now."""
        from haru_sim.dialogue.model import segments_to_frames
        from haru_sim.vap.codebook import ProjectionCodebook

        hz = self.frame_hz
        m = stop - first + ProjectionCodebook(hz).horizon + 1
        segs = future_without_robot(self._conversation, (first + m) / hz)
        t0 = first / hz
        va = np.stack([segments_to_frames(s[s[:, 1] > t0] - t0, m, hz) for s in segs],
                      axis=1).astype(np.float32)
        return np.clip(oracle_rows(va, stop - first, hz, self._tables), 0.0, 1.0)

    def _played_rows(self, first: int, stop: int, offset: float,
                     batch_s: float = 5.0) -> np.ndarray:
        """Rows of frames ``first .. stop - 1`` when episode time ``t`` shows recording time
        ``t + offset`` over all their windows (batched: one computation per ``batch_s``)."""
        from haru_sim.dialogue.model import segments_to_frames
        from haru_sim.vap.codebook import ProjectionCodebook

        hz, conv = self.frame_hz, self._conversation
        key, start, batch = self._played
        if key != offset or first < start or stop > start + len(batch):
            n = max(stop - first, int(round(batch_s * hz)))
            m = n + ProjectionCodebook(hz).horizon + 1
            t0 = first / hz
            va = []
            for seg in conv.segments:  # the recording (silent after its end), in episode time
                seg = np.minimum(seg[seg[:, 0] < conv.recording_end_s], conv.recording_end_s)
                va.append(segments_to_frames(seg - offset - t0, m, hz))
            batch = np.clip(oracle_rows(np.stack(va, axis=1).astype(np.float32), n, hz,
                                        self._tables), 0.0, 1.0)
            self._played = (offset, first, batch)
            start = first
        return batch[first - start:stop - start]


# ---- voice activity only -------------------------------------------------------------------
def va_history_rows(va: np.ndarray, frame_hz: float, tau_now: float = 0.3,
                    tau_future: float = 1.5) -> np.ndarray:
    """The model-free "va_only" rows (module docstring) of ``va`` ``(n, 2)``."""
    from scipy.signal import lfilter

    va = np.asarray(va, np.float64)
    pairs = {"va_prob": va, "p_bc": np.zeros_like(va)}
    for stem, tau in (("p_now", tau_now), ("p_future", tau_future)):
        a = np.exp(-1.0 / (tau * frame_hz))
        ema = lfilter([1 - a], [1, -a], va, axis=0)
        total = ema.sum(axis=1, keepdims=True)
        pairs[stem] = np.where(total > 1e-3, ema / np.maximum(total, 1e-12), 0.5)
        if stem == "p_now":  # whoever was just talking may go on: silence once both faded
            pairs["p_silence"] = np.prod(1.0 - np.clip(ema, 0.0, 1.0), axis=1)
    return vap_row_block(pairs)


class VAOnlyPerception(Perception):
    mode = "va_only"

    def __init__(self, model: Any = None, **kw: Any):
        super().__init__(**kw)
        self.model = _load_model(model) if model is not None else None
        self.model_key = _model_key(model, self.model)
        if self.model is not None:
            c = self.model.config
            if c.use_audio or c.use_face or not c.use_va:
                raise ConfigError("perception='va_only' needs a voice-activity-only MM-VAP "
                                  "(the 'va' variant: use_audio=False, use_face=False, use_va=True)")
            self.frame_hz = float(c.frame_hz)

    def _outputs(self, dialogue: Dialogue) -> np.ndarray:
        from haru_sim.vap.evaluate import model_outputs
        from haru_sim.vap.zero_shot import frame_scores

        out = model_outputs(self.model, dialogue)
        s = frame_scores(out["vap_probs"])
        return vap_row_block({"va_probs": out["va_probs"], **s})

    def _compute_rows(self, episode: Episode, rng: np.random.Generator) -> np.ndarray:
        d = episode.dialogue
        f0, n = self.start_frame(episode), self.n_frames(episode)
        if self.model is not None:
            rows = MODEL_ROWS.get(self.mode, self.model_key, d, lambda: self._outputs(d))
        else:
            va = d.va_frames(self.frame_hz)
            rows = va_history_rows(va[f0:f0 + n], self.frame_hz)
            f0 = 0
        out = np.repeat(NEUTRAL_VAP_ROW[None], n, axis=0)
        have = max(0, min(n, len(rows) - f0))
        out[:have] = rows[f0:f0 + have]
        return out


# ---- calibrated ----------------------------------------------------------------------------
class CalibratedPerception(Perception):
    """MM-VAP outputs of a chosen quality, simulated from the true future
    (:mod:`haru_sim.vap.calibrated`): ``calibration`` names a fitted point of
    ``assets/mmvap/calibrated/`` (e.g. ``noxi_talknet``, ``quality_0.6``), a JSON file, or
    the quality ladder at any value, ``ladder:<q>`` with ``q`` in [0, 1] (e.g. ``ladder:0.65``;
    0 = chance, 1 = the oracle).
    Every episode draws its own noise from the env's generator (same seed, same rows); the
    predictor's foresight is bounded by the point's lead time, beyond which it guesses from
    the history. ``p_now`` / ``p_future`` / ``p_bc`` come from the simulated bin probabilities
    as the zero-shot scores do."""

    mode = "calibrated"

    def __init__(self, calibration: str | Path | None, **kw: Any):
        super().__init__(**kw)
        from haru_sim.vap.calibrated import DEFAULT_FRAME_RATE, resolve_calibration

        if calibration is None:
            raise ConfigError("perception='calibrated' needs calibration= (a point of "
                              "assets/mmvap/calibrated, e.g. noxi_talknet, a JSON file, or "
                              "ladder:<q> with q in [0, 1])", field="calibration")
        self.point = resolve_calibration(calibration)
        self.frame_hz = float(DEFAULT_FRAME_RATE)

    def _compute_rows(self, episode: Episode, rng: np.random.Generator) -> np.ndarray:
        from haru_sim.vap.calibrated import (
            NoiseDraw,
            bin_probabilities,
            frame_scores_from_bins,
            va_probabilities,
        )
        from haru_sim.vap.codebook import ProjectionCodebook

        d = episode.dialogue
        f0, n = self.start_frame(episode), self.n_frames(episode)
        cb = ProjectionCodebook(self.frame_hz)
        va = d.va_frames(self.frame_hz)
        # The window and the projection horizon after it: the predictor may read the future
        # up to its lead time, never further.
        stop = min(len(va), f0 + n + cb.horizon)
        part = va[f0:stop]
        model = self.point.model
        draw = NoiseDraw.draw(len(part), rng, cb.n_bins)
        probs = bin_probabilities(part, model, draw, cb)
        rows = vap_row_block({"va_probs": va_probabilities(part, model, draw, self.frame_hz),
                              **frame_scores_from_bins(probs)})
        out = np.repeat(NEUTRAL_VAP_ROW[None], n, axis=0)
        have = max(0, min(n, len(rows)))
        out[:have] = rows[:have]
        return out


# ---- live model ----------------------------------------------------------------------------
def _model_path(model: Any) -> Path:
    from haru_sim.env.config import resolve_path

    path = resolve_path(model)
    if not path.is_file():
        raise ConfigError(f"{path}: MM-VAP model file not found")
    return path


def _load_model(model: Any):
    from haru_sim.vap.model import MMVAP, load_model

    if isinstance(model, MMVAP):
        return model.eval()
    return load_model(_model_path(model))[0].eval()


_FILE_DIGESTS = _LRU(16)
_WATCHED: weakref.WeakSet = weakref.WeakSet()


def _model_key(model: Any, loaded: Any) -> str:
    """The cache identity of a model: ``file:<sha256>`` of its file (digested once per file
    version), or, for a model object, its id in this process (the cache holds no file then)."""
    if model is None:
        return "none"
    from haru_sim.vap.model import MMVAP

    if isinstance(model, MMVAP):
        key = f"object:{id(loaded)}"
        if loaded not in _WATCHED:  # an id is reused once the object is gone: forget its rows
            _WATCHED.add(loaded)
            weakref.finalize(loaded, MODEL_ROWS.forget, key)
        return key
    path = _model_path(model)
    st = path.stat()
    return "file:" + _FILE_DIGESTS.get_or((str(path.resolve()), st.st_mtime_ns, st.st_size),
                                          lambda: file_digest(path))


def add_noise(audio: np.ndarray, va: np.ndarray, hop: int, snr_db: float,
              rng: np.random.Generator) -> np.ndarray:
    """``audio (2, n)`` plus white noise at ``snr_db`` below each channel's speech RMS (its
    voice-active frames ``va (T, 2)``; the whole channel where it never speaks)."""
    out = audio.astype(np.float32, copy=True)
    for k in range(2):
        active = np.repeat(va[:, k] >= 0.5, hop)[: audio.shape[1]]
        x = audio[k, : len(active)][active] if active.any() else audio[k]
        rms = float(np.sqrt(np.mean(np.square(x, dtype=np.float64)))) if x.size else 0.0
        std = rms / 10 ** (snr_db / 20.0)
        out[k] += (std * rng.standard_normal(audio.shape[1])).astype(np.float32)
    return out


class LivePerception(Perception):
    mode = "live"
    offline = False

    def __init__(self, model: Any, **kw: Any):
        super().__init__(**kw)
        import torch

        from haru_sim.vap.streaming import StreamingMMVAP

        self.model = _load_model(model)
        self.config = self.model.config
        self.frame_hz = float(self.config.frame_hz)
        self.streamer = StreamingMMVAP(self.model)
        self._torch = torch
        from haru_sim.vap.zero_shot import bc_state_mask

        # zero_shot.p_bc with its state mask built once, not per frame.
        self._bc_mask = bc_state_mask(self.model.vap_head.out_features).T.float()
        self.last_face_present = np.zeros(2, bool)
        #: Closed loop (set by the task after reset): episode seconds -> (recording seconds
        #: since the window start, held); None: open loop (frame t is recording frame t).
        self.clock = None
        #: Closed loop: ``(first, stop)`` episode samples -> the robot's voice as the
        #: microphones hear it (float32), or None.
        self.robot_audio = None

    def _compute_rows(self, episode: Episode, rng: np.random.Generator) -> None:
        from haru_sim.vap.data import ChunkConfig, load_window

        c = self.config
        n = self.n_frames(episode)
        cfg = ChunkConfig.from_model(c, chunk_seconds=max(n, 2) / c.frame_hz)
        win = load_window(episode.dialogue, self.start_frame(episode), n, cfg)
        self._va = win.va.numpy()
        self._audio = None
        if win.audio is not None:
            audio = win.audio.numpy()
            self._noise_std = np.zeros(2, np.float32)
            if self.audio_snr_db is not None:
                clean = audio
                audio = add_noise(audio, self._va, c.hop, self.audio_snr_db, rng)
                # The room noise's level, for held (silent) spans in closed loop.
                self._noise_std = np.std(audio - clean, axis=1).astype(np.float32)
            self._audio = self._torch.from_numpy(audio)
        self._rng = rng
        self._faces = self._mask = None
        if win.faces is not None:
            faces, mask = win.faces, win.face_mask.numpy().copy()
            shift = int(round(self.av_desync_s * c.face_fps))
            if shift > 0:  # video behind audio: frame k shows what was recorded at k - shift
                faces = self._torch.roll(faces, shift, dims=1)
                mask = np.roll(mask, shift, axis=1)
                mask[:, :shift] = False
            # Dropout is drawn per EPISODE face frame (the quality block reports it at episode
            # time), so it is applied where a frame is shown (advance), not to the recording's
            # frames: closed loop the frame shown at episode frame k is a mapped recording one.
            self._faces, self._mask = faces, mask
        self.streamer.reset()
        self._fifo = DelayLine(self.delay_frames)
        self._done = 0
        self._n = n
        return None

    def reset(self, episode: Episode, rng: np.random.Generator) -> None:
        super().reset(episode, rng)
        # Filled frame by frame with the FIFO's output as the episode advances.
        self.rows = np.repeat(NEUTRAL_VAP_ROW[None], self._n, axis=0)
        self.clock = self.robot_audio = None

    def _source(self, t: float, rate: float, count: int) -> tuple[int, bool]:
        """Closed loop: the recording frame (at ``rate``, of ``count``) shown at episode
        second ``t``, and whether the recording is held there."""
        r, held = self.clock(t)
        return min(max(int(np.floor(r * rate + 1e-6)), 0), count - 1), held

    def _hop(self, t: int, c) -> Any:
        """Frame ``t``'s audio hop (closed loop: mapped, held silent, plus the robot)."""
        torch = self._torch
        if self.clock is None:
            return self._audio[:, t * c.hop:(t + 1) * c.hop]
        src, held = self._source(t / c.frame_hz, c.frame_hz, self._n)
        if held:
            hop = (self._noise_std[:, None]
                   * self._rng.standard_normal((2, c.hop))).astype(np.float32)
        else:
            hop = self._audio[:, src * c.hop:(src + 1) * c.hop].numpy().copy()
        if self.robot_audio is not None:
            hop += self.robot_audio(t * c.hop, (t + 1) * c.hop)[None, :]
        return torch.from_numpy(hop)

    def advance(self, frames_done: int, faces_visible: tuple[bool, bool]) -> None:
        from haru_sim.vap.streaming import face_frames_due

        torch = self._torch
        c = self.config
        visible = np.asarray(faces_visible, bool)
        while self._done < min(frames_done, self._n):
            t = self._done
            hop = None if self._audio is None else self._hop(t, c)
            va = self._va[t]
            if self.clock is not None:
                src, held = self._source(t / c.frame_hz, c.frame_hz, self._n)
                va = np.zeros_like(va) if held else self._va[src]
            face = present = None
            if self._faces is not None:
                n_face = self._faces.shape[1]
                due = [k for k in face_frames_due(t, c.frame_hz, c.face_fps) if k < n_face]
                if due:
                    shown = (due if self.clock is None else  # the mapped recording frames
                             [self._source(k / c.face_fps, c.face_fps, n_face)[0] for k in due])
                    face = self._faces[:, shown].transpose(0, 1)
                    dropped = self._face_drop[np.minimum(due, len(self._face_drop) - 1)]
                    pres = self._mask[:, shown].T & ~dropped & visible[None, :]
                    self.last_face_present = pres[-1]
                    present = torch.from_numpy(pres)
            out = self.streamer.step(hop, torch.from_numpy(va), face, present)
            row = vap_row_block({"va_prob": out.va_probs.numpy()[None],
                                 "p_now": out.p_now.numpy()[None],
                                 "p_future": out.p_future.numpy()[None],
                                 "p_bc": (out.vap_probs @ self._bc_mask).numpy()[None],
                                 "p_silence": out.p_silence.numpy().reshape(1)})[0]
            np.clip(row, 0.0, 1.0, out=row)
            self.rows[t] = self._fifo.push(row)
            self._done += 1


def make_perception(mode: str, *, annotations: str | Path | None = None, model: Any = None,
                    calibration: str | Path | None = None, **kw: Any) -> Perception:
    """The :class:`Perception` of ``mode`` ("precomputed", "live", "oracle", "va_only",
    "calibrated")."""
    if mode == "precomputed":
        from haru_sim.env.config import resolve_path

        return PrecomputedPerception(resolve_path(annotations), **kw)
    if mode == "live":
        return LivePerception(model, **kw)
    if mode == "oracle":
        return OraclePerception(**kw)
    if mode == "va_only":
        return VAOnlyPerception(model, **kw)
    if mode == "calibrated":
        return CalibratedPerception(calibration, **kw)
    raise ConfigError(f"unknown perception mode {mode!r}; valid: precomputed, live, oracle, "
                      "va_only, calibrated")
