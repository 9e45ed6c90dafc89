"""The project's own session format, and corpora of sessions with train/validation/test splits.

A session is a folder ``<id>/``:

- ``meta.json``: id, language, roles, source, licence, duration (s), extra.
- ``audio.wav``: stereo 16 kHz PCM_16, channel 0 = A (optional: absent when no audio).
- ``va.json``: the VAP ``vad_list`` ``[[[s, e], ...], [[s, e], ...]]`` (seconds, A first).
- ``words.json``: ``[[[s, e, "word"], ...], [...]]`` per speaker.
- ``events.json``: ``[{"kind", "start", "end", "speaker"}, ...]``.
- ``cues.npz``: per speaker and cue ``{A|B}/{name}/values`` (float32), ``.../rate``, ``.../columns``.
- ``faces_A.npz`` / ``faces_B.npz`` (optional): ``frames`` uint8, ``present`` bool, ``fps``.

:func:`read_session` reads the audio lazily (``soundfile`` windows, no whole-file read).

A corpus is a folder of sessions plus ``manifest.json``: ``{"sessions": [...], "splits":
{"train": [...], "validation": [...], "test": [...]}, "seed": s, ...}``; splits are by
session, shuffled deterministically by the seed, 80/10/10 by default (at least one session in
validation and test once there are three or more).
"""

from __future__ import annotations

import json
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
from haru_sim.errors import RecordingError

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
    if not path.exists():
        raise RecordingError(path, "missing file")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RecordingError(path, f"not valid JSON ({exc})") from exc


def _segments(path: Path, raw, duration: float) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(raw, list) or len(raw) != 2:
        raise RecordingError(path, "vad_list must be a list of two speakers' segment lists")
    out = []
    for k, segs in enumerate(raw):
        try:
            a = np.asarray(segs, dtype=np.float64).reshape(-1, 2)
        except (ValueError, TypeError) as exc:
            raise RecordingError(path, f"speaker {_SPK[k]}: segments are not [start, end] pairs") from exc
        if len(a) and (np.any(a < 0) or np.any(a[:, 1] < a[:, 0]) or np.any(np.diff(a[:, 0]) < 0)):
            raise RecordingError(path, f"speaker {_SPK[k]}: segments negative or out of order")
        if len(a) and a[-1, 1] > duration + 0.05:
            raise RecordingError(path, f"speaker {_SPK[k]}: segment ends at {a[-1, 1]:.2f} s, after the session's {duration:.2f} s")
        out.append(a)
    return out[0], out[1]


def read_session(directory: str | Path) -> Dialogue:
    """Read a session folder written by :func:`write_session` (audio stays on disk)."""
    d = Path(directory)
    if not d.is_dir():
        raise RecordingError(d, "session folder not found")
    meta = _load_json(d / "meta.json")
    try:
        duration = float(meta["duration"])
        m = DialogueMeta(id=str(meta["id"]), language=meta.get("language", "en"),
                         roles=tuple(meta.get("roles", ("A", "B"))), source=meta.get("source", ""),
                         licence=meta.get("licence", ""), extra=meta.get("extra", {}))
    except (KeyError, TypeError, ValueError) as exc:
        raise RecordingError(d / "meta.json", f"missing or bad field ({exc})") from exc
    va = _segments(d / "va.json", _load_json(d / "va.json"), duration)
    audio = None
    if (d / "audio.wav").exists():
        audio = SoundFileAudio(d / "audio.wav")
        if abs(audio.duration - duration) > 0.05:
            raise RecordingError(d / "audio.wav", f"audio lasts {audio.duration:.2f} s but meta.json says {duration:.2f} s")
    words: tuple[list[Word], list[Word]] = ([], [])
    if (d / "words.json").exists():
        raw = _load_json(d / "words.json")
        try:
            words = tuple([Word(float(s), float(e), str(w)) for s, e, w in ws] for ws in raw)  # type: ignore[assignment]
        except (TypeError, ValueError) as exc:
            raise RecordingError(d / "words.json", f"bad word entry ({exc})") from exc
    events: list[Event] = []
    if (d / "events.json").exists():
        try:
            events = [Event(e["kind"], float(e["start"]), float(e["end"]), e.get("speaker"))
                      for e in _load_json(d / "events.json")]
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordingError(d / "events.json", f"bad event entry ({exc})") from exc
    cues: tuple[dict, dict] = ({}, {})
    if (d / "cues.npz").exists():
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
        if not p.exists():
            faces.append(None)
            continue
        try:
            z = np.load(p)
            faces.append(FaceStream(fps=float(z["fps"]), frames=z["frames"], present=z["present"]))
        except Exception as exc:
            raise RecordingError(p, f"unreadable face stream ({exc})") from exc
    return Dialogue(meta=m, duration=duration, va=va, audio=audio, words=words,
                    faces=(faces[0], faces[1]), cues=cues, events=events)


def make_splits(ids: list[str], seed: int = 0, fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)) -> dict[str, list[str]]:
    """Split session ids deterministically by ``seed`` (sorted ids, then a seeded shuffle)."""
    order = sorted(ids)
    np.random.default_rng(seed).shuffle(order)
    n = len(order)
    n_val = int(round(fractions[1] * n))
    n_test = int(round(fractions[2] * n))
    if n >= 3:
        n_val, n_test = max(1, n_val), max(1, n_test)
    n_train = max(0, n - n_val - n_test)
    return {"train": sorted(order[:n_train]), "validation": sorted(order[n_train:n_train + n_val]),
            "test": sorted(order[n_train + n_val:])}


@dataclass
class Corpus:
    """A folder of sessions with ``manifest.json``; iterating yields :class:`Dialogue` objects."""

    root: Path
    sessions: list[str]
    splits: dict[str, list[str]] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @classmethod
    def create(cls, root: str | Path, sessions: list[str], seed: int = 0,
               fractions: tuple[float, float, float] = (0.8, 0.1, 0.1), **info) -> Corpus:
        """Write ``manifest.json`` for the session folders ``sessions`` under ``root``."""
        root = Path(root)
        for s in sessions:
            if not (root / s / "meta.json").exists():
                raise RecordingError(root / s / "meta.json", "missing file")
        splits = make_splits(list(sessions), seed, fractions)
        manifest = {"sessions": sorted(sessions), "splits": splits, "seed": seed, **info}
        (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
        return cls(root, sorted(sessions), splits, manifest)

    @classmethod
    def open(cls, root: str | Path) -> Corpus:
        root = Path(root)
        m = _load_json(root / "manifest.json")
        try:
            sessions = list(m["sessions"])
            splits = {k: list(v) for k, v in m["splits"].items()}
        except (KeyError, TypeError, AttributeError) as exc:
            raise RecordingError(root / "manifest.json", f"missing or bad field ({exc})") from exc
        unknown = sorted({s for v in splits.values() for s in v} - set(sessions))
        if unknown:
            raise RecordingError(root / "manifest.json", f"splits name unknown sessions {unknown[:3]}")
        return cls(root, sessions, splits, m)

    def __len__(self) -> int:
        return len(self.sessions)

    def __iter__(self) -> Iterator[Dialogue]:
        for s in self.sessions:
            yield read_session(self.root / s)

    def __getitem__(self, session_id: str) -> Dialogue:
        if session_id not in self.sessions:
            raise KeyError(session_id)
        return read_session(self.root / session_id)

    def split(self, name: str) -> list[Dialogue]:
        """The dialogues of split ``name`` ("train", "validation" or "test"; "val" also works)."""
        key = "validation" if name == "val" else name
        if key not in self.splits:
            from haru_sim.errors import ConfigError

            raise ConfigError(f"unknown split {name!r}; have {sorted(self.splits)}")
        return [read_session(self.root / s) for s in self.splits[key]]
