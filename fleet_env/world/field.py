"""The obstacle discs of a batch of episodes: drawn at each reset, moved at each step.

:class:`ObstacleField` owns the (B, M, 3) array the step reads (the kernel's ``obstacles``):
rows ``[0, static)`` hold each env's static discs (:func:`fleet_env.world.layouts.static_obstacles`,
padded to the same count in every env), rows ``[static, M)`` its moving obstacles at the env's
current time (:func:`fleet_env.world.layouts.mover_positions`, written by :meth:`update`
before each step; they are held over the step).
"""

from __future__ import annotations

import numpy as np

from fleet_env.world.layouts import (
    PADDING,
    MoverPaths,
    layout_capacity,
    mover_paths,
    mover_positions,
    static_obstacles,
    track_length,
)
from fleet_env.world.settings import ObstacleWorld

__all__ = ["ObstacleField"]


class ObstacleField:
    """The obstacles of ``num_envs`` episodes of one configuration's world.

    ``planned``: the planned leader track (T, 2) [m], whose arc length sets the layout's size
    (:func:`~fleet_env.world.layouts.layout_capacity`, so that it does not depend on each
    episode's own track); ``control_dt``: the env step [s] (the movers' clock).
    """

    def __init__(self, world: ObstacleWorld, num_envs: int, planned: np.ndarray,
                 control_dt: float) -> None:
        self.world = world
        self.path_length = track_length(planned)
        self.static = layout_capacity(world, self.path_length)
        self.control_dt = control_dt
        self.discs = np.tile(np.asarray(PADDING), (num_envs, self.static + world.moving_obstacles,
                                                   1))
        k = world.moving_obstacles
        self.movers = MoverPaths(np.zeros((num_envs, k, 2)), np.zeros((num_envs, k, 2)),
                                 np.ones((num_envs, k)), np.zeros((num_envs, k)),
                                 np.zeros((num_envs, k)), np.zeros((num_envs, k)))

    @property
    def size(self) -> int:
        """M, the rows per env."""
        return self.discs.shape[1]

    def reset_env(self, index: int, track: np.ndarray, rng: np.random.Generator,
                  step: int = 0) -> None:
        """Env ``index``'s discs for a new episode along the leader's true track (T+1, 2) [m]
        (one point per env step), drawn from ``rng``; movers placed at ``step``."""
        if self.static:
            self.discs[index, :self.static] = static_obstacles(
                self.world, track, rng, path_length=self.path_length, rows=self.static)
        if self.world.moving_obstacles:
            times = np.arange(len(track)) * self.control_dt
            beat = mover_paths(self.world, track, times, rng)
            for name in ("centre", "direction", "half_length", "speed", "phase", "radius"):
                getattr(self.movers, name)[index] = getattr(beat, name)
            self.discs[index, self.static:, 2] = beat.radius
            self.update(np.full(1, step), np.array([index]))

    def update(self, steps: np.ndarray, envs: np.ndarray | None = None) -> None:
        """The movers of the envs ``envs`` (all: None) at their env steps ``steps``."""
        if not self.world.moving_obstacles:
            return
        rows = slice(None) if envs is None else envs
        beat = MoverPaths(*(getattr(self.movers, name)[rows] for name in
                            ("centre", "direction", "half_length", "speed", "phase", "radius")))
        self.discs[rows, self.static:, :2] = mover_positions(beat, steps * self.control_dt)
