"""Reading a 10-minute window of a 2-hour recording vs reading the whole file.

Writes a 2-hour stereo 16 kHz PCM_16 WAV (460 MB) to a temporary folder in blocks, opens it with
the stereo loader (``load_stereo_wav`` with a vad_list, as a user would), then reports for a
10-minute window read through the loader's lazy audio, and for reading the whole file:

- wall time (the file was just written, so both reads come from the page cache: this measures
  decoding and copying, not the disk);
- peak Python-tracked memory during the read (``tracemalloc``; numpy buffers are tracked);
- growth of the process's peak resident memory (``ru_maxrss``); the window is measured first,
  so its figure is not hidden under the whole-file peak.

Run: ``.venv/bin/python benchmarks/bench_dialogue_io.py [--hours 2] [--window-min 10]``.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import soundfile as sf

from haru_sim.dialogue.formats import load_stereo_wav, write_vad_list

SR = 16_000


def write_long_wav(path: Path, seconds: float) -> None:
    rng = np.random.default_rng(0)
    block = 60 * SR
    with sf.SoundFile(str(path), "w", SR, 2, subtype="PCM_16") as f:
        for i0 in range(0, int(seconds * SR), block):
            n = min(block, int(seconds * SR) - i0)
            f.write((rng.standard_normal((n, 2)) * 0.1).astype(np.float32))


def maxrss_mb() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024 * 1024) if sys.platform == "darwin" else r / 1024


def measure(fn):
    rss0 = maxrss_mb()
    tracemalloc.start()
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, dt, peak / 2**20, maxrss_mb() - rss0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--window-min", type=float, default=10.0)
    a = ap.parse_args()
    seconds, win = a.hours * 3600, a.window_min * 60
    with tempfile.TemporaryDirectory() as tmp:
        wav = Path(tmp) / "long.wav"
        t0 = time.perf_counter()
        write_long_wav(wav, seconds)
        size = wav.stat().st_size / 2**20
        print(f"wrote {a.hours:g} h stereo 16 kHz PCM_16 ({size:.0f} MB) in {time.perf_counter() - t0:.1f} s")
        vad = write_vad_list(Path(tmp) / "long.json", ([[1.0, 2.0]], [[3.0, 4.0]]))
        (d, dt_open, _, _) = measure(lambda: load_stereo_wav(wav, vad))
        start = seconds / 2
        x, dt_w, tm_w, rss_w = measure(lambda: d.audio.read(start, start + win))
        assert x.shape == (2, int(win * SR))
        y, dt_a, tm_a, rss_a = measure(lambda: d.audio.read())
        assert y.shape == (2, int(seconds * SR))
        np.testing.assert_array_equal(x, y[:, int(start * SR):int((start + win) * SR)])
        del y
        out_mb = lambda n: 2 * n * 4 / 2**20  # noqa: E731  (2 channels float32)
        print(f"open (load_stereo_wav + vad_list): {dt_open * 1000:.1f} ms")
        print(f"{'read':<28}{'time':>10}{'tracemalloc peak':>20}{'maxrss growth':>16}{'result':>12}")
        print(f"{f'{a.window_min:g}-min window (lazy)':<28}{dt_w:>9.3f}s{tm_w:>17.0f} MB{rss_w:>13.0f} MB"
              f"{out_mb(win * SR):>9.0f} MB")
        print(f"{f'whole {a.hours:g} h file':<28}{dt_a:>9.3f}s{tm_a:>17.0f} MB{rss_a:>13.0f} MB"
              f"{out_mb(seconds * SR):>9.0f} MB")
        print(f"window / whole: time {dt_w / dt_a:.3f}, memory {tm_w / tm_a:.3f}")


if __name__ == "__main__":
    main()
