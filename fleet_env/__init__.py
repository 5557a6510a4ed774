"""fleet_env: leader-follower formation control with EKF-SLAM as a multi-agent RL environment.

>>> import fleet_env, gymnasium as gym
>>> par = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2")   # PettingZoo ParallelEnv
>>> aec = fleet_env.env(n_followers=3)                                   # PettingZoo AEC
>>> single = gym.make("fleet_env/LeaderFollower-v0", n_followers=4)      # centralized view

The environment library, in layers (a module imports only from its own layer or below;
``tests/test_layering.py`` checks it):

* bottom, numpy only: :mod:`~fleet_env.validation`, :mod:`~fleet_env.geometry`,
  :mod:`~fleet_env.noise`;
* models and estimation: :mod:`~fleet_env.dynamics`, :mod:`~fleet_env.formation`,
  :mod:`fleet_env.slam`, :mod:`fleet_env.control` (each cites the SPEC equations it
  implements);
* the task: :mod:`~fleet_env.config` (composes the models' own config types),
  :mod:`~fleet_env.scenarios`, :mod:`~fleet_env.tasks`;
* simulation: :mod:`~fleet_env.kernel` (the fused numba step) and :mod:`~fleet_env.numpy_step`
  (the same step in numpy), :mod:`~fleet_env.sim` (the one batched core),
  :mod:`~fleet_env.leader_slam`, :mod:`~fleet_env.localization`, :mod:`~fleet_env.recording`;
* adapters: :mod:`fleet_env.envs` (PettingZoo, Gymnasium, vector, SB3) and
  :mod:`fleet_env.render` — the only places that import gymnasium, pettingzoo, pygame or
  matplotlib.

``fleet_env`` never imports ``baselines`` or ``benchmarks``.
"""

from fleet_env._version import __version__
from fleet_env.config import FleetConfig, RobotParams, SlamSettings, UnknownPlant, make_config
from fleet_env.envs import (CentralizedFleetEnv, FleetParallelEnv, FleetVectorEnv, env,
                            parallel_env, sb3_vec_env, vector_env)
from fleet_env.envs.registration import register_envs

register_envs()

__all__ = ["CentralizedFleetEnv", "FleetConfig", "FleetParallelEnv", "FleetVectorEnv",
           "RobotParams", "SlamSettings", "UnknownPlant", "env", "make_config", "parallel_env",
           "sb3_vec_env", "vector_env", "__version__"]
