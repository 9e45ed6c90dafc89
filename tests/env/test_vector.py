"""The vectorised environment (haru_sim.env.vector): N episodes at once give what N single
environments give with the same seeds, open and closed loop; Gymnasium's vector API and both
autoreset modes; the batched kinematic motors against MuJoCo's kinematics and the servos."""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import haru_sim.env  # noqa: F401  (registers the env)
from haru_sim.env import HaruMediationEnv, kinematic_kernel
from haru_sim.env.physics import BatchedKinematicRobot, MediationPhysics
from haru_sim.env.vector import MediationVectorEnv
from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ENV_ID, OBS_BLOCKS, REWARD_TERMS, flat_index

N = 3
EPISODE_S = 6.0  # 120 steps: 400 steps cover three episodes and an autoreset in each env


def _kw(corpus, annotations, **over):
    return {"corpus": str(corpus.root), "annotations": str(annotations),
            "episode_seconds": EPISODE_S, "physics": "kinematic", **over}


def _actions(mode: str, rng: np.random.Generator, gaze: np.ndarray) -> np.ndarray:
    """Gaze changes and interventions (4 % of steps) for N envs, in ``mode``'s encoding."""
    change = rng.random(N) < 0.1
    gaze[:] = np.where(change, rng.integers(0, 3, N), gaze)
    iv = np.where(rng.random(N) < 0.04, rng.integers(1, 3, N), 0)
    if mode == "multidiscrete":
        return np.stack([gaze, iv], 1)
    if mode == "discrete":
        return gaze * 3 + iv
    a = rng.uniform(-1, 1, (N, 9)).astype(np.float32)
    a[:, 7] = np.where(iv > 0, 1.0, -1.0)
    a[:, 8] = np.where(iv == 1, -0.5, 0.5)
    return a


def _row(obs, i: int) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([obs[k][i] for k in OBS_BLOCKS])
    return np.asarray(obs[i])


def _flat(obs) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([np.asarray(obs[k]).reshape(-1) for k in OBS_BLOCKS])
    return np.asarray(obs)


def _assert_scores_equal(single: dict, vector: dict, i: int) -> None:
    """The single env's ``episode_scores`` against env ``i`` of the vector infos (Gymnasium
    batches a score that is None as NaN next to float ones)."""
    for key, want in single.items():
        got = vector[key][i]
        assert vector[f"_{key}"][i], key
        if want is None:
            assert got is None or (isinstance(got, float) and math.isnan(got)), key
        elif isinstance(want, float):
            assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(want, abs=1e-9), \
                key
        else:
            assert got == want, key


def _compare(venv, singles, seed: int, steps: int, mode: str) -> int:
    """Step both with the same actions; returns how many episodes ended (scores compared)."""
    obs, infos = venv.reset(seed=seed)
    for i, env in enumerate(singles):
        single_obs, info = env.reset(seed=seed + i)
        np.testing.assert_array_equal(_flat(single_obs), _row(obs, i))
        assert infos["dialogue_id"][i] == info["dialogue_id"]
        assert infos["start_s"][i] == info["start_s"]
    rng = np.random.default_rng(seed)
    gaze = np.full(N, 2)
    ended, scored = np.zeros(N, bool), 0
    for _ in range(steps):
        actions = _actions(mode, rng, gaze)
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        for i, env in enumerate(singles):
            if ended[i]:  # next-step autoreset: this step reset env i
                single_obs, _ = env.reset()
                reward, term, trunc = 0.0, False, False
            else:
                single_obs, reward, term, trunc, info = env.step(actions[i])
                assert infos["looked_at"][i] == info["looked_at"]
                assert infos["intervention_ignored"][i] == info["intervention_ignored"]
                assert infos["recording_time"][i] == pytest.approx(info["recording_time"],
                                                                   abs=1e-12)
                for t in REWARD_TERMS:
                    assert infos["reward_terms"][t][i] == pytest.approx(
                        info["reward_terms"][t], abs=1e-12)
            np.testing.assert_allclose(_row(obs, i), _flat(single_obs), rtol=0, atol=1e-6)
            assert rewards[i] == pytest.approx(reward, abs=1e-9)
            assert (terminated[i], truncated[i]) == (term, trunc)
            if trunc:
                _assert_scores_equal(info["episode_scores"], infos["episode_scores"], i)
                assert infos["timeline"][i].va.shape == info["timeline"].va.shape
                scored += 1
            ended[i] = trunc
    return scored


@pytest.mark.parametrize("response", ["open_loop", "closed_loop"])
@pytest.mark.parametrize("extra", [{}, {"obs_mode": "dict", "action_mode": "discrete",
                                        "intervention_s": 0.5},
                                   {"action_mode": "joint", "perception": "oracle",
                                    "face_dropout": 0.3, "perception_latency_s": 0.1},
                                   {"reward_gaze_shift": 0.5, "reward_gaze_baseline": 1.0,
                                    "reward_false_shift": -0.5}],
                         ids=["default", "dict-discrete", "joint-oracle-degraded", "shift-reward"])
def test_trajectories_equal_single_envs(tiny_corpus, tiny_annotations, response, extra):
    kw = _kw(tiny_corpus, tiny_annotations, response=response, **extra)
    venv = MediationVectorEnv(N, **kw)
    singles = [HaruMediationEnv(**kw) for _ in range(N)]
    scored = _compare(venv, singles, seed=10, steps=400, mode=venv.config.action_mode)
    assert scored == 3 * N


def test_make_vec_api_and_same_step_autoreset(tiny_corpus, tiny_annotations):
    kw = _kw(tiny_corpus, tiny_annotations)
    envs = gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point", **kw)
    venv = envs.unwrapped
    assert isinstance(venv, MediationVectorEnv) and envs.num_envs == N
    single = HaruMediationEnv(**kw)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space.shape == (N, *single.observation_space.shape)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = envs.reset(seed=0)
    assert obs in envs.observation_space

    same = MediationVectorEnv(N, autoreset_mode="same_step", **kw)
    nxt = MediationVectorEnv(N, **kw)
    a, _ = same.reset(seed=4)
    b, _ = nxt.reset(seed=4)
    np.testing.assert_array_equal(a, b)
    steps = int(round(EPISODE_S / same.dt))
    for k in range(steps):
        action = np.tile([k % 3, 0], (N, 1))
        a, ra, _, ta, ia = same.step(action)
        b, rb, _, tb, ib = nxt.step(action)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(ta, tb)
    assert ta.all() and "final_obs" in ia and ia["_final_obs"].all()
    for i in range(N):  # the ended episode aside, the next one's first observation returned
        np.testing.assert_array_equal(ia["final_obs"][i], b[i])
        assert ia["final_info"]["episode_scores"]["gaze_correctness"][i] == \
            ib["episode_scores"]["gaze_correctness"][i]
    c, _, _, _, ic = nxt.step(np.zeros((N, 2), int))  # next step: the reset happens now
    np.testing.assert_array_equal(a, c)
    assert ic["_start_s"].all() and "episode_scores" not in ic


def test_reset_mask_and_options(tiny_corpus, tiny_annotations):
    venv = MediationVectorEnv(N, **_kw(tiny_corpus, tiny_annotations))
    obs, info = venv.reset(seed=1, options={"start_s": 2.0})
    assert (info["start_s"] == 2.0).all()
    for _ in range(5):
        obs, *_ = venv.step(np.tile([0, 0], (N, 1)))
    mask = np.array([True, False, False])
    again, info = venv.reset(options={"reset_mask": mask})
    assert info["_start_s"].tolist() == mask.tolist()
    np.testing.assert_array_equal(again[1:], obs[1:])
    assert again[0, flat_index("gaze_target_group")] == 1.0
    with pytest.raises(ConfigError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True]})
    with pytest.raises(ConfigError, match="unknown reset option"):
        venv.reset(options={"nope": 1})


def test_bad_arguments_are_config_errors(tiny_corpus, tiny_annotations):
    kw = _kw(tiny_corpus, tiny_annotations)
    with pytest.raises(ConfigError, match="num_envs"):
        MediationVectorEnv(0, **kw)
    with pytest.raises(ConfigError, match="live"):
        MediationVectorEnv(2, **{**kw, "perception": "live"})
    with pytest.raises(ConfigError, match="render"):
        MediationVectorEnv(2, render_mode="rgb_array", **kw)
    with pytest.raises(ConfigError, match="autoreset_mode"):
        MediationVectorEnv(2, autoreset_mode="disabled", **kw)


def test_batched_kinematics_equal_mujoco():
    """The NumPy chain against mj_kinematics / mj_camlight at random joints."""
    physics = MediationPhysics(mode="kinematic")
    robots = BatchedKinematicRobot(physics, 32)
    s = physics.scene
    m, d = s.model, s.data
    q = np.random.default_rng(0).uniform(s.lows, s.highs, (32, len(s.lows)))
    robots.q = q.copy()
    robots._kinematics()
    for i in range(32):
        d.qpos[s.qpos_adr] = q[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        np.testing.assert_allclose(robots.origin[i], d.site_xpos[s.gaze_origin_site], atol=1e-12)
        np.testing.assert_allclose(robots.pupil[i], d.site_xpos[s.pupil_site], atol=1e-12)
        np.testing.assert_allclose(robots.eye_rot[i], d.xmat[s.eye_body].reshape(3, 3),
                                   atol=1e-12)
        np.testing.assert_allclose(robots.cam_pos[i], d.cam_xpos[s.eye_camera], atol=1e-12)
        np.testing.assert_allclose(robots.cam_rot[i], d.cam_xmat[s.eye_camera].reshape(3, 3),
                                   atol=1e-12)


@pytest.mark.parametrize("motor_rate_hz", [100.0, 20.0])
def test_kinematic_motors_match_the_servos(tiny_corpus, tiny_annotations, motor_rate_hz):
    """The stated tolerance against the default MuJoCo servos (env/vector.py docstring):
    the gaze on the same person in at least 97 % of the steps of whole random-gaze episodes;
    the servos trail the ramps by a few ms, so joints differ during saccades only."""
    kw = dict(corpus=str(tiny_corpus.root), annotations=str(tiny_annotations),
              episode_seconds=None, response="open_loop", motor_rate_hz=motor_rate_hz)
    venv = MediationVectorEnv(N, **kw)  # physics "mujoco" (the preset's) runs kinematic motors
    singles = [HaruMediationEnv(**kw) for _ in range(N)]
    venv.reset(seed=3)
    for i, env in enumerate(singles):
        env.reset(seed=3 + i)
    rng = np.random.default_rng(1)
    gaze = np.full(N, 2)
    cols = [flat_index(c) for c in ("base_yaw", "neck_tilt", "pupil_horizontal",
                                    "pupil_vertical")]
    same, diffs = [], []
    for _ in range(int(round(tiny_corpus[tiny_corpus.sessions[0]].duration / venv.dt)) - 1):
        gaze = np.where(rng.random(N) < 0.08, rng.integers(0, 3, N), gaze)
        actions = np.stack([gaze, np.zeros(N, int)], 1)
        obs, _, _, truncated, infos = venv.step(actions)
        for i, env in enumerate(singles):
            single_obs, *_, info = env.step(actions[i])
            same.append(info["looked_at"] == infos["looked_at"][i])
            diffs.append(np.abs(single_obs[cols] - obs[i, cols]))
    diffs = np.array(diffs)
    assert np.mean(same) >= 0.97
    assert np.median(diffs) < 0.01  # at rest and on slow pursuits they agree
    assert diffs.max() < 0.5  # a saccade: the servo a few ms behind the ramp


def test_sb3_adapter_trains_ppo(tiny_corpus, tiny_annotations):
    """haru_sim.training.vec_env: SB3's VecEnv conventions (reset within the ending step, the
    last observation in ``terminal_observation``, ``TimeLimit.truncated``) and PPO trains."""
    from stable_baselines3 import PPO

    from haru_sim.training.vec_env import SB3VecEnv, make_sb3_vec_env

    kw = _kw(tiny_corpus, tiny_annotations, episode_seconds=2.0)
    venv = make_sb3_vec_env(N, seed=7, **kw)
    reference = MediationVectorEnv(N, **kw)  # next step: the ending step's obs is the last one
    obs = venv.reset()
    ref_obs, _ = reference.reset(seed=7)
    np.testing.assert_array_equal(obs, ref_obs)
    steps = int(round(2.0 / reference.dt))
    for k in range(steps):
        action = np.tile([k % 3, 0], (N, 1))
        obs, rewards, dones, infos = venv.step(action)
        ref_obs, ref_rewards, _, ref_trunc, ref_infos = reference.step(action)
        np.testing.assert_allclose(rewards, ref_rewards, rtol=0, atol=1e-6)
    assert dones.all() and ref_trunc.all()
    for i, info in enumerate(infos):
        np.testing.assert_array_equal(info["terminal_observation"], ref_obs[i])
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["l"] == steps  # VecMonitor
        assert info["episode_scores"]["gaze_correctness"] == \
            ref_infos["episode_scores"]["gaze_correctness"][i]
    ref_obs, *_ = reference.step(np.zeros((N, 2), int))  # the reset the adapter did at once
    np.testing.assert_array_equal(obs, ref_obs)
    with pytest.raises(ConfigError, match="SAME_STEP"):
        SB3VecEnv(MediationVectorEnv(N, **kw))

    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=24, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2 * 16 * N)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (N, 2)


@pytest.mark.skipif(not kinematic_kernel.AVAILABLE, reason="numba is not installed")
@pytest.mark.parametrize("motor_rate_hz", [100.0, 20.0])
def test_compiled_motor_loop_equals_the_numpy_one(motor_rate_hz):
    """numba's loop (haru_sim.env.kinematic_kernel) against the NumPy path, step for step,
    with moving faces, target switches and joint goals: joints, gaze geometry, head travel to
    1e-12; whom the gaze is on and the faces in view exactly."""
    physics = MediationPhysics(mode="kinematic", motor_rate_hz=motor_rate_hz)
    n = 12
    fast = BatchedKinematicRobot(physics, n)
    slow = BatchedKinematicRobot(physics, n, compiled=False)
    assert fast.compiled and not slow.compiled
    rng = np.random.default_rng(1)
    home = np.array([[0.6, 0.5, 0.25], [0.6, -0.5, 0.25]])
    for robots in (fast, slow):
        for i in range(n):
            robots.reset(i, home)
    targets = rng.integers(0, 3, n)
    for k in range(200):
        if k % 7 == 0:
            targets = rng.integers(0, 3, n)
        faces = home + rng.normal(0.0, 0.03, (n, 2, 3))
        goals = rng.uniform(-0.5, 0.5, (n, 7)) if k % 50 > 45 else None
        got, want = fast.step(targets, goals, faces, 0.05), slow.step(targets, goals, faces, 0.05)
        np.testing.assert_array_equal(got[0], want[0])  # looked at
        np.testing.assert_array_equal(got[1], want[1])  # faces in view
        for a, b in zip(got[2:], want[2:], strict=True):  # head travel, observed joints
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        for name in ("q", "setpoint", "goal", "origin", "eye_rot", "pupil", "cam_pos", "cam_rot"):
            np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0,
                                       atol=1e-12, err_msg=f"{name} at step {k}")


@pytest.mark.parametrize("response", ["open_loop", "closed_loop"])
def test_trajectories_equal_single_envs_without_numba(tiny_corpus, tiny_annotations, response,
                                                      monkeypatch):
    """The NumPy motor loop (where numba is absent) gives the single envs' trajectories too."""
    monkeypatch.setattr(kinematic_kernel, "AVAILABLE", False)
    kw = _kw(tiny_corpus, tiny_annotations, response=response)
    venv = MediationVectorEnv(N, **kw)
    assert not venv.robots.compiled
    singles = [HaruMediationEnv(**kw) for _ in range(N)]
    assert _compare(venv, singles, seed=11, steps=200, mode=venv.config.action_mode) >= N
