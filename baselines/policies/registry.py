"""Reference policies by name: re-export of :mod:`fleet_env.control.policies.registry`."""

from fleet_env.control.policies.registry import DESCRIPTIONS, LABELS, POLICIES, make_policy

__all__ = ["DESCRIPTIONS", "LABELS", "POLICIES", "make_policy"]
