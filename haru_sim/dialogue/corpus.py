"""The project's own session format, and corpora of sessions with train/validation/test splits.

A session is a folder ``<id>/``:

- ``meta.json``: id, language, roles, source, licence, duration (s), extra.
- ``audio.wav``: stereo 16 kHz PCM_16, channel 0 = A (optional: absent when no audio).
- ``va.json``: the VAP ``vad_list`` ``[[[s, e], ...], [[s, e], ...]]`` (seconds, A first).
- ``words.json``: ``[[[s, e, "word"], ...], [...]]`` per speaker.
- ``events.json``: ``[{"kind", "start", "end", "speaker"}, ...]``.
- ``cues.npz``: per speaker and cue ``{A|B}/{name}/values`` (float32), ``.../rate``, ``.../columns``.
- ``faces_A.npz`` / ``faces_B.npz`` (optional): ``frames`` uint8, ``present`` bool, ``fps``.

:func:`read_session` reads the audio lazily (``soundfile`` windows, no whole-file read) and the
face crops on first use (:class:`NpzFrames`).

A corpus is a folder of sessions plus ``manifest.json``: ``{"sessions": [...], "splits":
{"train": [...], "validation": [...], "test": [...]}, "seed": s, ...}``; splits are by
session, shuffled deterministically by the seed, 80/10/10 by default (at least one session in
validation and test once there are three or more; a request the sessions cannot meet is an
error, see :func:`make_splits`).

Reading is strict: every session file must hold the documented types (a word is exactly
``[start, end, "text"]``, a duration a finite number of seconds up to 24 h), and a session file
that is a symbolic link to nothing is an error, not a missing optional file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile as sf

from haru_sim.dialogue.model import (
    AUDIO_RATE,
    CueTrack,
    Dialogue,
    DialogueMeta,
    Event,
    FaceStream,
    Word,
)
from haru_sim.dialogue.validate import check_duration, check_link, check_segments, segment_list
from haru_sim.errors import ConfigError, RecordingError

_SPK = ("A", "B")
SPLITS = ("train", "validation", "test")


class SoundFileAudio:
    """Stereo audio read by window from a sound file (only the requested frames are read)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            info = sf.info(str(self.path))
        except Exception as exc:  # soundfile raises its own LibsndfileError / RuntimeError
            raise RecordingError(self.path, f"unreadable audio ({exc})") from exc
        if info.channels != 2:
            raise RecordingError(self.path, f"expected 2 channels, found {info.channels}")
        if info.samplerate != AUDIO_RATE:
            raise RecordingError(self.path, f"expected {AUDIO_RATE} Hz, found {info.samplerate} Hz")
        self.sample_rate = info.samplerate
        self.frames = info.frames
        self.duration = info.frames / info.samplerate

    def read(self, start: float = 0.0, end: float | None = None) -> np.ndarray:
        i0 = max(0, int(round(start * self.sample_rate)))
        i1 = self.frames if end is None else min(self.frames, int(round(end * self.sample_rate)))
        if i1 <= i0:
            return np.zeros((2, 0), np.float32)
        try:
            x = sf.read(str(self.path), start=i0, stop=i1, dtype="float32", always_2d=True)[0]
        except Exception as exc:
            raise RecordingError(self.path, f"unreadable audio ({exc})") from exc
        return np.ascontiguousarray(x.T)


def write_session(dialogue: Dialogue, directory: str | Path) -> Path:
    """Write ``dialogue`` as a session folder (created if needed); returns the folder."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    m = dialogue.meta
    meta = {"id": m.id, "language": m.language, "roles": list(m.roles), "source": m.source,
            "licence": m.licence, "duration": float(dialogue.duration), "extra": m.extra}
    (d / "meta.json").write_text(json.dumps(meta, indent=1, default=_json_default))
    if dialogue.audio is not None:
        x = dialogue.audio.read(0.0, None)
        if dialogue.audio.sample_rate != AUDIO_RATE:
            raise RecordingError(d / "audio.wav", f"audio must be {AUDIO_RATE} Hz to write")
        sf.write(str(d / "audio.wav"), np.clip(x.T, -1, 1), AUDIO_RATE, subtype="PCM_16")
    (d / "va.json").write_text(json.dumps([np.round(v, 6).tolist() for v in dialogue.va]))
    (d / "words.json").write_text(json.dumps(
        [[[float(w.start), float(w.end), w.text] for w in ws] for ws in dialogue.words]))
    (d / "events.json").write_text(json.dumps(
        [{"kind": e.kind, "start": float(e.start), "end": float(e.end), "speaker": e.speaker}
         for e in dialogue.events], indent=0))
    arrays: dict[str, np.ndarray] = {}
    for spk, cues in zip(_SPK, dialogue.cues, strict=False):
        for name, c in cues.items():
            arrays[f"{spk}/{name}/values"] = c.values
            arrays[f"{spk}/{name}/rate"] = np.float64(c.rate)
            arrays[f"{spk}/{name}/columns"] = np.array(c.columns, dtype=str)
    np.savez_compressed(d / "cues.npz", **arrays)
    write_face_streams(d, dialogue.faces)
    return d


def write_face_streams(directory: str | Path, faces) -> None:
    """Write ``faces_A.npz`` / ``faces_B.npz`` of a session (None entries are skipped).

    Each file is written to a temporary name and renamed, so a killed run never leaves a
    half-written face file that would later read as complete."""
    d = Path(directory)
    for spk, f in zip(_SPK, faces, strict=False):
        if f is not None:
            tmp = d / f"faces_{spk}.tmp.npz"
            np.savez_compressed(tmp, frames=np.asarray(f.frames, np.uint8),
                                present=f.present, fps=np.float64(f.fps))
            tmp.replace(d / f"faces_{spk}.npz")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def _load_json(path: Path):
    check_link(path)
    if not path.exists():
        raise RecordingError(path, "missing file")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RecordingError(path, f"not valid JSON ({exc})") from None
    except RecursionError:
        raise RecordingError(path, "not valid JSON (nested too deeply)") from None
    except OSError as exc:
        raise RecordingError(path, f"unreadable file ({exc})") from None


def _present(path: Path) -> bool:
    """Whether an optional session file is there (a dangling link is an error)."""
    check_link(path)
    return path.exists()


def _segments(path: Path, raw, duration: float) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(raw, list) or len(raw) != 2:
        raise RecordingError(path, "vad_list must be a list of two speakers' segment lists")
    out = [check_segments(segment_list(segs, path, spk), path, spk)
           for segs, spk in zip(raw, _SPK, strict=True)]
    for seg, spk in zip(out, _SPK, strict=True):
        if len(seg) and seg[-1, 1] > duration + 0.05:
            raise RecordingError(path, f"speaker {spk}: segment ends at {seg[-1, 1]:.2f} s, after "
                                 f"the session's {duration:.2f} s")
    return out[0], out[1]


def _meta(path: Path, meta) -> tuple[DialogueMeta, float]:
    """The session's metadata and duration, every field of the expected type."""
    if not isinstance(meta, dict):
        raise RecordingError(path, f"expected a JSON object, found {type(meta).__name__}")
    for key in ("id", "duration"):
        if key not in meta:
            raise RecordingError(path, f"missing field {key!r}")
    if not isinstance(meta["duration"], (int, float)) or isinstance(meta["duration"], bool):
        raise RecordingError(path, f"duration {meta['duration']!r} is not a number of seconds")
    duration = check_duration(meta["duration"], path, "duration")
    expected = {"id": (str, int), "language": str, "source": str, "licence": str, "extra": dict,
                "roles": list}
    for key, kind in expected.items():
        if key in meta and (not isinstance(meta[key], kind) or isinstance(meta[key], bool)):
            raise RecordingError(path, f"field {key!r} is {meta[key]!r}, not "
                                 f"{'a list' if kind is list else 'an object' if kind is dict else 'a string'}")
    roles = meta.get("roles", ["A", "B"])
    if len(roles) != 2 or not all(isinstance(r, str) for r in roles):
        raise RecordingError(path, f"roles must be two names, found {roles!r}")
    m = DialogueMeta(id=str(meta["id"]), language=meta.get("language", "en"),
                     roles=(roles[0], roles[1]), source=meta.get("source", ""),
                     licence=meta.get("licence", ""), extra=meta.get("extra", {}))
    return m, duration


def read_session(directory: str | Path) -> Dialogue:
    """Read a session folder written by :func:`write_session` (audio stays on disk)."""
    d = Path(directory)
    if not d.is_dir():
        raise RecordingError(d, "session folder not found")
    m, duration = _meta(d / "meta.json", _load_json(d / "meta.json"))
    va = _segments(d / "va.json", _load_json(d / "va.json"), duration)
    audio = None
    if _present(d / "audio.wav"):
        audio = SoundFileAudio(d / "audio.wav")
        if abs(audio.duration - duration) > 0.05:
            raise RecordingError(d / "audio.wav", f"audio lasts {audio.duration:.2f} s but meta.json says {duration:.2f} s")
    words: tuple[list[Word], list[Word]] = ([], [])
    if _present(d / "words.json"):
        words = _words(d / "words.json", _load_json(d / "words.json"))
    events: list[Event] = []
    if _present(d / "events.json"):
        events = _events(d / "events.json", _load_json(d / "events.json"))
    cues: tuple[dict, dict] = ({}, {})
    if _present(d / "cues.npz"):
        try:
            with np.load(d / "cues.npz") as z:
                for key in z.files:
                    spk, name, part = key.split("/")
                    if part != "values":
                        continue
                    cues[_SPK.index(spk)][name] = CueTrack(
                        name, float(z[f"{spk}/{name}/rate"]), z[key],
                        tuple(str(c) for c in z[f"{spk}/{name}/columns"]))
        except Exception as exc:
            raise RecordingError(d / "cues.npz", f"unreadable cue tracks ({exc})") from exc
    faces = []
    for spk in _SPK:
        p = d / f"faces_{spk}.npz"
        if not _present(p):
            faces.append(None)
            continue
        try:
            with np.load(p) as z:
                fps, present = float(z["fps"]), z["present"]
            faces.append(FaceStream(fps=fps, frames=NpzFrames.open(p), present=present))
        except Exception as exc:
            raise RecordingError(p, f"unreadable face stream ({exc})") from exc
    return Dialogue(meta=m, duration=duration, va=va, audio=audio, words=words,
                    faces=(faces[0], faces[1]), cues=cues, events=events)


class NpzFrames:
    """The ``frames`` of a face stream file, decompressed on first use.

    A session read for its voice activity and audio alone (an evaluation episode whose
    perception is precomputed) then does not pay for its crops (2 x 18 MB per 3-minute
    session). Reading the file checks the array's header; slices along the first axis stay
    lazy (a dialogue window slices its faces); anything else (an index, ``np.asarray``, an
    array method) decompresses the file once and works on the array."""

    def __init__(self, path: Path, shape: tuple[int, ...], dtype: np.dtype,
                 start: int = 0, stop: int | None = None, root: NpzFrames | None = None):
        self.path, self.dtype = path, np.dtype(dtype)
        self._file_shape = tuple(shape)
        self._start, self._stop = start, shape[0] if stop is None else stop
        self._root = self if root is None else root
        self._array: np.ndarray | None = None

    @classmethod
    def open(cls, path: Path) -> NpzFrames:
        """The frames of ``path`` (only the array's header is read)."""
        import zipfile

        fmt = np.lib.format
        with zipfile.ZipFile(path) as zf, zf.open("frames.npy") as fh:
            version = fmt.read_magic(fh)
            read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
            shape, _, dtype = read(fh)
        return cls(Path(path), shape, dtype)

    @property
    def shape(self) -> tuple[int, ...]:
        return (self._stop - self._start, *self._file_shape[1:])

    @property
    def ndim(self) -> int:
        return len(self._file_shape)

    def __len__(self) -> int:
        return self._stop - self._start

    def _whole(self) -> np.ndarray:
        root = self._root
        if root._array is None:
            try:
                with np.load(root.path) as z:
                    root._array = z["frames"]
            except Exception as exc:
                raise RecordingError(root.path, f"unreadable face stream ({exc})") from exc
        return root._array

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        a = self._whole()[self._start:self._stop]
        if dtype is not None:
            return a.astype(dtype, copy=bool(copy))
        return a.copy() if copy else a

    def __getitem__(self, key):
        if isinstance(key, slice) and key.step in (None, 1):
            i0, i1, _ = key.indices(len(self))
            return NpzFrames(self.path, self._file_shape, self.dtype, self._start + i0,
                             self._start + max(i0, i1), self._root)
        return np.asarray(self)[key]

    def __eq__(self, other):
        return np.asarray(self) == other

    def __ne__(self, other):
        return np.asarray(self) != other

    __hash__ = None  # type: ignore[assignment]  (an array-like, as numpy's arrays)

    def __getattr__(self, name: str):
        if name.startswith("_"):  # not set yet (unpickling): never the array's
            raise AttributeError(name)
        return getattr(np.asarray(self), name)

    def __reduce__(self):  # pickled as the file and the range (as the audio is), never the crops
        return NpzFrames, (self.path, self._file_shape, self.dtype.str, self._start, self._stop)

    def __repr__(self) -> str:
        return f"NpzFrames({self.path}, shape={self.shape}, dtype={self.dtype})"


def _names(x) -> bool:
    return isinstance(x, list) and all(isinstance(s, str) for s in x)


def _number(x) -> bool:
    """A finite JSON number (not a boolean, not an integer too large for a float)."""
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def _words(path: Path, raw) -> tuple[list[Word], list[Word]]:
    """``[[[s, e, "word"], ...], [...]]``: two speakers' lists of (start, end, text)."""
    if not isinstance(raw, list) or len(raw) != 2 or not all(isinstance(ws, list) for ws in raw):
        raise RecordingError(path, "expected two speakers' lists of [start, end, text] entries")
    out: list[list[Word]] = []
    for spk, ws in zip(_SPK, raw, strict=True):
        for i, w in enumerate(ws):
            if not (isinstance(w, list) and len(w) == 3 and _number(w[0]) and _number(w[1])
                    and isinstance(w[2], str)):
                raise RecordingError(path, f"speaker {spk}: word {i} is {w!r:.60}, not "
                                     "[start, end, text]")
        out.append([Word(float(s), float(e), w) for s, e, w in ws])
    return out[0], out[1]


def _events(path: Path, raw) -> list[Event]:
    """``[{"kind", "start", "end", "speaker"}, ...]``."""
    if not isinstance(raw, list):
        raise RecordingError(path, "expected a list of events")
    out = []
    for i, e in enumerate(raw):
        if not (isinstance(e, dict) and isinstance(e.get("kind"), str) and _number(e.get("start"))
                and _number(e.get("end")) and isinstance(e.get("speaker"), (str, type(None)))):
            raise RecordingError(path, f"event {i} is {e!r:.80}, not {{kind, start, end, "
                                 "speaker}}")
        out.append(Event(e["kind"], float(e["start"]), float(e["end"]), e.get("speaker")))
    return out


def make_splits(ids: list[str], seed: int = 0, fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)) -> dict[str, list[str]]:
    """Split session ids deterministically by ``seed`` (sorted ids, then a seeded shuffle).

    Validation and test get ``round(fraction * n)`` sessions (at least one each once there are
    three or more sessions, unless its fraction is 0), train the rest. A split whose fraction is
    0 gets none. A request the sessions cannot meet is a ConfigError rather than a quietly
    different split: a split asked for half a session or more (``fraction * n >= 0.5``) that
    would be empty, e.g. ``(0, 0.5, 0.5)`` with one session.
    """
    f = _check_fractions(fractions)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"the split seed must be an integer >= 0, got {seed!r}")
    order = sorted(ids)
    np.random.default_rng(seed).shuffle(order)
    n = len(order)
    n_val = int(round(f[1] * n))
    n_test = int(round(f[2] * n))
    if n >= 3:
        n_val = max(1, n_val) if f[1] > 0 else 0
        n_test = max(1, n_test) if f[2] > 0 else 0
    n_val = min(n_val, n)
    n_test = min(n_test, n - n_val)
    n_train = n - n_val - n_test
    if f[0] == 0 and n_train:  # nothing may go to a split asked to be empty
        if f[2] > 0:
            n_test += n_train
        else:
            n_val += n_train
        n_train = 0
    counts = (n_train, n_val, n_test)
    for name, frac, got in zip(SPLITS, f, counts, strict=True):
        if got == 0 and frac * n >= 0.5:
            asked = ", ".join(f"{k} {x:g}" for k, x in zip(SPLITS, f, strict=True))
            raise ConfigError(
                f"splits ({asked}) cannot be met with {n} session(s): {name} would be empty "
                f"(train {n_train}, validation {n_val}, test {n_test}); use more sessions or "
                "other fractions")
    return {"train": sorted(order[:n_train]), "validation": sorted(order[n_train:n_train + n_val]),
            "test": sorted(order[n_train + n_val:])}


def _check_fractions(fractions) -> tuple[float, float, float]:
    try:
        f = tuple(float(x) for x in fractions)
    except (TypeError, ValueError):
        f = ()
    if len(f) != 3 or not all(np.isfinite(x) and x >= 0 for x in f) or abs(sum(f) - 1) > 1e-6:
        raise ConfigError(f"split fractions must be three non-negative numbers (train, "
                          f"validation, test) summing to 1, got {fractions!r}")
    return f  # type: ignore[return-value]


@dataclass
class Corpus:
    """A folder of sessions with ``manifest.json``; iterating yields :class:`Dialogue` objects."""

    root: Path
    sessions: list[str]
    splits: dict[str, list[str]] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @classmethod
    def create(cls, root: str | Path, sessions: list[str], seed: int = 0,
               fractions: tuple[float, float, float] = (0.8, 0.1, 0.1),
               splits: dict[str, list[str]] | None = None, **info) -> Corpus:
        """Write ``manifest.json`` for the session folders ``sessions`` under ``root``.
        ``splits``: the splits to record (each a list of ``sessions``); None draws them with
        :func:`make_splits` from ``seed`` and ``fractions``."""
        root = Path(root)
        if root.exists() and not root.is_dir():
            raise RecordingError(root, "exists and is not a folder (a corpus is a folder)")
        root.mkdir(parents=True, exist_ok=True)
        for s in sessions:
            if not (root / s / "meta.json").exists():
                raise RecordingError(root / s / "meta.json", "missing file")
        if splits is None:
            splits = make_splits(list(sessions), seed, fractions)
        else:
            splits = {k: sorted(v) for k, v in splits.items()}
            unknown = sorted({s for v in splits.values() for s in v} - set(sessions))
            if unknown:
                raise ConfigError(f"splits name sessions not in the corpus: {unknown[:3]}")
        manifest = {"sessions": sorted(sessions), "splits": splits, "seed": seed, **info}
        (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
        return cls(root, sorted(sessions), splits, manifest)

    @classmethod
    def open(cls, root: str | Path) -> Corpus:
        root = Path(root)
        path = root / "manifest.json"
        if not root.is_dir():
            raise RecordingError(root, "corpus folder not found")
        m = _load_json(path)
        if not isinstance(m, dict):
            raise RecordingError(path, f"expected a JSON object, found {type(m).__name__}")
        if not _names(m.get("sessions")):
            raise RecordingError(path, "'sessions' must be a list of session folder names")
        splits = m.get("splits")
        if not isinstance(splits, dict) or not all(
                isinstance(k, str) and _names(v) for k, v in splits.items()):
            raise RecordingError(path, "'splits' must map split names to lists of sessions")
        sessions = list(m["sessions"])
        bad = [s for s in sessions if s in ("", ".", "..") or "/" in s or "\\" in s]
        if bad:
            raise RecordingError(path, f"session name {bad[0]!r} is not a folder name in the corpus")
        if len(set(sessions)) != len(sessions):
            dup = next(s for s in sessions if sessions.count(s) > 1)
            raise RecordingError(path, f"session {dup!r} is listed twice")
        splits = {k: list(v) for k, v in splits.items()}
        unknown = sorted({s for v in splits.values() for s in v} - set(sessions))
        if unknown:
            raise RecordingError(path, f"splits name unknown sessions {unknown[:3]}")
        return cls(root, sessions, splits, m)

    def __len__(self) -> int:
        return len(self.sessions)

    def __iter__(self) -> Iterator[Dialogue]:
        for s in self.sessions:
            yield read_session(self.root / s)

    def __getitem__(self, session_id: str) -> Dialogue:
        """The session ``session_id`` (a KeyError when the manifest does not list it)."""
        if session_id not in self.sessions:
            raise KeyError(session_id)
        return read_session(self.root / session_id)

    def split(self, name: str) -> list[Dialogue]:
        """The dialogues of split ``name`` ("train", "validation" or "test"; "val" also works)."""
        key = "validation" if name == "val" else name
        if key not in self.splits:
            raise ConfigError(f"unknown split {name!r}; have {sorted(self.splits)}")
        return [read_session(self.root / s) for s in self.splits[key]]
