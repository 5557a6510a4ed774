"""Episode bookkeeping for one environment on the batched core (``B = 1``).

Shared by the PettingZoo and the centralized Gymnasium views: seeding (one
``np.random.Generator`` per environment, re-made by ``reset(seed=...)``), reset options,
torque validation and clipping, the end of the episode, and per-agent ``infos``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fleet_env.config import FleetConfig
from fleet_env.envs.validation import clip_torques, reset_overrides
from fleet_env.sim import METRIC_KEYS, FleetSimulator, StepResult

REWARD_INFO_KEYS = ("reward_potential", "reward_effort", "reward_collision", "collisions",
                    "clipped_torques")
INFO_KEYS = METRIC_KEYS + REWARD_INFO_KEYS


class SingleEpisode:
    """Runs episodes of one fleet environment; the views translate its arrays."""

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        self.sim = FleetSimulator(config, num_envs=1)
        self.agents = config.agents
        self.rng: np.random.Generator | None = None
        self.running = False

    def reset(self, seed: int | None, options: dict[str, Any] | None) -> StepResult:
        """Start an episode; a seed re-creates the generator, else its stream continues."""
        poses, velocities = reset_overrides(options, self.config.n_followers)
        if seed is not None or self.rng is None:
            self.rng = np.random.default_rng(seed)
        self.sim.reset_env(0, self.rng, poses, velocities)
        self.running = True
        return self.sim.observe()

    def step(self, torques: np.ndarray) -> tuple[StepResult, np.ndarray]:
        """Clip finite torques (N, 2) to the limits, advance, and return the result with the
        number of clipped components per agent."""
        if not self.running:
            raise RuntimeError("step() called before reset() or after the episode ended; "
                               "call reset() first")
        clipped, n_clipped = clip_torques(torques, self.config.robot.torque_limit)
        result = self.sim.step(clipped[None])
        if result.terminated[0] or result.truncated[0]:
            self.running = False
        return result, n_clipped

    def info_columns(self, result: StepResult, n_clipped: np.ndarray | None = None
                     ) -> dict[str, np.ndarray]:
        """Info values as (N,) float64 arrays; the reward terms only after a step."""
        columns = {key: np.asarray(result.metrics[key][0], dtype=np.float64)
                   for key in METRIC_KEYS}
        if n_clipped is not None:
            terms = result.rewards
            columns.update(reward_potential=terms.potential[0], reward_effort=terms.effort[0],
                           reward_collision=terms.collision[0],
                           collisions=terms.collisions[0].astype(np.float64),
                           clipped_torques=n_clipped.astype(np.float64))
        return columns

    def infos(self, result: StepResult, n_clipped: np.ndarray | None = None
              ) -> list[dict[str, float]]:
        """Per-agent info dicts of python floats."""
        columns = {key: values.tolist()
                   for key, values in self.info_columns(result, n_clipped).items()}
        return [{key: values[i] for key, values in columns.items()}
                for i in range(len(self.agents))]
