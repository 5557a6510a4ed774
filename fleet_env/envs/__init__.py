"""Adapters: the RL-API views of the batched core (PettingZoo ParallelEnv and AEC, the
centralized Gymnasium env and its ids, the Gymnasium vector env, the SB3 VecEnv).

They convert dicts, spaces and seeds and check the input at the API boundary; the physics,
observations and rewards are the core's (:mod:`fleet_env.sim`). Imports: the rest of
:mod:`fleet_env`, gymnasium, pettingzoo; Stable-Baselines3 only in :mod:`fleet_env.envs.sb3`,
which nothing imports until :func:`sb3_vec_env` is called."""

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
