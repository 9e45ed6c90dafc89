"""The comparison's baselines and bounds: last-speaker, the blanked mediator, the ceiling."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ADDRESS_A, ADDRESS_B, GAZE_A, GAZE_B, GAZE_GROUP
from haru_sim.mediation.scoring import EpisodeTimeline, GroundTruth, Intervention, score_episode
from haru_sim.policies import CeilingPolicy, LastSpeakerPolicy, load_agent, make_policy
from haru_sim.policies.last_speaker import LastSpeakerConfig
from tests.policies.test_policies import DT, obs, run

# --- last speaker ---------------------------------------------------------------------------


def test_last_speaker_follows_the_newest_voice_at_once():
    p = LastSpeakerPolicy()
    a = run(p, [(obs(), 3), (obs(va=(0.9, 0.0)), 2), (obs(), 4), (obs(va=(0.9, 0.9)), 2),
                (obs(va=(0.0, 0.9)), 2), (obs(va=(0.9, 0.9)), 2), (obs(), 2)])
    gaze = list(a[:, 0])
    assert gaze[:3] == [GAZE_GROUP] * 3  # before anyone spoke
    assert gaze[3:9] == [GAZE_A] * 6  # at once (no hangover), and kept through the silence
    assert gaze[9:11] == [GAZE_A] * 2  # both start together: A's run is older -> keep
    assert gaze[11:13] == [GAZE_B] * 2
    assert gaze[13:15] == [GAZE_A] * 2  # A starts again while B talks: the newest voice
    assert gaze[15:] == [GAZE_A] * 2
    assert not a[:, 1].any()  # no interventions by default


def test_last_speaker_ignores_predictions():
    p, q = LastSpeakerPolicy(), LastSpeakerPolicy()
    frames = [(obs(va=(0.9, 0.0)), 5), (obs(), 20)]
    predicted = [(obs(va=(0.9, 0.0), p_future=(0.0, 1.0), p_now=(0.0, 1.0)), 5),
                 (obs(p_future=(0.0, 1.0), p_bc=(0.0, 0.9)), 20)]
    np.testing.assert_array_equal(run(p, frames), run(q, predicted))


def test_last_speaker_documented_silence_rule():
    p = LastSpeakerPolicy(LastSpeakerConfig(silence_threshold_s=1.0))
    a = run(p, [(obs(va=(0.9, 0.0)), 4)] + [(obs(silence=k * DT, share=(0.8, 0.2)), 1)
                                           for k in range(1, 40)])
    prompts = np.flatnonzero(a[:, 1])
    assert len(prompts) == 1 and a[prompts[0], 1] == ADDRESS_B  # once, to the quieter person
    assert prompts[0] == 4 + 19  # silence 1.0 s
    with pytest.raises(ConfigError, match="silence_threshold_s"):
        LastSpeakerConfig(silence_threshold_s=-1.0)


# --- blanked mediator -----------------------------------------------------------------------


def test_blanked_mediator_reads_the_neutral_row():
    preset = load_agent("mmvap_blank")
    assert preset.policy == "mmvap" and preset.params == {"blank_predictions": True}
    full, blank = make_policy("mmvap"), make_policy("mmvap_blank")
    assert blank.config.blank_predictions and not full.config.blank_predictions
    # A speaks, then a silence in which the model predicts B: only the full mediator moves.
    frames = [(obs(va=(0.9, 0.0)), 8), (obs(silence=0.1, p_future=(0.1, 0.9), p_now=(0.1, 0.9)), 6)]
    assert run(full, frames)[-1, 0] == GAZE_B
    assert run(blank, frames)[-1, 0] == GAZE_A
    # Whatever the predictions, the blanked one acts as the full one on neutral predictions.
    neutral = [(obs(va=(0.9, 0.0)), 8), (obs(silence=0.1), 6)]
    np.testing.assert_array_equal(run(make_policy("mmvap_blank"), frames),
                                  run(make_policy("mmvap"), neutral))


def test_blanked_mediator_prompts_although_someone_is_predicted():
    """Blanked, a predicted speaker no longer blocks the silence rule."""
    frames = [(obs(va=(0.9, 0.0), share=(0.6, 0.4)), 8)] + [
        (obs(silence=k * DT, p_now=(0.05, 0.95), p_future=(0.05, 0.95), share=(0.6, 0.4)), 1)
        for k in range(1, 40)]
    assert not run(make_policy("mmvap"), frames)[:, 1].any()
    assert run(make_policy("mmvap_blank"), frames)[:, 1].any()


# --- ceiling --------------------------------------------------------------------------------


def _conversation(rate: float = 20.0) -> np.ndarray:
    """A speaks 0.5-4 s, B 4.5-8 s, a 3 s silence, A 11-15 s (dominant), silence, B 19-22 s."""
    n = int(24 * rate)
    va = np.zeros((n, 2), bool)
    for s, a, b in ((0, 0.5, 4.0), (1, 4.5, 8.0), (0, 11.0, 15.0), (1, 19.0, 22.0)):
        va[int(a * rate):int(b * rate), s] = True
    return va


def _run_ceiling(truth: GroundTruth, **kw) -> tuple[np.ndarray, list[Intervention]]:
    p = CeilingPolicy(make_policy("ceiling", **kw).config)
    p.reset(0)
    gaze, ivs = [], []
    info = {"time": 0.0, "start_s": 0.0, "truth": truth}
    for k in range(truth.n):
        g, iv = p.act(obs(), info)
        if iv:
            ivs.append(Intervention(k * DT, int(iv) - ADDRESS_A))
        gaze.append(g)
        info = {"time": (k + 1) * DT, "recording_time": (k + 1) * DT}
    return np.array(gaze), ivs


def test_ceiling_scores_what_the_scorer_rewards():
    truth = GroundTruth(_conversation(), 20.0)
    assert truth.opportunities  # the test needs some
    gaze, ivs = _run_ceiling(truth)
    # A head that arrives lead_s (9 frames) after the command: the gaze looked at is the one
    # commanded 9 steps before, and every frame someone holds the floor is right.
    looked = np.where(gaze == GAZE_GROUP, -1, gaze)
    looked = np.concatenate([np.full(9, -1), looked[:-9]])
    s = score_episode(EpisodeTimeline(truth.va, looked, ivs, 20.0), truth=truth)
    assert s.gaze_correctness == pytest.approx(1.0)
    # An instant head with lead_s = 0 is right everywhere too.
    g0, _ = _run_ceiling(truth, lead_s=0.0)
    s0 = score_episode(EpisodeTimeline(truth.va, np.where(g0 == GAZE_GROUP, -1, g0), [], 20.0),
                       truth=truth)
    assert s0.gaze_correctness == pytest.approx(1.0)
    assert s.mediation_recall == 1.0 and s.inappropriate_rate == 0.0
    assert len(ivs) == len(truth.opportunities)
    for iv, o in zip(ivs, truth.opportunities, strict=True):
        assert iv.start == pytest.approx(o.start) and iv.addressee == o.addressee
    # Group before the first speech; on A lead_s before A starts (0.5 s).
    assert gaze[0] == GAZE_GROUP and gaze[1] == GAZE_A
    assert (g0[:10] == GAZE_GROUP).all() and g0[10] == GAZE_A
    # Gaze only: no prompt at all.
    assert _run_ceiling(truth, prompt=False)[1] == []


def test_ceiling_reads_ahead_by_lead_s():
    truth = GroundTruth(_conversation(), 20.0)
    g0, _ = _run_ceiling(truth, lead_s=0.0)
    g1, _ = _run_ceiling(truth, lead_s=0.45)
    first_b = lambda g: int(np.flatnonzero(g == GAZE_B)[0])  # noqa: E731
    assert first_b(g0) - first_b(g1) == 9  # 0.45 s earlier at 20 Hz


def test_ceiling_follows_the_recording_time_closed_loop():
    """Held steps (the recording paused for the robot) keep reading the same truth frame."""
    truth = GroundTruth(_conversation(), 20.0)
    p = make_policy("ceiling", lead_s=0.0)
    p.reset(0)
    p.act(obs(), {"time": 0.0, "start_s": 10.0, "truth": truth})
    a = p.act(obs(), {"time": 5.0, "recording_time": 10.0 + 5.0})  # B speaks at 5 s
    b = p.act(obs(), {"time": 9.0, "recording_time": 10.0 + 5.0})  # held: still 5 s
    assert a[0] == b[0] == GAZE_B


def test_ceiling_without_truth_is_a_config_error():
    p = make_policy("ceiling")
    p.reset(0)
    with pytest.raises(ConfigError, match=r"info\['truth'\]"):
        p.act(obs(), {"time": 0.0})
    assert ADDRESS_B == ADDRESS_A + 1  # the addressee encoding the policy relies on


# --- the ceiling in the real environment ----------------------------------------------------

@pytest.fixture(scope="module")
def corpus2(tmp_path_factory) -> dict:
    from haru_sim.dialogue.corpus import Corpus, write_session
    from tests.evaluation.conftest import env_helpers

    helpers = env_helpers()
    root = tmp_path_factory.mktemp("corpus2")
    ids = ["tiny-0", "tiny-1"]
    for i, did in enumerate(ids):
        write_session(helpers.tiny_dialogue(i, did), root / "corpus" / did)
    corpus = Corpus.create(root / "corpus", ids, seed=0, fractions=(1.0, 0.0, 0.0))
    ann = helpers.write_fake_annotations(corpus, root / "annotations")
    return {"root": str(root / "corpus"), "ids": ids,
            "overrides": {"episode_seconds": None, "physics": "kinematic", "motor_rate_hz": 20.0,
                          "annotations": str(ann)}}


@pytest.mark.parametrize("response", ["open_loop", "closed_loop"])
def test_ceiling_bounds_the_baselines_in_the_env(corpus2, response):
    """The env's reset info carries the GroundTruth the ceiling reads (info['truth'])."""
    from haru_sim.evaluation.runner import run_episode
    from haru_sim.evaluation.spec import EpisodeSpec

    def scores(agent: str, did: str) -> dict:
        spec = EpisodeSpec(agent=agent, dialogue_id=did, corpus=corpus2["root"], split="train",
                           env_overrides={**corpus2["overrides"], "response": response})
        return run_episode(spec)["scores"]

    opportunities = 0
    for did in corpus2["ids"]:
        ceiling, reactive = scores("ceiling", did), scores("reactive", did)
        assert ceiling["gaze_correctness"] > reactive["gaze_correctness"]
        assert ceiling["gaze_correctness"] > 0.85
        assert ceiling["inappropriate"] == 0
        if response == "open_loop":  # closed loop the people's answers re-time the silences
            assert ceiling["covered_opportunities"] == ceiling["opportunities"]
        opportunities += ceiling["opportunities"]
    assert opportunities > 0


# --- the closed-loop ceiling on a hand-made episode -----------------------------------------

#: A ends at 3.02 s, inside the 20 Hz frame [3.0, 3.05) it covers less than half of: the frames
#: say the 3 s silence (an opportunity for B, the quieter) starts at 3.0 s, but A still speaks
#: then. B speaks 6-9 s, A 9.5-12 s, a second 3 s silence (for B), B 15-18 s, A 18.5-22 s.
_HAND = ([[0.5, 3.02], [9.5, 12.0], [18.5, 22.0]], [[6.0, 9.0], [15.0, 18.0]])


@pytest.fixture(scope="module")
def hand_made(tmp_path_factory) -> dict:
    import dataclasses

    from haru_sim.dialogue.corpus import Corpus, write_session
    from tests.evaluation.conftest import env_helpers

    helpers = env_helpers()
    root = tmp_path_factory.mktemp("hand_made")
    d = helpers.tiny_dialogue(0, "hand-0")
    d = dataclasses.replace(d, va=tuple(np.array(s, float) for s in _HAND), events=[])
    write_session(d, root / "corpus" / "hand-0")
    corpus = Corpus.create(root / "corpus", ["hand-0"], seed=0, fractions=(1.0, 0.0, 0.0))
    ann = helpers.write_fake_annotations(corpus, root / "annotations")
    return {"root": str(root / "corpus"),
            "overrides": {"episode_seconds": None, "physics": "kinematic",
                          "motor_rate_hz": 20.0, "annotations": str(ann),
                          "response": "closed_loop"}}


class _TruthOnly:
    """The ceiling without the environment's look-ahead: the recording's truth at the mapped
    recording time (what the ceiling did before it had one)."""

    name = "ceiling_truth_only"

    def __init__(self):
        self.policy = make_policy("ceiling")

    def reset(self, seed=None):
        self.policy.reset(seed)

    def act(self, obs, info):
        return self.policy.act(obs, {k: v for k, v in info.items() if k != "lookahead"})


def _hand_run(hand_made, agent: str = "ceiling", policy=None):
    from haru_sim.evaluation.runner import EpisodeRunner
    from haru_sim.evaluation.spec import EpisodeSpec

    spec = EpisodeSpec(agent=agent, dialogue_id="hand-0", corpus=hand_made["root"],
                       split="train", env_overrides=hand_made["overrides"])
    with EpisodeRunner(spec, policy=policy) as runner:
        first = runner.info
        runner.run()
        return runner, first, runner.scores()


def test_closed_loop_ceiling_prompts_only_where_the_judge_will_approve(hand_made):
    runner, first, s = _hand_run(hand_made)
    truth = first["truth"]
    assert [(o.start, o.addressee) for o in truth.opportunities] == [(3.0, 1), (12.0, 1)]
    # Every prompt appropriate, every opportunity covered: the first one a step late (at
    # 3.0 s A still speaks, a barge-in), the second at its start.
    assert s["interventions"] == s["appropriate"] == s["covered_opportunities"] == 2
    assert s["inappropriate"] == 0 and s["opportunities"] == 2 and s["barge_ins"] == 0
    starts = [iv.recording_s for iv in runner.final_info["timeline"].interventions]
    # (after the answer's skip the steps no longer fall on the recording's 50 ms grid)
    assert starts[0] == pytest.approx(3.05) and 12.0 <= starts[1] < 12.0 + DT
    assert s["gaze_correctness"] > 0.9
    # Without the look-ahead the same policy barges in at the frames' silence start.
    _, _, old = _hand_run(hand_made, policy=_TruthOnly())
    assert old["inappropriate"] >= 1 and old["barge_ins"] >= 1
    assert old["covered_opportunities"] < s["covered_opportunities"]
    # It covers at least what the baselines cover (gaze is not compared: each agent's prompts
    # make a different simulated conversation).
    for agent in ("reactive", "last_speaker", "mmvap"):
        other = _hand_run(hand_made, agent)[2]
        assert s["covered_opportunities"] >= other["covered_opportunities"], agent


def test_lookahead_reads_what_the_scorer_will(hand_made):
    """Silent from now on, the look-ahead's conversation is the one the scorer reads; a prompt
    changes it (the answer re-times the recording) and the cache follows."""
    from haru_sim.evaluation.runner import EpisodeRunner
    from haru_sim.evaluation.spec import EpisodeSpec
    from haru_sim.mediation.scoring import APPROPRIATE, INAPPROPRIATE

    spec = EpisodeSpec(agent="reactive", dialogue_id="hand-0", corpus=hand_made["root"],
                       split="train", env_overrides=hand_made["overrides"])
    with EpisodeRunner(spec, policy=_Scripted({61: 2})) as runner:  # B addressed at 3.05 s
        look = runner.info["lookahead"]
        silent = look.truth().va.copy()
        verdicts = {}
        while not runner.done:
            if look.step in (60, 61, 62):
                verdicts[look.step] = look.prompt_verdict(1)
            if look.step == 62:
                after = look.truth().va.copy()
            runner.step()
        final = runner.final_info["timeline"].va
        covered = runner.scores()["covered_opportunities"]
    assert verdicts[60].outcome == INAPPROPRIATE and verdicts[60].reason == "speaking_at_start"
    assert verdicts[61].outcome == APPROPRIATE and verdicts[61].covers
    assert verdicts[61].opportunity == 0 and covered >= 1
    assert verdicts[62] is None  # the robot speaks: a prompt would be ignored
    np.testing.assert_array_equal(after, final)  # exact once nothing more is said
    assert not np.array_equal(silent, final)  # the prompt (and its answer) changed it


def test_lookahead_survives_pickling_detached(hand_made):
    """Infos cross process boundaries (AsyncVectorEnv, SubprocVecEnv pickle them): the look-ahead
    pickles, arrives detached from its episode, and says so when read."""
    import pickle

    from haru_sim.errors import ConfigError
    from haru_sim.evaluation.runner import EpisodeRunner
    from haru_sim.evaluation.spec import EpisodeSpec

    spec = EpisodeSpec(agent="reactive", dialogue_id="hand-0", corpus=hand_made["root"],
                       split="train", env_overrides=hand_made["overrides"])
    with EpisodeRunner(spec, policy=_Scripted({})) as runner:
        info = pickle.loads(pickle.dumps(runner.info))
        assert runner.info["lookahead"].truth() is not None  # the live one still answers
    with pytest.raises(ConfigError, match="pickled"):
        info["lookahead"].truth()
    with pytest.raises(ConfigError, match="detached"):
        info["lookahead"].prompt_verdict(0)


class _Scripted:
    """Looks at A; prompts (contract intervention code) at the given steps."""

    name = "scripted"

    def __init__(self, prompts: dict[int, int]):
        self.prompts = prompts

    def reset(self, seed=None):
        self.k = 0

    def act(self, obs, info):
        iv = self.prompts.get(self.k, 0)
        self.k += 1
        return np.array([0, iv])
