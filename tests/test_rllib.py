"""Ray RLlib: one multi-agent PPO iteration (shared policy) on the ParallelEnv."""

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="needs the 'rllib' extra (ray[rllib])")
pytest.importorskip("ray.rllib", reason="needs the 'rllib' extra (ray[rllib])")

from baselines.training.rllib_ppo import (  # noqa: E402
    SHARED_MODULE,
    RLlibSettings,
    env_creator,
    shared_policy,
    train_rllib,
)


@pytest.fixture(scope="module")
def ray_session():
    """One local Ray instance for this module (starting one takes seconds), shut down before
    another module starts its own (tests/test_rllib_cluster.py)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_env_creator_gives_a_multi_agent_env_and_one_shared_module():
    env = env_creator({"n_followers": 3, "max_cycles": 5})
    obs, infos = env.reset(seed=0)
    assert sorted(obs) == ["follower_0", "follower_1", "follower_2"]
    assert {shared_policy(agent) for agent in obs} == {SHARED_MODULE}
    actions = {agent: np.zeros(2, dtype=np.float32) for agent in obs}
    for _ in range(5):
        obs, rewards, terminateds, truncateds, infos = env.step(actions)
    assert truncateds["__all__"] and not terminateds["__all__"]


def test_settings_are_validated():
    with pytest.raises(ValueError, match="minibatch_size"):
        RLlibSettings(train_batch_size=100, minibatch_size=200)
    with pytest.raises(ValueError, match="num_env_runners"):
        RLlibSettings(num_env_runners=-1)
    with pytest.raises(TypeError, match="unknown config"):
        RLlibSettings(env=(("no_such_field", 1),))


@pytest.mark.slow
def test_one_training_iteration_with_one_env_runner(ray_session, tmp_path):
    settings = RLlibSettings(env=(("n_followers", 3), ("max_cycles", 50)), iterations=1,
                             num_env_runners=1, train_batch_size=300, minibatch_size=100,
                             num_epochs=1)
    result = train_rllib(settings, out=tmp_path, verbose=False)
    assert len(result.returns) == 1 and np.isfinite(result.returns[0])
    assert result.timesteps[0] >= 300 // 3     # env steps: all three followers step at once
    assert result.checkpoint is not None and result.checkpoint.is_dir()
    assert ray.is_initialized()                # the module's instance is left running
