"""The learned policy: the shipped PPO model loads through its agent preset and acts on either
observation mode; a model reads its observation columns by name (the recorded list, or the
legacy 30-column layout), so it survives a contract with more columns and names a missing one;
bad model files give typed errors. (Training: tests/training.)"""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import OBS_BLOCKS, OBS_COLUMNS, as_obs_dict, encode_discrete
from haru_sim.paths import AGENTS_DIR
from haru_sim.policies import LearnedPolicy, learned, load_agent, make_policy, policy_entry

# The earlier PPO (Discrete(9)), saved before models recorded their observation columns.
LEGACY = AGENTS_DIR / "rl" / "ppo_default" / "model.zip"


def _observations(n: int = 50, seed: int = 0) -> list[np.ndarray]:
    """Flat observations within each block's bounds."""
    rng = np.random.default_rng(seed)
    lows = np.concatenate([b.low_array() for b in OBS_BLOCKS.values()])
    highs = np.concatenate([b.high_array() for b in OBS_BLOCKS.values()])
    return [rng.uniform(lows, highs).astype(np.float32) for _ in range(n)]


def test_shipped_ppo_preset_loads_and_acts():
    """agents/ppo.yaml: the PPO (warm-started by cloning) trained on the recorded 31 columns,
    4 stacked decisions, one decision every 4 steps, factorised actions."""
    preset = load_agent("ppo")
    assert preset.policy == "rl" and preset.params["algo"] == "ppo"
    assert "ppo_bc_mediation" in preset.params["path"]
    assert policy_entry("rl").cls is LearnedPolicy
    pol = preset.build()
    assert isinstance(pol, LearnedPolicy) and pol.name == "ppo" and pol.config.model_hash
    assert not pol._discrete and pol.columns == OBS_COLUMNS
    assert (pol.frame_stack, pol.action_repeat) == (4, 4)
    runs = []
    for as_dict in (False, True):  # the Dict observation acts as the flat one
        pol.reset(0)
        runs.append(np.array([pol.act(as_obs_dict(o) if as_dict else o, {})
                              for o in _observations(40)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0].shape == (40, 2) and runs[0].min() >= 0 and runs[0].max() <= 2
    assert (runs[0][1:4] == runs[0][0]).all()  # the first decision held for 4 steps


def test_legacy_discrete_ppo_loads_and_acts():
    """agents/rl/ppo_default: saved before models recorded their columns, Discrete(9)."""
    pol = make_policy("rl", path=str(LEGACY))
    assert isinstance(pol, LearnedPolicy) and pol.config.model_hash
    assert pol._discrete  # trained on Discrete(9)
    pol.reset(0)
    acts = []
    for flat in _observations():
        a = pol.act(flat, {})
        # The Dict observation acts the same (flattened in the contract's order).
        np.testing.assert_array_equal(pol.act(as_obs_dict(flat), {}), a)
        # The model's own Discrete index maps to [gaze, intervention] by the contract's rule.
        # (on the columns it was trained on, picked by name)
        index, _ = pol.model.predict(pol.observe(flat), deterministic=True)
        assert encode_discrete(*a) == int(index)
        acts.append(a)
    acts = np.array(acts)
    assert acts.shape == (50, 2) and acts.dtype == np.int64
    assert acts.min() >= 0 and acts.max() <= 2


def test_learned_policy_errors(tmp_path):
    with pytest.raises(ConfigError, match="params.path"):
        make_policy("rl")
    with pytest.raises(ConfigError, match="not found"):
        make_policy("rl", path="/nonexistent/model.zip")
    with pytest.raises(ConfigError, match="algo must be one of"):
        make_policy("rl", path=str(LEGACY), algo="sac")
    with pytest.raises(ConfigError, match="unknown parameter"):
        make_policy("rl", path=str(LEGACY), model_hash="x")  # computed, not a parameter
    bad = tmp_path / "broken.zip"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(ConfigError, match="not a loadable PPO model"):
        make_policy("rl", path=str(bad))


def test_learned_policy_refuses_other_spaces(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    env = gym.make("CartPole-v1")
    path = tmp_path / "cartpole.zip"
    PPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu").save(path)
    with pytest.raises(ConfigError, match=r"30 columns, a Box of shape \(30,\)"):
        make_policy("rl", path=str(path))


def test_shipped_ppo_reads_the_legacy_columns_by_name():
    pol = make_policy("rl", path=str(LEGACY))
    # Saved before models recorded their columns: the frozen 30-column layout.
    assert pol.columns == learned.LEGACY_OBS_COLUMNS and pol.frame_stack == 1
    assert all(c in learned.OBS_COLUMNS for c in pol.columns)


def _fake_contract(monkeypatch, columns):
    """The learned policy as it would run against a contract whose flat columns are
    ``columns`` (observations handed to it flat in that order)."""
    monkeypatch.setattr(learned, "OBS_COLUMNS", tuple(columns))
    monkeypatch.setattr(learned, "flat_index", tuple(columns).index)
    monkeypatch.setattr(learned, "as_obs_dict", lambda obs: obs)
    monkeypatch.setattr(learned, "flatten_obs", lambda obs: np.asarray(obs, np.float32))


def test_shipped_ppo_keeps_acting_when_the_vap_block_gains_a_column(monkeypatch):
    legacy = learned.LEGACY_OBS_COLUMNS
    by_name = [dict(zip(OBS_COLUMNS, o, strict=True)) for o in _observations(30)]
    wider = (*legacy[:8], "p_silence", *legacy[8:])  # the vap block gains a column
    _fake_contract(monkeypatch, wider)
    pol = learned.LearnedPolicy(learned.LearnedConfig(path=str(LEGACY)))
    rng = np.random.default_rng(1)
    for row in by_name:
        old = np.array([row[c] for c in legacy], np.float32)
        new = np.concatenate([old[:8], rng.uniform(0, 1, 1), old[8:]]).astype(np.float32)
        index, _ = pol.model.predict(old, deterministic=True)
        assert encode_discrete(*pol.act(new, {})) == int(index)


def test_a_column_the_contract_lost_is_named(monkeypatch):
    _fake_contract(monkeypatch, [c for c in learned.LEGACY_OBS_COLUMNS if c != "p_bc_B"])
    with pytest.raises(ConfigError, match=r"column\(s\) \['p_bc_B'\]"):
        learned.LearnedPolicy(learned.LearnedConfig(path=str(LEGACY)))


def test_recorded_columns_and_frame_stack_are_read_by_name(tmp_path):
    """A model that recorded a few columns in its own order (and a stack of 3) is fed exactly
    those values, oldest frame first, the first frame repeated at an episode's start."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    columns = ["gaze_on_B", "va_prob_A", "current_mutual_silence_s"]

    class Probe(gym.Env):
        observation_space = gym.spaces.Box(-100, 100, (3, len(columns)), np.float32)
        action_space = gym.spaces.MultiDiscrete([3, 3])

    model = PPO("MlpPolicy", Probe(), n_steps=8, batch_size=8, device="cpu")
    learned.record_observation_layout(model, columns, frame_stack=3)
    path = tmp_path / "probe.zip"
    model.save(path)
    pol = make_policy("rl", path=str(path))
    assert pol.columns == tuple(columns) and pol.frame_stack == 3
    obs = _observations(3, seed=4)
    pick = [learned.flat_index(c) for c in columns]
    first = pol.observe(as_obs_dict(obs[0]))
    np.testing.assert_array_equal(first, np.stack([obs[0][pick]] * 3))
    pol.observe(obs[1])
    np.testing.assert_array_equal(pol.observe(obs[2]), np.stack([o[pick] for o in obs]))
    pol.reset(0)  # a new episode starts a new stack
    np.testing.assert_array_equal(pol.observe(obs[2]), np.stack([obs[2][pick]] * 3))
    assert pol.act(obs[1], {}).shape == (2,)
