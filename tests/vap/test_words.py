"""The words + voice-activity MM-VAP: causal word inputs with a recognition delay, the lexical
branch, streaming, training and resuming, recipes, and the errors of a wrong input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from haru_sim.dialogue.model import Dialogue, DialogueMeta, Word
from haru_sim.dialogue.switchboard import words_to_ipus
from haru_sim.errors import ConfigError
from haru_sim.vap.data import ChunkConfig, MMVAPChunks, collate_words, load_window, word_tracks
from haru_sim.vap.evaluate import model_outputs, variant_of
from haru_sim.vap.model import MMVAP, MMVAPConfig, load_model, save_model
from haru_sim.vap.streaming import StreamingMMVAP, stream_offline
from haru_sim.vap.train import CHECKPOINT, FINAL_MODEL, TrainConfig, train
from haru_sim.vap.words import WORD_FEATURES, known_from_frame, word_bucket, word_inputs

RECIPES = Path(__file__).resolve().parents[2] / "assets" / "mmvap" / "recipes"
HZ = 20
TINY = dict(frame_hz=HZ, dim=16, heads=2, conv_layers=1, conv_kernel=3, self_layers=1,
            cross_layers=1, context_seconds=1.0, dropout=0.0, word_buckets=64)
VOCAB = ["yeah", "uh", "um", "so", "i", "think", "you", "know", "right", "[laughter]", "[noise]"]


def random_words(seconds: float, seed: int) -> tuple[list[Word], list[Word]]:
    rng = np.random.default_rng(seed)
    out: tuple[list[Word], list[Word]] = ([], [])
    for spk in range(2):
        t = rng.uniform(0, 1.5)
        while t < seconds - 0.5:
            d = rng.uniform(0.1, 0.5)
            out[spk].append(Word(round(t, 3), round(t + d, 3), str(rng.choice(VOCAB))))
            t += d + rng.exponential(0.8 if spk == 0 else 1.6)
    return out


def words_dialogue(words: tuple[list[Word], list[Word]], seconds: float, i: int = 0) -> Dialogue:
    va = (words_to_ipus(words[0]), words_to_ipus(words[1]))
    return Dialogue(DialogueMeta(id=f"w{i}"), seconds, va, words=words)


def test_a_word_is_known_from_its_end_plus_the_delay():
    # Frame t ends at (t+1)/HZ: a word ending at 1.0 s with 0.3 s delay is known from the
    # frame ending at 1.3 s (t = 25 at 20 Hz), not the one before.
    assert known_from_frame(np.array([1.0]), 0.3, HZ).tolist() == [25]
    assert known_from_frame(np.array([1.01]), 0.3, HZ).tolist() == [26]
    assert known_from_frame(np.array([1.0]), 0.0, HZ).tolist() == [19]
    d = words_dialogue(([Word(0.5, 1.0, "yeah")], [Word(2.0, 2.4, "uh")]), 4.0)
    cfg = ChunkConfig(frame_hz=HZ, use_audio=False, use_face=False, use_words=True,
                      word_delay_s=0.3, word_buckets=64)
    ids, feats = word_inputs(word_tracks(d, cfg), 0, 80, HZ)
    assert feats.shape == (80, 2, WORD_FEATURES)
    assert (ids[:25, 0, 0] == 0).all() and (ids[25:, 0, 0] == word_bucket("yeah", 64)).all()
    assert feats[24, 0, 0] == 0 and feats[25, 0, 0] == 1  # has_word
    assert feats[25, 0, 3] == pytest.approx(0.5)  # the word's duration
    assert feats[25, 0, 1] == pytest.approx(0.3 / 5)  # 0.3 s since it ended
    assert (ids[:, 1, 0] == 0).sum() == known_from_frame(np.array([2.4]), 0.3, HZ)[0]
    # The delay is the model's setting: 0 makes the word known 0.3 s (6 frames) earlier.
    ids0, _ = word_inputs(word_tracks(d, replace(cfg, word_delay_s=0.0)), 0, 80, HZ)
    assert (ids0[:, 0, 0] > 0).argmax() == 19


def test_noise_tokens_are_not_words_and_a_dialogue_without_words_is_an_error():
    d = words_dialogue(([Word(0.2, 0.6, "[noise]"), Word(0.8, 1.0, "[laughter]")],
                        [Word(1.0, 1.5, "so")]), 3.0)
    cfg = ChunkConfig(frame_hz=HZ, use_audio=False, use_face=False, use_words=True,
                      word_buckets=64)
    a, _ = word_tracks(d, cfg)
    assert a.ids.tolist() == [word_bucket("[laughter]", 64)]
    bare = Dialogue(DialogueMeta(id="bare"), 3.0, d.va)
    with pytest.raises(ConfigError, match="'bare' has no words"):
        load_window(bare, 0, 20, cfg)


@pytest.fixture(scope="module")
def words_model() -> MMVAP:
    torch.manual_seed(0)
    m = MMVAP(MMVAPConfig.variant("words_va", **TINY)).eval()
    with torch.no_grad():  # make the lexical branch matter (its init is small next to VA)
        for table in m.word_encoder.embed:
            table.weight.mul_(5.0)
    return m


def test_outputs_up_to_t_ignore_words_not_yet_known(words_model):
    seconds, delay = 20.0, words_model.config.word_delay_s
    words = random_words(seconds, seed=3)
    d = words_dialogue(words, seconds)
    base = model_outputs(words_model, d)["vap_probs"]
    t = 200  # frame 200 ends at 10.05 s: words ending after 9.75 s are not known yet
    cut = (t + 1) / HZ - delay
    changed = tuple([w if w.end <= cut else Word(w.start, w.end, "right") for w in ws]
                    for ws in words)
    changed[0].append(Word(9.8, 9.9, "um"))  # a new word that ends after the cut
    assert changed != words
    # Same voice activity, other words: only the word inputs differ.
    d2 = Dialogue(DialogueMeta(id="w0"), seconds, d.va, words=changed)
    other = model_outputs(words_model, d2)["vap_probs"]
    np.testing.assert_allclose(other[: t + 1], base[: t + 1], atol=1e-6)
    assert np.abs(other[t + 1:] - base[t + 1:]).max() > 1e-4  # and they do matter later
    # A word that ends exactly at the cut is known at t: changing it changes frame t.
    at_cut = tuple(list(ws) for ws in words)
    at_cut[1].append(Word(cut - 0.2, cut, "yeah"))
    d3 = Dialogue(DialogueMeta(id="w0"), seconds, d.va, words=at_cut)
    third = model_outputs(words_model, d3)["vap_probs"]
    np.testing.assert_allclose(third[:t], base[:t], atol=1e-6)
    assert np.abs(third[t] - base[t]).max() > 1e-5


def test_streaming_matches_the_offline_pass_with_words(words_model):
    d = words_dialogue(random_words(6.0, seed=1), 6.0)
    offline = model_outputs(words_model, d)["vap_probs"]
    cfg = ChunkConfig.from_model(words_model.config, chunk_seconds=6.0)
    win = load_window(d, 0, d.n_frames(HZ), cfg)
    outs = stream_offline(StreamingMMVAP(words_model), va=win.va, word_ids=win.word_ids,
                          word_feats=win.word_feats)
    np.testing.assert_allclose(np.stack([o.vap_probs.numpy() for o in outs]), offline,
                               atol=1e-5)
    with pytest.raises(ValueError, match="reads words"):
        StreamingMMVAP(words_model).step(va_frame=torch.zeros(2))


def test_a_va_checkpoint_does_not_load_as_words_and_says_why(tmp_path, words_model):
    path = tmp_path / "m.pt"
    save_model(words_model, path)
    data = torch.load(path, weights_only=True)
    data["config"]["use_words"] = False  # a words model's weights under a VA-only config
    torch.save(data, path)
    with pytest.raises(ConfigError, match=r"m\.pt: the weights do not fit its config: "
                                          r"unexpected tensor 'word_encoder"):
        load_model(path)
    with pytest.raises(ValueError, match="reads words"):
        words_model(va=torch.zeros(1, 10, 2))


def test_recipes_load_and_name_their_variants():
    va = TrainConfig.from_yaml(RECIPES / "swb_va_20hz.yaml")
    words = TrainConfig.from_yaml(RECIPES / "swb_words_va.yaml")
    assert variant_of(va.model_config()) == "va"
    assert variant_of(words.model_config()) == "words_va"
    assert words.model_config().word_delay_s == pytest.approx(0.3)
    # The words recipe and its VA-only twin differ only in the lexical branch.
    assert {k: v for k, v in words.model.items() if not k.startswith("word_")} == va.model
    assert replace(words, variant="va", model=va.model) == va
    assert variant_of(TrainConfig.from_yaml(RECIPES / "swb_va.yaml").model_config()) == "va"
    with pytest.raises(ConfigError, match="augment: false"):
        TrainConfig(variant="words_va", model=TINY, augment=True)


def test_words_training_resumes_to_the_same_weights(tmp_path):
    ds = [words_dialogue(random_words(12.0, seed=s), 12.0, i=s) for s in range(3)]
    cfg = TrainConfig(variant="words_va", model=TINY, chunk_seconds=4.0, batch_size=2, steps=6,
                      checkpoint_every=2, augment=False, progress=False, lr=3e-3,
                      out_dir=str(tmp_path / "a"))
    chunks = MMVAPChunks(ds, cfg.chunk_config())
    extra = collate_words([chunks[0], chunks[1]])
    assert extra["word_ids"].shape[:3] == (2, 80, 2)
    full = load_model(train(cfg, ds))[0]
    part = replace(cfg, out_dir=str(tmp_path / "b"))
    assert train(part, ds, stop_after=4).name == CHECKPOINT
    resumed = train(part, ds)
    assert resumed.name == FINAL_MODEL
    for (k, a), b in zip(full.state_dict().items(), load_model(resumed)[0].state_dict().values(),
                         strict=True):
        assert torch.equal(a, b), k


def test_snapshots_make_a_learning_curve_on_switchboard_files(tmp_path, capsys):
    import gzip
    import json

    from haru_sim.cli import main
    from haru_sim.dialogue.switchboard import load_swb_split
    from haru_sim.vap.evaluate import run_snapshots

    root = tmp_path / "swb"
    root.mkdir()
    with gzip.open(root / "val.jsonl.gz", "wt") as fh:
        for s in range(4):
            words = random_words(40.0, seed=10 + s)
            fh.write(json.dumps({"session": str(1000 + s), "duration": 40.0,
                                 "words": {k: [[w.start, w.end, w.text] for w in ws]
                                           for k, ws in zip("AB", words, strict=True)}}) + "\n")
    calls = list(load_swb_split("val", root))
    cfg = TrainConfig(variant="words_va", model=TINY, chunk_seconds=4.0, batch_size=2, steps=4,
                      checkpoint_every=2, snapshot_every=2, augment=False, progress=False,
                      out_dir=str(tmp_path / "run"))
    train(cfg, calls)
    steps = [s for s, _ in run_snapshots(cfg.out_dir)]
    assert steps == [2, 4]
    out_json = tmp_path / "curve.json"
    assert main(["vap", "curve", "--run", cfg.out_dir, "--swb", str(root), "--json",
                 str(out_json)]) == 0
    printed = capsys.readouterr().out
    assert "| 2 |" in printed and "| 4 |" in printed
    curve = json.loads(out_json.read_text())
    assert [p["step"] for p in curve] == [2, 4]
    assert all(p["loss"]["vap"] > 0 for p in curve)
    # The loss is the true state's NLL: outputs that put all mass on it score 0, uniform log 256.
    from haru_sim.vap.codebook import IGNORE_INDEX, labels_from_va
    from haru_sim.vap.evaluate import outputs_loss

    va = calls[0].va_frames(HZ)
    labels = labels_from_va(va, HZ)
    sure = np.zeros((len(va), 256), np.float32)
    sure[np.arange(len(va)), np.where(labels == IGNORE_INDEX, 0, labels)] = 1.0
    assert outputs_loss([{"vap_probs": sure, "va_probs": va}], calls[:1], HZ)["vap"] < 1e-5
    flat = np.full((len(va), 256), 1 / 256, np.float32)
    assert outputs_loss([{"vap_probs": flat, "va_probs": va}], calls[:1],
                        HZ)["vap"] == pytest.approx(np.log(256), rel=1e-4)
    assert main(["vap", "curve", "--run", str(tmp_path / "nope"), "--swb", str(root)]) != 0
    assert "no such run folder" in capsys.readouterr().err


def test_the_shipped_words_model_loads_and_reads_words():
    path = RECIPES.parent / "swb_words_va" / "model.pt"
    model, extra = load_model(path)
    assert variant_of(model.config) == "words_va" and extra["steps"] == 1200
    assert model.config.word_delay_s == pytest.approx(0.3) and model.config.frame_hz == HZ
    d = words_dialogue(random_words(8.0, seed=5), 8.0)
    out = model_outputs(model, d)["vap_probs"]
    assert out.shape == (d.n_frames(HZ), 256)
    np.testing.assert_allclose(out.sum(axis=1), 1.0, atol=1e-4)
