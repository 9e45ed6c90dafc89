"""Synthesis speed of the synthetic corpus as a multiple of real time, and windowed reading.

Prints: the timing process alone; audio + voice activity (espeak-ng, F0 shaping, inhalations,
mixing) in one process; the cue tracks (the face representation) separately; rendered 64x64
face crops on the same poses through the old path (the whole scene, one person at a time),
``FaceRenderer`` drawing directly (how many pixels differ from the old) and the face render
table (``haru_sim.robot.face_table``: how far its pixels are from the direct render, and what
building it costs); the whole corpus path (fresh worker processes, session folders written)
and its face streams in two worker processes (from the render table, and drawn directly); and
the time and peak Python-heap memory (tracemalloc) to read a 10-minute window of a 2-hour
session's ``audio.wav``.
Usage: ``python benchmarks/bench_synthesis.py [minutes]``.
"""

from __future__ import annotations

import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import soundfile as sf

from haru_sim.dialogue.corpus import SoundFileAudio
from haru_sim.dialogue.synth import (
    SynthConfig,
    TimingConfig,
    generator,
    sample_timeline,
    synthesize_corpus,
)
from haru_sim.dialogue.synth.cues import face_cues


def _cpu_with_children() -> float:
    """CPU seconds of this process and of its children that have been waited for."""
    import resource

    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main(minutes: float = 3.0) -> None:
    seconds = minutes * 60
    t = time.perf_counter()
    for i in range(20):
        sample_timeline(TimingConfig(), seconds, np.random.default_rng(i))
    dt = (time.perf_counter() - t) / 20
    print(f"timing process only            : {seconds / dt:10.0f}x real time")

    cfg = SynthConfig(dialogue_minutes=minutes)
    generator._synthesize_here(SynthConfig(dialogue_minutes=0.3), 0, "warm")  # library load
    # Time the cue tracks apart by wrapping the generator's call to face_cues.
    spent = [0.0]

    def timed_face_cues(*a, **k):
        t0 = time.perf_counter()
        out = face_cues(*a, **k)
        spent[0] += time.perf_counter() - t0
        return out

    generator.face_cues = timed_face_cues
    t = time.perf_counter()
    generator._synthesize_here(cfg, 1, "bench")
    dt = time.perf_counter() - t
    generator.face_cues = face_cues
    audio_dt = dt - spent[0]
    print(f"audio + voice activity, 1 proc : {seconds / audio_dt:10.1f}x real time ({audio_dt:.2f} s for {minutes:g} min)")
    print(f"cue tracks (faces) separately  : {seconds / spent[0]:10.1f}x real time ({spent[0]:.2f} s)")
    print(f"all of one dialogue, 1 proc    : {seconds / dt:10.1f}x real time")

    # Rendered face crops (the face stream `corpus synth --faces` writes): 2 people x 25 fps.
    # Three paths on the same poses: the old one (the whole scene, one person at a time), the
    # direct FaceRenderer (the same pixels) and the render table (interpolated; built first,
    # into a temporary cache, by two processes as `corpus faces` does on first use).
    import multiprocessing as mp
    import os

    from haru_sim.robot.face_table import FaceTable
    from haru_sim.robot.faces import (
        FaceRenderer,
        _worker_init,
        ensure_face_table,
        render_face_reference,
    )
    from haru_sim.robot.render import SceneRenderer
    from haru_sim.robot.scene import HaruScene

    cache = tempfile.TemporaryDirectory()
    os.environ["HARU_SIM_CACHE"] = cache.name  # the corpus steps below use this table too
    t, c = time.perf_counter(), _cpu_with_children()
    with mp.get_context("spawn").Pool(2, initializer=_worker_init, initargs=(64,)) as pool:
        folder = ensure_face_table(size=64, map_fn=pool.map)
        pool.close()
        pool.join()
    build_dt, build_cpu = time.perf_counter() - t, _cpu_with_children() - c
    table = FaceTable.load(folder)
    nodes = 2 * int(np.prod(table.grid.shape))

    frames = 250
    rng = np.random.default_rng(0)
    renderer = FaceRenderer(size=64)
    tracks = {p: (np.stack([renderer.scene.people[p].partner_yaw + rng.uniform(-0.5, 0.5, frames),
                            rng.uniform(-0.1, 0.1, frames), rng.uniform(-0.05, 0.05, frames)], 1),
                  rng.uniform(0, 1, frames)) for p in "AB"}
    reference = SceneRenderer(HaruScene())
    render_face_reference(reference, "A")
    t, c = time.perf_counter(), time.process_time()
    old = {p: np.stack([render_face_reference(reference, p, yaw=y, pitch=q, roll=r, jaw=j)
                        for (y, q, r), j in zip(*tracks[p], strict=True)]) for p in "AB"}
    old_dt, old_cpu = time.perf_counter() - t, time.process_time() - c
    reference.close()
    renderer.render("A")
    t, c = time.perf_counter(), time.process_time()
    new = renderer.render_pair(tracks)
    new_dt, new_cpu = time.perf_counter() - t, time.process_time() - c
    t, c = time.perf_counter(), time.process_time()
    tabled = renderer.render_pair(tracks, table=table)
    tab_dt, tab_cpu = time.perf_counter() - t, time.process_time() - c
    renderer.close()
    differing = sum(int((old[p] != new[p]).sum()) for p in "AB")
    crops = 2 * frames
    for name, dt, cpu in (("old (whole scene)", old_dt, old_cpu),
                          ("FaceRenderer, direct", new_dt, new_cpu),
                          ("render table", tab_dt, tab_cpu)):
        print(f"face crops 64x64, {name:20s}: {crops / dt:7.0f} crops/s, {crops / dt / 50:6.1f}x "
              f"real time per process ({dt / crops * 1e3:.3f} ms per crop wall, "
              f"{cpu / crops * 1e3:.3f} ms CPU: {2 * crops / cpu / 50:.0f}x on two idle cores; "
              f"2 people at 25 fps)")
    print(f"face crops, direct vs old pixels   : {differing} of {crops * 64 * 64} differ")
    error = np.concatenate([np.abs(tabled[p].astype(int) - new[p]).ravel() for p in "AB"])
    print(f"face crops, table vs direct pixels : mean |difference| {error.mean():.2f} grey levels "
          f"of 255, {100 * (error > 32).mean():.2f} % of pixels off by more than 32, "
          f"max {error.max()}")
    print(f"face render table build (once)     : {build_dt:.1f} s wall, 2 processes, {nodes} "
          f"renders ({build_cpu:.1f} s CPU with the workers' start)")

    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        synthesize_corpus(tmp, 2 * minutes, seed=0, config=cfg, progress=False)
        dt = time.perf_counter() - t
        print(f"corpus, 2 workers, written     : {2 * seconds / dt:10.1f}x real time ({dt:.2f} s for {2 * minutes:g} min)")

        from haru_sim.dialogue.corpus import Corpus
        from haru_sim.robot.faces import render_session_faces

        sessions = [Path(tmp) / s for s in Corpus.open(tmp).sessions]
        for name, exact in (("render table", False), ("drawn directly", True)):
            t, c = time.perf_counter(), _cpu_with_children()
            render_session_faces(sessions, workers=2, exact=exact)
            dt, cpu = time.perf_counter() - t, _cpu_with_children() - c
            # CPU time (this process and its joined workers) does not depend on how busy the
            # machine is: 2 * minutes / CPU is the idle two-core figure.
            print(f"corpus face streams, 2 workers, {name:14s}: {2 * seconds / dt:7.1f}x real time "
                  f"({dt:.2f} s for {2 * minutes:g} min incl. process start and compressed writes; "
                  f"{cpu:.1f} s CPU, so {2 * 2 * seconds / cpu:.0f}x on two idle cores)")

        wav = Path(tmp) / "long.wav"
        block = (0.05 * np.random.default_rng(0).standard_normal((60 * 16000, 2))).astype(np.float32)
        with sf.SoundFile(str(wav), "w", 16000, 2, subtype="PCM_16") as f:
            for _ in range(120):
                f.write(block)
        audio = SoundFileAudio(wav)
        tracemalloc.start()
        t = time.perf_counter()
        x = audio.read(3000.0, 3600.0)
        dt = time.perf_counter() - t
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        print(f"10-min window of a 2-h WAV     : {dt * 1000:8.0f} ms, peak {peak / 2**20:.0f} MiB "
              f"(the window itself is {x.nbytes / 2**20:.0f} MiB; the file {wav.stat().st_size / 2**20:.0f} MiB)")
    cache.cleanup()


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 3.0)
