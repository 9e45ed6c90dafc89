"""The grounded synthetic corpus: timing process, espeak-ng speech, planted cues, generator."""

from haru_sim.dialogue.synth.cues import CueConfig
from haru_sim.dialogue.synth.generator import SynthConfig, synthesize_corpus, synthesize_dialogue
from haru_sim.dialogue.synth.timing import TimingConfig, sample_timeline

__all__ = ["CueConfig", "SynthConfig", "TimingConfig", "sample_timeline", "synthesize_corpus",
           "synthesize_dialogue"]
