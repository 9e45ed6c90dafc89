"""Training data for MM-VAP: fixed-length chunks of dialogues as a torch ``Dataset``.

Each item is one chunk ``[start, start + chunk_frames)`` of one dialogue, on the model's frame
grid (``frame_hz``, 50 Hz by default), with everything the model reads and the loss needs:

* ``audio (2, chunk_frames * hop)`` float32, read by window with ``dialogue.audio.read(t0, t1)``
  (never the whole recording); zero-padded where the recording's audio ends early.
* ``va (chunk_frames, 2)`` float32 voice activity of the chunk's own frames.
* ``labels (chunk_frames,)`` int64 VAP states from ``codebook.chunk_labels`` over the WHOLE
  recording's voice activity, so the chunk's last 2 s are labelled from the real future after
  the chunk. Only frames whose 2 s future runs past the recording's end are ``IGNORE_INDEX``
  (never a silence-padded future: the public code's label-window clipping bug,
  docs/references.md).
* ``faces`` and ``face_mask (2, chunk_face_frames)`` bool at ``face_fps`` (25), face frame ``k``
  covering ``[t0 + k/fps, t0 + (k+1)/fps)``, which is what ``MMVAP`` assumes
  (``face_available_frame``). For the "cnn" face branch, ``faces (2, K, S, S[, 3])`` uint8 crops
  from ``dialogue.faces``; for the "features" branch, ``faces (2, K, F)`` float32 cue vectors
  from ``dialogue.cues``: the tracks named in ``face_cues`` (default ``mouth_open``,
  ``head_pose``, ``gaze_at_partner``: 5 columns, the synthetic corpus's face representation),
  concatenated in that order and zero-padded to ``face_features`` columns. A speaker without a
  face stream (or without one of the cue tracks), frames past the stream's end, frames with
  ``present=False`` and cue frames with a NaN are masked, never read as black faces or zeros.
* ``frame_mask (chunk_frames,)`` bool: False on padding after a recording that is shorter than
  one chunk (the loss leaves those frames out).

Alignment choices (written down because several are possible):

* Chunk starts are whole multiples of ``frame_hz / gcd(frame_hz, face_fps)`` frames (2 at
  50 Hz / 25 fps), so a chunk starts on a face-frame boundary and the face grid inside the chunk
  is the model's. ``chunk_seconds`` is rounded to such a multiple too.
* A face stream stored at another rate is resampled causally by sample-and-hold: output frame
  ``k`` shows the newest source frame that has ENDED by the output frame's end,
  ``j = floor((k+1) * src_fps / fps) - 1`` (so no pixel from the future leaks in; -1, before
  the first source frame has ended, is masked). At the same rate ``j = k``.
* Crops whose size is not ``face_size`` are resized (area interpolation) so that a batch stacks.
* The last chunk of a recording is kept when it has at least ``min_chunk_seconds`` of frames; it
  is right-padded to ``chunk_frames`` with ``frame_mask`` False on the padding (the model is
  causal, so padding after a frame cannot change that frame's output).

Chunk order is deterministic: ``chunks`` lists ``(dialogue, start)`` in dialogue order, and
``epoch_order(seed, epoch)`` is a permutation drawn from a ``torch.Generator`` seeded with
``(seed, epoch)`` only, so a resumed run sees the same batches as an uninterrupted one.

VA-only dialogues (Switchboard: no audio, no faces) work with ``use_audio=False,
use_face=False`` (the "va" variant); a dialogue without audio for a variant that needs it is a
``ConfigError`` naming the dialogue. With ``use_words`` (the "words_va" variant) items also carry
``word_ids`` / ``word_feats`` (``haru_sim.vap.words``: each word known from its end plus the
recognition delay), computed from the whole recording's words, so a chunk's first frames know
the words said before the chunk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from haru_sim.dialogue.model import Dialogue, FaceStream
from haru_sim.errors import ConfigError
from haru_sim.vap.augment import MMVAPBatch
from haru_sim.vap.codebook import IGNORE_INDEX, ProjectionCodebook, chunk_labels
from haru_sim.vap.model import MMVAPConfig
from haru_sim.vap.words import WordTrack, word_inputs, word_track

__all__ = ["DEFAULT_FACE_CUES", "ChunkConfig", "Window", "MMVAPChunks", "collate_chunks",
           "collate_words", "face_cue_columns", "load_window", "word_tracks"]


# Cue tracks read as the face input of the "features" face branch, in this column order.
DEFAULT_FACE_CUES: tuple[str, ...] = ("mouth_open", "head_pose", "gaze_at_partner")


@dataclass(frozen=True)
class ChunkConfig:
    """How dialogues are cut into training chunks, and which modalities are read.

    ``hop_seconds`` None = consecutive, non-overlapping chunks. ``use_*`` and the rates follow
    the model (``from_model``); ``use_va`` input is always produced (it is also the target).
    """

    chunk_seconds: float = 10.0
    hop_seconds: float | None = None
    min_chunk_seconds: float = 3.0
    frame_hz: int = 50
    sample_rate: int = 16000
    face_fps: float = 25.0
    face_size: int = 64
    face_branch: str = "cnn"
    face_features: int = 8
    face_cues: tuple[str, ...] = DEFAULT_FACE_CUES
    use_audio: bool = True
    use_face: bool = True
    use_words: bool = False
    word_delay_s: float = 0.3
    word_buckets: int = 1024

    def __post_init__(self) -> None:
        if self.chunk_seconds <= 0:
            raise ConfigError(f"chunk_seconds must be > 0, got {self.chunk_seconds}")
        if self.hop_seconds is not None and self.hop_seconds <= 0:
            raise ConfigError(f"hop_seconds must be > 0, got {self.hop_seconds}")
        if self.sample_rate % self.frame_hz:
            raise ConfigError(f"sample_rate {self.sample_rate} is not a multiple of frame_hz "
                              f"{self.frame_hz}")
        if self.use_face and (self.frame_hz * 1000) % round(self.face_fps * 1000):
            raise ConfigError(f"frame_hz {self.frame_hz} is not a whole multiple of face_fps "
                              f"{self.face_fps}: chunks could not start on face frames")
        if self.chunk_frames < 1:
            raise ConfigError(f"chunk_seconds {self.chunk_seconds} is under one frame step")

    @classmethod
    def from_model(cls, model: MMVAPConfig, chunk_seconds: float = 10.0,
                   hop_seconds: float | None = None, min_chunk_seconds: float = 3.0,
                   face_cues: Sequence[str] = DEFAULT_FACE_CUES) -> ChunkConfig:
        """The chunking that feeds a model with config ``model``."""
        return cls(chunk_seconds=chunk_seconds, hop_seconds=hop_seconds,
                   min_chunk_seconds=min_chunk_seconds, frame_hz=model.frame_hz,
                   sample_rate=model.sample_rate, face_fps=model.face_fps,
                   face_size=model.face_size, face_branch=model.face_branch,
                   face_features=model.face_features, face_cues=tuple(face_cues),
                   use_audio=model.use_audio, use_face=model.use_face,
                   use_words=model.use_words, word_delay_s=model.word_delay_s,
                   word_buckets=model.word_buckets)

    @property
    def hop(self) -> int:
        return self.sample_rate // self.frame_hz

    @property
    def frame_step(self) -> int:
        """Model frames per face frame (chunk starts and lengths are multiples of it)."""
        if not self.use_face:
            return 1
        return max(1, int(round(self.frame_hz / self.face_fps)))

    def _frames(self, seconds: float) -> int:
        step = self.frame_step
        return int(round(seconds * self.frame_hz / step)) * step

    @property
    def chunk_frames(self) -> int:
        return self._frames(self.chunk_seconds)

    @property
    def hop_frames(self) -> int:
        return self.chunk_frames if self.hop_seconds is None else max(self.frame_step,
                                                                     self._frames(self.hop_seconds))

    @property
    def min_chunk_frames(self) -> int:
        return max(1, int(round(self.min_chunk_seconds * self.frame_hz)))

    def face_frames(self, n_frames: int) -> int:
        """Face frames covering ``n_frames`` model frames."""
        return int(math.ceil(n_frames * self.face_fps / self.frame_hz))


@dataclass
class Window:
    """Model inputs for frames ``[start, start + n_frames)`` of one dialogue (no batch axis)."""

    audio: torch.Tensor | None  # (2, n_frames * hop) float32
    va: torch.Tensor  # (n_frames, 2) float32
    faces: torch.Tensor | None  # (2, K, S, S[, 3]) uint8
    face_mask: torch.Tensor | None  # (2, K) bool
    frame_mask: torch.Tensor  # (n_frames,) bool: True where the recording has that frame
    word_ids: torch.Tensor | None = None  # (n_frames, 2, WORD_HISTORY) int64
    word_feats: torch.Tensor | None = None  # (n_frames, 2, WORD_FEATURES) float32


def word_tracks(dialogue: Dialogue, cfg: ChunkConfig) -> tuple[WordTrack, WordTrack]:
    """Both speakers' :class:`~haru_sim.vap.words.WordTrack` for a model with ``use_words``; a
    ConfigError naming the dialogue when it carries no words at all."""
    if not any(dialogue.words):
        raise ConfigError(f"dialogue {dialogue.id!r} has no words, but this model variant reads "
                          "words (use the 'va' variant for voice activity only)")
    a, b = (word_track(ws, cfg.frame_hz, cfg.word_delay_s, cfg.word_buckets)
            for ws in dialogue.words)
    return a, b


def _read_audio(dialogue: Dialogue, start: int, n_frames: int, cfg: ChunkConfig) -> torch.Tensor:
    if dialogue.audio is None:
        raise ConfigError(f"dialogue {dialogue.id!r} has no audio, but this model variant reads "
                          "audio (use the 'va' variant for voice-activity-only recordings)")
    if dialogue.audio.sample_rate != cfg.sample_rate:
        raise ConfigError(f"dialogue {dialogue.id!r}: audio at {dialogue.audio.sample_rate} Hz, "
                          f"the model expects {cfg.sample_rate} Hz")
    n = n_frames * cfg.hop
    t0 = start / cfg.frame_hz
    x = np.asarray(dialogue.audio.read(t0, t0 + n / cfg.sample_rate), dtype=np.float32)
    out = np.zeros((2, n), dtype=np.float32)  # audio shorter than the VA is padded with silence
    m = min(n, x.shape[1])
    out[:, :m] = x[:, :m]
    return torch.from_numpy(out)


def _face_indices(k0: int, k: int, src_fps: float, fps: float) -> np.ndarray:
    """Source frame shown at output face frames ``k0 .. k0+k-1`` (causal sample-and-hold)."""
    out = np.arange(k0, k0 + k)
    if abs(src_fps - fps) < 1e-9:
        return out
    return np.floor((out + 1) * src_fps / fps + 1e-9).astype(np.int64) - 1


def _resize(frames: np.ndarray, size: int) -> np.ndarray:
    if frames.shape[1] == size and frames.shape[2] == size:
        return frames
    import cv2  # only needed for crops stored at another size

    return np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in frames])


def face_cue_columns(dialogue: Dialogue, names: Sequence[str] = DEFAULT_FACE_CUES) -> int | None:
    """Columns the cue tracks ``names`` give together (first speaker that has them all), or
    None when neither speaker has every one of them."""
    for cues in dialogue.cues:
        if all(n in cues for n in names):
            return sum(cues[n].values.shape[1] for n in names)
    return None


def _read_cues(dialogue: Dialogue, start: int, n_frames: int,
               cfg: ChunkConfig) -> tuple[torch.Tensor, torch.Tensor] | None:
    k0 = start // cfg.frame_step
    k = cfg.face_frames(n_frames)
    feats = np.zeros((2, k, cfg.face_features), dtype=np.float32)
    mask = np.zeros((2, k), dtype=bool)
    found = False
    for spk, cues in enumerate(dialogue.cues):
        if not all(n in cues for n in cfg.face_cues):
            continue
        cols, ok_all = [], np.ones(k, dtype=bool)
        for name in cfg.face_cues:
            track = cues[name]
            idx = _face_indices(k0, k, track.rate, cfg.face_fps)
            ok = (idx >= 0) & (idx < len(track.values))
            vals = np.zeros((k, track.values.shape[1]), dtype=np.float32)
            vals[ok] = track.values[idx[ok]]
            ok &= ~np.isnan(vals).any(axis=1)
            cols.append(np.nan_to_num(vals))
            ok_all &= ok
        x = np.concatenate(cols, axis=1)
        if x.shape[1] > cfg.face_features:
            raise ConfigError(f"dialogue {dialogue.id!r}: cue tracks {list(cfg.face_cues)} give "
                              f"{x.shape[1]} columns but the model's face_features is "
                              f"{cfg.face_features}")
        feats[spk, :, : x.shape[1]] = x * ok_all[:, None]
        mask[spk] = ok_all
        found = True
    if not found:
        return None
    return torch.from_numpy(feats), torch.from_numpy(mask)


def _read_faces(dialogue: Dialogue, start: int, n_frames: int,
                cfg: ChunkConfig) -> tuple[torch.Tensor, torch.Tensor] | None:
    streams: Sequence[FaceStream | None] = dialogue.faces
    if all(s is None for s in streams):
        return None
    k0 = start // cfg.frame_step
    k = cfg.face_frames(n_frames)
    examples = [np.asarray(s.frames[:1]) for s in streams if s is not None and len(s.frames)]
    if not examples:
        return None
    example = examples[0]
    tail = (3,) if example.ndim == 4 else ()
    faces = np.zeros((2, k, cfg.face_size, cfg.face_size, *tail), dtype=np.uint8)
    mask = np.zeros((2, k), dtype=bool)
    for spk, stream in enumerate(streams):
        if stream is None or not len(stream.frames):
            continue
        idx = _face_indices(k0, k, stream.fps, cfg.face_fps)
        ok = (idx >= 0) & (idx < len(stream.frames))
        if not ok.any():
            continue
        src = idx[ok]
        lo, hi = int(src.min()), int(src.max()) + 1
        block = np.asarray(stream.frames[lo:hi])  # one slice: works on memory maps too
        crops = block[src - lo]
        if crops.ndim != faces.ndim - 1:
            raise ConfigError("face streams of one dialogue mix grayscale and RGB crops")
        faces[spk, ok] = _resize(crops, cfg.face_size).astype(np.uint8, copy=False)
        mask[spk, ok] = stream.present[src]
    return torch.from_numpy(faces), torch.from_numpy(mask)


def load_window(dialogue: Dialogue, start: int, n_frames: int, cfg: ChunkConfig,
                va_frames: np.ndarray | None = None,
                tracks: tuple[WordTrack, WordTrack] | None = None) -> Window:
    """Read frames ``[start, start + n_frames)`` of ``dialogue`` as model inputs.

    ``va_frames`` (the dialogue's ``va_frames(frame_hz)``) and ``tracks`` (its
    :func:`word_tracks`, with ``use_words``) may be passed to avoid recomputing them. Frames
    past the recording's end are zero with ``frame_mask`` False. The word inputs of a frame
    come from the whole recording's words known by then, not from the window alone.
    """
    full = dialogue.va_frames(cfg.frame_hz) if va_frames is None else va_frames
    va = np.zeros((n_frames, 2), dtype=np.float32)
    have = max(0, min(n_frames, len(full) - start))
    va[:have] = full[start:start + have]
    frame_mask = np.zeros(n_frames, dtype=bool)
    frame_mask[:have] = True
    audio = _read_audio(dialogue, start, n_frames, cfg) if cfg.use_audio else None
    faces = face_mask = None
    if cfg.use_face:
        read = _read_faces if cfg.face_branch == "cnn" else _read_cues
        got = read(dialogue, start, n_frames, cfg)
        if got is not None:
            faces, face_mask = got
    word_ids = word_feats = None
    if cfg.use_words:
        ids, feats = word_inputs(tracks or word_tracks(dialogue, cfg), start, n_frames,
                                 cfg.frame_hz)
        word_ids, word_feats = torch.from_numpy(ids), torch.from_numpy(feats)
    return Window(audio=audio, va=torch.from_numpy(va), faces=faces, face_mask=face_mask,
                  frame_mask=torch.from_numpy(frame_mask), word_ids=word_ids,
                  word_feats=word_feats)


class MMVAPChunks(Dataset):
    """Fixed-length training chunks over a list of dialogues (e.g. ``Corpus.split("train")``).

    ``self[i]`` is a dict with ``audio``, ``va``, ``faces``, ``face_mask``, ``labels``,
    ``frame_mask`` (see the module docstring), plus ``dialogue`` (id) and ``start`` (frame).
    Beyond the dialogues themselves (whose audio stays lazy), only their voice-activity frames
    are held; audio windows, faces and labels are made per item.
    """

    def __init__(self, dialogues: Sequence[Dialogue], config: ChunkConfig,
                 codebook: ProjectionCodebook | None = None):
        self.dialogues = list(dialogues)
        self.config = config
        self.codebook = codebook or ProjectionCodebook(frame_rate=config.frame_hz)
        self._va: list[np.ndarray] = [d.va_frames(config.frame_hz) for d in self.dialogues]
        self._words = ([word_tracks(d, config) for d in self.dialogues] if config.use_words
                       else None)
        self.chunks: list[tuple[int, int]] = []
        n, hop = config.chunk_frames, config.hop_frames
        for i, va in enumerate(self._va):
            total = len(va)
            for start in range(0, total, hop):
                length = min(n, total - start)
                # The first chunk is kept even when short (a recording under one chunk).
                if length == n or start == 0 or length >= config.min_chunk_frames:
                    self.chunks.append((i, start))
                if start + n >= total:
                    break
        if config.use_audio:
            for d in self.dialogues:
                if d.audio is None:
                    raise ConfigError(f"dialogue {d.id!r} has no audio, but this model variant "
                                      "reads audio (use the 'va' variant for voice activity only)")

    def __len__(self) -> int:
        return len(self.chunks)

    def __getitem__(self, index: int) -> dict:
        i, start = self.chunks[index]
        cfg = self.config
        n = cfg.chunk_frames
        win = load_window(self.dialogues[i], start, n, cfg, self._va[i],
                          self._words[i] if self._words is not None else None)
        full = self._va[i]
        end = min(len(full), start + n)
        labels = np.full(n, IGNORE_INDEX, dtype=np.int64)
        # Labels from the recording's real future after the chunk (chunk_labels reads 2 s on).
        labels[: end - start] = chunk_labels(full, start, end, self.codebook)
        return {"audio": win.audio, "va": win.va, "faces": win.faces, "face_mask": win.face_mask,
                "labels": torch.from_numpy(labels), "frame_mask": win.frame_mask,
                "word_ids": win.word_ids, "word_feats": win.word_feats,
                "dialogue": self.dialogues[i].id, "start": start}

    def epoch_order(self, seed: int, epoch: int) -> list[int]:
        """The chunk order of ``epoch``: a permutation that depends on ``(seed, epoch)`` only."""
        g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, epoch]).generate_state(1)[0]))
        return torch.randperm(len(self), generator=g).tolist()


def collate_chunks(items: Sequence[dict]) -> tuple[MMVAPBatch, torch.Tensor]:
    """Stack items into ``(MMVAPBatch, frame_mask (B, T))``.

    Faces: if some items have faces and others none, the latter get zero crops with an
    all-False mask (the model reads its "no face" token for them).
    """
    def stack(key: str) -> torch.Tensor | None:
        xs = [it[key] for it in items]
        return None if any(x is None for x in xs) else torch.stack(xs)

    faces = face_mask = None
    with_faces = [it for it in items if it["faces"] is not None]
    if with_faces:
        ref = with_faces[0]
        faces = torch.stack([it["faces"] if it["faces"] is not None
                             else torch.zeros_like(ref["faces"]) for it in items])
        face_mask = torch.stack([it["face_mask"] if it["face_mask"] is not None
                                 else torch.zeros_like(ref["face_mask"]) for it in items])
    batch = MMVAPBatch(audio=stack("audio"), va=stack("va"), faces=faces, face_mask=face_mask,
                       labels=stack("labels"))
    return batch, torch.stack([it["frame_mask"] for it in items])


def collate_words(items: Sequence[dict]) -> dict[str, torch.Tensor]:
    """``{"word_ids": (B, T, 2, H), "word_feats": (B, T, 2, F)}`` for a model with
    ``use_words`` (extra keyword arguments of ``MMVAP.forward``), ``{}`` when the items carry
    no words."""
    if any(it.get("word_ids") is None for it in items):
        return {}
    return {"word_ids": torch.stack([it["word_ids"] for it in items]),
            "word_feats": torch.stack([it["word_feats"] for it in items])}
