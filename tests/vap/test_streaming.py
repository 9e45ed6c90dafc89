"""Streaming MM-VAP: equal to the offline pass, bounded memory, face timing."""

from __future__ import annotations

import torch

from haru_sim.vap.model import MMVAP, MMVAPConfig, face_available_frame
from haru_sim.vap.probabilities import p_future, p_now, p_silence
from haru_sim.vap.streaming import FrameOutput, StreamingMMVAP, face_frames_due, stream_offline

HOP = 320


def tiny_model(**kw) -> MMVAP:
    base = dict(dim=32, heads=2, conv_layers=2, conv_kernel=3, self_layers=1, cross_layers=1,
                context_seconds=1.0, face_context_seconds=0.4, face_size=16, dropout=0.0,
                use_va=True)
    base.update(kw)
    torch.manual_seed(0)
    return MMVAP(MMVAPConfig(**base)).eval()


def random_dialogue(n_frames: int, seed: int = 0, face_size: int = 16):
    g = torch.Generator().manual_seed(seed)
    n_face = n_frames // 2
    return dict(
        audio=torch.randn(2, n_frames * HOP, generator=g) * 0.1,
        va=(torch.rand(n_frames, 2, generator=g) > 0.5).float(),
        faces=torch.randint(0, 256, (2, n_face, face_size, face_size), generator=g,
                            dtype=torch.uint8),
        face_mask=torch.rand(2, n_face, generator=g) > 0.3,
    )


def offline(model: MMVAP, d: dict):
    with torch.no_grad():
        out = model(audio=d["audio"][None], va=d["va"][None], faces=d["faces"][None],
                    face_mask=d["face_mask"][None])
    return out.va_logits[0].sigmoid(), out.vap_logits[0].softmax(-1)


def test_streaming_equals_offline_over_30_s_with_a_1_s_context():
    model = tiny_model()
    n = 30 * 50
    d = random_dialogue(n)
    va_off, vap_off = offline(model, d)
    streamer = StreamingMMVAP(model)
    outs = stream_offline(streamer, **d)
    va_s = torch.stack([o.va_probs for o in outs])
    vap_s = torch.stack([o.vap_probs for o in outs])
    assert len(outs) == n and outs[-1].frame == n - 1
    assert (va_s - va_off).abs().max() < 1e-4
    assert (vap_s - vap_off).abs().max() < 1e-4
    assert (torch.stack([o.p_now for o in outs]) - p_now(vap_off)).abs().max() < 1e-4
    assert (torch.stack([o.p_future for o in outs]) - p_future(vap_off)).abs().max() < 1e-4
    # memory: the caches never hold more than the context
    lengths = streamer.cache_lengths()
    assert lengths["kv"] == model.config.context_frames
    face_keep = model.config.face_context_frames // 2  # 25 fps faces inside a 50 Hz window
    assert lengths["face"] <= face_keep


def test_caches_stay_bounded_at_every_step_and_reset_restarts():
    model = tiny_model(context_seconds=0.2, face_context_seconds=0.1)
    d = random_dialogue(200, seed=3)
    streamer = StreamingMMVAP(model)
    first = []
    for t in range(200):
        due = list(face_frames_due(t, 50, 25))
        face = d["faces"][:, due[0]] if due else None
        present = d["face_mask"][:, due[0]] if due else None
        out = streamer.step(d["audio"][:, t * HOP:(t + 1) * HOP], d["va"][t], face, present)
        first.append(out.vap_probs)
        sizes = streamer.cache_lengths()
        assert sizes["kv"] <= 10 and sizes["face"] <= 3
    streamer.reset()
    again = stream_offline(streamer, **d)
    assert torch.allclose(torch.stack(first), torch.stack([o.vap_probs for o in again]))


def test_frame_output_shapes_and_normalisation():
    model = tiny_model()
    streamer = StreamingMMVAP(model)
    out = streamer.step(torch.zeros(2, HOP), torch.zeros(2), None)
    assert isinstance(out, FrameOutput)
    assert out.va_probs.shape == (2,) and out.vap_probs.shape == (256,)
    assert torch.isclose(out.vap_probs.sum(), torch.tensor(1.0))
    assert torch.isclose(out.p_now.sum(), torch.tensor(1.0))
    assert torch.isclose(out.p_future.sum(), torch.tensor(1.0))
    assert out.p_silence.shape == () and torch.isclose(out.p_silence, p_silence(out.vap_probs))


def test_va_only_and_audio_only_stream_like_offline():
    for variant in ("va", "audio"):
        torch.manual_seed(1)
        model = MMVAP(MMVAPConfig.variant(variant, dim=16, heads=2, conv_layers=2,
                                          context_seconds=0.5, dropout=0.0)).eval()
        d = random_dialogue(120, seed=2)
        with torch.no_grad():
            off = model(audio=d["audio"][None], va=d["va"][None]).vap_logits[0].softmax(-1)
        outs = stream_offline(StreamingMMVAP(model), audio=d["audio"], va=d["va"])
        assert (torch.stack([o.vap_probs for o in outs]) - off).abs().max() < 1e-4, variant


def test_face_frames_due_matches_availability():
    for hz, fps in ((50, 25), (50, 29.97), (25, 25), (20, 25)):
        avail = face_available_frame(torch.arange(300), hz, fps)
        for t in range(200):
            expected = [k for k in range(300) if int(avail[k]) == t]
            assert list(face_frames_due(t, hz, fps)) == expected


def test_rgb_face_crops_stream_like_offline():
    model = tiny_model()
    d = random_dialogue(80, seed=5)
    g = torch.Generator().manual_seed(5)
    d["faces"] = torch.randint(0, 256, (2, 40, 16, 16, 3), generator=g, dtype=torch.uint8)
    va_off, vap_off = offline(model, d)
    outs = stream_offline(StreamingMMVAP(model), **d)
    assert (torch.stack([o.vap_probs for o in outs]) - vap_off).abs().max() < 1e-4
    # gray crops made with the same luma weights give the same numbers
    gray = (d["faces"].float() / 255) @ torch.tensor([0.299, 0.587, 0.114])
    _, vap_gray = offline(model, {**d, "faces": gray})
    assert torch.allclose(vap_gray, vap_off, atol=1e-5)


def test_missing_audio_streams_like_offline():
    model = tiny_model(use_face=False)
    d = random_dialogue(60, seed=6)
    audio_mask = torch.ones(2, 60, dtype=torch.bool)
    audio_mask[1, 20:45] = False
    with torch.no_grad():
        off = model(audio=d["audio"][None], va=d["va"][None],
                    audio_mask=audio_mask[None]).vap_logits[0].softmax(-1)
    streamer = StreamingMMVAP(model)
    outs = [streamer.step(d["audio"][:, t * HOP:(t + 1) * HOP], d["va"][t],
                          audio_present=audio_mask[:, t]) for t in range(60)]
    assert (torch.stack([o.vap_probs for o in outs]) - off).abs().max() < 1e-4
