"""The fleet as a TorchRL environment through TorchRL's own ``PettingZooWrapper``.

TorchRL builds each agent's ``info`` spec from the infos of a reset and then expects every step
to report exactly those keys; the fleet's ParallelEnv reports the same keys after a reset (the
reward terms as 0.0) as after a step, so it is wrapped directly.

>>> env = make_torchrl_env(n_followers=3, max_cycles=200)      # doctest: +SKIP
>>> td = env.rollout(10)   # td["follower", "observation"]: (10, 3, 24)
"""

from __future__ import annotations

from typing import Any


def make_torchrl_env(seed: int | None = 0, device: str = "cpu", **config: Any):
    """``torchrl.envs.PettingZooWrapper`` over ``fleet_env.parallel_env(**config)``: one group
    ``"follower"`` (observations ``(N, 12 + 3k)``, actions ``(N, 2)``), the global state
    (``return_state``), no agent masks (followers never leave an episode early); its tensors
    on ``device``."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import fleet_env

    return PettingZooWrapper(env=fleet_env.parallel_env(**config), return_state=True,
                             use_mask=False, categorical_actions=False, seed=seed,
                             device=device)
