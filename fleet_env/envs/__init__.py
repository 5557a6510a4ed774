"""Adapters: the RL-API views of the batched core."""

from typing import Any

from fleet_env.envs.centralized import CentralizedFleetEnv
from fleet_env.envs.parallel import FleetParallelEnv, env, parallel_env
from fleet_env.envs.vector import FleetVectorEnv, vector_env


def sb3_vec_env(num_envs: int = 1, **kwargs: Any):
    """``num_envs`` fleets as one Stable-Baselines3 ``VecEnv`` with one sub-env per follower
    (:class:`fleet_env.envs.sb3.FleetSB3VecEnv`); keyword arguments are ``FleetConfig``
    fields and ``backend``. Imports stable_baselines3 (the ``rl`` extra) on first use."""
    from fleet_env.envs.sb3 import FleetSB3VecEnv

    return FleetSB3VecEnv(num_envs=num_envs, **kwargs)


__all__ = ["CentralizedFleetEnv", "FleetParallelEnv", "FleetVectorEnv", "env", "parallel_env",
           "sb3_vec_env", "vector_env"]
