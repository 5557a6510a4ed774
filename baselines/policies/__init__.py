"""Policies: the protocol every policy follows, the thesis's controllers, learned policies.

* :mod:`~baselines.policies.protocol`: :class:`Policy` (the members the evaluation harness
  and the env adapters use), :class:`BatchedPolicy` (a policy over many envs at once) and
  :class:`EnvSpec` (what a policy may know of the env).
* the thesis's reference controllers: :mod:`~baselines.policies.potential_field` (C1, C1-FF:
  potential field + feedback linearisation), :mod:`~baselines.policies.neural_adaptive` (C2,
  C2-PD: the online-tuned neural-network law), by name in :mod:`~baselines.policies.registry`;
* learned policies: :mod:`~baselines.policies.predict` (to and from Stable-Baselines3's
  ``predict``), :mod:`~baselines.policies.features` (body-frame observation features),
  :mod:`~baselines.policies.learned` (trained policy bundles on disk).

Imports: :mod:`fleet_env` (config, control laws, observation layout) and numpy; nothing from
the other subpackages of :mod:`baselines` (training and evaluation build on this one).
"""
