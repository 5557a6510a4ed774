"""Centralized single-agent Gymnasium view: ``gym.make("fleet_env/LeaderFollower-v0")``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fleet_env.actions import action_bounds
from fleet_env.config import FleetConfig, make_config
from fleet_env.envs.episode import SingleEpisode, team_rewards
from fleet_env.envs.rendering import RenderingMixin
from fleet_env.envs.validation import check_seed, refuse_agent_leader, reshape_flat_action


class CentralizedFleetEnv(RenderingMixin, gym.Env):
    """One controller for the whole fleet: the same task as :class:`FleetParallelEnv`.

    * Observation: the followers' observations concatenated, ``(n * (12 + 3k),)`` float32.
    * Action: ``(2n,)`` float32 in ``[-tau_max, tau_max]``:
      ``[tau_right_0, tau_left_0, tau_right_1, ...]`` [N m] (finite values clipped, counted;
      NaN/inf or values that are not real numbers raise naming the follower); in the
      velocity and residual action modes the followers' normalised actions in [-1, 1]
      (docs/action_modes.md).
    * Reward: the sum of the followers' rewards.
    * ``terminated``/``truncated``: as the parallel env's (all followers end together).
    * ``info``: every per-agent info key as an ``(n,)`` float64 array.

    Keyword arguments are the fields of :class:`fleet_env.config.FleetConfig`; ``render_mode``
    and ``render_config`` are those of :class:`FleetParallelEnv`.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, config: FleetConfig | None = None, render_mode: str | None = None,
                 render_config: Any = None, **kwargs: Any) -> None:
        self.config = make_config(config, **kwargs)
        refuse_agent_leader(self.config, "centralized Gymnasium env (gym ids)")
        self._init_rendering(render_mode, render_config, self.config.control_dt)
        self._episode = SingleEpisode(self.config)
        n = self.config.n_followers
        low, high = self._episode.sim.layout.bounds()
        action_low, action_high = action_bounds(self.config)
        self.observation_space = spaces.Box(np.tile(low, n), np.tile(high, n), dtype=np.float32)
        self.action_space = spaces.Box(np.tile(action_low, n), np.tile(action_high, n),
                                       dtype=np.float32)

    @property
    def last_torques(self) -> np.ndarray | None:
        """The wheel torques (N, 2) [N m] of the last step, before clipping (in the velocity
        and residual action modes: what the action interface made of the actions)."""
        return self._episode.last_torques

    @property
    def simulator(self):
        """The batched core (B = 1) behind this view."""
        return self._episode.sim

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        super().reset(seed=check_seed(seed))
        result = self._episode.reset(seed, options)
        self._render_human()
        return result.observations[0].reshape(-1), self._episode.info_columns(result, False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, np.ndarray]]:
        if not self._episode.running:
            raise RuntimeError("step() called before reset() or after the episode ended; "
                               "call reset() first")
        result = self._episode.step(reshape_flat_action(action, self._episode.agents))
        info = self._episode.info_columns(result, True)
        self._render_human()
        terminated, truncated = result.ends[:, 0].tolist()
        return (result.observations[0].reshape(-1), float(team_rewards(result)[0]), terminated,
                truncated, info)
