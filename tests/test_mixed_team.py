"""The mixed-team Gymnasium id: one learning follower among reference-controlled ones."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import baselines
import fleet_env
from baselines.training.mixed_team import ENV_ID, MixedTeamEnv

SHORT = dict(n_followers=3, scenario="thesis_s2", max_cycles=60)


def test_registered_and_made_through_the_module_prefix():
    env = gym.make(f"baselines:{ENV_ID}", teammates="nn_adaptive", learner=2, **SHORT)
    assert isinstance(env.unwrapped, MixedTeamEnv)
    assert env.unwrapped.learner == "follower_2"
    assert env.observation_space.shape == (24,) and env.action_space.shape == (2,)
    check_env(env.unwrapped, skip_render_check=True)


def test_learner_acting_like_its_teammates_reproduces_the_all_reference_fleet():
    seed, steps = 7, 60
    fleet = fleet_env.parallel_env(**SHORT)
    reference = baselines.make_policy("pf_fbl_ff", fleet)
    obs, _ = fleet.reset(seed=seed)
    reference.reset(seed)
    expected_obs, expected_rewards = [], []
    for _ in range(steps):
        obs, rewards, *_ = fleet.step(reference.act(obs))
        expected_obs.append(obs["follower_1"])
        expected_rewards.append(rewards["follower_1"])

    env = MixedTeamEnv(teammates="pf_fbl_ff", learner=1, **SHORT)
    # C1-FF is stateless and decentralized: the learner's C1-FF action from its observation
    mirror = baselines.make_policy("pf_fbl_ff", env.fleet)
    mirror.reset(seed)
    observation, _ = env.reset(seed=seed)
    for k in range(steps):
        action = mirror.act(dict.fromkeys(env.fleet.possible_agents, observation))["follower_1"]
        observation, reward, terminated, truncated, info = env.step(action)
        np.testing.assert_array_equal(observation, expected_obs[k])
        assert reward == expected_rewards[k]
    assert truncated and not terminated


def test_team_reward_and_info():
    action = np.array([1.0, -0.5], dtype=np.float32)
    team = MixedTeamEnv(reward="team", **SHORT)
    team.reset(seed=0)
    _, team_reward, _, _, info = team.step(action)
    own = MixedTeamEnv(**SHORT)
    own.reset(seed=0)
    _, own_reward, _, _, own_info = own.step(action)
    fleet = fleet_env.parallel_env(**SHORT)
    obs, _ = fleet.reset(seed=0)
    teammates = baselines.make_policy("pf_fbl_ff", fleet)
    teammates.reset(0)
    actions = {**teammates.act(obs), "follower_0": action}
    _, rewards, _, _, infos = fleet.step(actions)
    assert own_reward == rewards["follower_0"]
    assert team_reward == info["team_reward"] == pytest.approx(sum(rewards.values()))
    assert own_info["team_reward"] == info["team_reward"]
    assert own_info["radius_error"] == infos["follower_0"]["radius_error"]


def test_seeded_resets_are_reproducible_and_unseeded_ones_continue():
    def run(env, seed):
        out = [env.reset(seed=seed)[0]]
        for _ in range(2):
            for _ in range(5):
                out.append(env.step(np.array([0.5, -0.5], dtype=np.float32))[0])
            out.append(env.reset()[0])
        return np.stack(out)

    a = run(MixedTeamEnv(teammates="nn_adaptive", **SHORT), 3)
    b = run(MixedTeamEnv(teammates="nn_adaptive", **SHORT), 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0], a[6])          # a new episode's start


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="learner"):
        MixedTeamEnv(learner=3, **SHORT)
    with pytest.raises(ValueError, match="reward"):
        MixedTeamEnv(reward="mine", **SHORT)
    with pytest.raises(ValueError, match="unknown teammates"):
        MixedTeamEnv(teammates="pid", **SHORT)
    with pytest.raises(TypeError, match="teammates"):
        MixedTeamEnv(teammates=42, **SHORT)
    other = baselines.make_policy("pf_fbl", fleet_env.parallel_env(n_followers=4))
    with pytest.raises(ValueError, match="acts for"):
        MixedTeamEnv(teammates=other, **SHORT)
    env = MixedTeamEnv(**SHORT)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))
