
# Recordings: loaders, writers, audio sources, Switchboard, voice activity (faces and the Silero
# model import OpenCV / torch, so they stay in their modules: haru_sim.dialogue.faces, .vad).
from haru_sim.dialogue.audio import (  # noqa: E402, F401
    MaskedMonoAudio,
    ResampledWarning,
    StereoWavAudio,
    TwoMonoWavAudio,
)
from haru_sim.dialogue.corpus import Corpus, read_session, write_session  # noqa: E402, F401
from haru_sim.dialogue.formats import (  # noqa: E402, F401
    load_eaf,
    load_noxi,
    load_rttm,
    load_stereo_wav,
    load_textgrid,
    load_two_mono_wavs,
    load_vad_list,
    read_vad_list,
    write_eaf,
    write_rttm,
    write_textgrid,
    write_vad_list,
)
from haru_sim.dialogue.io import load  # noqa: E402, F401
from haru_sim.dialogue.switchboard import (  # noqa: E402, F401
    SpeechPolicy,
    load_ms98,
    load_swb_split,
    read_swb_jsonl,
    swb_root,
    words_to_ipus,
)
from haru_sim.dialogue.synth import (  # noqa: E402, F401
    CueConfig,
    SynthConfig,
    TimingConfig,
    synthesize_corpus,
    synthesize_dialogue,
)
