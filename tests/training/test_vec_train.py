"""``rl train --vec-env vector``: the vectorised training env gives the learner what the
per-process envs give it (same episodes, observations, rewards and so the same first rollout
and update), writes the same Monitor files, and a killed run resumes exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from haru_sim.errors import ConfigError
from haru_sim.training import read_monitor, train_rl
from haru_sim.training.envs import make_env_fn
from haru_sim.training.vec_env import TrainingVecEnv

torch.set_num_threads(1)

# 5 s episodes (100 control steps); action repeat 3 ends every episode inside a decision.
ENV = {"perception": "oracle", "episode_seconds": 5.0, "physics": "kinematic",
       "motor_rate_hz": 20, "reward_gaze_baseline": 1.0, "reward_gaze_shift": 0.5,
       "reward_appropriate": 2.0}


def _env_kwargs(corpus) -> dict:
    return {"preset": "default", "corpus": str(corpus), **ENV}


def _first_rollout(venv, seed: int = 0):
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", n_steps=120, batch_size=60,
                n_epochs=1, policy_kwargs={"net_arch": [16]})
    model.learn(120 * venv.num_envs)
    buf = model.rollout_buffer
    params = torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy()
    return buf.observations.copy(), buf.actions.copy(), buf.rewards.copy(), buf.episode_starts.copy(), params


@pytest.mark.parametrize("frame_stack,action_repeat", [(1, 1), (3, 3)])
def test_vector_env_gives_the_first_rollout_of_the_process_envs(corpus, frame_stack, action_repeat):
    kw = _env_kwargs(corpus)
    dummy = DummyVecEnv([make_env_fn(kw, r, 7, None, frame_stack, action_repeat) for r in range(2)])
    vector = TrainingVecEnv(kw, 2, 7, frame_stack=frame_stack, action_repeat=action_repeat)
    assert vector.observation_space == dummy.observation_space
    a, b = _first_rollout(dummy), _first_rollout(vector)
    dummy.close()
    vector.close()
    obs_a, act_a, rew_a, starts_a, params_a = a
    obs_b, act_b, rew_b, starts_b, params_b = b
    assert starts_a[1:].any()  # the rollout crossed episode ends (and resets)
    np.testing.assert_allclose(obs_b, obs_a, atol=1e-5)
    np.testing.assert_array_equal(act_b, act_a)
    np.testing.assert_allclose(rew_b, rew_a, atol=1e-5)
    np.testing.assert_array_equal(starts_b, starts_a)
    np.testing.assert_allclose(params_b, params_a, atol=1e-4)  # the same update


def test_vector_training_writes_monitor_rows_and_resumes_exactly(corpus, tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback

    class Kill(Exception):
        pass

    class KillAt(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= 200:
                raise Kill
            return True

    kw = {"overrides": {**ENV, "corpus": str(corpus), "n_steps": 32, "batch_size": 32,
                        "n_epochs": 1, "frame_stack": 2, "action_repeat": 3},
          "timesteps": 384, "seed": 1, "n_envs": 2, "checkpoint_freq": 64, "eval_freq": 0,
          "vec_env": "vector"}
    whole = train_rl("ppo", out_dir=tmp_path / "whole", **kw)
    with pytest.raises(Kill):
        train_rl("ppo", out_dir=tmp_path / "killed", callbacks=[KillAt()], **kw)
    resumed = train_rl("ppo", out_dir=tmp_path / "killed", **kw)
    assert resumed.resumed_from == 192 and resumed.num_timesteps == whole.num_timesteps
    from haru_sim.policies.learned import algo_class

    wa = algo_class("ppo").load(whole.model_path, device="cpu").policy.state_dict()
    wb = algo_class("ppo").load(resumed.model_path, device="cpu").policy.state_dict()
    for k in wa:
        np.testing.assert_allclose(wb[k].numpy(), wa[k].numpy(), atol=1e-6)
    rows = read_monitor(tmp_path / "whole")
    assert len(rows["r"]) >= 10 and np.isfinite(rows["gaze_correctness"]).all()
    assert set(rows["l"].tolist()) == {34}  # ceil(100 / 3) decisions an episode
    again = read_monitor(tmp_path / "killed")  # the same training episodes, none twice
    for key in ("r", "l", "env", "steps", "gaze_correctness", "interventions"):
        np.testing.assert_allclose(again[key], rows[key], atol=1e-6)


def test_vector_env_refuses_mujoco_physics(corpus):
    with pytest.raises(ConfigError, match="kinematic"):
        TrainingVecEnv({**_env_kwargs(corpus), "physics": "mujoco"}, 2, 0)
