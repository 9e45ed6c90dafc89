"""Two-speaker check recordings made of real human speech that a registry package ships.

The ``auditok`` wheel (MIT; versions 0.2-0.3 ship its ``data/`` folder) holds two real
recordings of human speech, used here as two talkers (the package does not name its speakers):
``1to6arabic_16000_mono_bc_noise.wav`` (the numbers one to six in Arabic, with background
noise, 16 kHz, 18.8 s) and
``was_der_mensch_saet_das_wird_er_vielfach_ernten_44100Hz_mono_lead_trail_silence.wav`` (one
German sentence, 44.1 kHz, 16.9 s). Nothing is downloaded: the files are read from the
installed package (``pip install --no-deps auditok==0.3.0``; its declared dependency PyAudio has
no wheel, and the files need none of them).

How a session is made (:func:`build_session`), deterministic given its seed:

1. Voice activity of each source is **Silero VAD on the clean source** (``silero`` front-end,
   probability >= 0.5 per 32 ms chunk, gaps under 0.1 s closed, islands under 0.1 s dropped),
   the source having no timing of its own. Speech islands closer than 0.35 s form one
   utterance; an utterance is cut out with 0.15 s of the source around it.
2. Speaker A is the Arabic talker, B the German one; each has their own channel (one
   microphone each, as in a telephone call). Turns alternate (a hold, the same speaker again
   after a pause, with probability ``hold_p``), each turn one or two of that talker's
   utterances, gaps between turns drawn from 0.15-0.9 s and an overlap of up to 0.3 s with
   probability ``overlap_p``. Utterances are used in a shuffled cycle, so with about 7 s of
   speech per talker each is heard several times in a minute.
3. Between utterances each channel carries its own source's background (the source's quietest
   second without speech, tiled), so silence sounds like the room, not digital zero.
4. ``channel="telephone"`` then sends each channel through a fixed telephone line: an 8 kHz
   round trip, the 300-3400 Hz band and white noise 25 dB below the speech
   (``haru_sim.vap.augment``).

The reference voice activity written with the session (``va.json``) is the placed Silero
segments of step 1, computed on the clean source: so a model hearing the session (and more so
its telephone version) is scored against what the same detector says about undegraded audio.
:func:`write_corpus` writes sessions as a corpus (all in the test split) for
``haru-sim evaluate --corpus``; ``python -m haru_sim.vap.backbones.real_speech --out DIR``
does it from the command line.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from haru_sim.dialogue.model import Dialogue, DialogueMeta, InMemoryAudio
from haru_sim.errors import ConfigError

__all__ = ["AUDITOK_FILES", "auditok_recordings", "silero_segments", "Utterance",
           "talker_utterances", "build_session", "write_corpus", "frame_accuracy", "main"]

SR = 16000
AUDITOK_FILES = {
    "A": "1to6arabic_16000_mono_bc_noise.wav",
    "B": "was_der_mensch_saet_das_wird_er_vielfach_ernten_44100Hz_mono_lead_trail_silence.wav",
}
SOURCE = "auditok 0.3.0 wheel, auditok/data (MIT licence, Amine Sehili)"


def auditok_recordings() -> dict[str, Path]:
    """Speaker -> the installed ``auditok`` package's recording (found without importing it).
    ``ConfigError`` with the install command when the package or its data is absent."""
    spec = importlib.util.find_spec("auditok")
    if spec is None or not spec.submodule_search_locations:
        raise ConfigError("the real-speech check needs the auditok package's recordings: "
                          "pip install --no-deps 'auditok>=0.2,<0.4'")
    data = Path(next(iter(spec.submodule_search_locations))) / "data"
    paths = {k: data / name for k, name in AUDITOK_FILES.items()}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise ConfigError(f"{missing[0]} not found: auditok 0.4 and later no longer ship their "
                          "recordings; pip install --no-deps 'auditok>=0.2,<0.4'")
    return paths


def read_mono_16k(path: Path) -> np.ndarray:
    import soundfile as sf
    from scipy.signal import resample_poly

    x, sr = sf.read(str(path), dtype="float32", always_2d=True)
    x = x.mean(axis=1)
    if sr != SR:
        from math import gcd

        g = gcd(SR, sr)
        x = resample_poly(x, SR // g, sr // g).astype(np.float32)
    return x.astype(np.float32)


def silero_segments(x: np.ndarray, threshold: float = 0.5, min_gap_s: float = 0.1,
                    min_speech_s: float = 0.1) -> np.ndarray:
    """Speech segments ``(n, 2)`` seconds of a clean mono 16 kHz signal by Silero VAD."""
    import torch

    from haru_sim.vap.backbones.silero import SILERO_CHUNK, SileroFrontEnd, load_silero

    vad, _ = load_silero()
    with torch.no_grad():
        prob = SileroFrontEnd(vad).chunk_features(torch.from_numpy(x)[None])[0, :, 0].numpy()
    on = prob >= threshold
    dt = SILERO_CHUNK / SR
    segs: list[list[float]] = []
    for k in np.flatnonzero(on):
        s, e = k * dt, (k + 1) * dt
        if segs and s - segs[-1][1] < min_gap_s:
            segs[-1][1] = e
        else:
            segs.append([s, e])
    segs = [s for s in segs if s[1] - s[0] >= min_speech_s]
    return np.array(segs, dtype=np.float64).reshape(-1, 2)


@dataclass
class Utterance:
    """A cut of a source: ``audio`` and its speech ``segments`` (seconds from the cut's start)."""

    audio: np.ndarray
    segments: np.ndarray


def talker_utterances(x: np.ndarray, segments: np.ndarray, join_s: float = 0.35,
                      pad_s: float = 0.15) -> list[Utterance]:
    groups: list[list[np.ndarray]] = []
    for seg in segments:
        if groups and seg[0] - groups[-1][-1][1] < join_s:
            groups[-1].append(seg)
        else:
            groups.append([seg])
    out = []
    for g in groups:
        s0 = max(0.0, g[0][0] - pad_s)
        s1 = min(len(x) / SR, g[-1][1] + pad_s)
        i0, i1 = int(round(s0 * SR)), int(round(s1 * SR))
        out.append(Utterance(x[i0:i1].copy(), np.array(g) - i0 / SR))
    return out


def background(x: np.ndarray, segments: np.ndarray, pad_s: float = 0.2,
               seconds: float = 1.0) -> np.ndarray:
    """The source's quietest ``seconds`` without speech (at least ``pad_s`` from any segment):
    its steady room noise, never a one-off noise event of the source."""
    n = int(seconds * SR)
    free = np.ones(len(x), bool)
    for s, e in segments:
        free[max(0, int((s - pad_s) * SR)):int((e + pad_s) * SR)] = False
    best, best_rms = None, np.inf
    for i0 in range(0, len(x) - n + 1, SR // 10):
        if free[i0:i0 + n].all():
            rms = float(np.sqrt(np.mean(x[i0:i0 + n].astype(np.float64) ** 2)))
            if rms < best_rms:
                best, best_rms = i0, rms
    if best is None:
        return np.zeros(n, np.float32)
    return x[best:best + n].copy()


def _tile(bg: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    reps = -(-n // len(bg)) + 1
    start = int(rng.integers(len(bg)))
    return np.tile(bg, reps)[start:start + n]


def build_session(seed: int, seconds: float = 60.0, channel: str = "clean",
                  hold_p: float = 0.2, overlap_p: float = 0.15) -> Dialogue:
    """One two-speaker session (see the module docstring) as an in-memory ``Dialogue``."""
    from haru_sim.vap.augment import ChannelAugmentConfig, degrade_audio

    if channel not in ("clean", "telephone"):
        raise ConfigError(f"channel {channel!r}: choose 'clean' or 'telephone'")
    rng = np.random.default_rng([seed, 15])
    sources = {k: read_mono_16k(p) for k, p in auditok_recordings().items()}
    segs = {k: silero_segments(x) for k, x in sources.items()}
    utts = {k: talker_utterances(sources[k], segs[k]) for k in sources}
    if not all(utts.values()):
        raise ConfigError("Silero found no speech in one of the auditok recordings")
    queues: dict[str, list[Utterance]] = {k: [] for k in utts}

    def next_utt(k: str) -> Utterance:
        if not queues[k]:
            queues[k] = [utts[k][i] for i in rng.permutation(len(utts[k]))]
        return queues[k].pop()

    n = int(seconds * SR)
    audio = np.zeros((2, n), np.float32)
    speech = np.zeros((2, n), bool)  # where an utterance cut is placed (its source audio)
    va: tuple[list, list] = ([], [])
    t, spk = 0.5, int(rng.integers(2))
    while True:
        k = "AB"[spk]
        for j in range(1 + int(rng.random() < 0.4)):
            u = next_utt(k)
            i0 = int(t * SR)
            if i0 + len(u.audio) > n - int(0.3 * SR):
                break
            audio[spk, i0:i0 + len(u.audio)] += u.audio
            speech[spk, i0:i0 + len(u.audio)] = True
            va[spk].extend((u.segments + t).tolist())
            t += len(u.audio) / SR + (rng.uniform(0.2, 0.5) if j == 0 else 0.0)
        else:
            gap = rng.uniform(0.15, 0.9)
            if rng.random() < overlap_p:
                gap = -rng.uniform(0.05, 0.3)
            t = max(0.0, t + gap)
            spk = spk if rng.random() < hold_p else 1 - spk
            continue
        break
    for c, k in enumerate("AB"):
        bg = _tile(background(sources[k], segs[k]), n, rng)
        audio[c] = np.where(speech[c], audio[c], bg)
    if channel == "telephone":
        line = ChannelAugmentConfig(reverb_p=0.0, resample_8k_p=1.0, telephone_p=1.0,
                                    noise_p=1.0, snr_db=(25.0, 25.0), noise_colors=("white",),
                                    level_p=0.0)
        frames = np.zeros((n // 320, 2))
        for c in (0, 1):
            for s, e in va[c]:
                frames[int(s * 50):int(e * 50) + 1, c] = 1
        audio = degrade_audio(audio, line, rng, frames)
    segments = tuple(np.array(sorted(v), dtype=np.float64).reshape(-1, 2) for v in va)
    meta = DialogueMeta(id=f"auditok-{channel}-{seed}", language="ar/de", roles=("A", "B"),
                        source=SOURCE, licence="MIT",
                        extra={"va_reference": "Silero VAD on the clean source",
                               "channel": channel, "seed": seed})
    return Dialogue(meta, seconds, segments, audio=InMemoryAudio(np.clip(audio, -1, 1)))


def write_corpus(root: str | Path, seeds: tuple[int, ...] = (0, 1, 2), seconds: float = 60.0,
                 channel: str = "clean") -> Path:
    """Sessions ``auditok-<channel>-<seed>`` as a corpus folder, all in the test split."""
    from haru_sim.dialogue.corpus import write_session

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    ids = []
    for seed in seeds:
        d = build_session(seed, seconds, channel)
        write_session(d, root / d.id)
        ids.append(d.id)
    manifest = {"sessions": ids, "splits": {"train": [], "validation": [], "test": ids},
                "seed": 0, "source": SOURCE, "va_reference": "Silero VAD on the clean source"}
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return root


def frame_accuracy(model, dialogue: Dialogue) -> float:
    """The share of 50 Hz frames (both speakers) where the model's streamed VA probability,
    thresholded at 0.5, equals the reference voice activity."""
    import torch

    from haru_sim.vap.streaming import StreamingMMVAP

    c = model.config
    va = dialogue.va_frames(c.frame_hz) >= 0.5
    audio = torch.from_numpy(np.asarray(dialogue.audio.read(0.0, None), np.float32))
    streamer = StreamingMMVAP(model)
    hits = []
    with torch.no_grad():
        for t in range(len(va)):
            out = streamer.step(audio[:, t * c.hop:(t + 1) * c.hop])
            hits.append((out.va_probs.numpy() >= 0.5) == va[t])
    return float(np.mean(hits))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m haru_sim.vap.backbones.real_speech",
                                description="write two-speaker sessions of real speech (the "
                                            "auditok package's recordings) as a corpus")
    p.add_argument("--out", required=True)
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--channel", choices=("clean", "telephone"), default="clean")
    p.add_argument("--model", default=None, help="also print this MM-VAP's VA frame accuracy")
    args = p.parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    root = write_corpus(args.out, seeds, args.seconds, args.channel)
    print(root)
    if args.model:
        from haru_sim.dialogue.corpus import Corpus
        from haru_sim.vap.model import load_model

        model = load_model(args.model)[0]
        for d in Corpus.open(root):
            share = float(np.mean(d.va_frames(50) >= 0.5))
            print(f"{d.id}: VA frame accuracy {frame_accuracy(model, d):.3f} "
                  f"(speech in {share:.2f} of frames)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
