"""fleet_env: leader-follower formation control with EKF-SLAM as a multi-agent RL environment.

>>> import fleet_env, gymnasium as gym
>>> par = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2")   # PettingZoo ParallelEnv
>>> aec = fleet_env.env(n_followers=3)                                   # PettingZoo AEC
>>> single = gym.make("fleet_env/LeaderFollower-v0", n_followers=4)      # centralized view
"""

from fleet_env.config import FleetConfig, RobotParams, SlamSettings, UnknownPlant, make_config
from fleet_env.envs import (CentralizedFleetEnv, FleetParallelEnv, FleetVectorEnv, env,
                            parallel_env, sb3_vec_env, vector_env)
from fleet_env.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["CentralizedFleetEnv", "FleetConfig", "FleetParallelEnv", "FleetVectorEnv",
           "RobotParams", "SlamSettings", "UnknownPlant", "env", "make_config", "parallel_env",
           "sb3_vec_env", "vector_env", "__version__"]
