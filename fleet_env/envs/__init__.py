"""Adapters: the RL-API views of the batched core."""

from fleet_env.envs.centralized import CentralizedFleetEnv
from fleet_env.envs.parallel import FleetParallelEnv, env, parallel_env

__all__ = ["CentralizedFleetEnv", "FleetParallelEnv", "env", "parallel_env"]
