"""One module per recording format; each has a ``load_*`` and, where a format is written, a
``write_*``. :func:`haru_sim.dialogue.io.load` picks among them by looking at the path."""

from .eaf import load_eaf, read_eaf, write_eaf
from .noxi import load_noxi, read_transcript_csv
from .rttm import load_rttm, read_rttm, write_rttm
from .textgrid import load_textgrid, parse_textgrid, read_textgrid, write_textgrid
from .vadlist import load_vad_list, read_vad_list, write_vad_list
from .wav import load_stereo_wav, load_two_mono_wavs

__all__ = [
    "load_eaf", "read_eaf", "write_eaf", "load_noxi", "read_transcript_csv", "load_rttm", "read_rttm",
    "write_rttm", "load_textgrid", "parse_textgrid", "read_textgrid", "write_textgrid", "load_vad_list",
    "read_vad_list", "write_vad_list", "load_stereo_wav", "load_two_mono_wavs",
]
