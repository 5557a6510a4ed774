"""Obstacles in the fleet's world (issue 13, docs/obstacles.md): the configuration block."""

from fleet_env.world.settings import LAYOUTS, SENSORS, ObstacleWorld, check_obstacle_array

__all__ = ["LAYOUTS", "SENSORS", "ObstacleWorld", "check_obstacle_array"]
