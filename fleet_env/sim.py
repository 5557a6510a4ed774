"""The batched simulation core: ``B`` environments x ``N`` followers in contiguous arrays.

One core serves every view (PettingZoo ParallelEnv and AEC, the centralized Gymnasium env and
the vector envs): the views only convert dicts and spaces. A step advances all ``B``
environments at once; there is no Python loop over environments or agents in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.config import FleetConfig
from fleet_env.dynamics import (PlantParams, generalized_forces, kinetic_energy, rk4_step,
                                sample_plant)
from fleet_env.formation import formation_errors
from fleet_env.localization import LeaderEstimate, truth_estimate
from fleet_env.noise import counter_normals, draw_key
from fleet_env.scenarios import LeaderTrack, build_leader_track, start_poses
from fleet_env.tasks import (ObservationLayout, RewardTerms, build_observations, compute_rewards,
                             pair_geometry)

METRIC_KEYS = ("radius_error", "spacing_error", "shape_error", "min_pair_distance",
               "leader_estimate_error", "kinetic_energy", "potential_energy")


@dataclass(frozen=True)
class StepResult:
    """Arrays produced by one batched step (B = envs, N = followers)."""

    observations: np.ndarray    # (B, N, obs_size) float32
    rewards: RewardTerms        # (B, N) terms
    terminated: np.ndarray      # (B,) bool, all agents of an env end together
    truncated: np.ndarray       # (B,) bool
    metrics: dict[str, np.ndarray]  # METRIC_KEYS -> (B, N)


class FleetSimulator:
    """State and step of ``num_envs`` copies of the configured fleet task.

    State arrays: ``follower_states`` (B, N, 5) = [x, y, theta, v, omega] per follower,
    ``step_index`` (B,), the true plant per robot (:class:`PlantParams`, (B, N)), per-env
    noise keys and the leader estimate of each env's episode.
    """

    def __init__(self, config: FleetConfig, num_envs: int = 1) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        self.config = config
        self.num_envs = num_envs
        self.n = config.n_followers
        self.radius = config.circumradius
        self.layout = ObservationLayout(config.n_neighbors, config.observation_position_limit,
                                        config.observation_rate_limit, config.sensing_range,
                                        self.radius, config.formation_side)
        self._obs_bounds = self.layout.bounds()
        self.track: LeaderTrack = build_leader_track(config)
        self.n_steps = (self.track.n_steps if config.max_cycles is None
                        else min(config.max_cycles, self.track.n_steps))
        b, n = num_envs, self.n
        self.follower_states = np.zeros((b, n, 5))
        self.step_index = np.zeros(b, dtype=np.int64)
        self.plant: PlantParams = PlantParams.nominal(config, (b, n))
        self.noise_keys = np.zeros(b, dtype=np.uint64)
        self._noise_std = (np.asarray(config.plant.disturbance_noise_std)
                           if config.dynamics == "unknown" else np.zeros(2))
        # Leader estimates live in a bank (K, n_steps + 1, ...); env b reads row
        # estimate_index[b]. With "truth" localization all envs share the single true track.
        self.estimates: list[LeaderEstimate] = [truth_estimate(self.track)]
        self.estimate_bank = _stack_estimates(self.estimates)
        self.estimate_index = np.zeros(b, dtype=np.int64)

    # ------------------------------------------------------------------ reset
    def reset_env(self, index: int, rng: np.random.Generator,
                  follower_poses: np.ndarray | None = None,
                  follower_velocities: np.ndarray | None = None) -> None:
        """Start a new episode in sub-environment ``index`` using ``rng`` for all sampling."""
        poses = start_poses(self.config, rng)   # drawn even if overridden: same rng stream
        self.follower_states[index, :, :3] = poses if follower_poses is None else follower_poses
        self.follower_states[index, :, 3:] = 0.0 if follower_velocities is None \
            else follower_velocities
        self.step_index[index] = 0
        if self.config.dynamics == "unknown":
            self.plant.write(index, sample_plant(self.config, (self.n,), rng))
        self.noise_keys[index] = draw_key(rng)

    # ------------------------------------------------------------------ step
    def leader_view(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The leader estimate's position, velocity, acceleration at each env's step (B, 2)."""
        rows = self.estimate_index, self.step_index
        bank = self.estimate_bank
        return bank["position"][rows], bank["velocity"][rows], bank["acceleration"][rows]

    def observe(self) -> StepResult:
        """Observations and metrics of the current state (no reward is earned: zero torques)."""
        return self.evaluate(np.zeros((self.num_envs, self.n, 2)))

    def step(self, torques: np.ndarray) -> StepResult:
        """Advance every env by one control period with wheel torques (B, N, 2) [N m].

        Torques must already be finite and within the limits (the views validate and clip).
        They are held over ``control_substeps`` RK4 steps of ``physics_dt`` (zero-order hold).
        """
        cfg = self.config
        dt = cfg.physics_dt
        forces = generalized_forces(torques, cfg.robot.wheel_radius, cfg.robot.half_axle)
        state = self.follower_states
        t = (self.step_index * cfg.control_dt)[:, None]
        noisy = bool(np.any(self._noise_std > 0))
        for j in range(cfg.control_substeps):
            noise = 0.0
            if noisy:
                counter = (self.step_index * cfg.control_substeps + j).astype(np.uint64)
                noise = self._noise_std * counter_normals(self.noise_keys, counter, (self.n, 2))
            state = rk4_step(state, forces, t + j * dt, dt, self.plant, noise)
        self.follower_states = state
        self.step_index = self.step_index + 1
        return self.evaluate(torques)

    def evaluate(self, torques: np.ndarray) -> StepResult:
        """Observations, rewards (for the torques just applied), episode ends and metrics."""
        cfg = self.config
        if not np.isfinite(self.follower_states).all():
            env, robot = np.argwhere(~np.isfinite(self.follower_states).all(axis=-1))[0]
            raise FloatingPointError(
                f"physics diverged in env {env}, follower_{robot}: non-finite state "
                f"{self.follower_states[env, robot]}")
        position, velocity, acceleration = self.leader_view()
        true_leader = self.track.position[self.step_index]
        p = self.follower_states[..., :2]
        pairs = pair_geometry(p)
        rewards = compute_rewards(
            p, pairs[1], true_leader, position, torques, radius=self.radius,
            side=cfg.formation_side, center_gain=cfg.center_gain, agent_gain=cfg.agent_gain,
            potential_weight=cfg.potential_weight, effort_weight=cfg.effort_weight,
            collision_distance=cfg.collision_distance, collision_penalty=cfg.collision_penalty)
        obs = build_observations(self.layout, self.follower_states, pairs, position, velocity,
                                 acceleration, self._obs_bounds)
        terminated = np.zeros(self.num_envs, dtype=bool)
        if cfg.terminate_on_collision:
            terminated = rewards.collisions.sum(axis=-1) > 0
        truncated = (self.step_index >= self.n_steps) & ~terminated
        radius_error, spacing_error, shape_error, _ = formation_errors(
            p, position, self.radius, cfg.formation_side)
        error = self.estimate_bank["position_error"][self.estimate_index, self.step_index]
        metrics = {
            "radius_error": radius_error,
            "spacing_error": spacing_error,
            "shape_error": shape_error,
            "min_pair_distance": pairs[1].min(axis=-1),
            "leader_estimate_error": np.broadcast_to(error[:, None], radius_error.shape),
            "kinetic_energy": kinetic_energy(self.follower_states[..., 3:5], self.plant),
            "potential_energy": rewards.potential_energy,
        }
        return StepResult(obs, rewards, terminated, truncated, metrics)

    def global_state(self) -> np.ndarray:
        """Global state (B, 6N + 12) for centralized critics, see ``FleetParallelEnv.state``."""
        position, velocity, acceleration = self.leader_view()
        s = self.follower_states
        true_position = self.track.position[self.step_index]
        heading = self.estimate_bank["heading"][self.estimate_index, self.step_index]
        followers = np.concatenate((s[..., :2] - position[:, None, :], np.cos(s[..., 2:3]),
                                    np.sin(s[..., 2:3]), s[..., 3:5]), axis=-1)
        fraction = (self.step_index / self.n_steps)[:, None]
        leader = np.concatenate((true_position - position, np.cos(heading)[:, None],
                                 np.sin(heading)[:, None], velocity, acceleration,
                                 np.full((self.num_envs, 1), self.radius),
                                 np.full((self.num_envs, 1), self.config.formation_side),
                                 np.full((self.num_envs, 1), self.n_steps * self.config.control_dt),
                                 fraction), axis=-1)
        return np.concatenate((followers.reshape(self.num_envs, -1), leader), axis=-1)

    @property
    def state_size(self) -> int:
        return 6 * self.n + 12


def _stack_estimates(estimates: list[LeaderEstimate]) -> dict[str, np.ndarray]:
    names = ("position", "heading", "velocity", "acceleration", "position_error", "nees",
             "map_size", "pose_covariance")
    return {name: np.stack([getattr(e, name) for e in estimates]).astype(float)
            for name in names}
