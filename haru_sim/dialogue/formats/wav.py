"""Per-speaker audio files: one stereo WAV (A = channel 0), or two mono WAVs (A first), each with
an optional VAP ``vad_list`` JSON. Without a vad_list, voice activity is derived per channel with
Silero VAD (:mod:`haru_sim.dialogue.vad`), recorded as ``meta.extra["va_source"] = "silero"``."""

from __future__ import annotations

from pathlib import Path

from haru_sim.dialogue.audio import StereoWavAudio, TwoMonoWavAudio
from haru_sim.dialogue.model import Dialogue
from haru_sim.dialogue.validate import fit_to_duration

from .common import build, derive_va
from .vadlist import read_vad_list


def load_stereo_wav(
    path: str | Path, vad_list: str | Path | None = None, *, vad: bool = True, scan: bool = True
) -> Dialogue:
    """A stereo WAV (+ optional vad_list). ``scan`` checks float files for NaN up front."""
    path = Path(path)
    audio = StereoWavAudio(path)
    if scan:
        audio.scan()
    return _finish(path.stem, "stereo_wav", [path], audio, vad_list, vad)


def load_two_mono_wavs(
    path_a: str | Path,
    path_b: str | Path,
    vad_list: str | Path | None = None,
    *,
    vad: bool = True,
    scan: bool = True,
    id: str | None = None,
) -> Dialogue:
    """Two mono WAVs, speaker A's first (+ optional vad_list)."""
    path_a, path_b = Path(path_a), Path(path_b)
    audio = TwoMonoWavAudio(path_a, path_b)
    if scan:
        audio.scan()
    return _finish(id or path_a.stem, "two_mono_wav", [path_a, path_b], audio, vad_list, vad)


def _finish(id, fmt, files, audio, vad_list, vad) -> Dialogue:
    if vad_list is not None:
        va = fit_to_duration(read_vad_list(vad_list), audio.duration, vad_list, "vad_list")
        files = [*files, Path(vad_list)]
        source = "vad_list"
    else:
        va = derive_va(audio, files[0], vad)
        source = "silero"
    return build(id=id, fmt=fmt, files=files, va=va, audio=audio, extra={"va_source": source})
