"""MM-VAP network and loss: causality, context in frames, speaker symmetry, face masks."""

from __future__ import annotations

import math

import pytest
import torch

from haru_sim.errors import ConfigError
from haru_sim.vap.codebook import IGNORE_INDEX, labels_from_va
from haru_sim.vap.loss import mmvap_loss
from haru_sim.vap.model import (
    MMVAP,
    FaceFusion,
    MMVAPConfig,
    WindowedAttention,
    face_available_frame,
    latest_face_index,
    parameter_megabytes,
    speaker_swap_permutation,
)
from haru_sim.vap.probabilities import semantic_loss

HOP = 320


def tiny_config(**kw) -> MMVAPConfig:
    base = dict(dim=32, heads=2, conv_layers=2, conv_kernel=3, self_layers=1, cross_layers=1,
                ff_mult=2, context_seconds=0.3, face_context_seconds=0.2, face_size=16,
                dropout=0.0, use_va=True)
    base.update(kw)
    return MMVAPConfig(**base)


def tiny_model(seed: int = 0, **kw) -> MMVAP:
    torch.manual_seed(seed)
    return MMVAP(tiny_config(**kw)).eval()


def inputs(n_frames: int = 64, batch: int = 1, seed: int = 0, face_size: int = 16):
    g = torch.Generator().manual_seed(seed)
    n_face = n_frames // 2
    return dict(
        audio=torch.randn(batch, 2, n_frames * HOP, generator=g) * 0.1,
        va=(torch.rand(batch, n_frames, 2, generator=g) > 0.5).float(),
        faces=torch.randint(0, 256, (batch, 2, n_face, face_size, face_size), generator=g,
                            dtype=torch.uint8),
        face_mask=torch.rand(batch, 2, n_face, generator=g) > 0.2,
    )


def run(model: MMVAP, x: dict):
    with torch.no_grad():
        out = model(**x)
    return out.va_logits, out.vap_logits


def perturb_after(x: dict, t: int, seed: int = 1) -> dict:
    """Random new values for every input that lies after model frame t."""
    g = torch.Generator().manual_seed(seed)
    y = {k: v.clone() for k, v in x.items()}
    y["audio"][..., (t + 1) * HOP:] = torch.randn(y["audio"][..., (t + 1) * HOP:].shape,
                                                   generator=g)
    y["va"][:, t + 1:] = 1.0 - y["va"][:, t + 1:]
    k0 = math.floor((t + 1) / 2)  # first face frame not available at t (50 Hz, 25 fps)
    y["faces"][:, :, k0:] = torch.randint(0, 256, y["faces"][:, :, k0:].shape, generator=g,
                                          dtype=torch.uint8)
    y["face_mask"][:, :, k0:] = True
    return y


# ---- configuration ---------------------------------------------------------------------------
def test_context_seconds_become_frames_at_the_model_rate():
    assert MMVAPConfig(context_seconds=2.0).context_frames == 100
    assert MMVAPConfig(context_seconds=2.0, frame_hz=25, sample_rate=16000).context_frames == 50
    model = MMVAP(tiny_config(context_seconds=0.3))
    windows = {m.context_frames for m in model.modules() if isinstance(m, WindowedAttention)}
    assert windows == {15}  # 0.3 s at 50 Hz, not 0 (int(0.3)) and not 0.3
    fusion = next(m for m in model.modules() if isinstance(m, FaceFusion))
    assert fusion.face_context_frames == 10


def test_config_rejects_bad_values():
    with pytest.raises(ConfigError):
        MMVAPConfig(context_seconds=0.001)
    with pytest.raises(ConfigError):
        MMVAPConfig(use_audio=False, use_va=False)
    with pytest.raises(ConfigError):
        MMVAPConfig(dim=30, heads=4)
    with pytest.raises(ConfigError):
        MMVAPConfig.variant("video")
    cfg = MMVAPConfig.variant("va", dim=16, heads=2)
    assert MMVAPConfig.from_dict(cfg.to_dict()) == cfg
    # Every field is type-checked; ranges the arithmetic needs are checked before it runs.
    with pytest.raises(ConfigError, match="dim: expected a whole number, got 'x'"):
        MMVAPConfig.variant("va", dim="x")
    with pytest.raises(ConfigError, match="use_face: expected true or false"):
        MMVAPConfig.from_dict({"use_face": "maybe"})
    with pytest.raises(ConfigError, match="heads must be >= 1, got 0"):
        MMVAPConfig(heads=0)
    with pytest.raises(ConfigError, match="frame_hz must be >= 1"):
        MMVAPConfig(frame_hz=0)
    with pytest.raises(ConfigError, match="context_seconds must be a finite number"):
        MMVAPConfig(context_seconds=math.inf)
    with pytest.raises(ConfigError, match="unknown MM-VAP option.*'dimm'.*valid: .*heads"):
        MMVAPConfig.from_dict({"dimm": 3})


def test_default_model_size_fits_the_shipping_budget():
    model = MMVAP(MMVAPConfig())
    assert 1_000_000 <= model.n_parameters() <= 3_000_000
    assert parameter_megabytes(model) <= 20


# ---- the attention window is a frame count (context-limit bug, docs/references.md) ----------
def test_windowed_attention_reads_exactly_context_frames():
    torch.manual_seed(0)
    attn = WindowedAttention(dim=16, heads=2, context_frames=5).eval()
    x = torch.randn(1, 30, 16)
    y = x.clone()
    y[:, 10] += 5.0
    with torch.no_grad():
        d = (attn(x) - attn(y)).abs().amax(-1)[0]
    assert torch.all(d[:10] == 0)  # causal: earlier frames unaffected
    assert torch.all(d[10:15] > 1e-6)  # frames 10..14 see frame 10 (distance <= 4)
    assert torch.all(d[15:] == 0)  # distance >= 5 is outside a 5-frame window


def test_input_older_than_the_receptive_field_has_no_effect():
    model = tiny_model(context_seconds=0.1)  # 5 frames
    rf = model.receptive_field_frames()
    n = rf + 40
    x = inputs(n)
    t = n - 1
    old = t - rf  # the newest frame outside the receptive field of frame t
    y = {k: v.clone() for k, v in x.items()}
    y["audio"][..., : (old + 1) * HOP] = torch.randn(y["audio"][..., : (old + 1) * HOP].shape)
    y["va"][:, : old + 1] = 1 - y["va"][:, : old + 1]
    k_old = [k for k in range(y["faces"].shape[2]) if face_available_frame(k, 50, 25) <= old]
    y["faces"][:, :, k_old] = 255 - y["faces"][:, :, k_old]
    va_x, vap_x = run(model, x)
    va_y, vap_y = run(model, y)
    assert torch.allclose(va_x[:, t], va_y[:, t], atol=1e-6)
    assert torch.allclose(vap_x[:, t], vap_y[:, t], atol=1e-6)
    assert not torch.allclose(vap_x[:, old + 1], vap_y[:, old + 1], atol=1e-6)


# ---- causality (the whole-chunk attention bug, docs/references.md) --------------------------
@pytest.mark.parametrize("train_mode", [False, True])
def test_output_at_t_ignores_every_input_after_t(train_mode):
    model = tiny_model()
    model.train(train_mode)  # dropout is 0: train mode would expose batch/time statistics
    x = inputs(64, batch=2)
    va_x, vap_x = run(model, x)
    for t in (0, 7, 30, 62):
        y = perturb_after(x, t)
        va_y, vap_y = run(model, y)
        assert torch.allclose(va_x[:, : t + 1], va_y[:, : t + 1], atol=1e-6), t
        assert torch.allclose(vap_x[:, : t + 1], vap_y[:, : t + 1], atol=1e-6), t
        assert not torch.allclose(vap_x[:, t + 1:], vap_y[:, t + 1:], atol=1e-4), t


@pytest.mark.parametrize("modality", ["audio", "va", "faces"])
def test_each_modality_is_causal_on_its_own(modality):
    model = tiny_model()
    x = inputs(48)
    _, base = run(model, x)
    t = 20
    y = {k: v.clone() for k, v in x.items()}
    if modality == "audio":
        y["audio"][..., (t + 1) * HOP:] *= -3.0
    elif modality == "va":
        y["va"][:, t + 1:] = 1 - y["va"][:, t + 1:]
    else:
        k0 = math.floor((t + 1) / 2)
        y["faces"][:, :, k0:] = 255 - y["faces"][:, :, k0:]
        y["face_mask"][:, :, k0:] = True
    _, out = run(model, y)
    assert torch.allclose(base[:, : t + 1], out[:, : t + 1], atol=1e-6)
    assert not torch.allclose(base[:, t + 1:], out[:, t + 1:], atol=1e-5)


# ---- face alignment (the one-face-frame bug, docs/references.md) ----------------------------
def test_face_frame_becomes_available_when_it_has_ended():
    k = torch.arange(100)
    assert torch.equal(face_available_frame(k, 50, 25), 2 * k + 1)
    for hz, fps in ((50, 25), (50, 29.97), (50, 30), (25, 25), (20, 25)):
        t = face_available_frame(k, hz, fps)
        assert torch.all((t + 1) / hz >= (k + 1) / fps - 1e-12)  # ended by the frame's end
        assert torch.all(t / hz < (k + 1) / fps)  # and not usable one frame earlier


def test_latest_face_index_gives_one_face_per_model_frame_over_the_clip():
    idx = latest_face_index(n_frames=100, n_face=50, frame_hz=50, face_fps=25)
    assert idx.shape == (100,)
    assert idx[0] == -1 and idx[1] == 0 and idx[2] == 0 and idx[3] == 1
    assert idx[-1] == 49
    assert set(idx[idx >= 0].tolist()) == set(range(50))  # every face frame is used
    assert torch.all(idx[1:] >= idx[:-1])


def test_every_face_frame_influences_the_output_from_its_availability_on():
    model = tiny_model(face_context_seconds=0.1)
    x = inputs(40)
    x["face_mask"][:] = True
    _, base = run(model, x)
    for k in range(x["faces"].shape[2]):
        y = {kk: v.clone() for kk, v in x.items()}
        y["faces"][:, 0, k] = 255 - y["faces"][:, 0, k]
        _, out = run(model, y)
        diff = (out - base).abs().amax(-1)[0]
        first = int(face_available_frame(k, 50, 25))
        assert torch.all(diff[:first] == 0), k
        assert diff[first] > 1e-6, k


# ---- missing faces ---------------------------------------------------------------------------
def test_masked_face_frames_are_never_read():
    model = tiny_model()
    x = inputs(40)
    x["face_mask"][:, 0, 3:9] = False
    x["face_mask"][:, 1, :] = False
    _, base = run(model, x)
    y = {k: v.clone() for k, v in x.items()}
    y["faces"][:, 0, 3:9] = torch.randint(0, 256, y["faces"][:, 0, 3:9].shape, dtype=torch.uint8)
    y["faces"][:, 1] = 0
    _, out = run(model, y)
    assert torch.equal(base, out)
    # float crops: NaN pixels under the mask do not leak either
    z = {k: v.clone() for k, v in x.items()}
    z["faces"] = z["faces"].float() / 255
    z["faces"][:, 1] = float("nan")
    _, out_nan = run(model, z)
    assert torch.isfinite(out_nan).all()


def test_all_faces_missing_falls_back_to_the_no_face_token():
    model = tiny_model()
    x = inputs(40)
    x["face_mask"][:] = False
    _, masked = run(model, x)
    _, no_faces = run(model, {"audio": x["audio"], "va": x["va"]})
    assert torch.isfinite(masked).all()
    assert torch.allclose(masked, no_faces, atol=1e-6)


def test_face_feature_branch():
    model = tiny_model(face_branch="features", face_features=6)
    x = inputs(30)
    x["faces"] = torch.randn(1, 2, 15, 6)
    va, vap = run(model, x)
    assert va.shape == (1, 30, 2) and vap.shape == (1, 30, 256)


def test_audio_mask_replaces_audio():
    model = tiny_model(use_face=False)
    x = inputs(30)
    del x["faces"], x["face_mask"]
    x["audio_mask"] = torch.ones(1, 2, 30, dtype=torch.bool)
    x["audio_mask"][:, 1] = False
    _, base = run(model, x)
    x["audio"][:, 1] = torch.randn_like(x["audio"][:, 1])
    _, out = run(model, x)
    assert torch.allclose(base, out, atol=1e-6)


# ---- speaker symmetry ------------------------------------------------------------------------
def test_swap_permutation_exchanges_a_and_b_bits():
    perm = speaker_swap_permutation()
    assert perm[1] == 16 and perm[16] == 1  # A bin 0 <-> B bin 0
    assert perm[2] == 32  # A bin 1 -> B bin 1
    assert perm[0] == 0 and perm[255] == 255 and perm[17] == 17
    assert torch.equal(perm[perm], torch.arange(256))


def test_swapping_speakers_swaps_the_outputs():
    model = tiny_model()
    x = inputs(50, batch=2)
    va, vap = run(model, x)
    swapped = {"audio": x["audio"].flip(1), "va": x["va"].flip(-1),
               "faces": x["faces"].flip(1), "face_mask": x["face_mask"].flip(1)}
    va_s, vap_s = run(model, swapped)
    assert torch.allclose(va_s, va.flip(-1), atol=1e-5)
    assert torch.allclose(vap_s, vap[..., speaker_swap_permutation()], atol=1e-5)


# ---- variants --------------------------------------------------------------------------------
def test_va_only_and_audio_only_variants():
    va_model = MMVAP(MMVAPConfig.variant("va", dim=16, heads=2, conv_layers=2)).eval()
    assert va_model.audio_encoder is None and va_model.face_encoder is None
    x = inputs(30)
    with torch.no_grad():
        out = va_model(va=x["va"])
    assert out.vap_logits.shape == (1, 30, 256)
    audio_model = MMVAP(MMVAPConfig.variant("audio", dim=16, heads=2, conv_layers=2)).eval()
    assert audio_model.face_encoder is None and audio_model.va_encoder is None
    with torch.no_grad():
        out = audio_model(audio=x["audio"])
    assert out.va_logits.shape == (1, 30, 2)
    with pytest.raises(ValueError):
        va_model(audio=x["audio"])


def test_audio_and_va_lengths_must_agree():
    model = tiny_model()
    x = inputs(30)
    x["va"] = x["va"][:, :20]
    with pytest.raises(ValueError):
        model(**x)


def test_wrong_layouts_are_named():
    model = tiny_model()
    x = inputs(30)
    with pytest.raises(ValueError, match="audio must be"):
        model(**{**x, "audio": x["audio"][:, 0]})
    with pytest.raises(ValueError, match="faces must be"):
        model(**{**x, "faces": x["faces"][:, :, :, 0]})
    with pytest.raises(ValueError, match="face_mask must be"):
        model(**{**x, "face_mask": x["face_mask"][:, :, :3]})


# ---- loss ------------------------------------------------------------------------------------
def test_loss_terms_and_gradients():
    model = tiny_model()
    model.train()
    x = inputs(150, batch=2)
    x["audio_mask"] = torch.ones(2, 2, 150, dtype=torch.bool)
    x["audio_mask"][1, 0, 50:] = False  # so the "no audio" vector is in the graph too
    out = model(**x)
    labels = torch.from_numpy(labels_from_va(x["va"]))
    terms = mmvap_loss(out, x["va"], labels, mu=0.7)
    ce_valid = torch.nn.functional.cross_entropy(
        out.vap_logits[labels != IGNORE_INDEX], labels[labels != IGNORE_INDEX])
    assert torch.allclose(terms.vap, ce_valid.detach())
    sem = semantic_loss(out.vap_logits, labels)
    expected = terms.va + terms.vap + 0.7 * sem.detach()
    assert torch.allclose(terms.total.detach(), expected, atol=1e-6)
    terms.total.backward()
    no_grad = [n for n, p in model.named_parameters() if p.grad is None or not p.grad.any()]
    assert no_grad == []
    # labels default to those of va itself
    terms2 = mmvap_loss(model(**x), x["va"], None, mu=0.7)
    assert torch.isfinite(terms2.total)


def test_loss_ignores_frames_without_a_known_future():
    model = tiny_model()
    x = inputs(120)
    out = model(**x)
    labels = torch.from_numpy(labels_from_va(x["va"]))
    invalid = labels == IGNORE_INDEX
    assert invalid[0, -100:].all() and not invalid[0, :20].any()  # last 2 s have no label
    base = mmvap_loss(out, x["va"], labels).vap
    out.vap_logits.data[invalid] += torch.randn_like(out.vap_logits.data[invalid]) * 10
    assert torch.allclose(mmvap_loss(out, x["va"], labels).vap, base)


def test_blockwise_offline_pass_on_long_inputs_gives_the_same_numbers():
    model = tiny_model(context_seconds=0.1, face_context_seconds=0.1)
    x = inputs(90)
    _, whole = run(model, x)
    for m in model.modules():
        if hasattr(m, "query_block"):
            m.query_block = 8  # forces the blocked path (T > 2 * block)
    model.face_chunk = 7
    _, blocked = run(model, x)
    assert torch.allclose(whole, blocked, atol=1e-5)


def test_a_few_training_steps_reduce_the_loss():
    # Audio carries the answer: speaker s is active exactly where its channel is loud.
    torch.manual_seed(0)
    model = MMVAP(tiny_config(use_va=False, use_face=False, context_seconds=0.5))
    g = torch.Generator().manual_seed(0)
    va = (torch.rand(4, 30, 2, generator=g) > 0.5).float().repeat_interleave(5, dim=1)
    audio = torch.randn(4, 2, 150 * HOP, generator=g) * 0.01
    audio = audio * (1 + 30 * va.transpose(1, 2).repeat_interleave(HOP, dim=-1))
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(30):
        opt.zero_grad()
        terms = mmvap_loss(model(audio=audio), va)
        terms.total.backward()
        opt.step()
        losses.append(float(terms.va))
    assert losses[-1] < 0.5 * losses[0]


def test_a_25_hz_model_like_the_mm_vap_paper():
    cfg = tiny_config(frame_hz=25)
    assert cfg.hop == 640 and cfg.fft_size == 1024 and cfg.context_frames == 8
    model = MMVAP(cfg).eval()
    x = inputs(40)  # 40 frames at 50 Hz of audio = 20 frames at 25 Hz
    x["audio"] = x["audio"][..., : 20 * 640]
    x["va"] = x["va"][:, :20]
    x["faces"] = x["faces"][:, :, :20]
    x["face_mask"] = x["face_mask"][:, :, :20]
    va, vap = run(model, x)
    assert va.shape == (1, 20, 2) and vap.shape == (1, 20, 256)
    assert torch.equal(face_available_frame(torch.arange(5), 25, 25), torch.arange(5))


def test_save_and_load_round_trip(tmp_path):
    from haru_sim.vap.model import load_model, save_model

    model = tiny_model()
    save_model(model, tmp_path / "m.pt", extra={"seed": 3})
    loaded, extra = load_model(tmp_path / "m.pt")
    assert extra == {"seed": 3} and loaded.config == model.config
    x = inputs(30)
    assert torch.equal(run(model, x)[1], run(loaded, x)[1])
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError):
        load_model(tmp_path / "bad.pt")
    torch.save({"weights": 1}, tmp_path / "other.pt")
    with pytest.raises(ConfigError, match="not an MM-VAP checkpoint"):
        load_model(tmp_path / "other.pt")


def test_wrong_weights_name_the_file_and_the_first_mismatched_key(tmp_path):
    from haru_sim.vap.model import load_model, save_model

    save_model(tiny_model(), tmp_path / "m.pt")
    data = torch.load(tmp_path / "m.pt", weights_only=True)
    bigger = MMVAP(MMVAPConfig(**{**data["config"], "dim": 2 * data["config"]["dim"]}))
    key = next(iter(bigger.state_dict()))
    torch.save({**data, "state_dict": bigger.state_dict()}, tmp_path / "wrong.pt")
    with pytest.raises(ConfigError, match=rf"wrong\.pt: the weights do not fit its config: "
                                          rf"'{key}' is \("):
        load_model(tmp_path / "wrong.pt")
    state = dict(data["state_dict"])
    del state["va_head.weight"]
    torch.save({**data, "state_dict": state}, tmp_path / "missing.pt")
    with pytest.raises(ConfigError, match=r"missing\.pt: .*'va_head\.weight' is missing"):
        load_model(tmp_path / "missing.pt")
    torch.save({**data, "state_dict": {**data["state_dict"], "extra.w": torch.zeros(1)}},
               tmp_path / "extra.pt")
    with pytest.raises(ConfigError, match=r"extra\.pt: .*unexpected tensor 'extra\.w'"):
        load_model(tmp_path / "extra.pt")
    torch.save({**data, "config": {**data["config"], "dim": "wide"}}, tmp_path / "cfg.pt")
    with pytest.raises(ConfigError, match=r"cfg\.pt: config: dim: expected a whole number, "
                                          r"got 'wide'"):
        load_model(tmp_path / "cfg.pt")
