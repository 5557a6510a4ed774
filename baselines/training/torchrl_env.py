"""The fleet as a TorchRL environment through TorchRL's own ``PettingZooWrapper``.

TorchRL builds each agent's ``info`` spec from the infos of a reset and then expects every step
to report exactly those keys. The fleet's ParallelEnv reports its metrics at a reset and adds
the reward terms (``reward_potential``, ``reward_effort``, ``reward_collision``,
``collisions``, ``clipped_torques``) after a step, which PettingZoo allows.
:class:`SameInfoKeys` fills the reward terms of a reset with 0.0 (nothing has been paid yet),
so that the infos have one set of keys throughout; everything else is passed through.

>>> env = make_torchrl_env(n_followers=3, max_cycles=200)      # doctest: +SKIP
>>> td = env.rollout(10)   # td["follower", "observation"]: (10, 3, 24)
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.wrappers import BaseParallelWrapper

from fleet_env.tasks import REWARD_KEYS


class SameInfoKeys(BaseParallelWrapper):
    """A ParallelEnv whose reset infos also hold the step-only reward keys (as 0.0)."""

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        padded = {agent: {**dict.fromkeys(REWARD_KEYS, 0.0), **info}
                  for agent, info in infos.items()}
        return observations, padded


def make_torchrl_env(seed: int | None = 0, **config: Any):
    """``torchrl.envs.PettingZooWrapper`` over ``fleet_env.parallel_env(**config)``: one group
    ``"follower"`` (observations ``(N, 12 + 3k)``, actions ``(N, 2)``), the global state
    (``return_state``), no agent masks (followers never leave an episode early)."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import fleet_env

    return PettingZooWrapper(env=SameInfoKeys(fleet_env.parallel_env(**config)),
                             return_state=True, use_mask=False, categorical_actions=False,
                             seed=seed)
