"""The observation / action contract of ``haru_sim/Mediation-v0``, written once.

Everything that reads or writes an observation, an action, an annotation file or a reward term
takes its names from here: the environment builds its spaces from :data:`OBS_BLOCKS`, the
policies read values by name (:class:`ObsView`), the video reads the same names, and the tests
compare against this module. It imports neither MuJoCo nor torch.

Observation: four named blocks, concatenated in :data:`OBS_BLOCKS` order in the flat ``Box``
mode (``obs_mode="box"``) and kept apart in the ``Dict`` mode (``obs_mode="dict"``)::

    view = ObsView(obs)                 # either mode
    view["p_future_B"]                  # one column, by name
    view.pair("p_future")               # (A, B) as a length-2 array
    OBS_BLOCKS["vap"].slice("p_now")    # slice(2, 4) inside the block
    flat_index("gaze_on_A")             # position in the flat Box

Action (``action_mode="multidiscrete"``): ``(gaze target, intervention)``, gaze 0 = A,
1 = B, 2 = group; intervention 0 = none, 1 = address A, 2 = address B. ``"discrete"`` encodes
the pair as ``gaze * 3 + intervention`` (:func:`encode_discrete`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError

ENV_ID = "haru_sim/Mediation-v0"
SPEAKERS: tuple[str, str] = ("A", "B")

# --- action -----------------------------------------------------------------------------------
GAZE_A, GAZE_B, GAZE_GROUP = 0, 1, 2
#: Gaze target names in action order (the robot's look-at targets).
GAZE_TARGETS: tuple[str, ...] = ("A", "B", "group")
NO_INTERVENTION, ADDRESS_A, ADDRESS_B = 0, 1, 2
INTERVENTIONS: tuple[str, ...] = ("none", "address_A", "address_B")
ACTION_NVEC: tuple[int, int] = (len(GAZE_TARGETS), len(INTERVENTIONS))


def action(gaze: int, intervention: int = NO_INTERVENTION) -> np.ndarray:
    """The multidiscrete action ``[gaze, intervention]``."""
    return np.array([gaze, intervention], dtype=np.int64)


def encode_discrete(gaze: int, intervention: int) -> int:
    """The ``Discrete(9)`` index of ``(gaze, intervention)``."""
    return int(gaze) * ACTION_NVEC[1] + int(intervention)


def decode_discrete(index: int) -> tuple[int, int]:
    """``(gaze, intervention)`` of a ``Discrete(9)`` index."""
    return int(index) // ACTION_NVEC[1], int(index) % ACTION_NVEC[1]


def addressee_of(intervention: int) -> int:
    """Speaker index (0 = A, 1 = B) an intervention action addresses; -1 for none."""
    return int(intervention) - 1


# --- observation ------------------------------------------------------------------------------
#: Clip bounds of the interaction statistics (the observation's upper limits).
SILENCE_CLIP_S = 10.0
SINCE_CLIP_S = 60.0
RATE_CLIP_PER_MIN = 60.0
#: The SNR that counts as clean audio; the quality block reports ``snr / CLEAN_SNR_DB``.
CLEAN_SNR_DB = 60.0
MAX_PERCEPTION_LATENCY_S = 10.0


@dataclass(frozen=True)
class ObsBlock:
    """One named block of the observation: its columns and their bounds."""

    name: str
    columns: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    doc: str = ""

    def __post_init__(self) -> None:
        if not len(self.columns) == len(self.low) == len(self.high):
            raise ValueError(f"block {self.name}: columns and bounds differ in length")

    def __len__(self) -> int:
        return len(self.columns)

    def index(self, column: str) -> int:
        """Position of ``column`` inside this block."""
        try:
            return self.columns.index(column)
        except ValueError:
            raise ConfigError(f"observation block {self.name!r} has no column {column!r}; "
                              f"columns: {', '.join(self.columns)}") from None

    def slice(self, stem: str) -> slice:
        """The two columns ``<stem>_A, <stem>_B`` (adjacent, A first) as a slice."""
        i = self.index(f"{stem}_A")
        if self.index(f"{stem}_B") != i + 1:
            raise ConfigError(f"{stem}_A and {stem}_B are not adjacent in block {self.name!r}")
        return slice(i, i + 2)

    def low_array(self) -> np.ndarray:
        return np.array(self.low, np.float32)

    def high_array(self) -> np.ndarray:
        return np.array(self.high, np.float32)


VAP_BLOCK = ObsBlock(
    "vap",
    ("va_prob_A", "va_prob_B", "p_now_A", "p_now_B", "p_future_A", "p_future_B",
     "p_bc_A", "p_bc_B", "p_silence"),
    (0.0,) * 9, (1.0,) * 9,
    doc="perception outputs as produced perception_latency_s ago: voice activity probability, "
        "p_now / p_future (expected share of activity in projection bins 0-1 / 2-3, normalised "
        "over the two speakers), backchannel prediction, p_silence (probability that nobody "
        "speaks in the first P_SILENCE_BINS projection bins, the next 1.2 s)")
#: How many projection bins ``p_silence`` covers: the first three (0.2 + 0.4 + 0.6 s = 1.2 s),
#: the fewest whose span covers a 1 s robot prompt (the scorer's ``intervention_s``): a prompt
#: is safe when nobody starts while it runs. See haru_sim.vap.probabilities.p_silence.
P_SILENCE_BINS = 3
INTERACTION_BLOCK = ObsBlock(
    "interaction",
    ("speaking_share_A", "speaking_share_B", "floor_acquisitions_per_min_A",
     "floor_acquisitions_per_min_B", "current_mutual_silence_s", "overlaps_per_min",
     "seconds_since_last_intervention", "robot_speaking"),
    (0.0,) * 8,
    (1.0, 1.0, RATE_CLIP_PER_MIN, RATE_CLIP_PER_MIN, SILENCE_CLIP_S, RATE_CLIP_PER_MIN,
     SINCE_CLIP_S, 1.0),
    doc="causal statistics of the perceived voice activity (last 60 s), plus the robot's own "
        "speech")
QUALITY_BLOCK = ObsBlock(
    "quality",
    ("face_visible_A", "face_visible_B", "audio_snr_A_db_60", "audio_snr_B_db_60",
     "perception_latency_s"),
    (0.0, 0.0, -1.0, -1.0, 0.0), (1.0, 1.0, 1.0, 1.0, MAX_PERCEPTION_LATENCY_S),
    doc="which faces the robot sees, audio SNR in dB / 60 (clean = 1, no audio = 0), the "
        "perception latency in seconds")
ROBOT_BLOCK = ObsBlock(
    "robot",
    ("gaze_on_A", "gaze_on_B", "base_yaw", "neck_tilt", "pupil_horizontal", "pupil_vertical",
     "gaze_target_A", "gaze_target_B", "gaze_target_group"),
    (0.0, 0.0, -1.0, -1.0, -1.0, -1.0, 0.0, 0.0, 0.0), (1.0,) * 9,
    doc="whom the gaze ray is on, four joints over their largest absolute range, the commanded "
        "gaze target one-hot")

#: Observation blocks in order (the flat Box concatenates them in this order).
OBS_BLOCKS: dict[str, ObsBlock] = {b.name: b for b in (VAP_BLOCK, INTERACTION_BLOCK,
                                                       QUALITY_BLOCK, ROBOT_BLOCK)}
OBS_SIZE: int = sum(len(b) for b in OBS_BLOCKS.values())
#: Every column name in flat order.
OBS_COLUMNS: tuple[str, ...] = tuple(c for b in OBS_BLOCKS.values() for c in b.columns)
#: What the robot perceives before its perception has produced anything: nobody active,
#: nobody predicted (0.5 / 0.5), no backchannel, and no evidence of a coming silence
#: (``p_silence`` 0: nothing perceived is no reason to think it safe to speak).
NEUTRAL_VAP_ROW = np.array([0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0, 0.0], dtype=np.float32)
#: Interaction statistics before any frame was perceived (the first six columns).
NEUTRAL_STATS = np.array([0.5, 0.5, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)


def _block_offsets() -> dict[str, int]:
    out, i = {}, 0
    for name, block in OBS_BLOCKS.items():
        out[name] = i
        i += len(block)
    return out


_OFFSETS = _block_offsets()
_FLAT_INDEX = {c: _OFFSETS[b.name] + j for b in OBS_BLOCKS.values()
               for j, c in enumerate(b.columns)}


def flat_slice(block: str) -> slice:
    """Where block ``block`` lies in the flat observation."""
    if block not in OBS_BLOCKS:
        raise ConfigError(f"unknown observation block {block!r}; blocks: {', '.join(OBS_BLOCKS)}")
    return slice(_OFFSETS[block], _OFFSETS[block] + len(OBS_BLOCKS[block]))


def flat_index(column: str) -> int:
    """Where column ``column`` lies in the flat observation."""
    try:
        return _FLAT_INDEX[column]
    except KeyError:
        raise ConfigError(f"unknown observation column {column!r}; columns: "
                          f"{', '.join(OBS_COLUMNS)}") from None


def block_of(column: str) -> str:
    """The name of the block holding ``column``."""
    for name, block in OBS_BLOCKS.items():
        if column in block.columns:
            return name
    raise ConfigError(f"unknown observation column {column!r}; columns: {', '.join(OBS_COLUMNS)}")


def as_obs_dict(obs: Mapping[str, Any] | np.ndarray) -> dict[str, np.ndarray]:
    """The observation as a dict of float64 arrays per block (a flat Box is split)."""
    if isinstance(obs, Mapping):
        missing = [k for k in OBS_BLOCKS if k not in obs]
        if missing:
            raise ConfigError(f"observation lacks {missing}; expected keys {list(OBS_BLOCKS)}")
        out = {}
        for key, block in OBS_BLOCKS.items():
            v = np.asarray(obs[key], dtype=np.float64).reshape(-1)
            if len(v) != len(block):
                raise ConfigError(f"observation {key!r} has {len(v)} values, expected "
                                  f"{len(block)}")
            out[key] = v
        return out
    flat = np.asarray(obs, dtype=np.float64).reshape(-1)
    if len(flat) != OBS_SIZE:
        raise ConfigError(f"flat observation has {len(flat)} values, expected {OBS_SIZE}")
    return {key: flat[flat_slice(key)] for key in OBS_BLOCKS}


def flatten_obs(blocks: Mapping[str, np.ndarray]) -> np.ndarray:
    """The flat float32 observation of a dict of blocks."""
    return np.concatenate([np.asarray(blocks[k], np.float32).reshape(-1)
                           for k in OBS_BLOCKS]).astype(np.float32, copy=False)


class ObsView:
    """Named read access to one observation (flat or dict)::

        view = ObsView(obs); view["p_bc_A"]; view.pair("va_prob"); view.block("quality")
    """

    __slots__ = ("blocks",)

    def __init__(self, obs: Mapping[str, Any] | np.ndarray):
        self.blocks = as_obs_dict(obs)

    def block(self, name: str) -> np.ndarray:
        if name not in self.blocks:
            raise ConfigError(f"unknown observation block {name!r}; blocks: "
                              f"{', '.join(OBS_BLOCKS)}")
        return self.blocks[name]

    def __getitem__(self, column: str) -> float:
        name = block_of(column)
        return float(self.blocks[name][OBS_BLOCKS[name].index(column)])

    def pair(self, stem: str) -> np.ndarray:
        """``<stem>_A, <stem>_B`` as an array of two."""
        for name, block in OBS_BLOCKS.items():
            if f"{stem}_A" in block.columns:
                return self.blocks[name][block.slice(stem)]
        raise ConfigError(f"no observation columns {stem}_A / {stem}_B; columns: "
                          f"{', '.join(OBS_COLUMNS)}")


# --- annotation files (precomputed perception) -------------------------------------------------
#: Arrays of a ``<dialogue id>.npz`` annotation file, in VAP-block order: four ``(T, 2)`` pairs
#: and ``p_silence (T,)``.
ANNOTATION_KEYS: tuple[str, ...] = ("va_probs", "p_now", "p_future", "p_bc", "p_silence")
#: Optional scalar of an annotation file: its frame rate (50 Hz when absent).
ANNOTATION_RATE_KEY = "frame_hz"
#: Scalar of an annotation file: the :data:`P_SILENCE_BINS` its ``p_silence`` was computed with.
ANNOTATION_SILENCE_BINS_KEY = "p_silence_bins"
#: The VAP-block columns each annotation array holds, in block order.
ANNOTATION_COLUMNS: dict[str, tuple[str, ...]] = {
    "va_probs": ("va_prob_A", "va_prob_B"), "p_now": ("p_now_A", "p_now_B"),
    "p_future": ("p_future_A", "p_future_B"), "p_bc": ("p_bc_A", "p_bc_B"),
    "p_silence": ("p_silence",)}
if tuple(ANNOTATION_COLUMNS) != ANNOTATION_KEYS or tuple(
        c for cols in ANNOTATION_COLUMNS.values() for c in cols) != VAP_BLOCK.columns:
    raise ImportError("ANNOTATION_COLUMNS do not spell the VAP block's columns in order")
#: The stem (column name without ``_A`` / ``_B``) of each annotation array: another name
#: :func:`vap_row_block` accepts.
ANNOTATION_STEMS: dict[str, str] = {k: cols[0][:-2] if len(cols) == 2 else cols[0]
                                    for k, cols in ANNOTATION_COLUMNS.items()}
_VAP_COLUMN_SLICES = {k: slice(VAP_BLOCK.index(cols[0]), VAP_BLOCK.index(cols[-1]) + 1)
                      for k, cols in ANNOTATION_COLUMNS.items()}


def vap_row_block(arrays: Mapping[str, np.ndarray]) -> np.ndarray:
    """``(n, 9)`` float32 VAP-block rows from per-array values keyed by annotation key
    (``va_probs``, ..., ``p_silence``) or by stem (``va_prob``, ...): pairs ``(n, 2)``,
    ``p_silence`` ``(n,)`` or ``(n, 1)``, each placed by name. A missing array is a
    :class:`~haru_sim.errors.ConfigError`."""
    first = next(iter(arrays.values()))
    out = np.empty((len(first), len(VAP_BLOCK)), np.float32)
    for key, stem in ANNOTATION_STEMS.items():
        value = arrays[key] if key in arrays else arrays.get(stem)
        if value is None:
            raise ConfigError(f"VAP rows need {key!r} (or {stem!r}); got {sorted(arrays)}")
        cols = _VAP_COLUMN_SLICES[key]
        out[:, cols] = np.asarray(value, np.float32).reshape(-1, cols.stop - cols.start)
    return out


def annotation_arrays(rows: np.ndarray) -> dict[str, np.ndarray]:
    """The inverse of :func:`vap_row_block`: ``(n, 9)`` VAP rows as the float32 arrays of an
    annotation file, keyed by :data:`ANNOTATION_KEYS` (``p_silence`` as ``(n,)``)."""
    rows = np.asarray(rows, np.float32).reshape(-1, len(VAP_BLOCK))
    out = {k: rows[:, sl].copy() for k, sl in _VAP_COLUMN_SLICES.items()}
    out["p_silence"] = out["p_silence"][:, 0]
    return out

# --- reward and info --------------------------------------------------------------------------
#: The reward terms, each reported in ``info["reward_terms"]``; the reward is their sum.
REWARD_TERMS: tuple[str, ...] = ("gaze", "appropriate", "inappropriate", "head_motion")
#: Keys of every step's ``info``.
STEP_INFO_KEYS: tuple[str, ...] = ("reward_terms", "time", "looked_at", "robot_speaking",
                                   "intervention_ignored", "dialogue_id", "recording_time")
#: Keys added to the last step's ``info`` (the clock map: ``spans``, ``skips``,
#: ``response_events``; see the env docstring).
FINAL_INFO_KEYS: tuple[str, ...] = ("episode_scores", "timeline", "spans", "skips",
                                    "response_events")
