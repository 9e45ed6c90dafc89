"""The mediation environment: API checks on every preset, determinism, pickling, scores."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from haru_sim.dialogue.switchboard import swb_root
from haru_sim.env import ENV_ID, HaruMediationEnv, preset_names
from haru_sim.env.config import load_config, read_preset
from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ObsView
from haru_sim.mediation.scoring import ScoringConfig, score_episode

EPISODE_S = 4.0


@pytest.fixture
def make_env(tiny_corpus, tiny_annotations, tiny_model_path):
    def make(preset: str = "default", **kw) -> HaruMediationEnv:
        values = read_preset(preset)
        base = {"corpus": str(tiny_corpus.root), "annotations": str(tiny_annotations),
                "episode_seconds": EPISODE_S}
        if values.get("perception") in ("live",) or kw.get("perception") == "live":
            base["model"] = str(tiny_model_path)
        if str(values.get("corpus", "")).startswith("swb:"):
            base = {"swb_limit": 2, "episode_seconds": EPISODE_S}
        return HaruMediationEnv(preset=preset, **{**base, **kw})
    return make


def _run(env: HaruMediationEnv, seed: int, actions_seed: int = 0):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(actions_seed)
    observations, rewards, info = [obs], [], {}
    truncated = False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated
        observations.append(obs)
        rewards.append(reward)
    return np.array(observations), np.array(rewards), info


@pytest.mark.parametrize("preset", preset_names())
def test_check_env_on_every_preset(preset, make_env):
    if preset == "switchboard" and not (swb_root() / "val.jsonl.gz").is_file():
        pytest.skip("the Switchboard timings are absent")
    env = make_env(preset)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=True)


@pytest.mark.parametrize("kw", [
    {"obs_mode": "dict"}, {"action_mode": "discrete"}, {"action_mode": "joint"},
    {"physics": "kinematic", "motor_rate_hz": 20.0}, {"perception": "oracle"},
    {"perception": "va_only"},
], ids=lambda kw: "-".join(f"{k}={v}" for k, v in kw.items()))
def test_check_env_on_every_mode(kw, make_env):
    env = make_env(**kw)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=True)


def test_va_only_model_mode(make_env, tiny_va_model_path):
    env = make_env(perception="va_only", model=str(tiny_va_model_path))
    check_env(env.unwrapped, skip_render_check=True)


def test_gym_make_and_layout(make_env, tiny_corpus, tiny_annotations):
    env = gym.make(ENV_ID, corpus=str(tiny_corpus.root), annotations=str(tiny_annotations),
                   episode_seconds=EPISODE_S)
    obs, info = env.reset(seed=0)
    assert obs.shape == (31,) and obs.dtype == np.float32
    assert env.action_space == gym.spaces.MultiDiscrete([3, 3])
    assert env.spec.max_episode_steps is None
    d = make_env(obs_mode="dict")
    dobs, _ = d.reset(seed=0)
    assert list(dobs) == ["vap", "interaction", "quality", "robot"]
    assert [v.shape[0] for v in dobs.values()] == [9, 8, 5, 9]
    np.testing.assert_array_equal(np.concatenate(list(dobs.values())), obs)


def test_same_seed_same_episode_and_scores(make_env):
    a = _run(make_env(face_dropout=0.3), seed=7)
    b = _run(make_env(face_dropout=0.3), seed=7)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2]["episode_scores"] == b[2]["episode_scores"]
    c = _run(make_env(face_dropout=0.3), seed=8, actions_seed=1)
    assert not np.array_equal(a[0], c[0])


def test_env_pickles(make_env):
    env = make_env()
    obs, _ = env.reset(seed=3)
    clone = pickle.loads(pickle.dumps(env))
    obs2, _ = clone.reset(seed=3)
    np.testing.assert_array_equal(obs, obs2)
    o1, r1, *_ = env.step(np.array([1, 0]))
    o2, r2, *_ = clone.step(np.array([1, 0]))
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2


def test_unknown_preset_and_parameter_list_valid_ones():
    with pytest.raises(ConfigError, match="valid: .*default.*switchboard"):
        load_config("no_such_preset")
    with pytest.raises(ConfigError, match="valid: .*perception_latency_s"):
        load_config("default", perception_latncy_s=0.1)
    with pytest.raises(ConfigError, match="control period"):
        load_config("default", control_hz=30.0)
    with pytest.raises(ConfigError, match="motor_rate_hz"):
        load_config("default", motor_rate_hz=50.0)
    with pytest.raises(ConfigError, match="3 ms physics steps"):  # 50 ms is not whole 3 ms steps
        load_config("default", physics_timestep_s=0.003)
    with pytest.raises(ConfigError, match="physics_timestep_s"):
        load_config("default", physics_timestep_s=0.0)
    assert load_config("default", physics_timestep_s=0.002).physics_steps_per_control == 25
    assert load_config("default").physics_steps_per_control == 5
    with pytest.raises(ConfigError, match="perception"):
        load_config("default", perception="psychic")
    with pytest.raises(ConfigError, match="scoring option"):
        load_config("default", scoring={"anticipation": 1.0})


def test_last_info_has_the_scorers_scores(make_env):
    env = make_env(intervention_s=0.5)
    obs, rewards, info = _run(env, seed=1)
    assert len(rewards) == int(EPISODE_S * 20)
    timeline = info["timeline"]
    assert len(timeline.gaze) == len(rewards)
    expected = score_episode(timeline, ScoringConfig(intervention_s=0.5)).as_dict()
    assert info["episode_scores"] == expected


def test_reward_terms_and_intervention_accounting(make_env):
    env = make_env()
    env.reset(seed=2)
    env.action_space.seed(0)
    penalties = bonuses = ignored = 0
    truncated = False
    while not truncated:
        _, reward, _, truncated, info = env.step(env.action_space.sample())
        terms = info["reward_terms"]
        assert set(terms) == {"gaze", "appropriate", "inappropriate", "head_motion"}
        assert reward == pytest.approx(sum(terms.values()))
        assert "episode_scores" in info or not truncated
        penalties += round(-terms["inappropriate"])
        bonuses += round(terms["appropriate"])
        ignored += info["intervention_ignored"]
    scores = info["episode_scores"]
    assert penalties == scores["inappropriate"]
    assert bonuses <= scores["appropriate"]
    assert ignored > 0  # random actions ask to speak while the robot speaks


def test_intervention_while_speaking_is_ignored(make_env):
    env = make_env()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([2, 1]))
    assert not info["intervention_ignored"] and info["robot_speaking"]
    _, _, _, _, info = env.step(np.array([2, 2]))
    assert info["intervention_ignored"]


def test_gaze_reaches_the_commanded_person(make_env):
    env = make_env(perception="oracle")
    env.reset(seed=0)
    for _ in range(20):  # 1 s: the robot arrives within 0.6 s
        obs, _, _, _, info = env.step(np.array([1, 0]))
    assert info["looked_at"] == 1
    view = ObsView(obs)
    assert view["gaze_on_B"] == 1.0 and view["gaze_target_B"] == 1.0


@pytest.mark.render
def test_render_returns_a_frame_of_the_requested_size(make_env):
    env = make_env(render_mode="rgb_array", render_width=96, render_height=64)
    env.reset(seed=0)
    env.step(np.array([0, 0]))
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
    env.close()


def test_vectorised_people_poses_match_set_pose(tiny_corpus):
    from haru_sim.env.people import PeopleAnimator
    from haru_sim.robot.scene import HaruScene

    scene = HaruScene()
    anim = PeopleAnimator(scene)
    d = tiny_corpus["tiny-0"]
    anim.prepare(d, 1.0, 40, 0.05)
    tracks = anim.pose_tracks(d, 1.0, 40, 0.05)
    for i in (0, 17, 39):
        for key, tr in zip("AB", tracks, strict=True):
            scene.people[key].set_pose_from_cues(
                yaw_from_partner=tr["yaw_from_partner"][i], pitch_down=tr["pitch_down"][i],
                roll=tr["roll"][i], jaw=tr["jaw"][i])
        np.testing.assert_allclose(anim._pos[i], scene.data.mocap_pos, atol=1e-12)
        np.testing.assert_allclose(anim._quat[i], scene.data.mocap_quat, atol=1e-12)


def test_kinematic_motors_keep_the_gaze_timing():
    from haru_sim.env.physics import MediationPhysics

    arrivals = {}
    for mode, rate in (("mujoco", 100.0), ("kinematic", 100.0), ("kinematic", 20.0)):
        ph = MediationPhysics(mode=mode, motor_rate_hz=rate)
        ph.reset()
        ph.look_at("A")
        for _ in range(20):
            ph.advance(0.05)
        ph.look_at("B")
        step = 0
        while ph.sense()[0] != 1 and step < 30:
            ph.advance(0.05)
            step += 1
        arrivals[(mode, rate)] = step
    assert arrivals[("mujoco", 100.0)] <= 12  # under 0.6 s, as the robot's own tests require
    for v in arrivals.values():
        assert abs(v - arrivals[("mujoco", 100.0)]) <= 1, arrivals


@pytest.mark.parametrize("response", ["open_loop", "closed_loop"])
def test_interaction_statistics_count_the_speech_before_the_window(make_env, response):
    """A window starting 12 s into the dialogue: its statistics continue the recording's
    speech before it (the recording's voice activity, then the perceived rows), so the first
    step's speaking shares are those of the whole conversation so far, not of one step."""
    from haru_sim.env.interaction import InteractionConfig, history_frames, interaction_stats
    from haru_sim.env.task import clip_stats

    env = make_env(response=response, episode_seconds=4.0)
    env.reset(seed=0, options={"dialogue_id": "tiny-0", "start_s": 12.0})
    p = env.task.perception
    past = history_frames(env.episode.dialogue, 12.0, p.frame_hz)
    assert past.shape == (600, 2) and past.any()
    expected = clip_stats(interaction_stats(p.rows[:, :2], InteractionConfig(p.frame_hz),
                                            history=past))
    cut = clip_stats(interaction_stats(p.rows[:, :2], InteractionConfig(p.frame_hz)))
    obs, *_ = env.step(np.array([2, 0]))
    view = ObsView(obs)
    done = env.task._frames_done[1]
    got = [view["speaking_share_A"], view["speaking_share_B"]]
    np.testing.assert_allclose(got, expected[done - 1, :2], rtol=0, atol=1e-7)
    assert not np.allclose(got, cut[done - 1, :2])  # without the history it would differ


def _servo_run(physics, dialogue, targets, dt=0.05):
    """Per step: the gaze ray's direction, whom it is on, the joints."""
    physics.start_episode(dialogue, 0.0, len(targets), dt)
    s = physics.scene
    rays, looked, joints = [], [], []
    for k, target in enumerate(targets):
        sensed = physics.step(k, dt, gaze_target=int(target))
        ray = s.data.site_xpos[s.pupil_site] - s.data.site_xpos[s.gaze_origin_site]
        rays.append(ray / np.linalg.norm(ray))
        looked.append(sensed.looked_at)
        joints.append(physics.joints().copy())
    return np.array(rays), np.array(looked), np.array(joints)


@pytest.mark.parametrize("policy", ["switching", "uniform"])
def test_default_servo_timestep_stays_within_its_tolerance_of_2_ms(tiny_corpus, policy):
    """The default 10 ms physics step against the MJCF's 2 ms reference, same commands and
    people (whose heads jitter every step here): the tolerances ``haru_sim.env.physics``
    states. The gaze ray within 3.6 degrees at every step (the servo's lag differs by a few
    ms during a saccade; 0.05 degrees at rest), and whom the gaze is on the same in at least
    99.5 % of the steps of a policy that switches a few times per 10 s, 98 % of one that
    draws a new target every step."""
    from haru_sim.env.physics import MediationPhysics

    d = tiny_corpus["tiny-1"]
    n = int(d.duration / 0.05)
    rng = np.random.default_rng(3)
    if policy == "uniform":
        targets = rng.integers(0, 3, n)
    else:
        targets = np.repeat(rng.integers(0, 3, n // 40 + 1), 40)[:n]  # a new target every 2 s
    ref = _servo_run(MediationPhysics(timestep=0.002), d, targets)
    new = MediationPhysics()  # the MJCF's 2 ms: the env's default comes from its config
    assert new.scene.timestep == 0.002
    default = load_config("default").physics_timestep_s
    assert default == 0.01
    physics = MediationPhysics(timestep=default)
    got = _servo_run(physics, d, targets)
    angle = np.degrees(np.arccos(np.clip((ref[0] * got[0]).sum(1), -1.0, 1.0)))
    assert angle.max() < 3.6, angle.max()
    agree = (ref[1] == got[1]).mean()
    assert agree >= (0.995 if policy == "switching" else 0.98), agree
    if policy == "switching":  # settled on a target between switches: the same pose
        settled = np.r_[np.diff(targets) == 0, True] & (np.arange(n) % 40 >= 30)
        assert np.median(angle[settled]) < 0.05
    assert not physics.scene.warnings()  # stable: no MuJoCo instability warnings
