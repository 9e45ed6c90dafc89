"""Streaming MM-VAP on one CPU thread: ours (bounded caches) vs. re-running the context window.

Prints, side by side, for the default-size audio+face model at 50 Hz:

* ``stream``: ``StreamingMMVAP.step`` per frame (KV caches, conv and STFT state buffers);
* ``recompute``: what public real-time VAP code does: keep the last ``context`` seconds of raw
  input and re-run the whole offline model over it every frame, keeping the last output.

Figures: per-frame latency (median, 99th percentile), real-time factor (mean compute time per
frame / 20 ms; <= 0.2 is the target), peak resident memory of a process that runs only that
approach, the size of the streaming state, and how far each approach's outputs are from the
offline pass over the whole stream. Then the model's training cost (forward + backward) per
hour of two-speaker audio, one thread. Last, the per-frame time of the tests' tiny model
(under 20 ms: it keeps up with 50 Hz; a timing, so checked here and not in a unit test). Each
approach runs in its own spawned process, so the peak-memory figures do not mix.

    .venv/bin/python benchmarks/bench_vap_streaming.py            # ~1-2 min
    .venv/bin/python benchmarks/bench_vap_streaming.py --quick    # a few seconds
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import resource
import statistics
import time

# --model sets this (children are spawned and inherit the environment).
MODEL_ENV = "HARU_SIM_BENCH_MODEL"


def _setup(threads: int, variant: str = "audio_face"):
    import os

    import torch

    torch.set_num_threads(threads)
    from haru_sim.vap.model import MMVAP, MMVAPConfig, load_model

    torch.manual_seed(0)
    path = os.environ.get(MODEL_ENV)
    if path and variant == "audio_face":
        model, _ = load_model(path)
        return torch, model.eval()
    config = MMVAPConfig.variant(variant)
    if path:  # the other variants at the shipped model's size
        base, _ = load_model(path)
        config = MMVAPConfig.variant(variant, **{
            k: v for k, v in base.config.to_dict().items()
            if k not in ("use_audio", "use_face", "use_va")})
    model = MMVAP(config).eval()
    return torch, model


def run_variant(threads: int, variant: str, seconds: float, queue) -> None:
    """Streaming latency of the audio-only and VA-only variants (no offline comparison)."""
    torch, model = _setup(threads, variant)
    from haru_sim.vap.streaming import StreamingMMVAP

    c = model.config
    n = int(seconds * c.frame_hz)
    audio, _, _ = _inputs(torch, n, c.hop, c.face_size)
    va = (torch.rand(n, 2) > 0.5).float()
    streamer = StreamingMMVAP(model)
    lat = []
    for t in range(n):
        start = time.perf_counter()
        streamer.step(audio[:, t * c.hop:(t + 1) * c.hop], va[t])
        lat.append(time.perf_counter() - start)
    res = _summary(lat[c.frame_hz:], 1 / c.frame_hz)
    res["params"] = model.n_parameters()
    queue.put(res)


def run_tiny(threads: int, frames: int, queue) -> None:
    """Per-frame time of the tests' tiny audio+face model (dim 32, 16 px faces): it must keep
    up with 50 Hz (under 20 ms a frame) even on a shared CPU. A timing, so a benchmark and not a
    unit test."""
    import torch

    from haru_sim.vap.model import MMVAP, MMVAPConfig
    from haru_sim.vap.streaming import StreamingMMVAP

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = MMVAP(MMVAPConfig(dim=32, heads=2, conv_layers=2, conv_kernel=3, self_layers=1,
                              cross_layers=1, context_seconds=1.0, face_context_seconds=0.4,
                              face_size=16, dropout=0.0, use_va=True)).eval()
    streamer = StreamingMMVAP(model)
    hop = torch.zeros(2, model.config.hop)
    face = torch.zeros(2, 16, 16, dtype=torch.uint8)
    start = time.perf_counter()
    for _ in range(frames):
        streamer.step(hop, torch.zeros(2), face)
    queue.put({"ms_per_frame": 1000 * (time.perf_counter() - start) / frames})


def _inputs(torch, n_frames: int, hop: int, face: int = 64):
    g = torch.Generator().manual_seed(0)
    audio = torch.randn(2, n_frames * hop, generator=g) * 0.1
    faces = torch.randint(0, 256, (2, n_frames // 2, face, face), generator=g, dtype=torch.uint8)
    mask = torch.rand(2, n_frames // 2, generator=g) > 0.1
    return audio, faces, mask


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _summary(lat: list[float], frame_s: float) -> dict:
    lat_sorted = sorted(lat)
    p99 = lat_sorted[min(len(lat) - 1, int(round(0.99 * (len(lat) - 1))))]
    return {"median_ms": statistics.median(lat) * 1e3, "p99_ms": p99 * 1e3,
            "rtf": statistics.fmean(lat) / frame_s, "frames": len(lat)}


def _current_rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


def run_stream(threads: int, seconds: float, queue) -> None:
    torch, model = _setup(threads)
    from haru_sim.vap.streaming import StreamingMMVAP, face_frames_due

    c = model.config
    n = int(seconds * c.frame_hz)
    audio, faces, mask = _inputs(torch, n, c.hop, c.face_size)
    rss_base = _rss_mb()
    streamer = StreamingMMVAP(model)
    outputs = torch.empty(n, 256)  # preallocated, so the RSS trace shows the streamer alone
    lat, rss_trace = [], []
    rss_start = _current_rss_mb()
    for t in range(n):
        hop = audio[:, t * c.hop:(t + 1) * c.hop]
        due = list(face_frames_due(t, c.frame_hz, c.face_fps))
        face = faces[:, due[0]] if due else None
        present = mask[:, due[0]] if due else None
        start = time.perf_counter()
        out = streamer.step(hop, None, face, present)
        lat.append(time.perf_counter() - start)
        outputs[t] = out.vap_probs
        if (t + 1) % (n // 4) == 0:
            rss_trace.append(round(_current_rss_mb() - rss_start, 1))
    peak = _rss_mb()  # before the offline reference below, which needs far more memory
    with torch.no_grad():
        offline = model(audio=audio[None], faces=faces[None], face_mask=mask[None])
    max_diff = float((outputs - offline.vap_logits[0].softmax(-1)).abs().max())
    warm = lat[c.frame_hz:]  # the first second warms up allocator and caches
    res = _summary(warm, 1 / c.frame_hz)
    res.update(peak_rss_mb=peak, rss_base_mb=rss_base, max_abs_diff=max_diff,
               rss_growth_mb=rss_trace,
               state_kb=streamer.state_bytes() / 1024, cache_frames=streamer.cache_lengths()["kv"],
               params=model.n_parameters(), context_s=c.context_seconds,
               receptive_field_frames=model.receptive_field_frames())
    queue.put(res)


def run_recompute(threads: int, frames: int, queue) -> None:
    """Re-run the offline model over the last ``context_seconds`` of input at every frame."""
    torch, model = _setup(threads)
    c = model.config
    w = c.context_frames
    n = w + frames
    audio, faces, mask = _inputs(torch, n, c.hop, c.face_size)
    rss_base = _rss_mb()
    lat, last = [], []
    for t in range(w, n):  # the buffer is full: the steady state of a long stream
        start_frame = t + 1 - w  # keep start even so face frames stay on the 25 fps grid
        start_frame -= start_frame % 2
        a = audio[:, start_frame * c.hop:(t + 1) * c.hop]
        f0 = start_frame // 2
        f1 = (t + 1) // 2
        start = time.perf_counter()
        with torch.no_grad():
            out = model(audio=a[None], faces=faces[None, :, f0:f1], face_mask=mask[None, :, f0:f1])
        last.append(out.vap_logits[0, -1].softmax(-1))
        lat.append(time.perf_counter() - start)
    peak = _rss_mb()
    with torch.no_grad():
        offline = model(audio=audio[None], faces=faces[None], face_mask=mask[None])
    max_diff = float((torch.stack(last) - offline.vap_logits[0, w:].softmax(-1)).abs().max())
    res = _summary(lat[2:], 1 / c.frame_hz)
    res.update(peak_rss_mb=peak, rss_base_mb=rss_base, max_abs_diff=max_diff, window_frames=w)
    queue.put(res)


def run_training_cost(threads: int, steps: int, queue) -> None:
    torch, model = _setup(threads)
    from haru_sim.vap.loss import mmvap_loss

    c = model.config
    model.train()
    b, t = 4, 10 * c.frame_hz  # four 10 s chunks
    audio, faces, mask = _inputs(torch, t, c.hop, c.face_size)
    audio = audio.expand(b, -1, -1).contiguous()
    faces = faces.expand(b, -1, -1, -1, -1).contiguous()
    mask = mask.expand(b, -1, -1).contiguous()
    va = (torch.rand(b, t, 2) > 0.5).float()
    labels = torch.randint(0, 256, (b, t))
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    times = []
    for _ in range(steps + 1):
        start = time.perf_counter()
        opt.zero_grad()
        mmvap_loss(model(audio=audio, faces=faces, face_mask=mask), va, labels).total.backward()
        opt.step()
        times.append(time.perf_counter() - start)
    per_step = statistics.median(times[1:])
    audio_hours = b * t / c.frame_hz / 3600
    queue.put({"s_per_step": per_step, "batch": f"{b} x {t / c.frame_hz:.0f} s",
               "s_per_corpus_hour": per_step / audio_hours, "peak_rss_mb": _rss_mb()})


def _in_child(target, *args):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=target, args=(*args, queue))
    proc.start()
    res = queue.get()
    proc.join()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="streamed audio (s)")
    ap.add_argument("--recompute-frames", type=int, default=40)
    ap.add_argument("--train-steps", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="5 s stream, 5 recompute frames")
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--model", help="benchmark this model file (default: an untrained default-size model)")
    args = ap.parse_args()
    if args.model:
        import os

        os.environ[MODEL_ENV] = args.model
    if args.quick:
        args.seconds, args.recompute_frames, args.train_steps = 5.0, 5, 1

    stream = _in_child(run_stream, args.threads, args.seconds)
    recompute = _in_child(run_recompute, args.threads, args.recompute_frames)
    train = _in_child(run_training_cost, args.threads, args.train_steps)
    variants = {v: _in_child(run_variant, args.threads, v, min(args.seconds, 20.0))
                for v in ("audio", "va")}
    tiny = _in_child(run_tiny, args.threads, 50)

    print(f"MM-VAP audio+face, {'model ' + args.model if args.model else 'default size'}: {stream['params']:,} parameters "
          f"({stream['params'] * 4 / 1e6:.1f} MB float32), 50 Hz, context "
          f"{stream['context_s']:.0f} s, receptive field {stream['receptive_field_frames']} "
          f"frames, {args.threads} CPU thread(s)")
    rows = [("per-frame latency, median (ms)", "median_ms", "{:.2f}"),
            ("per-frame latency, p99 (ms)", "p99_ms", "{:.2f}"),
            ("real-time factor at 50 Hz", "rtf", "{:.3f}"),
            ("RSS before the run: torch+model (MB)", "rss_base_mb", "{:.0f}"),
            ("peak RSS of the process (MB)", "peak_rss_mb", "{:.0f}"),
            ("max |p - offline| over the stream", "max_abs_diff", "{:.2e}"),
            ("frames timed", "frames", "{}")]
    print(f"{'':38s} {'streaming (ours)':>18s} {'recompute window':>18s}")
    for label, key, fmt in rows:
        print(f"{label:38s} {fmt.format(stream[key]):>18s} {fmt.format(recompute[key]):>18s}")
    print(f"streaming state: {stream['state_kb']:.0f} kB (ring buffers, conv/STFT state) "
          f"({stream['cache_frames']} frames per layer, constant over any stream length)")
    print(f"streaming RSS growth at 1/4, 1/2, 3/4, 4/4 of the stream (MB): "
          f"{stream['rss_growth_mb']}")
    print(f"recompute sustains at most {1000 / recompute['median_ms']:.1f} Hz; its outputs "
          f"differ from the offline pass because it forgets everything before its "
          f"{recompute['window_frames']}-frame window")
    print(f"training (forward + backward + AdamW, {train['batch']} batch): "
          f"{train['s_per_step']:.2f} s/step = {train['s_per_corpus_hour'] / 60:.1f} min per "
          f"corpus hour per epoch")
    for name, res in variants.items():
        print(f"streaming, {name}-only variant ({res['params']:,} parameters): median "
              f"{res['median_ms']:.2f} ms, p99 {res['p99_ms']:.2f} ms, RTF {res['rtf']:.3f}")
    ok = "keeps up with 50 Hz" if tiny["ms_per_frame"] < 20.0 else "SLOWER than 50 Hz"
    print(f"streaming, the tests' tiny model: {tiny['ms_per_frame']:.2f} ms per frame ({ok})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"stream": stream, "recompute": recompute, "train": train,
                       "variants": variants, "tiny": tiny}, fh, indent=2)


if __name__ == "__main__":
    main()
