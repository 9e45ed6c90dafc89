"""MM-VAP data chunks, training (seeded, checkpointed, resumable), evaluation, annotation, CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from haru_sim.cli import main
from haru_sim.dialogue.corpus import Corpus, write_session
from haru_sim.dialogue.model import CueTrack, Dialogue, DialogueMeta, FaceStream, InMemoryAudio
from haru_sim.errors import ConfigError
from haru_sim.vap.codebook import IGNORE_INDEX, labels_from_va
from haru_sim.vap.data import ChunkConfig, MMVAPChunks, collate_chunks, load_window
from haru_sim.vap.evaluate import annotate, evaluate_models, model_outputs
from haru_sim.vap.events import EVENT_NAMES
from haru_sim.vap.model import MMVAP, MMVAPConfig, load_model
from haru_sim.vap.train import CHECKPOINT, FINAL_MODEL, LOG, TrainConfig, train, train_variants

SR = 16000
TINY_YAML = Path(__file__).with_name("mmvap_tiny.yaml")
TINY = dict(dim=16, heads=2, conv_layers=1, conv_kernel=3, self_layers=1, cross_layers=1,
            n_mels=16, context_seconds=1.0, face_context_seconds=0.2, face_size=16,
            face_temporal_layers=1, dropout=0.1)


def make_dialogue(i: int, seconds: float = 30.0, seed: int = 0, crops: bool = False,
                  audio: bool = True) -> Dialogue:
    """Turns of 1-3 s with 0.3-0.8 s gaps (shifts and holds), a short backchannel inside some
    long turns; noise bursts exactly where a speaker is active (a trivially learnable signal);
    mouth-opening cue = voice activity; optional random face crops."""
    rng = np.random.default_rng([seed, i])
    segs: tuple[list, list] = ([], [])
    t, spk = 0.5, 0
    while t < seconds - 1.0:
        d = rng.uniform(1.0, 3.0) if rng.random() < 0.7 else rng.uniform(4.5, 6.0)
        end = min(seconds - 0.2, t + d)
        segs[spk].append([t, end])
        if end - t > 4.0:  # backchannel of the listener in the middle of a long turn
            segs[1 - spk].append([t + 2.0, t + 2.4])
        t = end + rng.uniform(0.3, 0.8)
        if rng.random() < 0.6:
            spk = 1 - spk
    for s in segs:
        s.sort()
    n = int(seconds * SR)
    wave = rng.normal(0, 0.005, (2, n)).astype(np.float32)
    for k in (0, 1):
        for a, b in segs[k]:
            i0, i1 = int(a * SR), int(b * SR)
            wave[k, i0:i1] += rng.normal(0, 0.3, i1 - i0).astype(np.float32)
    d = Dialogue(DialogueMeta(id=f"d{i}"), seconds, (np.array(segs[0]), np.array(segs[1])),
                 audio=InMemoryAudio(wave) if audio else None)
    va25 = d.va_frames(25)
    d.cues = tuple({"mouth_open": CueTrack("mouth_open", 25, va25[:, k:k + 1]),
                    "head_pose": CueTrack("head_pose", 25, np.zeros((len(va25), 3))),
                    "gaze_at_partner": CueTrack("gaze_at_partner", 25, np.ones(len(va25)))}
                   for k in (0, 1))
    if crops:
        nf = int(seconds * 25)
        d.faces = tuple(FaceStream(25.0, rng.integers(0, 256, (nf, 16, 16, 3), dtype=np.uint8),
                                   rng.random(nf) > 0.1) for _ in (0, 1))
    return d


def tiny_config(tmp: Path, **kw) -> TrainConfig:
    base = dict(variant="audio_face", model=TINY, chunk_seconds=4.0, batch_size=4, lr=3e-3,
                warmup_steps=2, steps=20, checkpoint_every=5, out_dir=str(tmp), progress=False)
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def dialogues() -> list[Dialogue]:
    return [make_dialogue(i) for i in range(4)]


# ---- data ------------------------------------------------------------------------------------
def test_chunk_labels_use_the_real_future(dialogues):
    d = dialogues[0]
    ds = MMVAPChunks([d], ChunkConfig(chunk_seconds=4.0, min_chunk_seconds=1.0, use_face=False))
    full = labels_from_va(d.va_frames(50))
    n = 200
    assert [s for _, s in ds.chunks] == list(range(0, 1500, n))  # 7 full chunks + a 2 s tail
    first = ds[0]
    # The chunk's last 2 s are labelled from the frames after the chunk, not IGNORE.
    assert (first["labels"][-100:] != IGNORE_INDEX).all()
    for idx, (_, start) in enumerate(ds.chunks[:-1]):
        item = ds[idx]
        np.testing.assert_array_equal(item["labels"].numpy(), full[start:start + n])
    # The last full chunk [1200, 1400) ends 2 s before the recording: every frame has a label.
    assert (ds[6]["labels"] != IGNORE_INDEX).all()
    # Only where the recording itself ends is the future unknown (the tail, and its padding).
    tail = ds[7]
    assert (tail["labels"] == IGNORE_INDEX).all() and tail["frame_mask"].sum() == 100
    # Audio is the recording's window, on the model's frame grid.
    a = first["audio"]
    assert a.shape == (2, n * 320)
    np.testing.assert_array_equal(ds[1]["audio"].numpy(), d.audio.read(4.0, 8.0))
    assert first["va"].shape == (n, 2) and first["frame_mask"].all()


def test_chunk_order_is_seeded_and_short_tails_are_padded_and_masked(dialogues):
    d = make_dialogue(9, seconds=9.0)
    ds = MMVAPChunks([d, dialogues[1]], ChunkConfig(chunk_seconds=4.0, min_chunk_seconds=0.5,
                                                    use_face=False))
    assert ds.epoch_order(0, 3) == ds.epoch_order(0, 3)
    assert ds.epoch_order(0, 3) != ds.epoch_order(0, 4)
    assert sorted(ds.epoch_order(1, 0)) == list(range(len(ds)))
    tail = ds[2]  # frames 400..450 of a 450-frame recording, padded to 200
    assert ds.chunks[2] == (0, 400)
    assert tail["frame_mask"].sum() == 50 and not tail["frame_mask"][50:].any()
    assert (tail["labels"][50:] == IGNORE_INDEX).all()
    batch, mask = collate_chunks([ds[0], tail])
    assert batch.audio.shape == (2, 2, 200 * 320) and mask.shape == (2, 200)


def test_faces_and_cues_align_with_the_model_grid(dialogues):
    d = make_dialogue(5, seconds=12.0, crops=True)
    cfg = ChunkConfig(chunk_seconds=4.0, face_size=16)
    w = load_window(d, 200, 200, cfg)
    assert w.faces.shape == (2, 100, 16, 16, 3) and w.face_mask.shape == (2, 100)
    np.testing.assert_array_equal(w.faces[0].numpy(), d.faces[0].frames[100:200])
    np.testing.assert_array_equal(w.face_mask[1].numpy(), d.faces[1].present[100:200])
    # A stream at 12.5 fps with 8-px crops: resized, and frame k shows the newest source frame
    # that has ended by the end of output frame k (never one from the future).
    low = FaceStream(12.5, d.faces[0].frames[::2, ::2, ::2], np.ones(150, bool))
    d2 = replace(d, faces=(low, None))
    w2 = load_window(d2, 0, 200, cfg)
    assert w2.faces.shape == (2, 100, 16, 16, 3)
    assert not w2.face_mask[0, 0] and w2.face_mask[0, 1:].all() and not w2.face_mask[1].any()
    # The "features" branch reads the cue tracks (5 columns, zero-padded to face_features).
    cue_cfg = ChunkConfig(chunk_seconds=4.0, face_branch="features", face_features=8)
    w3 = load_window(d, 200, 200, cue_cfg)
    assert w3.faces.shape == (2, 100, 8) and w3.face_mask.all()
    np.testing.assert_array_equal(w3.faces[:, :, 0].numpy().T, d.va_frames(25)[100:200])


def test_va_only_dialogues_work_and_audio_variants_refuse_them(tmp_path):
    d = make_dialogue(7, seconds=10.0, audio=False)  # like Switchboard: timing only
    ds = MMVAPChunks([d], ChunkConfig.from_model(MMVAPConfig.variant("va"), chunk_seconds=4.0))
    item = ds[0]
    assert item["audio"] is None and item["faces"] is None and item["va"].shape == (200, 2)
    with pytest.raises(ConfigError, match="d7"):
        MMVAPChunks([d], ChunkConfig(chunk_seconds=4.0))
    model = load_model(train(tiny_config(tmp_path, variant="va", steps=2), [d]))[0]
    assert model_outputs(model, d)["va_probs"].shape == (500, 2)


# ---- training --------------------------------------------------------------------------------
def _losses(out_dir: Path) -> list[float]:
    return [json.loads(line)["total"] for line in (out_dir / LOG).read_text().splitlines()]


def test_loss_decreases_and_model_is_written(tmp_path, dialogues):
    cfg = tiny_config(tmp_path, steps=30, checkpoint_every=10)
    path = train(cfg, dialogues)
    assert path == tmp_path / FINAL_MODEL and (tmp_path / CHECKPOINT).exists()
    losses = _losses(tmp_path)
    assert len(losses) == 30
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5])
    model, extra = load_model(path)
    # The synthetic-style corpus has cue tracks, no crops: the face branch reads the cues.
    assert model.config.face_branch == "features" and model.config.face_features == 5
    assert extra["train_config"]["steps"] == 30
    assert torch.load(tmp_path / CHECKPOINT, weights_only=True)["step"] == 30


def test_killed_run_resumes_to_the_same_weights(tmp_path, dialogues):
    cfg = tiny_config(tmp_path / "killed")
    assert train(cfg, dialogues, stop_after=10) == tmp_path / "killed" / CHECKPOINT
    assert torch.load(tmp_path / "killed" / CHECKPOINT, weights_only=True)["step"] == 10
    assert not (tmp_path / "killed" / FINAL_MODEL).exists()
    with (tmp_path / "killed" / LOG).open("a") as fh:  # a step logged after the last checkpoint
        fh.write(json.dumps({"step": 11, "total": 0.0}) + "\n")
    resumed = train(cfg, dialogues)
    straight = train(replace(cfg, out_dir=str(tmp_path / "straight")), dialogues)
    a, b = load_model(resumed)[0].state_dict(), load_model(straight)[0].state_dict()
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert _losses(tmp_path / "killed") == _losses(tmp_path / "straight")
    # Rerunning a finished run does nothing; a different recipe in the same folder is refused.
    assert train(cfg, dialogues) == resumed
    with pytest.raises(ConfigError, match="different training run"):
        train(replace(cfg, lr=1e-3), dialogues)


def test_train_config_from_yaml(tmp_path):
    cfg = TrainConfig.from_yaml(TINY_YAML, steps=7, out_dir=str(tmp_path))
    assert cfg.steps == 7 and cfg.model["dim"] == 16 and cfg.chunk_seconds == 4.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("stepz: 3\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        TrainConfig.from_yaml(bad)
    with pytest.raises(ConfigError, match="missing.yaml"):
        TrainConfig.from_yaml(tmp_path / "missing.yaml")
    bad.write_text("steps: abc\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: steps: expected a whole number or null, "
                                          r"got 'abc'"):
        TrainConfig.from_yaml(bad)
    bad.write_text("model: {dim: wide}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: model: dim: expected a whole number"):
        TrainConfig.from_yaml(bad)
    bad.write_text("- 1\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: expected a mapping of training options"):
        TrainConfig.from_yaml(bad)
    with pytest.raises(ConfigError, match="threads must be >= 1"):
        TrainConfig(threads=0)
    with pytest.raises(ConfigError, match="lr must be a finite number > 0"):
        TrainConfig(lr=float("nan"))
    with pytest.raises(ConfigError, match="the command-line options: augment: expected true or "
                                          "false, got 'sometimes'"):
        TrainConfig.from_yaml(TINY_YAML, augment="sometimes")


def test_vap_cli_options_are_checked(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    (tmp_path / "corpus").mkdir()
    assert main(["vap", "train", "--swb", str(tmp_path), "--swb-limit", "0",
                 "--out", str(tmp_path / "r")]) == 2
    assert "--swb-limit must be >= 1, got 0" in capsys.readouterr().err
    assert main(["vap", "eval", "--corpus", str(tmp_path), "--model", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "manifest.json" in err
    corpus = tmp_path / "c"
    Corpus.create(corpus, [], seed=0)
    assert main(["vap", "eval", "--corpus", str(corpus), "--model", str(tmp_path)]) == 2
    assert "needs sessions in both the validation and test splits" in capsys.readouterr().err
    assert main(["vap", "annotate", "--corpus", str(corpus), "--model", str(tmp_path),
                 "--out", str(tmp_path / "a")]) == 2
    assert "a folder, not a model file" in capsys.readouterr().err
    assert main(["vap", "annotate", "--corpus", str(corpus), "--model", str(tmp_path / "file"),
                 "--out", str(tmp_path / "file")]) == 2
    assert "--out" in capsys.readouterr().err


# ---- evaluation and annotation ---------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory, dialogues) -> dict[str, MMVAP]:
    root = tmp_path_factory.mktemp("variants")
    # threads=1 here too: a module fixture is set up before the per-test one-thread fixture.
    cfg = tiny_config(root, steps=8, checkpoint_every=8, threads=1)
    paths = train_variants(cfg, dialogues[:2], variants=("va", "audio_face"))
    assert paths == {v: root / v / FINAL_MODEL for v in ("va", "audio_face")}
    return {v: load_model(p)[0] for v, p in paths.items()}


def test_eval_table_has_rows_per_variant_and_event_columns(trained, dialogues):
    table = evaluate_models(list(trained.values()), [dialogues[2]], [dialogues[3]])
    assert list(table.rows) == ["VA history only", "audio+face"]
    md = table.to_markdown()
    assert "| model | " + " | ".join(EVENT_NAMES) + " |" in md
    assert "Threshold (tuned on validation" in md
    for row in table.rows.values():
        assert {"S/H", "S-pred", "BC-pred"} <= set(row)
        assert all(0.0 <= r.f1_weighted <= 1.0 for r in row.values())


def test_block_outputs_equal_one_pass(trained, dialogues):
    model = trained["audio_face"]
    d = dialogues[2]
    whole = model_outputs(model, d, block_seconds=60.0)
    blocks = model_outputs(model, d, block_seconds=6.0)
    assert model.receptive_field_frames() <= 300
    assert whole["vap_probs"].shape == (d.n_frames(50), 256)
    assert np.abs(whole["vap_probs"] - blocks["vap_probs"]).max() < 1e-5


def test_annotate_writes_one_file_per_dialogue_and_skips_done(tmp_path, trained, dialogues):
    model = trained["audio_face"]
    report = annotate(model, dialogues[2:], tmp_path)
    assert sorted(p.name for p in report.written) == ["d2.npz", "d3.npz"]
    with np.load(tmp_path / "d2.npz") as z:
        n = dialogues[2].n_frames(50)
        for key in ("va_probs", "p_now", "p_future", "p_bc"):
            assert z[key].shape == (n, 2)
        np.testing.assert_allclose(z["p_now"].sum(1), 1.0, atol=1e-5)
    stamp = (tmp_path / "d2.npz").stat().st_mtime_ns
    again = annotate(model, dialogues[1:], tmp_path, include_vap=True)
    assert [p.name for p in again.written] == ["d1.npz"] and len(again.skipped) == 2
    assert (tmp_path / "d2.npz").stat().st_mtime_ns == stamp
    with np.load(tmp_path / "d1.npz") as z:
        assert z["vap_probs"].shape == (dialogues[1].n_frames(50), 256)


# ---- command line ----------------------------------------------------------------------------
def test_cli_train_eval_annotate(tmp_path, dialogues, capsys):
    corpus = tmp_path / "corpus"
    for d in dialogues[:3]:
        write_session(d, corpus / d.id)
    Corpus.create(corpus, [d.id for d in dialogues[:3]], seed=0)
    run = tmp_path / "run"
    assert main(["vap", "train", "--corpus", str(corpus), "--out", str(run), "--config",
                 str(TINY_YAML), "--steps", "3", "--no-progress"]) == 0
    assert (run / FINAL_MODEL).exists()
    capsys.readouterr()
    assert main(["vap", "eval", "--corpus", str(corpus), "--model", str(run / FINAL_MODEL)]) == 0
    out = capsys.readouterr().out
    assert "| audio+face |" in out and "Weighted F1" in out
    ann = tmp_path / "ann"
    assert main(["vap", "annotate", "--corpus", str(corpus), "--model", str(run / FINAL_MODEL),
                 "--out", str(ann)]) == 0
    assert sorted(p.name for p in ann.glob("*.npz")) == ["d0.npz", "d1.npz", "d2.npz"]
    # Bad input: one line naming the path, exit status 2.
    capsys.readouterr()
    assert main(["vap", "eval", "--corpus", str(tmp_path / "nope"), "--model",
                 str(run / FINAL_MODEL)]) == 2
    assert str(tmp_path / "nope") in capsys.readouterr().err
    assert main(["vap", "annotate", "--corpus", str(corpus), "--model", str(tmp_path / "m.pt"),
                 "--out", str(ann)]) == 2
    assert "m.pt" in capsys.readouterr().err


def test_a_checkpoint_from_before_a_new_model_option_resumes(tmp_path, dialogues):
    """A checkpoint written before an MMVAPConfig option existed lacks it in its trajectory: it
    resumes while the option keeps its default, and is refused once the run sets it."""
    cfg = replace(tiny_config(tmp_path, variant="va", steps=4, checkpoint_every=2),
                  augment=False)
    train(cfg, dialogues[:2], stop_after=2)
    ckpt = Path(cfg.out_dir) / CHECKPOINT
    state = torch.load(ckpt, weights_only=True)
    for key in ("use_words", "word_buckets", "word_delay_s"):
        del state["trajectory"]["resolved_model"][key]
    torch.save(state, ckpt)
    assert train(cfg, dialogues[:2]).name == FINAL_MODEL
    other = replace(cfg, out_dir=str(tmp_path / "b"))
    train(other, dialogues[:2], stop_after=2)
    ckpt = Path(other.out_dir) / CHECKPOINT
    state = torch.load(ckpt, weights_only=True)
    del state["trajectory"]["resolved_model"]["word_delay_s"]
    torch.save(state, ckpt)
    changed = replace(other, model={**other.model, "word_delay_s": 0.5})
    with pytest.raises(ConfigError, match="different training run"):
        train(changed, dialogues[:2])
