"""Perception modes: latency as a FIFO, faces and the eye camera, oracle, precomputed files."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.env import HaruMediationEnv
from haru_sim.env.perception import (
    DelayLine,
    Episode,
    OraclePerception,
    add_noise,
    delay_rows,
    va_history_rows,
)
from haru_sim.errors import RecordingError
from haru_sim.mediation.contract import (
    ANNOTATION_KEYS,
    VAP_BLOCK,
    ObsView,
    flat_slice,
    vap_row_block,
)
from haru_sim.mediation.contract import NEUTRAL_VAP_ROW as NEUTRAL_ROW

EPISODE_S = 4.0
VAP = flat_slice("vap")


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """The tiny models' small ops run far faster on one thread of a shared 2-core machine."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def env_factory(tiny_corpus, tiny_annotations, tiny_model_path):
    def make(**kw) -> HaruMediationEnv:
        base = {"corpus": str(tiny_corpus.root), "annotations": str(tiny_annotations),
                "episode_seconds": EPISODE_S, "dialogue_id": "tiny-0"}
        if kw.get("perception") == "live":  # live perception runs open loop only
            base.update(model=str(tiny_model_path), response="open_loop")
        return HaruMediationEnv(**{**base, **kw})
    return make


def _vap_trace(env, actions, seed=0, start_s=2.0):
    obs, _ = env.reset(seed=seed, options={"start_s": start_s})
    out = [obs[VAP]]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs[VAP])
    return np.array(out)


def test_delay_line_is_a_fifo_and_matches_the_shift():
    rows = np.random.default_rng(0).random((30, len(VAP_BLOCK))).astype(np.float32)
    line = DelayLine(4)
    fifo = np.array([line.push(r) for r in rows])
    np.testing.assert_array_equal(fifo, delay_rows(rows, 4))
    np.testing.assert_array_equal(fifo[:4], np.repeat(NEUTRAL_ROW[None], 4, 0))
    np.testing.assert_array_equal(fifo[4:], rows[:-4])


@pytest.mark.parametrize("mode", ["oracle", "precomputed", "live"])
def test_latency_delays_the_vap_block_by_exactly_the_latency(mode, env_factory):
    # 0.1 s = 5 frames at 50 Hz = 2 control steps at 20 Hz.
    actions = [np.array([i // 10 % 2, 0]) for i in range(40)]
    clean = _vap_trace(env_factory(perception=mode), actions)
    late = _vap_trace(env_factory(perception=mode, perception_latency_s=0.1), actions)
    np.testing.assert_allclose(late[2:], clean[:-2], atol=1e-6)
    np.testing.assert_array_equal(late[1], NEUTRAL_ROW)


def test_face_outside_the_view_is_flagged_and_masked_for_the_live_model(env_factory):
    env = env_factory(perception="live")
    env.reset(seed=0, options={"start_s": 2.0})
    for _ in range(20):  # look at A for 1 s: B (75 degrees away) leaves the eye camera's view
        obs, *_ = env.step(np.array([0, 0]))
    assert ObsView(obs)["face_visible_A"] == 1.0 and ObsView(obs)["face_visible_B"] == 0.0
    assert list(env.perception.last_face_present) == [True, False]
    for _ in range(20):
        obs, *_ = env.step(np.array([1, 0]))
    assert ObsView(obs)["face_visible_A"] == 0.0 and ObsView(obs)["face_visible_B"] == 1.0
    assert list(env.perception.last_face_present) == [False, True]


def test_face_dropout_flags_faces_missing(env_factory):
    env = env_factory(perception="oracle", face_dropout=1.0)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([2, 0]))
        assert ObsView(obs)["face_visible_A"] == 0.0 and ObsView(obs)["face_visible_B"] == 0.0


def test_quality_reports_snr_and_latency(env_factory):
    obs, _ = env_factory(perception="oracle", audio_snr_db=6.0,
                         perception_latency_s=0.2).reset(seed=0)
    view = ObsView(obs)
    np.testing.assert_allclose([view["audio_snr_A_db_60"], view["audio_snr_B_db_60"],
                                view["perception_latency_s"]], [0.1, 0.1, 0.2], rtol=1e-6)


def test_oracle_reads_the_true_future():
    from haru_sim.dialogue.model import Dialogue, DialogueMeta

    # A speaks 0-5 s, silence 5-8 s, B speaks 8-10 s; the episode is the window 4-9 s.
    d = Dialogue(DialogueMeta(id="hand"), 12.0, (np.array([[0.0, 5.0]]), np.array([[8.0, 10.0]])))
    p = OraclePerception()
    p.reset(Episode(d, 4.0, 5.0), np.random.default_rng(0))
    va = d.va_frames(50)[200:450]
    np.testing.assert_array_equal(p.rows[:, :2], va)
    np.testing.assert_allclose(p.rows[0, 2:6], [1, 0, 1, 0])  # 4.0 s: A for 1 s more
    np.testing.assert_allclose(p.rows[100, 2:6], 0.5)  # 6.0 s: silent future ... until 8 s
    # 7.4 s: B starts at 8.0 s, inside bins 2-3 (0.6-2 s ahead): the future is B's.
    np.testing.assert_allclose(p.rows[170, 2:6], [0.5, 0.5, 0, 1])
    # The window's last frames see the real future after the window (B still speaking).
    np.testing.assert_allclose(p.rows[-1, 2:4], [0, 1])
    assert set(np.unique(p.rows[:, 6:])) <= {0.0, 1.0}


def test_precomputed_reads_the_annotate_files(tiny_corpus, tmp_path, tiny_model_path):
    from haru_sim.vap.evaluate import annotate
    from haru_sim.vap.model import load_model

    model, _ = load_model(tiny_model_path)
    d = tiny_corpus["tiny-1"]
    annotate(model, [d], tmp_path)
    env = HaruMediationEnv(corpus=str(tiny_corpus.root), split="validation",
                           annotations=str(tmp_path), episode_seconds=EPISODE_S,
                           dialogue_id="tiny-1")
    obs, _ = env.reset(seed=0, options={"start_s": 1.0})
    with np.load(tmp_path / "tiny-1.npz") as z:
        rows = vap_row_block({k: z[k] for k in ANNOTATION_KEYS})
    for k in range(1, 6):
        obs, *_ = env.step(np.array([2, 0]))
        frame = 50 + int(np.floor(k * 0.05 * 50 + 1e-9)) - 1  # start 1.0 s = frame 50
        np.testing.assert_allclose(obs[VAP], rows[frame], atol=1e-6)


def test_missing_annotation_file_names_it(tiny_corpus, tmp_path):
    env = HaruMediationEnv(corpus=str(tiny_corpus.root), annotations=str(tmp_path),
                           episode_seconds=EPISODE_S)
    with pytest.raises(RecordingError, match="annotate"):
        env.reset(seed=0)


def test_va_history_heuristic():
    va = np.zeros((200, 2), np.float32)
    va[:150, 0] = 1
    rows = va_history_rows(va, 50.0)
    np.testing.assert_array_equal(rows[:, :2], va)
    assert rows[149, 2] == pytest.approx(1.0) and rows[149, 4] == pytest.approx(1.0)
    assert rows[0, 3] == 0.0 and np.all(rows[:, VAP_BLOCK.slice("p_bc")] == 0)
    silence = rows[:, VAP_BLOCK.index("p_silence")]
    # (1 - EMA_A)(1 - EMA_B) with tau 0.3 s: ~0 while A speaks, 1 - exp(-1 / 0.3) 1 s after.
    a = np.exp(-1 / 15)  # per frame at 50 Hz
    assert silence[149] == pytest.approx(a**150, rel=1e-4)
    assert silence[199] == pytest.approx(1 - (1 - a**150) * a**50, rel=1e-4)
    assert np.all(np.diff(silence[150:]) > 0)


def test_audio_noise_has_the_requested_snr():
    rng = np.random.default_rng(0)
    audio = np.zeros((2, 32000), np.float32)
    audio[:, :16000] = 0.1 * rng.standard_normal((2, 16000))
    va = np.zeros((100, 2), np.float32)
    va[:50] = 1
    noisy = add_noise(audio, va, 320, 10.0, np.random.default_rng(1))
    noise = noisy - audio
    snr = 10 * np.log10(np.mean(audio[0, :16000] ** 2) / np.mean(noise[0] ** 2))
    assert snr == pytest.approx(10.0, abs=0.3)


@pytest.mark.parametrize("margin", [0.0, 0.2])
def test_fast_sensing_matches_the_robot_gaze_geometry(margin):
    from haru_sim.env.physics import MediationPhysics
    from haru_sim.robot.gaze import face_in_eye_view, looked_at

    ph = MediationPhysics(view_margin=margin)
    ph.reset()
    seen = set()
    for target in ["A", "group", "B", "A", "B"]:
        ph.look_at(target)
        for _ in range(12):
            ph.advance(0.05)
            who, vis = ph.sense()
            ref = looked_at(ph.scene)
            assert who == (-1 if ref is None else "AB".index(ref))
            assert vis == (face_in_eye_view(ph.scene, "A", margin=margin),
                           face_in_eye_view(ph.scene, "B", margin=margin))
            seen.add((who, vis))
    assert len(seen) >= 3


# ---- p_silence in every mode ----------------------------------------------------------------
P_SILENCE = VAP_BLOCK.index("p_silence")


def _hand_dialogue():
    from haru_sim.dialogue.model import Dialogue, DialogueMeta

    # A speaks 0-5 s, silence 5-8 s, B speaks 8-10 s.
    return Dialogue(DialogueMeta(id="hand"), 12.0, (np.array([[0.0, 5.0]]), np.array([[8.0, 10.0]])))


def test_oracle_p_silence_is_one_exactly_when_the_true_future_is_silent():
    p = OraclePerception()
    p.reset(Episode(_hand_dialogue(), 4.0, 5.0), np.random.default_rng(0))
    silence = p.rows[:, P_SILENCE]
    # Frame t (from 4.0 s) looks at frames t+1 .. t+60 (bins of 10, 20, 30 frames, each active
    # when at least half its frames are): A's last frame is 49, B's first 200.
    assert np.all(silence[:45] == 0) and np.all(silence[45:154] == 1) and np.all(silence[154:] == 0)


def test_calibrated_p_silence_at_quality_one_is_the_oracles():
    from haru_sim.env.perception import CalibratedPerception

    cal, oracle = CalibratedPerception("quality_1.0"), OraclePerception()
    cal.reset(Episode(_hand_dialogue(), 4.0, 5.0), np.random.default_rng(0))
    oracle.reset(Episode(_hand_dialogue(), 4.0, 5.0), np.random.default_rng(0))
    np.testing.assert_allclose(cal.rows[:, P_SILENCE], oracle.rows[:, P_SILENCE], atol=1e-5)


def _tiny_va_model():
    import torch

    from haru_sim.vap.model import MMVAP, MMVAPConfig

    torch.manual_seed(0)
    return MMVAP(MMVAPConfig.variant("va", dim=16, heads=2, conv_layers=1, context_seconds=0.5,
                                     dropout=0.0)).eval()


def test_model_modes_give_the_256_state_sum(tiny_corpus, tmp_path):
    import torch

    from haru_sim.env.perception import VAOnlyPerception
    from haru_sim.vap.evaluate import annotate, model_outputs
    from haru_sim.vap.probabilities import silence_state_mask

    model, d = _tiny_va_model(), tiny_corpus["tiny-0"]
    annotate(model, [d], tmp_path, include_vap=True)
    with np.load(tmp_path / "tiny-0.npz") as z:
        vap, written, bins = z["vap_probs"], z["p_silence"], int(z["p_silence_bins"])
    by_hand = np.array([sum(row[k] for k in range(256) if k % 8 == 0 and (k >> 4) % 8 == 0)
                        for row in vap[::50]])  # bits 0-2 of A and of B clear
    assert bins == 3 and written.shape == (len(vap),)
    np.testing.assert_allclose(written[::50], by_hand, atol=1e-5)
    # va_only with a model: the same numbers, read off model_outputs.
    p = VAOnlyPerception(model)
    p.reset(Episode(d, 2.0, EPISODE_S), np.random.default_rng(0))
    probs = torch.from_numpy(model_outputs(model, d)["vap_probs"][100:100 + len(p.rows)])
    want = (probs @ silence_state_mask().to(probs.dtype)).numpy()
    np.testing.assert_allclose(p.rows[:, P_SILENCE], want, atol=1e-5)


def test_live_perception_reports_the_streamed_p_silence(env_factory):
    env = env_factory(perception="live")
    env.reset(seed=0, options={"start_s": 2.0})
    seen = []
    step = env.perception.streamer.step

    def spy(*args, **kw):
        out = step(*args, **kw)
        seen.append(float(out.p_silence))
        return out

    env.perception.streamer.step = spy
    for _ in range(10):
        obs, *_ = env.step(np.array([2, 0]))
    assert ObsView(obs)["p_silence"] == pytest.approx(seen[-1], abs=1e-6)
    assert 0.0 < min(seen) <= max(seen) < 1.0


def test_stale_annotation_file_is_a_config_error_naming_it_and_the_command(tiny_corpus, tmp_path):
    from haru_sim.errors import ConfigError

    for d in tiny_corpus:  # the arrays `vap annotate` wrote before p_silence joined the contract
        t = d.n_frames(50.0)
        np.savez(tmp_path / f"{d.id}.npz", va_probs=np.zeros((t, 2), np.float32),
                 p_now=np.full((t, 2), 0.5, np.float32), p_future=np.full((t, 2), 0.5, np.float32),
                 p_bc=np.zeros((t, 2), np.float32), frame_hz=np.float64(50.0))
    env = HaruMediationEnv(corpus=str(tiny_corpus.root), annotations=str(tmp_path),
                           episode_seconds=EPISODE_S, dialogue_id="tiny-0")
    with pytest.raises(ConfigError, match=r"tiny-0\.npz.*p_silence.*haru-sim vap annotate"):
        env.reset(seed=0)


def test_annotate_rewrites_stale_files_and_keeps_current_ones(tiny_corpus, tmp_path):
    from haru_sim.vap.evaluate import annotate, stale_annotation

    model, d = _tiny_va_model(), tiny_corpus["tiny-0"]
    path = tmp_path / "tiny-0.npz"
    assert stale_annotation(path) == "no such file"
    np.savez(path, va_probs=np.zeros((3, 2), np.float32))
    assert "p_silence" in stale_annotation(path)
    assert annotate(model, [d], tmp_path).written == [path]
    assert stale_annotation(path) is None
    assert annotate(model, [d], tmp_path).skipped == [path]


# ---- closed loop: the oracle reads the simulated future ---------------------------------------
def _closed_loop_oracle(dialogue, prompt_step, n_steps, latency_s=0.0, gap_s=0.5):
    """Drive a ClosedLoopConversation and an oracle as the task does (prompt to A at
    ``prompt_step``, 1 s; response gap exactly ``gap_s``); return (oracle, conversation)."""
    from haru_sim.env.response import ClosedLoopConversation, ResponseConfig

    dt, hz = 0.05, 50.0
    conv = ClosedLoopConversation(dialogue.va, start_s=0.0, recording_end_s=dialogue.duration,
                                  config=ResponseConfig(gap_min_s=gap_s, gap_max_s=gap_s),
                                  rng=np.random.default_rng(0))
    p = OraclePerception(latency_s=latency_s)
    p.reset(Episode(dialogue, 0.0, n_steps * dt), np.random.default_rng(0))
    p.follow(conv)
    for k in range(n_steps):
        if k == prompt_step:
            conv.robot_says(1.0, 0)
        conv.advance((k + 1) * dt)
        p.advance(int(np.floor((k + 1) * dt * hz + 1e-9)), (True, True))
    return p, conv


def test_closed_loop_oracle_sees_the_hold_not_the_recording():
    from haru_sim.dialogue.model import Dialogue, DialogueMeta
    from haru_sim.env.perception import oracle_rows

    # A speaks 0-2 s, B 3.5-5 s, A 7-8 s. The robot prompts A at 2.6 s for 1 s: B's onset at
    # 3.5 s (0.9 s into the prompt) is held until the prompt ends (3.6 s) + the 0.5 s gap, so B
    # speaks 4.1-5.6 s of episode time and A's IPU moves to 7.6-8.6 s.
    d = Dialogue(DialogueMeta(id="hold"), 12.0,
                 (np.array([[0.0, 2.0], [7.0, 8.0]]), np.array([[3.5, 5.0]])))
    p, conv = _closed_loop_oracle(d, prompt_step=52, n_steps=200)
    assert [s.kind for s in conv.spans] == ["play", "hold", "play"]
    np.testing.assert_allclose(conv.sim_segments(1), [[4.1, 5.6]])
    sim_va = conv.va_frames(50.0, 1000)
    recording = oracle_rows(d.va_frames(50.0), 500, 50.0)  # the open-loop (recording) oracle
    simulated = oracle_rows(sim_va, 500, 50.0)
    # Frames completed before the prompt's step saw a robot-free future: the recording's.
    np.testing.assert_allclose(p.rows[:130], recording[:130], atol=1e-6)
    # From the prompt on, the robot does nothing more: the simulated conversation, exactly.
    np.testing.assert_allclose(p.rows[130:500], simulated[130:500], atol=1e-6)
    # At 3.0 s (frame 150) the recording says B starts in 0.5 s (bin 2 active: p_silence 0);
    # the simulated future, held, keeps the next 1.2 s silent (B only 1.1 s on, for 5 frames
    # of bin 2's 30).
    assert recording[150, P_SILENCE] == 0.0 and p.rows[150, P_SILENCE] == 1.0
    # During the hold (3.5-4.1 s) everyone is silent and the oracle knows B resumes at 4.1 s.
    assert np.all(p.rows[175:205, :2] == 0)
    assert p.rows[190, VAP_BLOCK.index("p_now_B")] == 1.0 and p.rows[190, P_SILENCE] == 0.0


def test_closed_loop_oracle_batches_equal_the_frame_by_frame_future(monkeypatch):
    from haru_sim.dialogue.model import Dialogue, DialogueMeta
    from haru_sim.env.perception import oracle_rows

    # A gap of 0.513 s: after the hold, episode and recording frames no longer line up.
    d = Dialogue(DialogueMeta(id="hold"), 12.0,
                 (np.array([[0.0, 2.0], [7.0, 8.0], [8.6, 9.3]]), np.array([[3.5, 5.0]])))
    fast, conv = _closed_loop_oracle(d, prompt_step=52, n_steps=200, gap_s=0.513)
    np.testing.assert_allclose(conv.sim_segments(1), [[4.113, 5.613]])
    simulated = oracle_rows(conv.va_frames(50.0, 1000), 500, 50.0)
    np.testing.assert_allclose(fast.rows[130:500], simulated[130:500], atol=1e-6)
    # The played spans' batches give what the frame-by-frame rollout gives.
    monkeypatch.setattr(OraclePerception, "_played_rows",
                        lambda self, first, stop, offset: self._simulated_rows(first, stop))
    slow, _ = _closed_loop_oracle(d, prompt_step=52, n_steps=200, gap_s=0.513)
    np.testing.assert_array_equal(fast.rows, slow.rows)


def test_closed_loop_oracle_with_latency_is_the_same_rows_shifted():
    from haru_sim.dialogue.model import Dialogue, DialogueMeta

    d = Dialogue(DialogueMeta(id="hold"), 12.0,
                 (np.array([[0.0, 2.0], [7.0, 8.0]]), np.array([[3.5, 5.0]])))
    clean, _ = _closed_loop_oracle(d, prompt_step=52, n_steps=200)
    late, _ = _closed_loop_oracle(d, prompt_step=52, n_steps=200, latency_s=0.1)
    np.testing.assert_array_equal(late.rows[:5], np.repeat(NEUTRAL_ROW[None], 5, 0))
    np.testing.assert_allclose(late.rows[5:500], clean.rows[:495], atol=1e-6)


def test_closed_loop_oracle_without_prompts_equals_open_loop(env_factory):
    actions = [np.array([i // 10 % 2, 0]) for i in range(60)]
    open_loop = _vap_trace(env_factory(perception="oracle", response="open_loop"), actions)
    closed = _vap_trace(env_factory(perception="oracle", response="closed_loop"), actions)
    np.testing.assert_allclose(closed, open_loop, atol=1e-6)


def test_closed_loop_env_runs_the_online_oracle(env_factory):
    env = env_factory(perception="oracle", response="closed_loop")
    env.reset(seed=0, options={"start_s": 2.0})
    assert env.perception.offline is False
    for k in range(60):  # a prompt to A at 1 s
        obs, *_ = env.step(np.array([2, 1 if k == 20 else 0]))
        assert set(np.round(ObsView(obs).block("vap")[2:], 6)) <= {0.0, 1 / 3, 0.5, 2 / 3, 1.0}
    env.close()
    env = env_factory(perception="oracle", response="open_loop")
    env.reset(seed=0)
    assert env.perception.offline is True


# ---- live perception: face dropout at the episode's face frame --------------------------------
def test_live_face_dropout_follows_the_episode_frame_not_the_mapped_one(tiny_corpus,
                                                                       tiny_model_path):
    from haru_sim.env.perception import LivePerception

    p = LivePerception(str(tiny_model_path), face_dropout=0.5)
    p.reset(Episode(tiny_corpus["tiny-0"], 0.0, 4.0), np.random.default_rng(1))
    p.clock = lambda t: (0.0, True)  # closed loop, held at the first frame all episode
    shown = []
    step = p.streamer.step

    def spy(hop, va, face, present):
        if present is not None:
            shown.extend(present.numpy().tolist())
        return step(hop, va, face, present)

    p.streamer.step = spy
    p.advance(200, (True, True))  # 4 s = 100 face frames
    expected = ~p._face_drop[:100]  # every shown frame is recording frame 0, with its face
    assert p._mask[:, 0].all()
    np.testing.assert_array_equal(np.array(shown), expected)
    # The quality block reports the same frames dropped (at episode time).
    for k in (10, 37, 80):
        assert p.face_dropped((k + 1) / 25) == tuple(bool(x) for x in p._face_drop[k])


# ---- va_only: the per-dialogue model outputs are cached ----------------------------------------
def test_va_only_model_runs_once_per_dialogue_across_envs_and_processes(tiny_corpus, tmp_path,
                                                                        monkeypatch):
    import torch

    import haru_sim.vap.evaluate as vap_evaluate
    from haru_sim.env import perception as P
    from haru_sim.vap.model import save_model

    monkeypatch.setenv("HARU_SIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(P, "MODEL_ROWS", P.DialogueRowCache())
    calls = []
    real = vap_evaluate.model_outputs
    monkeypatch.setattr(vap_evaluate, "model_outputs",
                        lambda m, d, **kw: calls.append(d.id) or real(m, d, **kw))
    model_file = tmp_path / "va.pt"
    save_model(_tiny_va_model(), model_file)
    d = tiny_corpus["tiny-0"]

    def episode(start_s, dialogue=d):
        p = P.VAOnlyPerception(str(model_file))  # a new env's perception, as evaluate makes
        p.reset(Episode(dialogue, start_s, EPISODE_S), np.random.default_rng(0))
        return p.rows.copy()

    first = episode(2.0)
    assert calls == ["tiny-0"]
    np.testing.assert_array_equal(episode(2.0), first)  # the second episode: no model run
    episode(6.0)  # another window of the same dialogue
    assert calls == ["tiny-0"]
    episode(2.0, tiny_corpus["tiny-1"])
    assert calls == ["tiny-0", "tiny-1"]
    # A new process (an empty in-process cache) reads the files instead.
    monkeypatch.setattr(P, "MODEL_ROWS", P.DialogueRowCache())
    np.testing.assert_array_equal(episode(2.0), first)
    assert calls == ["tiny-0", "tiny-1"]
    assert len(list((tmp_path / "cache" / "perception").rglob("*.npz"))) == 2
    # Another model file (other weights) is another key; "memory" writes no file.
    with torch.no_grad():
        other = _tiny_va_model()
        next(other.parameters()).add_(1.0)
    save_model(other, model_file)
    monkeypatch.setenv("HARU_SIM_PERCEPTION_CACHE", "memory")
    assert not np.array_equal(episode(2.0), first)
    assert calls == ["tiny-0", "tiny-1", "tiny-0"]
    assert len(list((tmp_path / "cache" / "perception").rglob("*.npz"))) == 2


def test_va_only_cache_never_mixes_model_objects(tiny_corpus):
    import gc

    from haru_sim.env import perception as P

    d = tiny_corpus["tiny-0"]
    rows = []
    for _ in range(2):  # the second model may reuse the first one's id once it is gone
        p = P.VAOnlyPerception(_tiny_va_model())
        p.reset(Episode(d, 2.0, EPISODE_S), np.random.default_rng(0))
        rows.append(p.rows.copy())
        del p
        gc.collect()
    np.testing.assert_array_equal(rows[0], rows[1])  # same seed, same weights, same rows
    assert not any(k[1].startswith("object:") for k in P.MODEL_ROWS.memory)
