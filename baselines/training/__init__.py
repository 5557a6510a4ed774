"""Training learned policies on the fleet task.

* :mod:`~baselines.training.stable_baselines`: Stable-Baselines3 PPO (one policy shared by
  the followers) and SAC (centralized), the ``fleet-env train`` job;
* :mod:`~baselines.training.vec_wrappers`: the SB3 ``VecEnv`` pieces those runs need;
* :mod:`~baselines.training.mixed_team`: ``baselines/MixedTeam-v0``, one learning follower
  among reference-controlled ones;
* :mod:`~baselines.training.rllib_ppo` (Ray RLlib) and :mod:`~baselines.training.torchrl_env`
  (TorchRL) on the PettingZoo view; :mod:`~baselines.training.ray_cluster`: a local multi-node
  Ray cluster and env runners spread over a cluster's nodes;
* :mod:`~baselines.training.benchmarl_task`: the fleet as a BenchMARL task, MAPPO, IPPO and
  MASAC with a centralized critic on the global ``state()``;
* :mod:`~baselines.training.learning_study`: the committed learning study.

Imports: :mod:`fleet_env`, :mod:`baselines.policies`, :mod:`baselines.evaluation` (the study
evaluates what it trains) and the learning libraries, the latter only inside the functions
that need them, so importing this package costs nothing without the ``rl`` extra.
"""
