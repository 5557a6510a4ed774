"""The obstacle discs of a batch of episodes: drawn at each reset, moved at each step.

:class:`ObstacleField` owns the (B, M, 3) array the step reads (``KernelState.obstacles``):
rows ``[0, static)`` hold each env's static discs (:mod:`fleet_env.world.layouts`), rows
``[static, M)`` its moving obstacles at the env's current time. Every env has the same
``M``; a layout with fewer discs is padded with :data:`PADDING` rows.
"""

from __future__ import annotations

import numpy as np

from fleet_env.world.settings import ObstacleWorld

__all__ = ["PADDING", "ObstacleField", "static_capacity"]

#: A padding row: radius 0, far away; never touched, seen or sensed.
PADDING = (1.0e6, 1.0e6, 0.0)


class ObstacleField:
    """The obstacles of ``num_envs`` episodes of one configuration's world.

    ``static_capacity``: the number of static rows (the layout's, for the planned path).
    """

    def __init__(self, world: ObstacleWorld, num_envs: int, static_capacity: int) -> None:
        self.world = world
        self.static = int(static_capacity)
        self.movers = world.moving_obstacles
        self.discs = np.tile(np.asarray(PADDING), (num_envs, self.static + self.movers, 1))
        self._user = world.static_array()
        if self._user is not None:
            self.discs[:, :self.static] = self._user

    @property
    def size(self) -> int:
        """M, the rows per env."""
        return self.discs.shape[1]

    def reset_env(self, index: int, track: np.ndarray, rng: np.random.Generator) -> None:
        """Env ``index``'s discs for a new episode along the leader's true track (T+1, 2)."""
        if self._user is not None:
            self.discs[index, :self.static] = self._user


def static_capacity(world: ObstacleWorld, path_length: float) -> int:
    """The static rows of ``world`` for a planned leader path of arc length ``path_length``
    [m]: the user's array's length, 0 for ``"none"``."""
    user = world.static_array()
    if user is not None:
        return len(user)
    if world.obstacles == "none":
        return 0
    raise NotImplementedError(f"obstacles={world.obstacles!r}")
