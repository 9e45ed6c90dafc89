"""RL training: PPO trains, checkpoints after its updates and is scored by the evaluation; a
killed run resumes exactly (the same weights as an unkilled run); DQN and A2C run on the
discrete action space; the execution engines."""

from __future__ import annotations

import json
import operator

import numpy as np
import pytest
import torch

from haru_sim.errors import ConfigError
from haru_sim.evaluation.engine import LocalEngine, get_engine, ray_available
from haru_sim.mediation.contract import OBS_SIZE
from haru_sim.policies import LearnedPolicy, make_policy
from haru_sim.training import (
    MONITOR_KEYS,
    apply_overrides,
    latest_checkpoint,
    load_hyperparams,
    read_monitor,
    resumable_checkpoint,
    train_rl,
    train_seeds,
)

torch.set_num_threads(1)

# The fast settings on a tiny corpus: kinematic physics and 20 Hz motors come from the YAMLs.
ENV = {"perception": "oracle", "episode_seconds": 5.0}  # 100 steps per episode
PPO_SMALL = {"n_steps": 128, "batch_size": 64, "n_epochs": 2}


def _overrides(corpus, **more) -> dict:
    return {"corpus": str(corpus), **ENV, **more}


class Kill(Exception):
    """Stands for SIGKILL: training stops mid-run without saving a final model."""


def _kill_at(steps: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class KillAt(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= steps:
                raise Kill
            return True

    return KillAt()


def _record_start(seen: list[int]):
    from stable_baselines3.common.callbacks import BaseCallback

    class RecordStart(BaseCallback):
        def _on_training_start(self) -> None:
            seen.append(self.model.num_timesteps)

        def _on_step(self) -> bool:
            return True

    return RecordStart()


# --- configuration ----------------------------------------------------------------------------

def test_hyperparams_and_overrides():
    for algo in ("ppo", "a2c", "dqn", "ppo_lstm"):
        hp = load_hyperparams(algo)
        # DQN needs Discrete(9); the others act in the factorised MultiDiscrete([3, 3])
        assert hp["env_kwargs"].get("action_mode", "multidiscrete") == (
            "discrete" if algo == "dqn" else "multidiscrete")
        assert hp["env_kwargs"]["physics"] == "kinematic" and hp["env_kwargs"]["motor_rate_hz"] == 20
        assert hp["env_kwargs"]["reward_gaze_baseline"] == 1.0  # the designed reward
        assert hp["n_envs"] >= 1 and hp["n_timesteps"] > 0
        assert hp["policy"] == ("MlpLstmPolicy" if algo == "ppo_lstm" else "MlpPolicy")
    hp = apply_overrides(load_hyperparams("ppo"), {"physics": "mujoco", "env.episode_seconds": 9,
                                                   "learning_rate": "1e-3"})
    assert hp["env_kwargs"]["physics"] == "mujoco" and hp["env_kwargs"]["episode_seconds"] == 9
    assert hp["learning_rate"] == 1e-3
    with pytest.raises(ConfigError, match="valid"):
        load_hyperparams("sac")
    with pytest.raises(ConfigError, match="params.path"):
        make_policy("rl")
    with pytest.raises(ConfigError, match="not found"):
        make_policy("rl", path="/nonexistent/model.zip")


# --- PPO end to end -----------------------------------------------------------------------

def test_ppo_trains_loads_acts_and_is_scored(corpus, tmp_path, capsys):
    out = tmp_path / "ppo"
    r = train_rl("ppo", timesteps=2048, seed=0, out_dir=out, n_envs=1,
                 overrides=_overrides(corpus, **PPO_SMALL), checkpoint_freq=1024,
                 eval_freq=1024, n_eval_episodes=1)
    assert r.num_timesteps == 2048 and r.resumed_from == 0 and r.model_path.is_file()
    assert latest_checkpoint(out)[1] == 2048
    assert (out / "best" / "best_model.zip").is_file() and (out / "eval" / "evaluations.npz").is_file()
    # Validation ran through the evaluation's episode runner, with the scoring table's metrics.
    lines = [json.loads(x) for x in (out / "eval" / "scores.jsonl").read_text().splitlines()]
    assert [x["timesteps"] for x in lines] == [1024, 2048]
    assert {"gaze_correctness", "mediation_recall"} <= set(lines[0]["scores"])
    assert lines[0]["scores"]["duration_s"] == pytest.approx(5.0)
    progress = (out / "logs" / "run0" / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"eval/mean_reward", "eval/gaze_correctness"} <= set(progress)
    assert (out / "logs" / "run0" / "progress.csv").is_file()
    header = (out / "monitor" / "run0_env0.monitor.csv").read_text().splitlines()[1].split(",")
    assert set(MONITOR_KEYS) <= set(header)  # Monitor logged the episode scores
    assert json.loads((out / "config.json").read_text())["timesteps"] == 2048

    # The saved policy loads and acts on the evaluation's Dict observation.
    from haru_sim.env import HaruMediationEnv

    pol = make_policy("rl", path=str(r.model_path), algo="ppo")
    assert isinstance(pol, LearnedPolicy) and pol.config.model_hash
    env = HaruMediationEnv(corpus=str(corpus), split="test", obs_mode="dict", **ENV,
                           physics="kinematic", motor_rate_hz=20)
    obs, info = env.reset(seed=0)
    pol.reset(0)
    acts = []
    for _ in range(20):
        a = pol.act(obs, info)
        acts.append(a)
        obs, _, _, _, info = env.step(a)
    env.close()
    acts = np.array(acts)
    assert acts.shape == (20, 2) and acts.dtype.kind == "i" and acts.min() >= 0 and acts.max() <= 2

    # Scored through the evaluation runner, in the same table as the scripted agents.
    from haru_sim.cli import main

    ev = tmp_path / "ev"
    assert main(["rl", "eval", "--model", str(r.model_path), "--algo", "ppo", "--seeds", "0",
                 "--agents", "reactive,mmvap", "--split", "test", "--out", str(ev),
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "| metric | reactive | mmvap | mmvap - reactive | ppo | ppo - reactive |" in printed
    recs = [json.loads(x) for x in (ev / "results.jsonl").read_text().splitlines()]
    agents = [x["agent"] for x in recs]  # the same episodes (windows) for every agent
    assert sorted(set(agents)) == ["mmvap", "ppo", "reactive"]
    assert agents.count("ppo") == agents.count("reactive") == agents.count("mmvap") >= 1
    ppo = next(x for x in recs if x["agent"] == "ppo")
    assert ppo["scores"]["duration_s"] == pytest.approx(5.0) and ppo["steps"] == 100
    assert (ev / "agents" / "ppo.yaml").is_file() and (ev / "summary.md").is_file()

    # One model per training seed: a mean +- sd table over them (here two snapshots of one run).
    ev2 = tmp_path / "ev2"
    assert main(["rl", "eval", "--model", str(r.model_path), "--model",
                 str(out / "best" / "best_model.zip"), "--seeds", "0", "--agents", "reactive",
                 "--out", str(ev2), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "| metric | reactive | ppo mean ± sd (n=2 seeds) |" in printed
    assert "| gaze_correctness |" in (ev2 / "seeds.md").read_text()
    assert main(["rl", "plot", "--run", str(out)]) == 0
    assert (out / "training_curve.png").stat().st_size > 1000


# --- resume -------------------------------------------------------------------------------

def test_killed_training_resumes_from_checkpoint(corpus, tmp_path):
    out = tmp_path / "resume"
    # Two spawn subprocess envs: 2 x 128 = 256 steps per rollout, a checkpoint every rollout.
    kw = {"algo": "ppo", "timesteps": 1024, "seed": 1, "out_dir": out, "n_envs": 2,
          "overrides": _overrides(corpus, **PPO_SMALL), "checkpoint_freq": 256, "eval_freq": 0}
    with pytest.raises(Kill):  # in the third rollout, after the second update
        train_rl(**kw, callbacks=[_kill_at(600)])
    assert latest_checkpoint(out)[1] == 512
    assert not (out / "model.zip").exists()

    seen: list[int] = []
    r = train_rl(**kw, callbacks=[_record_start(seen)])
    assert seen == [512]  # continued from the checkpoint, not from 0
    assert r.resumed_from == 512 and r.num_timesteps == 1024
    assert latest_checkpoint(out)[1] == 1024
    assert (out / "monitor" / "run512_env1.monitor.csv").is_file()
    # Done: calling again trains nothing.
    again = train_rl(**kw)
    assert again.num_timesteps == 1024 and again.wall_s == 0.0
    # A different configuration in the same folder is refused rather than mixed in.
    with pytest.raises(ConfigError, match="different configuration"):
        train_rl(**{**kw, "seed": 2})


KILL_SCRIPT = """
import sys
from haru_sim.training import train_rl
if __name__ == "__main__":
    train_rl("ppo", timesteps=10**6, seed=3, out_dir=sys.argv[1], n_envs=1,
             overrides={"corpus": sys.argv[2], "perception": "oracle", "episode_seconds": 5.0,
                        "n_steps": 128, "batch_size": 64, "n_epochs": 2},
             checkpoint_freq=256, eval_freq=0)
"""


def test_sigkilled_training_resumes(corpus, tmp_path):
    """A real kill: the training process gets SIGKILL after its first checkpoints."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "sigkill"
    script = tmp_path / "train.py"
    script.write_text(KILL_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(out), str(corpus)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while (latest_checkpoint(out) or (None, 0))[1] < 512:
            assert proc.poll() is None, "training exited before its checkpoints"
            assert time.monotonic() < deadline, "no checkpoint within 60 s"
            time.sleep(0.2)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    killed_at = resumable_checkpoint(out)[1]  # a checkpoint cut by the kill is not taken
    assert not (out / "model.zip").exists()
    seen: list[int] = []
    # The same run continued to a nearer target (the step target is not part of its identity).
    kw = {"seed": 3, "n_envs": 1, "overrides": _overrides(corpus, **PPO_SMALL),
          "checkpoint_freq": 256, "eval_freq": 0}
    r = train_rl("ppo", timesteps=killed_at + 256, out_dir=out, callbacks=[_record_start(seen)],
                 **kw)
    assert seen == [killed_at] and r.resumed_from == killed_at
    # ... and it is the run that was never killed.
    ref = train_rl("ppo", timesteps=killed_at + 256, out_dir=tmp_path / "ref", **kw)
    _assert_same_weights(ref.model_path, r.model_path, "ppo")
    assert r.num_timesteps == killed_at + 256


def _assert_same_weights(a, b, algo: str) -> None:
    from haru_sim.policies.learned import algo_class

    ma, mb = algo_class(algo).load(a), algo_class(algo).load(b)
    assert ma.num_timesteps == mb.num_timesteps
    sa, sb = ma.policy.state_dict(), mb.policy.state_dict()
    assert sa.keys() == sb.keys()
    diff = {k: float((sa[k] - sb[k]).abs().max()) for k in sa if not torch.equal(sa[k], sb[k])}
    assert not diff, f"weights differ: {diff}"


@pytest.mark.parametrize("algo, kill_at, expect_ckpt, extra", [
    # 128-step rollouts, 100-step episodes: the checkpoint at 384 is mid-episode.
    ("ppo", 400, 384, PPO_SMALL),
    # DQN: its replay buffer and exploration schedule resume too.
    ("dqn", 350, 256, {"learning_starts": 100, "buffer_size": 1000}),
    # Stacked frames and held decisions: the replayed episode rebuilds each env's stack.
    ("ppo", 400, 384, {**PPO_SMALL, "frame_stack": 3, "action_repeat": 2}),
    # RecurrentPPO: the LSTM states the next rollout starts from are in the checkpoint.
    ("ppo_lstm", 400, 384, PPO_SMALL),
])
def test_resume_is_exact(corpus, tmp_path, algo, kill_at, expect_ckpt, extra):
    """Train N steps == train, kill at k, resume to N: the same weights, step count, training
    episodes and validation results."""
    from haru_sim.policies.learned import algo_class

    kw = {"algo": algo, "timesteps": 768, "seed": 5, "n_envs": 1,
          "overrides": _overrides(corpus, **extra), "checkpoint_freq": 128, "eval_freq": 256,
          "n_eval_episodes": 1}
    whole = train_rl(out_dir=tmp_path / "whole", **kw)
    out = tmp_path / "killed"
    with pytest.raises(Kill):
        train_rl(out_dir=out, callbacks=[_kill_at(kill_at)], **kw)
    ckpt, steps = resumable_checkpoint(out)
    assert steps == expect_ckpt
    if algo.startswith("ppo"):  # taken after the update of every rollout it holds
        assert algo_class(algo).load(ckpt)._n_updates == 3 * PPO_SMALL["n_epochs"]
    resumed = train_rl(out_dir=out, **kw)
    assert resumed.resumed_from == expect_ckpt and resumed.num_timesteps == whole.num_timesteps
    _assert_same_weights(whole.model_path, resumed.model_path, algo)
    a, b = read_monitor(tmp_path / "whole"), read_monitor(out)
    assert len(a["r"]) == len(b["r"]) > 0
    for key in ("steps", "r", "l", "gaze_correctness"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    ea, eb = (np.load(d / "eval" / "evaluations.npz") for d in (tmp_path / "whole", out))
    np.testing.assert_array_equal(ea["timesteps"], [256, 512, 768])
    np.testing.assert_array_equal(ea["timesteps"], eb["timesteps"])
    np.testing.assert_array_equal(ea["results"], eb["results"])


def test_validation_specs_cycle_the_split(corpus):
    from haru_sim.training.validation import validation_specs

    kw = {"preset": "default", "corpus": str(corpus), "action_mode": "discrete", **ENV}
    specs = validation_specs(kw, "validation", 3, seed=7)
    ids = [s.dialogue_id for s in specs]
    assert len(set(ids)) == 1 and [s.seed for s in specs] == [7, 8, 9]  # one validation dialogue
    assert specs[0].split == "validation" and specs[0].corpus == str(corpus)
    assert specs[0].env_overrides == ENV  # the spaces are the runner's own
    with pytest.raises(ConfigError, match="split='nosuchsplit' is not valid"):
        validation_specs(kw, "nosuchsplit", 1, seed=0)


def test_no_resume_starts_over(corpus, tmp_path):
    kw = {"algo": "ppo", "seed": 0, "n_envs": 1, "out_dir": tmp_path / "run",
          "overrides": _overrides(corpus, **PPO_SMALL), "checkpoint_freq": 128, "eval_freq": 0}
    train_rl(timesteps=384, **kw)
    r = train_rl(timesteps=256, resume=False, **kw)
    assert r.resumed_from == 0 and r.num_timesteps == 256
    # The first run's later checkpoints are gone, so a resume cannot pick them up.
    assert latest_checkpoint(tmp_path / "run")[1] == 256
    with pytest.raises(ConfigError, match="checkpoint_freq"):
        train_rl(timesteps=256, **{**kw, "checkpoint_freq": -1})


# --- DQN ------------------------------------------------------------------------------------

def test_dqn_discrete_via_cli(corpus, tmp_path, capsys):
    from haru_sim.cli import main

    out = tmp_path / "dqn"
    args = ["rl", "train", "--algo", "dqn", "--timesteps", "300", "--seed", "0", "--out", str(out),
            "--checkpoint-freq", "150", "--eval-freq", "0", "--set", f"corpus={corpus}",
            "--set", "perception=oracle", "--set", "episode_seconds=5",
            "--set", "learning_starts=100", "--set", "buffer_size=1000"]
    assert main(args) == 0
    assert "dqn seed 0: 300 steps" in capsys.readouterr().out
    assert (out / "checkpoints" / "rl_model_replay_buffer_300_steps.pkl").is_file()
    pol = make_policy("rl", path=str(out / "model.zip"), algo="dqn")
    assert pol._discrete
    obs = np.zeros(OBS_SIZE, np.float32)
    a = pol.act(obs, {})
    assert a.shape == (2,) and 0 <= a[0] <= 2 and 0 <= a[1] <= 2


def test_a2c_runs(corpus, tmp_path):
    r = train_rl("a2c", timesteps=160, seed=0, out_dir=tmp_path / "a2c", n_envs=1,
                 overrides=_overrides(corpus), checkpoint_freq=0, eval_freq=0)
    assert r.num_timesteps == 160
    assert make_policy("rl", path=str(r.model_path), algo="a2c").act(np.zeros(OBS_SIZE), {}).shape == (2,)


# --- engines ------------------------------------------------------------------------------

def test_local_engine():
    assert get_engine().name == "local" and isinstance(get_engine("local"), LocalEngine)
    eng = LocalEngine()
    assert list(eng.imap_unordered(operator.neg, [1, 2, 3])) == [-1, -2, -3]
    assert sorted(eng.imap_unordered(abs, [-1, -2, -3], workers=2)) == [1, 2, 3]  # spawn pool
    with pytest.raises(ConfigError, match="valid"):
        get_engine("dask")


def test_seeds_in_parallel_with_subprocess_envs(corpus, tmp_path):
    """Two seeds at once on the local engine, each with two spawn subprocess envs (the pool's
    workers must be allowed children)."""
    results = train_seeds("ppo", [0, 1], tmp_path / "seeds", engine="local", workers=2,
                          timesteps=256, n_envs=2, overrides=_overrides(corpus, **PPO_SMALL),
                          checkpoint_freq=0, eval_freq=0)
    assert [r.config["seed"] for r in results] == [0, 1]
    assert all(r.num_timesteps == 256 for r in results)
    assert (tmp_path / "seeds" / "seed_1" / "model.zip").is_file()


@pytest.mark.skipif(ray_available(), reason="ray is installed")
def test_ray_engine_missing_names_the_extra(tmp_path):
    with pytest.raises(ConfigError, match=r"haru-sim\[ray\]"):
        get_engine("ray")
    from haru_sim.cli import main

    assert main(["rl", "train", "--seeds", "0,1", "--engine", "ray", "--out", str(tmp_path)]) == 2


@pytest.mark.skipif(not ray_available(), reason="ray not installed (pip install 'haru-sim[ray]')")
def test_ray_engine_local_mode():
    # Ray 2.48+ has no local mode: the engine then starts a one-node cluster on this machine.
    eng = get_engine("ray", local_mode=True, init_kwargs={"num_cpus": 1})
    # A Python function (Ray refuses builtins); cloudpickle ships the lambda by value.
    assert sorted(eng.imap_unordered(lambda x: abs(x), [-1, -2, -3], workers=2)) == [1, 2, 3]


# --- bad input ------------------------------------------------------------------------------

def test_bad_training_input_is_named_before_training(corpus, tmp_path, capsys):
    from haru_sim.cli import main

    base = ["rl", "train", "--timesteps", "10", "--out", str(tmp_path / "x"),
            "--set", f"corpus={corpus}"]
    assert main([*base, "--set", "n_stepz=3"]) == 2
    err = capsys.readouterr().err
    assert "unknown PPO hyperparameter(s) ['n_stepz']" in err and "n_steps" in err
    assert main([*base, "--set", "control_hz=abc"]) == 2
    assert "control_hz: expected a number, got 'abc'" in capsys.readouterr().err
    assert not (tmp_path / "x" / "config.json").exists()  # nothing was started
    with pytest.raises(SystemExit):
        main([*base, "--checkpoint-freq", "-5"])
    with pytest.raises(ConfigError, match="policy_kwargs must be a YAML mapping"):
        train_rl("ppo", timesteps=10, out_dir=tmp_path / "y",
                 overrides=_overrides(corpus, policy_kwargs="dict(net_arch=[8])"))


def test_env_failing_in_its_process_gives_its_error(tmp_path):
    """Two spawn envs that cannot load their corpus: the corpus error, not a broken pipe."""
    from haru_sim.errors import RecordingError

    with pytest.raises(RecordingError, match="nonexistent: corpus folder not found"):
        train_rl("ppo", timesteps=10, out_dir=tmp_path / "z", n_envs=2,
                 overrides={"corpus": str(tmp_path / "nonexistent"), **ENV},
                 checkpoint_freq=0, eval_freq=0)
