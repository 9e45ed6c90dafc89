"""The environment's spaces, info and docstring against the contract, and its bad-input errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from haru_sim.env import HaruMediationEnv
from haru_sim.errors import ConfigError
from haru_sim.mediation import contract


@pytest.fixture
def make_env(tiny_corpus, tiny_annotations):
    def make(**kw) -> HaruMediationEnv:
        return HaruMediationEnv(**{"corpus": str(tiny_corpus.root),
                                   "annotations": str(tiny_annotations),
                                   "episode_seconds": 4.0, **kw})
    return make


def test_dict_space_equals_the_contract_block_for_block(make_env):
    space = make_env(obs_mode="dict").observation_space
    assert isinstance(space, gym.spaces.Dict)
    assert list(space.spaces) == list(contract.OBS_BLOCKS)
    for name, block in contract.OBS_BLOCKS.items():
        box = space[name]
        assert box.shape == (len(block),) and box.dtype == np.float32
        for j, column in enumerate(block.columns):
            assert (box.low[j], box.high[j]) == (block.low[j], block.high[j]), column


def test_box_space_equals_the_contract_column_for_column(make_env):
    space = make_env(obs_mode="box").observation_space
    assert space.shape == (contract.OBS_SIZE,) and space.dtype == np.float32
    for column in contract.OBS_COLUMNS:
        block = contract.OBS_BLOCKS[contract.block_of(column)]
        j = block.index(column)
        i = contract.flat_index(column)
        assert (space.low[i], space.high[i]) == (block.low[j], block.high[j]), column


def test_observations_of_both_modes_agree_by_name(make_env):
    box, _ = make_env(obs_mode="box").reset(seed=4)
    dct, _ = make_env(obs_mode="dict").reset(seed=4)
    a, b = contract.ObsView(box), contract.ObsView(dct)
    for column in contract.OBS_COLUMNS:
        assert a[column] == b[column], column


def test_action_spaces_follow_the_contract(make_env):
    assert make_env().action_space == gym.spaces.MultiDiscrete(list(contract.ACTION_NVEC))
    assert make_env(action_mode="discrete").action_space.n == int(np.prod(contract.ACTION_NVEC))
    env = make_env(action_mode="discrete")
    env.reset(seed=0)
    _, _, _, _, info = env.step(contract.encode_discrete(contract.GAZE_B, contract.ADDRESS_A))
    assert info["robot_speaking"]


def test_info_keys_and_reward_terms_are_the_contracts(make_env):
    env = make_env()
    env.reset(seed=0)
    truncated = False
    while not truncated:
        _, reward, _, truncated, info = env.step(env.action_space.sample())
        assert set(contract.STEP_INFO_KEYS) <= set(info)
        assert tuple(info["reward_terms"]) == contract.REWARD_TERMS
    assert set(contract.FINAL_INFO_KEYS) <= set(info)


def test_docstring_names_every_column_and_reward_term():
    doc = HaruMediationEnv.__doc__
    for section in ("## Description", "## Action Space", "## Observation Space", "## Rewards",
                    "## Starting State", "## Episode End", "## Arguments", "## Version History"):
        assert section in doc
    for name in (*contract.OBS_COLUMNS, *contract.REWARD_TERMS, *contract.STEP_INFO_KEYS):
        assert name in doc, name


def test_unknown_reset_options_list_the_valid_ones(make_env):
    env = make_env()
    with pytest.raises(ConfigError, match="start_seconds.*valid: dialogue_id, start_s"):
        env.reset(seed=0, options={"start_seconds": 1.0})
    env.reset(seed=0, options={"dialogue_id": "tiny-0", "start_s": 2.0})
    assert env.episode.start_s == 2.0


def test_episode_longer_than_the_dialogue_is_an_error(make_env):
    env = make_env(episode_seconds=30.0)  # the tiny dialogues last 24 s
    with pytest.raises(ConfigError, match=r"episode_seconds=30 .*'tiny-\d' .*24\.00 s"):
        env.reset(seed=0)
    env = make_env(episode_seconds=24.0)  # exactly the dialogue: fine
    env.reset(seed=0)
    assert env.episode.duration_s == pytest.approx(24.0)
    env = make_env(episode_seconds=None)  # null: the whole dialogue
    env.reset(seed=0)
    assert env.episode.duration_s == pytest.approx(24.0)


def test_p_silence_is_one_vap_column_with_a_neutral_value_and_an_annotation_array():
    block = contract.OBS_BLOCKS["vap"]
    assert block.columns[-1] == "p_silence" and len(contract.NEUTRAL_VAP_ROW) == len(block)
    assert contract.NEUTRAL_VAP_ROW[block.index("p_silence")] == 0.0  # nothing perceived yet
    assert contract.P_SILENCE_BINS == 3
    assert "p_silence" in contract.ANNOTATION_KEYS
    rows = np.random.default_rng(0).random((7, len(block))).astype(np.float32)
    arrays = contract.annotation_arrays(rows)
    assert set(arrays) == set(contract.ANNOTATION_KEYS) and arrays["p_silence"].shape == (7,)
    np.testing.assert_array_equal(contract.vap_row_block(arrays), rows)
    by_stem = {contract.ANNOTATION_STEMS[k]: v for k, v in arrays.items()}
    np.testing.assert_array_equal(contract.vap_row_block(by_stem), rows)
    with pytest.raises(ConfigError, match="p_silence"):
        contract.vap_row_block({k: v for k, v in arrays.items() if k != "p_silence"})


def test_every_mode_observes_p_silence_in_range(make_env):
    for mode in ("precomputed", "oracle", "va_only"):
        for response in ("open_loop", "closed_loop"):
            env = make_env(perception=mode, response=response)
            env.reset(seed=1)
            values = []
            for k in range(40):
                obs, *_ = env.step(np.array([2, 1 if k == 10 else 0]))
                values.append(contract.ObsView(obs)["p_silence"])
            assert all(0.0 <= v <= 1.0 for v in values), (mode, response)
            assert len(set(values)) > 1, (mode, response)  # it moves with the conversation
