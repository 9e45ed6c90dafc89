"""Streaming MM-VAP memory over a long stream: resident memory once a minute.

    .venv/bin/python benchmarks/bench_vap_memory.py [--minutes 60] [--model PATH]

Streams random audio and face crops frame by frame through ``StreamingMMVAP`` (one thread) and
prints the process's resident memory every minute of stream and the size of the streaming
state. Bounded memory shows as a flat line after the first minute (allocator warm-up).
"""

from __future__ import annotations

import argparse
import resource
import time

import torch

from haru_sim.paths import ASSETS_DIR
from haru_sim.vap.model import load_model
from haru_sim.vap.streaming import StreamingMMVAP, face_frames_due


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--model", default=str(ASSETS_DIR / "mmvap" / "synth_audio_face" / "model.pt"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    model, _ = load_model(args.model)
    c = model.config
    streamer = StreamingMMVAP(model)
    g = torch.Generator().manual_seed(0)
    face = torch.randint(0, 256, (2, c.face_size, c.face_size), dtype=torch.uint8, generator=g)
    present = torch.ones(2, dtype=torch.bool)
    n, per_minute = int(args.minutes * 60 * c.frame_hz), 60 * c.frame_hz
    marks, start = [], time.perf_counter()
    for t in range(n):
        hop = torch.randn(2, c.hop, generator=g) * 0.1
        due = list(face_frames_due(t, c.frame_hz, c.face_fps))
        streamer.step(hop, None, face if due else None, present if due else None)
        if t % per_minute == 0:
            marks.append(rss_mb())
    elapsed = time.perf_counter() - start
    print(f"{args.minutes:g} min stream, {n} frames, {elapsed / n * 1e3:.2f} ms per frame; "
          f"streaming state {streamer.state_bytes() / 1024:.0f} kB")
    print("resident MB at each minute:", " ".join(f"{m:.1f}" for m in marks))
    print(f"growth after the first minute: {max(marks[1:] or marks) - (marks[1] if len(marks) > 1 else marks[0]):.1f} MB")


if __name__ == "__main__":
    main()
