"""Where a reference policy learns the obstacles it avoids (issue 13, docs/obstacles.md).

Every source gives the same thing, the obstacle points ``o - p`` (B, N, P, 2) [m] around each
follower with a validity mask (B, N, P), which :func:`fleet_env.control.avoidance.repulsion_force`
turns into the FIRAS repulsion; ``obstacle_knowledge`` picks the source:

* ``"map"``: the true map, from the env's ``known_obstacles()`` (the nearest surface point of
  each disc near a follower, computed from the true positions): :class:`MapObstacles`;
* ``"sensor"``: the follower's own sensor block, the last columns of its observation
  (``follower_sensor="nearest"``: ``2k`` world-frame offsets then ``k`` mask flags;
  ``"lidar"``: ``lidar_beams`` normalised ranges, one point per local minimum of the scan,
  :func:`fleet_env.control.avoidance.lidar_points`): :class:`SensorObstacles`;
* ``"none"``: no avoidance (the laws are then exactly those of the empty world).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from fleet_env.control.avoidance import lidar_points
from fleet_env.config import FleetConfig
from fleet_env.tasks import ObservationLayout
from fleet_env.world import ObstacleWorld

#: The values of ``make_policy(..., obstacle_knowledge=...)``.
KNOWLEDGE = ("map", "sensor", "none")

#: ``known_obstacles() -> (offsets (B, N, k, 2), mask (B, N, k))`` of an env.
ObstacleProvider = Callable[[], tuple[np.ndarray, np.ndarray]]


def default_knowledge(world: ObstacleWorld) -> str:
    """``"map"`` when the world holds obstacles, else ``"none"`` (``make_policy``'s default)."""
    return "map" if world.has_obstacles else "none"


def reference_knowledge(world: ObstacleWorld) -> str:
    """What the env's residual reference controller knows: it acts on observations only (the
    action interface holds no simulator), so its follower's sensor when the world has
    obstacles and a sensor, else nothing."""
    return "sensor" if world.has_obstacles and world.follower_sensor != "none" else "none"


def sensor_columns(layout: ObservationLayout, world: ObstacleWorld) -> slice:
    """The follower-sensor block's columns of the observation (``layout.sensor_block``).

    ``ValueError`` if the layout carries no block of ``world``'s sensor (the policy would
    read other fields)."""
    if world.follower_sensor == "none" or layout.sensor != world.follower_sensor:
        raise ValueError(f"obstacle_knowledge='sensor': the observation layout (sensor "
                         f"{layout.sensor!r}) carries no {world.follower_sensor!r} block")
    return layout.sensor_block


def sensed_obstacle_points(block: np.ndarray, heading: np.ndarray, world: ObstacleWorld
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle points ``o - p`` (..., P, 2) [m] and mask (..., P) of sensor blocks (..., W).

    ``"nearest"``: the block's k offsets and flags (``> 0.5``); ``"lidar"``: the beams'
    endpoints in the world frame (``heading`` (...) [rad]) masked to the scan's local minima.
    """
    if world.follower_sensor == "nearest":
        k = world.nearest_obstacles
        offsets = block[..., :2 * k].reshape(block.shape[:-1] + (k, 2))
        return offsets, block[..., 2 * k:3 * k] > 0.5
    if world.follower_sensor == "lidar":
        return lidar_points(block, heading, world.lidar_range)
    raise ValueError("follower_sensor='none' has no sensor block")


class SensorObstacles:
    """``"sensor"`` knowledge: each follower's points from its own observation only."""

    knowledge = "sensor"

    def __init__(self, layout: ObservationLayout, world: ObstacleWorld) -> None:
        self.world = world
        self.columns = sensor_columns(layout, world)

    def __call__(self, obs: np.ndarray, view: dict[str, np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray]:
        return sensed_obstacle_points(obs[..., self.columns], view["heading"], self.world)


class MapObstacles:
    """``"map"`` knowledge: the env's true obstacle map through ``provider`` (None: a policy
    made from a config, bound to its simulator's map later, e.g. by the batched rollout)."""

    knowledge = "map"

    def __init__(self, provider: ObstacleProvider | None) -> None:
        self.provider = provider

    def __call__(self, obs: np.ndarray, view: dict[str, np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray]:
        if self.provider is None:
            raise ValueError("obstacle_knowledge='map' needs the env's obstacle map (a "
                             "known_obstacles() method): make the policy from the env, or "
                             "bind it with policy.bind_obstacle_map(simulator.known_obstacles)"
                             "; or choose obstacle_knowledge='sensor' or 'none'")
        offsets, mask = self.provider()
        offsets, mask = np.asarray(offsets, dtype=np.float64), np.asarray(mask, dtype=bool)
        batch = obs.shape[:-1]
        if (offsets.shape[:-2] != batch or offsets.shape[-1:] != (2,)
                or mask.shape != offsets.shape[:-1]):
            raise ValueError(f"known_obstacles() must give offsets {batch + ('k', 2)} and a "
                             f"mask {batch + ('k',)} for the observations {obs.shape}, got "
                             f"{offsets.shape} and {mask.shape}")
        return offsets, mask


def map_provider(env: Any) -> ObstacleProvider | None:
    """The ``known_obstacles`` method of ``env`` (or of its ``unwrapped`` env, or of their
    ``simulator``); None for a config or an :class:`EnvSpec` (no map yet: the policy is
    bound to one later, :meth:`BatchedPolicy.bind_obstacle_map`); ``ValueError`` naming
    ``obstacle_knowledge`` for another object without one."""
    candidates = [env, getattr(env, "unwrapped", None)]
    candidates += [getattr(c, "simulator", None) for c in candidates if c is not None]
    for candidate in candidates:
        method = getattr(candidate, "known_obstacles", None)
        if callable(method):
            return method
    from fleet_env.control.policies.base import EnvSpec   # base imports this module

    if isinstance(env, (FleetConfig, EnvSpec)):
        return None
    raise ValueError(f"obstacle_knowledge='map' needs an env that exposes its obstacle map "
                     f"(a known_obstacles() method on the env or its simulator); "
                     f"{type(env).__name__} has none: pass the env itself, or choose "
                     f"obstacle_knowledge='sensor' (needs follower_sensor != 'none') or "
                     f"'none'")
