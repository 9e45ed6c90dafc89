"""Memory (stacked frames, RecurrentPPO) from training to acting, the validation grid search
and the per-algorithm curves (tiny corpus, oracle perception, 5 s episodes)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import OBS_COLUMNS
from haru_sim.policies import make_policy
from haru_sim.training import train_rl, train_seeds
from haru_sim.training.curves import plot_algorithm_curves, scripted_levels, seed_curves, seed_runs
from haru_sim.training.search import grid_points, grid_search, validation_metrics

ENV = {"perception": "oracle", "episode_seconds": 5.0, "physics": "kinematic",
       "motor_rate_hz": 20}
SMALL = {"n_steps": 128, "batch_size": 64, "n_epochs": 2}


def _overrides(corpus, **more):
    return {"corpus": str(corpus), **ENV, **more}


@pytest.mark.parametrize("algo, extra, stack, repeat", [
    ("ppo", {"frame_stack": 3, "action_repeat": 3}, 3, 3), ("ppo_lstm", {}, 1, 4)])
def test_memory_models_record_their_layout_and_act(corpus, tmp_path, algo, extra, stack,
                                                   repeat):
    from haru_sim.env import HaruMediationEnv

    r = train_rl(algo, timesteps=256, seed=0, out_dir=tmp_path / algo, n_envs=1,
                 overrides=_overrides(corpus, **SMALL, **extra), checkpoint_freq=0,
                 eval_freq=256, n_eval_episodes=1)
    cfg = json.loads((tmp_path / algo / "config.json").read_text())
    assert cfg["frame_stack"] == stack and cfg["obs_columns"] == list(OBS_COLUMNS)
    assert cfg["action_repeat"] == repeat
    pol = make_policy("rl", path=str(r.model_path), algo=algo)
    assert pol.columns == OBS_COLUMNS and pol.frame_stack == stack
    assert pol.action_repeat == repeat
    env = HaruMediationEnv(corpus=str(corpus), split="test", obs_mode="dict", **ENV)
    runs = []
    for _ in range(2):  # the same episode twice: reset clears the stack / the LSTM state
        obs, info = env.reset(seed=0)
        pol.reset(0)
        acts = []
        for _ in range(30):
            a = pol.act(obs, info)
            acts.append(a)
            obs, _, _, _, info = env.step(a)
        runs.append(np.array(acts))
    env.close()
    np.testing.assert_array_equal(runs[0], runs[1])
    # a decision every `repeat` steps, held in between (as the training wrapper holds it)
    for start in range(0, 30, repeat):
        assert (runs[0][start:start + repeat] == runs[0][start]).all()
    assert runs[0].shape == (30, 2) and runs[0].min() >= 0 and runs[0].max() <= 2


def test_grid_search_on_validation(corpus, tmp_path):
    assert grid_points({"a": [1, 2], "b": ["x"]}) == [{"a": 1, "b": "x"}, {"a": 2, "b": "x"}]
    with pytest.raises(ConfigError, match="no values"):
        grid_points({"a": []})
    with pytest.raises(ConfigError, match="never test"):
        grid_search("ppo", {"ent_coef": [0.0]}, tmp_path / "t", timesteps=128,
                    eval_split="test", overrides=_overrides(corpus, **SMALL))
    res = grid_search("ppo", {"ent_coef": [0.0, 0.05]}, tmp_path / "s", timesteps=128,
                      objective="gaze_correctness", overrides=_overrides(corpus, **SMALL),
                      n_eval_episodes=1, n_envs=1)
    assert [t["ent_coef"] for t in res.trials] == [0.0, 0.05]
    assert all(t["steps"] == 128 and 0 <= t["gaze_correctness"] <= 1 for t in res.trials)
    assert res.best["objective"] == max(t["objective"] for t in res.trials)
    rows = (tmp_path / "s" / "trials.csv").read_text().splitlines()
    assert len(rows) == 3 and "gaze_correctness" in rows[0]
    saved = json.loads((tmp_path / "s" / "search.json").read_text())
    assert saved["eval_split"] == "validation" and saved["grid"] == {"ent_coef": [0.0, 0.05]}
    # Pooled ratios and plain means
    m = validation_metrics([{"mediation_recall": 1.0, "covered_opportunities": 1,
                             "opportunities": 1, "gaze_correctness": 0.5},
                            {"mediation_recall": 0.0, "covered_opportunities": 0,
                             "opportunities": 3, "gaze_correctness": None}],
                           ["mediation_recall", "gaze_correctness"])
    assert m == {"mediation_recall": 0.25, "gaze_correctness": 0.5}


def test_curves_over_seeds_with_levels(corpus, tmp_path):
    train_seeds("ppo", [0, 1], tmp_path / "ppo", timesteps=512, n_envs=1,
                overrides=_overrides(corpus, **SMALL), checkpoint_freq=0, eval_freq=0)
    runs = seed_runs(tmp_path / "ppo")
    assert [r.name for r in runs] == ["seed_0", "seed_1"]
    steps, values = seed_curves(runs, "gaze_correctness", window=2, points=10)
    assert values.shape == (2, 10) and np.isfinite(values).any()
    # env steps: the learner's 512 steps, each held for ppo.yml's action_repeat of 4
    assert np.nanmin(values) >= 0 and np.nanmax(values) <= 1 and 512 < steps[-1] <= 4 * 512
    levels = scripted_levels(["reactive"], runs[0] / "config.json", n_episodes=1)
    assert set(levels["reactive"]) == {"gaze_correctness", "inappropriate", "balance"}
    png = plot_algorithm_curves({"ppo": runs}, tmp_path / "fig" / "rl_test.png", levels=levels,
                                window=2)
    assert png.is_file() and png.stat().st_size > 10_000
    with pytest.raises(ConfigError, match="no training runs"):
        seed_runs(tmp_path / "nothing")


@pytest.mark.parametrize("space", ["multidiscrete", "discrete"])
def test_intervention_prior_sets_the_starting_probability(space):
    import gymnasium as gym
    import torch
    from stable_baselines3 import A2C, DQN

    from haru_sim.mediation.contract import decode_discrete
    from haru_sim.training.priors import apply_intervention_prior

    class Probe(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (5,), np.float32)
        action_space = (gym.spaces.MultiDiscrete([3, 3]) if space == "multidiscrete"
                        else gym.spaces.Discrete(9))

    model = A2C("MlpPolicy", Probe(), device="cpu", seed=0)
    apply_intervention_prior(model, 0.98)
    obs = torch.as_tensor(np.random.default_rng(0).uniform(-1, 1, (64, 5)), dtype=torch.float32)
    dist = model.policy.get_distribution(obs).distribution
    if space == "multidiscrete":
        gaze, iv = (d.probs.detach().numpy() for d in dist)
        np.testing.assert_allclose(gaze, 1 / 3, atol=0.02)  # the gaze keeps its uniform start
        np.testing.assert_allclose(iv[:, 0], 0.98, atol=0.005)
    else:
        probs = dist.probs.detach().numpy()
        none = sum(probs[:, i] for i in range(9) if decode_discrete(i)[1] == 0)
        np.testing.assert_allclose(none, 0.98, atol=0.005)
    with pytest.raises(ConfigError, match=r"in \(0, 1\)"):
        apply_intervention_prior(model, 1.0)
    if space == "discrete":
        with pytest.raises(ConfigError, match="policy-gradient"):
            apply_intervention_prior(DQN("MlpPolicy", Probe(), device="cpu"), 0.9)


def test_search_and_curves_from_the_command_line(corpus, tmp_path, capsys):
    from haru_sim.cli import main

    env = [f"--set=corpus={corpus}", "--set=perception=oracle", "--set=episode_seconds=5.0",
           "--set=n_steps=128", "--set=batch_size=64", "--set=n_epochs=1"]
    out = tmp_path / "search"
    assert main(["rl", "search", "--grid", "frame_stack=1,2", "--timesteps", "128",
                 "--eval-episodes", "1", "--objective", "gaze_correctness", "--out", str(out),
                 *env]) == 0
    assert "best:" in capsys.readouterr().out
    assert len((out / "trials.csv").read_text().splitlines()) == 3
    assert main(["rl", "search", "--grid", "frame_stack", "--timesteps", "128", *env]) == 2
    assert "KEY=V1,V2" in capsys.readouterr().err
    png = tmp_path / "curves.png"
    assert main(["rl", "curves", "--run", f"ppo={out / 'trial_000'}", "--agents", "",
                 "--window", "1", "--out", str(png)]) == 0
    assert png.is_file()
