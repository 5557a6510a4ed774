"""The thesis's reference controllers as batched policies over observations.

* :mod:`~fleet_env.control.policies.base`: :class:`EnvSpec` (what a policy may know of the
  env) and :class:`BatchedPolicy` (seeding, validation, the dict form, the action modes);
* :mod:`~fleet_env.control.policies.targets`: a follower's formation target from its
  observation (fleet tasks, issue 12);
* :mod:`~fleet_env.control.policies.potential_field` (C1, C1-FF) and
  :mod:`~fleet_env.control.policies.neural_adaptive` (C2, C2-PD), by name in
  :mod:`~fleet_env.control.policies.registry`;
* :mod:`~fleet_env.control.policies.obstacles`: where a policy learns the obstacles it avoids
  (``obstacle_knowledge``: the env's map, the follower's sensor, or none; issue 13).

They live in ``fleet_env`` (not only in ``baselines``, which re-exports them) because the env's
``action_mode="residual"`` adds the policy's action to one of them (:mod:`fleet_env.actions`),
and ``fleet_env`` never imports ``baselines``. Imports: config, the control laws, the
observation layout; nothing of the simulator or the adapters (the ``"map"`` knowledge holds
the env's ``known_obstacles`` method, found on the env given to ``make_policy``).
"""

from fleet_env.control.policies.base import BatchedPolicy, EnvSpec
from fleet_env.control.policies.neural_adaptive import NeuralAdaptivePolicy
from fleet_env.control.policies.potential_field import PotentialFieldPolicy
from fleet_env.control.policies.registry import DESCRIPTIONS, LABELS, POLICIES, make_policy

__all__ = ["DESCRIPTIONS", "LABELS", "POLICIES", "BatchedPolicy", "EnvSpec",
           "NeuralAdaptivePolicy", "PotentialFieldPolicy", "make_policy"]
