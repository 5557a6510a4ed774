"""The obstacle block of a configuration (issue 13, docs/obstacles.md).

Its defaults mean today's behaviour: an empty world, no contact forces, no follower sensor.
Every obstacle is a disc ``[x, y, radius]`` (a wall is a chain of overlapping discs), so that
contact, the lidar, the avoidance potential and the pictures have one primitive to handle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fleet_env.validation import (
    check_choice,
    check_count,
    check_flag,
    check_interval,
    check_positive,
    fail,
)

__all__ = ["LAYOUTS", "SENSORS", "ObstacleWorld", "check_obstacle_array"]

#: Named static layouts of ``obstacles`` (besides an (m, 3) array).
LAYOUTS = ("none", "forest", "corridor", "gate")
#: Follower sensors of ``follower_sensor``.
SENSORS = ("none", "lidar", "nearest")


def check_obstacle_array(name: str, value: Any) -> np.ndarray:
    """An (m, 3) array of discs ``[x, y, radius]`` [m]: finite, radius > 0; ``ValueError``
    naming ``name`` (and the row) otherwise."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        fail(name, "must be an (m, 3) array of [x, y, radius] [m]", value)
    if array.ndim != 2 or array.shape[1] != 3:
        fail(name, f"must be an (m, 3) array of [x, y, radius] [m], got shape {array.shape}",
             value)
    bad = ~np.isfinite(array).all(axis=1)
    if bad.any():
        fail(f"{name}[{int(np.argmax(bad))}]", "must be finite", value)
    small = array[:, 2] <= 0.0
    if small.any():
        fail(f"{name}[{int(np.argmax(small))}] radius", "must be > 0 [m]", value)
    return array


@dataclass(frozen=True, kw_only=True)
class ObstacleWorld:
    """Obstacles, their contact with the followers and the followers' obstacle sensor.

    Each field is also a flat keyword of :func:`~fleet_env.config.make_config` and of every
    env constructor (``parallel_env(obstacles="forest", follower_sensor="lidar")``). Invalid
    values raise ``ValueError`` naming the field.

    Attributes
    ----------
    obstacles : the static discs: ``"none"`` (default), ``"forest"`` (random discs along the
        leader's path, drawn per episode from the reset's seed: ``forest_density`` discs per
        metre of path, radii uniform in ``forest_radius``, centres ``forest_band`` [m] to
        either side of the path), ``"corridor"`` (two walls ``corridor_width`` [m] apart
        along the middle third of the path), ``"gate"`` (a wall across the path with a gap
        of ``gate_width`` [m] centred on it, at the path's middle) or an (m, 3) array of
        ``[x, y, radius]`` [m] in the world frame (stored as a tuple of triples). The
        leader's path is kept ``path_clearance`` [m] clear of the forest's discs (so
        ``forest_band`` must reach beyond ``path_clearance`` + the smallest radius), and no
        two trees are closer than ``forest_gap`` [m] surface to surface (default 0.6 m, a
        follower's body and 0.1 m: one follower fits between any two trees; 0: they may
        touch).
    moving_obstacles : discs (other robots) of radius ``mover_radius`` that go back and forth
        across the leader's path at ``mover_speed`` [m/s] (count >= 0, default 0).
    contact : whether bodies are solid (the followers to the obstacles and to each other):
        None (default) when the world has obstacles, True also in an empty world (robots as
        bodies to each other), False never (obstacles are then only measured: ghosts).
    contact_stiffness, contact_damping : the spring-damper of the contact model
        (docs/obstacles.md) [N/m, N s/m].
    body_radius : the followers' body disc [m]; None: half ``collision_distance``.
    follower_sensor : ``"none"`` (default), ``"lidar"`` (``lidar_beams`` rays evenly spaced
        in the body frame, range ``lidar_range`` [m], normalised to [0, 1]) or ``"nearest"``
        (the ``nearest_obstacles`` nearest obstacle surface points within ``lidar_range`` as
        world-frame offsets with a mask, like the neighbour block).
    """

    obstacles: str | tuple = "none"
    moving_obstacles: int = 0
    forest_density: float = 1.5
    forest_radius: tuple[float, float] = (0.1, 0.3)
    forest_band: tuple[float, float] = (0.5, 2.5)
    forest_gap: float = 0.6
    corridor_width: float = 1.8
    gate_width: float = 1.0
    wall_radius: float = 0.15
    path_clearance: float = 0.4
    mover_radius: float = 0.25
    mover_speed: float = 0.3
    contact: bool | None = None
    contact_stiffness: float = 2.0e4
    contact_damping: float = 400.0
    body_radius: float | None = None
    follower_sensor: str = "none"
    lidar_beams: int = 16
    lidar_range: float = 3.0
    nearest_obstacles: int = 4

    def __post_init__(self) -> None:
        def store(name: str, value: Any) -> None:   # canonical value into the frozen field
            object.__setattr__(self, name, value)

        if isinstance(self.obstacles, str):
            check_choice("obstacles", self.obstacles, LAYOUTS)
        else:
            array = check_obstacle_array("obstacles", self.obstacles)
            store("obstacles", tuple(tuple(float(c) for c in row) for row in array))
        store("moving_obstacles", check_count("moving_obstacles", self.moving_obstacles))
        for name in ("forest_density", "corridor_width", "gate_width", "wall_radius",
                     "path_clearance", "mover_radius", "mover_speed", "contact_stiffness",
                     "lidar_range"):
            store(name, check_positive(name, getattr(self, name)))
        store("forest_gap", check_positive("forest_gap", self.forest_gap, allow_zero=True))
        store("contact_damping",
              check_positive("contact_damping", self.contact_damping, allow_zero=True))
        for name in ("forest_radius", "forest_band"):
            low, high = check_interval(name, getattr(self, name), allow_zero=False)
            store(name, (low, high))
        if self.contact is not None:
            store("contact", check_flag("contact", self.contact))
        if (self.obstacles == "forest"
                and self.forest_band[1] <= self.path_clearance + self.forest_radius[0]):
            fail("forest_band", f"must reach beyond path_clearance + the smallest forest "
                 f"radius ({self.path_clearance + self.forest_radius[0]:g} m), or no tree keeps "
                 f"the leader's path clear", self.forest_band)
        if self.body_radius is not None:
            store("body_radius", check_positive("body_radius", self.body_radius))
        check_choice("follower_sensor", self.follower_sensor, SENSORS)
        store("lidar_beams", check_count("lidar_beams", self.lidar_beams, 1))
        store("nearest_obstacles", check_count("nearest_obstacles", self.nearest_obstacles, 1))

    @property
    def has_static(self) -> bool:
        """Whether there are static discs (a named layout other than ``"none"`` or an array
        with rows)."""
        return self.obstacles != "none" and len(self.obstacles) > 0

    @property
    def has_obstacles(self) -> bool:
        """Whether the world holds any obstacle (static or moving)."""
        return self.has_static or self.moving_obstacles > 0

    @property
    def solid(self) -> bool:
        """Whether contact forces act (``contact``, or None and the world has obstacles)."""
        return self.has_obstacles if self.contact is None else self.contact

    @property
    def is_default(self) -> bool:
        """Whether every field has its default (today's behaviour)."""
        return self == ObstacleWorld()

    def static_array(self) -> np.ndarray | None:
        """The user's (m, 3) array, or None for a named layout."""
        return None if isinstance(self.obstacles, str) else np.asarray(self.obstacles, float)
