"""The grounded synthetic corpus: timing process + espeak-ng speech + planted cues.

``synthesize_dialogue(config, seed, id)`` gives a :class:`~haru_sim.dialogue.model.Dialogue`
with stereo 16 kHz audio (A = channel 0), voice activity (the exact extent of each synthesised
IPU; inhalations are not voice activity), words with times, per-speaker cue tracks at 25 fps and
every planted event as ground truth: ``shift`` (region between the previous speaker's end and
the next speaker's onset, either order; ``speaker`` = next speaker), ``hold`` (a pause inside a
turn; ``speaker`` = holder), ``backchannel``, ``interruption`` (interrupter's onset to the
interrupted speaker's cut-off), ``long_silence`` and ``question`` (the question IPU).

Determinism: espeak-ng keeps synthesis state in C statics (pitch flutter phase and others) that
carry over between calls and cannot be reset, so the same text synthesised twice in one process
gives different samples. Each dialogue is therefore synthesised in a fresh child process
(``forkserver``): same seed, same call sequence from a clean library, byte-identical audio.
"""

from __future__ import annotations

import math
import multiprocessing as mp
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from haru_sim.dialogue.model import AUDIO_RATE, Dialogue, DialogueMeta, InMemoryAudio, Word
from haru_sim.dialogue.synth.cues import CueConfig, face_cues, inhalation, shape_intonation
from haru_sim.dialogue.synth.speech import (
    BACKCHANNELS,
    VOICE_A,
    VOICE_B,
    WORDS_PER_SECOND,
    Voice,
    random_sentence,
    synthesize,
)
from haru_sim.dialogue.synth.timing import TimingConfig, sample_timeline
from haru_sim.errors import ConfigError

GENERATOR_VERSION = "1"
#: espeak-ng peaks near full scale (and WORLD resynthesis can overshoot): -6 dB keeps headroom.
SPEECH_GAIN = 0.5


@dataclass
class SynthConfig:
    """Every knob of the synthetic corpus. ``dialogue_minutes`` is each session's length."""

    timing: TimingConfig = field(default_factory=TimingConfig)
    cues: CueConfig = field(default_factory=CueConfig)
    dialogue_minutes: float = 3.0
    voice_a: Voice = VOICE_A
    voice_b: Voice = VOICE_B
    #: Background noise per channel in dBFS RMS (None: digital silence between utterances).
    noise_dbfs: float | None = -65.0
    language: str = "en"

    def validate(self) -> None:
        self.timing.validate()
        self.cues.validate()
        if not 0.2 <= self.dialogue_minutes <= 60:
            raise ConfigError(f"dialogue_minutes must be in [0.2, 60], got {self.dialogue_minutes}")


def _fit_rate(text: str, voice: Voice, target: float, extra=None):
    """Synthesise ``text`` close to ``target`` seconds: rescale the speaking rate (100-350 wpm)
    when more than 13-15 % off; when still too short at the slowest rate, append words from
    ``extra()``. An IPU planned longer than 1 s is never realised under 1.05 s, since that is
    what makes it a floor transfer in the statistics."""
    u = synthesize(text, voice)
    rate = voice.rate
    for _ in range(4):
        ratio = u.duration / max(target, 0.1)
        short_floor = target > 1.0 and u.duration < 1.05
        if (0.87 < ratio < 1.15 and not short_floor) or u.duration == 0:
            break
        new_rate = int(np.clip(rate * ratio, 100, 350))
        if new_rate == rate and extra is not None and ratio < 1:
            text = text.rstrip(",") + " " + extra() + ","
        rate = new_rate
        u = synthesize(text, Voice(voice.name, voice.pitch, voice.range, rate))
    return u


def _synthesize_here(config: SynthConfig, seed: int, dialogue_id: str) -> Dialogue:
    """The whole dialogue in this process (call through a fresh process for determinism)."""
    config.validate()
    rng = np.random.default_rng(seed)
    text_rng = np.random.default_rng([seed, 1])
    voices = (config.voice_a, config.voice_b)
    strength = config.cues.intonation

    def realize(spk: int, kind: str, target: float, inton: str):
        if kind == "backchannel":
            text = BACKCHANNELS[int(text_rng.integers(len(BACKCHANNELS)))]
            u = _fit_rate(text + ",", voices[spk], target)
        else:
            n = max(1, int(round(target * WORDS_PER_SECOND)))
            text = random_sentence(text_rng, n, question=inton == "rising")
            u = _fit_rate(text + ",", voices[spk], target,
                          extra=lambda: random_sentence(text_rng, 2))
            u.samples = shape_intonation(u.samples, inton, strength, config.cues.tail_s)
        u.samples = u.samples * SPEECH_GAIN
        if len(u.samples) < int(0.1 * AUDIO_RATE):
            u.samples = np.pad(u.samples, (0, int(0.1 * AUDIO_RATE) - len(u.samples)))
        return u.duration, u

    duration = config.dialogue_minutes * 60.0
    tl = sample_timeline(config.timing, duration, rng, realize)
    n = int(round(duration * AUDIO_RATE))
    audio = np.zeros((2, n), np.float32)
    words: tuple[list[Word], list[Word]] = ([], [])
    for unit in tl.units:
        utt = unit.payload
        i0 = int(round(unit.start * AUDIO_RATE))
        keep = min(int(round((unit.end - unit.start) * AUDIO_RATE)), len(utt.samples), n - i0)
        x = utt.samples[:keep].copy()
        if keep < len(utt.samples):  # cut by an interruption: fade out over 20 ms
            f = min(keep, int(0.02 * AUDIO_RATE))
            x[keep - f:] *= np.linspace(1.0, 0.0, f)
        audio[unit.speaker, i0:i0 + keep] += x
        for s, e, w in utt.words:
            if unit.start + s < unit.end - 0.05:
                words[unit.speaker].append(Word(round(unit.start + s, 4), round(min(unit.start + e, unit.end), 4), w))
    # Turn-taking preparation windows: inhalation (audio) and pre-turn mouth opening (face).
    cue_rng = np.random.default_rng([seed, 2])
    pre_turn = []
    va = tl.va()
    for ev in tl.events:
        if ev.kind != "shift":
            continue
        k = 0 if ev.speaker == "A" else 1
        onset = ev.end if np.any(np.abs(va[k][:, 0] - ev.end) < 1e-6) else ev.start
        lead = cue_rng.uniform(0.2, 0.6)
        pre_turn.append((k, onset - lead, onset))
        if cue_rng.random() < config.cues.inhalation:
            breath = inhalation(cue_rng)
            end = onset - cue_rng.uniform(0.1, 0.25)
            s = end - len(breath) / AUDIO_RATE
            own = va[k]
            if s > 0 and not np.any((own[:, 0] < end + 0.05) & (own[:, 1] > s - 0.05)):
                i0 = int(round(s * AUDIO_RATE))
                audio[k, i0:i0 + len(breath)] += breath
    if config.noise_dbfs is not None:
        noise_rng = np.random.default_rng([seed, 3])
        audio += (10 ** (config.noise_dbfs / 20) * noise_rng.standard_normal(audio.shape)).astype(np.float32)
    np.clip(audio, -1.0, 1.0, out=audio)
    cues = face_cues(tl, audio, config.cues, np.random.default_rng([seed, 4]), pre_turn)
    meta = DialogueMeta(
        id=dialogue_id, language=config.language, roles=("A", "B"),
        source=f"haru_sim synthetic corpus v{GENERATOR_VERSION} (espeak-ng)",
        licence="CC0-1.0 (generated)",
        extra={"seed": int(seed), "config": asdict(config), "generator": GENERATOR_VERSION},
    )
    return Dialogue(meta=meta, duration=duration, va=va, audio=InMemoryAudio(audio),
                    words=words, cues=cues, events=list(tl.events))


def _context():
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["haru_sim.dialogue.synth.generator"])
    return ctx


def synthesize_dialogue(config: SynthConfig | None = None, seed: int = 0, id: str = "synth-0") -> Dialogue:
    """One synthetic dialogue, deterministic by ``seed`` (synthesised in a fresh process)."""
    config = config or SynthConfig()
    config.validate()
    with _context().Pool(1, maxtasksperchild=1) as pool:
        return pool.apply(_synthesize_here, (config, seed, id))


def _write_one(args) -> tuple[str, float]:
    config, seed, sid, out_dir = args
    from haru_sim.dialogue.corpus import write_session

    d = _synthesize_here(config, seed, sid)
    write_session(d, Path(out_dir) / sid)
    return sid, d.duration


def synthesize_corpus(out_dir: str | Path, minutes: float, seed: int = 0,
                      config: SynthConfig | None = None, workers: int | None = None,
                      progress: bool = True,
                      fractions: tuple[float, float, float] = (0.8, 0.1, 0.1),
                      only_splits: Sequence[str] | None = None):
    """Write about ``minutes`` of dialogue as sessions of ``config.dialogue_minutes`` each under
    ``out_dir`` plus a manifest with train/validation/test splits (``fractions`` of the
    sessions; ``(0, 0.5, 0.5)`` makes an evaluation-only corpus); returns the Corpus.
    Session ``i`` uses seed ``[seed, i]`` folded to an int, so sessions are independent.

    ``only_splits`` (e.g. ``["test"]``) synthesises only the sessions those splits get: the
    same sessions, byte for byte, as the whole corpus has in them (the splits are drawn over
    every session first). The manifest then lists only what was written, the other splits
    empty, and names the sessions left out under ``"omitted"``; running again without
    ``only_splits`` writes the whole corpus."""
    from tqdm import tqdm

    from haru_sim.dialogue.corpus import Corpus, make_splits

    config = config or SynthConfig()
    config.validate()
    if not (math.isfinite(minutes) and 0 < minutes <= 100_000):
        raise ConfigError(f"minutes must be a number in (0, 100000], got {minutes}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if workers is not None and workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    n = max(1, int(round(minutes / config.dialogue_minutes)))
    # An impossible split request fails now, not after minutes of synthesis.
    names = [f"synth-{seed}-{i:04d}" for i in range(n)]
    splits = make_splits(names, seed, fractions)
    keep = set(names)
    if only_splits is not None:
        wanted = ["validation" if k == "val" else k for k in only_splits]
        unknown = sorted(set(wanted) - set(splits))
        if unknown or not wanted:
            raise ConfigError(f"only_splits must name some of {list(splits)}, "
                              f"got {list(only_splits)}")
        keep = {s for k in wanted for s in splits[k]}
        if not keep:
            raise ConfigError(f"only_splits {list(only_splits)}: no sessions go to those splits "
                              f"(fractions {tuple(fractions)})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    per = minutes / n
    cfg = SynthConfig(**{**config.__dict__, "dialogue_minutes": per})
    seeds = np.random.SeedSequence(seed).generate_state(n)
    jobs = [(cfg, int(seeds[i]), names[i], str(out)) for i in range(n) if names[i] in keep]
    workers = workers or min(2, mp.cpu_count() or 1)
    ids = []
    with _context().Pool(min(workers, len(jobs)), maxtasksperchild=1) as pool:
        for sid, _ in tqdm(pool.imap(_write_one, jobs), total=len(jobs), desc="synth",
                           unit="session", disable=not progress):
            ids.append(sid)
    info: dict = {"source": "haru_sim synthetic"}
    if only_splits is not None:
        # What a later run needs to write the rest: the sessions, and the recipe's size.
        info["omitted"] = {k: [s for s in v if s not in keep] for k, v in splits.items()
                           if not set(v) <= keep}
        info["recipe"] = {"minutes": float(minutes), "fractions": [float(f) for f in fractions]}
    return Corpus.create(out, ids, seed=seed, fractions=fractions,
                         splits={k: [s for s in v if s in keep] for k, v in splits.items()},
                         **info)
