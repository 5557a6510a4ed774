"""A real client: Stable-Baselines3 PPO trains on the env (SuperSuit and the Gymnasium id)."""

import gymnasium as gym
import numpy as np
import pytest

import fleet_env

sb3 = pytest.importorskip("stable_baselines3", reason="needs the 'rl' extra (stable-baselines3)")
ss = pytest.importorskip("supersuit", reason="needs the 'rl' extra (supersuit)")


def test_ppo_trains_on_parallel_env_through_supersuit(tmp_path):
    env = fleet_env.parallel_env(n_followers=3, max_cycles=200)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit's ConcatVecEnv has no seed(): seed torch/numpy directly, not through PPO.
    sb3.common.utils.set_random_seed(0)
    model = sb3.PPO("MlpPolicy", vec, n_steps=256, batch_size=256, n_epochs=2, device="cpu",
                    verbose=0)
    model.learn(total_timesteps=3000)
    assert model.num_timesteps >= 3000
    obs = vec.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (6, 2) and np.isfinite(actions).all()
    path = tmp_path / "ppo_parallel"
    model.save(path)
    reloaded = sb3.PPO.load(path, device="cpu")
    np.testing.assert_array_equal(reloaded.predict(obs, deterministic=True)[0], actions)
    vec.close()


def test_ppo_trains_on_gymnasium_id():
    env = gym.make("fleet_env/LeaderFollower-v0", n_followers=3, max_cycles=200)
    env = gym.wrappers.RescaleAction(env, -1.0, 1.0)
    model = sb3.PPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0,
                    device="cpu", verbose=0)
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048
