"""The RL-API contracts: PettingZoo, Gymnasium and Stable-Baselines3 checkers."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, seed_test

import fleet_env
from fleet_env.envs.registration import ENV_IDS

SHORT = dict(scenario="thesis_s2", max_cycles=120)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_parallel_api(n):
    parallel_api_test(fleet_env.parallel_env(n_followers=n, **SHORT), num_cycles=200)


@pytest.mark.parametrize("dynamics", ["known", "unknown"])
def test_aec_api_without_warnings(dynamics):
    env = fleet_env.env(n_followers=3, dynamics=dynamics, **SHORT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(env, num_cycles=200)
    assert not caught, [str(w.message) for w in caught]


def test_aec_seed_test():
    seed_test(lambda: fleet_env.env(n_followers=3, dynamics="unknown", randomize_dynamics=True,
                                     **SHORT), num_cycles=100)


def test_max_cycles():
    max_cycles_test(fleet_env)


def test_episode_truncates_at_scenario_end():
    env = fleet_env.parallel_env(n_followers=3, scenario="static", static_duration=2.0)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step({a: np.zeros(2) for a in env.agents})
        steps += 1
    assert steps == 40                      # 2 s at the default 0.05 s control period
    assert all(trunc.values()) and not any(term.values())


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env
    env = gym.make(env_id, max_cycles=50)
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_sb3_check_env(env_id):
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id, max_cycles=50)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")   # SB3 reports problems as warnings
        sb3_env_checker.check_env(env.unwrapped, warn=True)
    # The one accepted remark: actions are physical torques in [-5, 5] N m as the thesis
    # defines them (wrap with gymnasium.wrappers.RescaleAction for [-1, 1]).
    remarks = [str(w.message) for w in caught if "normalized Box action space" not in str(w.message)]
    assert not remarks, remarks


def test_gym_make_centralized_shapes():
    env = gym.make("fleet_env/LeaderFollower-v0", n_followers=4)
    obs, info = env.reset(seed=0)
    assert obs.shape == (4 * 24,) and obs.dtype == np.float32
    assert env.action_space.shape == (8,)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and info["radius_error"].shape == (4,)


def test_state_space():
    env = fleet_env.parallel_env(n_followers=4)
    env.reset(seed=0)
    state = env.state()
    assert env.state_space.contains(state)
    assert state.shape == (6 * 4 + 12,)
