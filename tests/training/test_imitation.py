"""Behaviour cloning (the ``imitation`` zoo key): the teacher's decisions in the learner's own
env, a clone that reproduces them, and ``rl train`` starting PPO from the clone."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import NO_INTERVENTION
from haru_sim.training import apply_overrides, load_hyperparams, train_rl
from haru_sim.training.imitation import (
    Demonstrations,
    ImitationConfig,
    clone,
    collect_demonstrations,
    discounted_returns,
    imitation_config,
)

torch.set_num_threads(1)

ENV = {"perception": "oracle", "episode_seconds": 5.0, "physics": "kinematic",
       "motor_rate_hz": 20}


def _env(corpus) -> dict:
    return {"preset": "default", "corpus": str(corpus), **ENV}


def test_discounted_returns():
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 0.0, 2.0]), 0.5),
                               [1.5, 1.0, 2.0])


def test_demonstrations_are_the_teachers_decisions_in_the_learners_env(corpus, tmp_path):
    demos = collect_demonstrations("reactive", _env(corpus), episodes=2, seed=3, gamma=0.9,
                                   frame_stack=2, action_repeat=4)
    assert demos.obs.shape == (2 * 25, 2, len(demos.obs[0, 0]))  # 100 steps / 4 per decision
    assert demos.actions.shape == (50, 2) and len(demos.episode_scores) == 2
    assert {"gaze_correctness", "interventions"} <= set(demos.episode_scores[0])
    # The teacher follows the floor: it looks at more than one target.
    assert len(set(demos.actions[:, 0].tolist())) > 1
    demos.save(tmp_path / "d.npz")
    back = Demonstrations.load(tmp_path / "d.npz")
    np.testing.assert_array_equal(back.actions, demos.actions)
    assert back.key == demos.key and back.key["seed"] == 3
    (tmp_path / "bad.npz").write_text("no")
    with pytest.raises(ConfigError, match="bad.npz"):
        Demonstrations.load(tmp_path / "bad.npz")


def test_clone_reproduces_the_teacher(corpus):
    from stable_baselines3 import PPO

    from haru_sim.training.envs import make_vec_env

    demos = collect_demonstrations("reactive", _env(corpus), episodes=4, seed=0, gamma=0.99)
    venv = make_vec_env(_env(corpus), 1, 0)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    before = np.asarray(model.policy.predict(demos.obs, deterministic=True)[0])
    stats = clone(model, demos, ImitationConfig(epochs=60, intervention_weight=3.0))
    venv.close()
    after = np.asarray(model.policy.predict(demos.obs, deterministic=True)[0])
    agree = float(np.mean(after[:, 0] == demos.actions[:, 0]))
    assert agree == pytest.approx(stats["gaze_agreement"]) and agree > 0.75  # chance: 1/3
    assert agree > float(np.mean(before[:, 0] == demos.actions[:, 0]))
    assert stats["requests_teacher"] == np.sum(demos.actions[:, 1] != NO_INTERVENTION)


def test_rl_train_starts_ppo_from_the_clone(corpus, tmp_path):
    kw = {"overrides": {**ENV, "corpus": str(corpus), "n_steps": 64, "batch_size": 64,
                        "n_epochs": 1, "imitation": {"teacher": "reactive", "episodes": 2,
                                                     "epochs": 5}},
          "timesteps": 64, "seed": 0, "n_envs": 1, "checkpoint_freq": 0, "eval_freq": 64,
          "n_eval_episodes": 1}
    out = tmp_path / "bc"
    r = train_rl("ppo", out_dir=out, **kw)
    assert (out / "imitation" / "bc_model.zip").is_file() and r.num_timesteps == 64
    report = json.loads((out / "imitation" / "imitation.json").read_text())
    assert report["teacher"]["episodes"] == 2 and report["config"]["epochs"] == 5
    assert json.loads((out / "config.json").read_text())["imitation"]["teacher"] == "reactive"
    # Validated where it began (the clone, step 0) and after training.
    lines = (out / "eval" / "scores.jsonl").read_text().splitlines()
    assert [json.loads(x)["timesteps"] for x in lines] == [0, 64]


def test_the_same_collection_is_read_back_another_is_collected(corpus, tmp_path):
    from stable_baselines3 import PPO

    from haru_sim.training.envs import make_vec_env
    from haru_sim.training.imitation import warm_start

    venv = make_vec_env(_env(corpus), 1, 0)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu")
    cfg = ImitationConfig(teacher="reactive", episodes=1, epochs=1)
    path = tmp_path / "demonstrations.npz"
    warm_start(model, cfg, tmp_path, _env(corpus), 0, 0.99, 1, 1)
    first = path.stat().st_mtime_ns
    warm_start(model, cfg, tmp_path, _env(corpus), 0, 0.99, 1, 1)
    assert path.stat().st_mtime_ns == first  # read back
    warm_start(model, cfg, tmp_path, _env(corpus), 1, 0.99, 1, 1)  # another seed
    venv.close()
    assert path.stat().st_mtime_ns != first and Demonstrations.load(path).key["seed"] == 1


def test_imitation_settings_are_checked():
    assert imitation_config({"teacher": "reactive"}).episodes == 48
    with pytest.raises(ConfigError, match="teachr"):
        imitation_config({"teachr": "reactive"})
    with pytest.raises(ConfigError, match="imitation.epochs"):
        ImitationConfig(epochs=0)
    with pytest.raises(ConfigError, match="epochs"):
        imitation_config({"epochs": "many"})
    hp = apply_overrides(load_hyperparams("ppo"), {"imitation.intervention_weight": 3.0})
    assert hp["imitation"] == {"intervention_weight": 3.0}
    hp = apply_overrides(load_hyperparams("ppo", "agents/rl/ppo_bc.yml"),
                         {"imitation.epochs": 7})
    assert hp["imitation"]["epochs"] == 7 and hp["imitation"]["intervention_weight"] == 3.0


def test_imitation_needs_a_policy_gradient_learner(corpus, tmp_path):
    with pytest.raises(ConfigError, match="imitation"):
        train_rl("dqn", out_dir=tmp_path / "dqn", timesteps=10,
                 overrides={**ENV, "corpus": str(corpus), "imitation": {"teacher": "reactive"}})


def test_rl_eval_names_a_clone_after_its_run():
    from pathlib import Path

    from haru_sim.cli.rl import _model_names

    models = [Path("r/seed_0/model.zip"), Path("r/seed_1/model.zip"),
              Path("r/seed_0/imitation/bc_model.zip")]
    assert _model_names("ppo", models) == ["ppo_seed_0", "ppo_seed_1", "ppo_seed_0_bc"]
