"""Re-export of :mod:`fleet_env.control.policies.potential_field` (C1, C1-FF)."""

from fleet_env.control.policies.potential_field import PotentialFieldPolicy

__all__ = ["PotentialFieldPolicy"]
