"""Obstacles in the fleet's world (issue 13, docs/obstacles.md), physics only (never the env).

:mod:`~fleet_env.world.settings` the configuration block, :mod:`~fleet_env.world.layouts`
the static layouts and moving obstacles, :mod:`~fleet_env.world.geometry` the batched disc
geometry (lidar, nearest surface points), :mod:`~fleet_env.world.kernel_sensor` the sensor
in compiled code (numba; imported by the kernel, not here).
"""

from fleet_env.world.settings import LAYOUTS, SENSORS, ObstacleWorld, check_obstacle_array

__all__ = ["LAYOUTS", "SENSORS", "ObstacleWorld", "check_obstacle_array"]
