"""Gymnasium ids, registered on ``import fleet_env``."""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = {
    "fleet_env/LeaderFollower-v0": "fleet_env.envs.centralized:CentralizedFleetEnv",
}


def register_envs() -> None:
    """Register every fleet_env id with Gymnasium (idempotent)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)
