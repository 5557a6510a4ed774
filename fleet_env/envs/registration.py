"""Gymnasium ids, registered on ``import fleet_env`` (an adapter: it imports gymnasium)."""

from __future__ import annotations

import gymnasium as gym

from fleet_env.presets import TASKS

THESIS_ID = "fleet_env/LeaderFollower-v0"

ENV_IDS = {
    "fleet_env/LeaderFollower-v0": "fleet_env.envs.centralized:CentralizedFleetEnv",
}
# gym.make_vec(id, num_envs=B) builds the batched vector env instead of B copies
VECTOR_ENTRY_POINTS = {
    "fleet_env/LeaderFollower-v0": "fleet_env.envs.vector:FleetVectorEnv",
}


def register_envs() -> None:
    """Register every fleet_env id with Gymnasium (idempotent): the thesis task and each
    named task of :data:`fleet_env.presets.TASKS` (its ``task`` keyword preset) that has one."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point,
                         vector_entry_point=VECTOR_ENTRY_POINTS.get(env_id))
    for task in TASKS.values():   # a PettingZoo-only task (Task.gym False) has no id
        if task.gym and task.env_id not in gym.registry:
            gym.register(id=task.env_id, entry_point=ENV_IDS[THESIS_ID],
                         vector_entry_point=VECTOR_ENTRY_POINTS[THESIS_ID],
                         kwargs={"task": task.name})
