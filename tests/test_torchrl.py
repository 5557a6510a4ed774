"""TorchRL's PettingZooWrapper on the fleet: spec check and a rollout."""

import pytest

torch = pytest.importorskip("torch", reason="needs torch (the 'torchrl' extra)")
pytest.importorskip("torchrl", reason="needs the 'torchrl' extra")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from baselines.training.torchrl_env import make_torchrl_env  # noqa: E402


def test_check_env_specs_and_a_rollout():
    env = make_torchrl_env(n_followers=3, max_cycles=30, seed=0)
    check_env_specs(env, seed=0)
    td = env.rollout(50, break_when_any_done=True)
    assert td.batch_size == torch.Size([30])                # stopped at the episode's end
    assert td["follower", "observation"].shape == (30, 3, 24)
    assert td["follower", "action"].shape == (30, 3, 2)
    assert td["next", "follower", "reward"].shape == (30, 3, 1)
    assert td["next", "follower", "truncated"][-1].all()
    assert not td["next", "follower", "done"][:-1].any()
    assert (td["next", "follower", "reward"] <= 0).all()   # potential, effort, collisions
    assert td["state"].shape[0] == 30
    info = td["next", "follower", "info"]
    assert "radius_error" in info.keys() and "reward_effort" in info.keys()


def test_same_seed_same_rollout():
    def policy(td):   # deterministic and state-dependent: push away from the leader estimate
        obs = td["follower", "observation"]
        return td.set(("follower", "action"), torch.tanh(obs[..., :2]))

    def run():
        env = make_torchrl_env(n_followers=3, max_cycles=20, seed=4)
        return env.rollout(20, policy=policy)["next", "follower", "observation"]

    assert torch.equal(run(), run())
