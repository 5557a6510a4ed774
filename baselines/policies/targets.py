"""Re-export of :mod:`fleet_env.control.policies.targets` (the module moved there so that the
env's residual action mode can use the reference controllers)."""

from fleet_env.control.policies.targets import LEADER_HORIZON, FollowerTarget, follower_target

__all__ = ["LEADER_HORIZON", "FollowerTarget", "follower_target"]
