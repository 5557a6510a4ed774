"""The evaluation of a step with fleet management, in plain numpy: the check on the kernel.

:class:`FleetView` computes, for the evaluated envs of a :class:`fleet_env.numpy_step.NumpyStep`
whose config uses fleet management (docs/fleet_management.md), what the compiled kernel's
evaluation computes: rewards and metrics against the leader estimate at the env's step,
observations from the leader message each follower holds, absent followers out of the world,
absent and failed followers with zero rows, the live followers' polygon fit (SPEC §7.3) or
their slot errors. It composes the documented functions (:func:`fleet_env.tasks.pair_geometry`,
:func:`~fleet_env.tasks.build_observations`, :func:`~fleet_env.tasks.nearest_neighbors`,
:func:`fleet_env.formation.formation_errors`) and shares nothing with the kernel.
"""

from __future__ import annotations

import numpy as np

from fleet_env.config import FleetConfig
from fleet_env.dynamics import PlantParams, kinetic_energy
from fleet_env.formation import formation_errors
from fleet_env.geometry import rotate_by
from fleet_env.kernel import (
    ABSENT,
    LIVE,
    NEIGHBOR_SALT,
    KernelState,
    LeaderBank,
    Outputs,
)
from fleet_env.leader_clock import LeaderSample, true_rows
from fleet_env.noise import counter_normals
from fleet_env.tasks import (
    LEADER_REPORT_KEYS,
    TABLE_COLUMNS,
    ObservationLayout,
    build_observations,
    nearest_neighbors,
    pair_geometry,
)
from fleet_env.world.contact import obstacle_contacts


class FleetView:
    """The fleet state of the evaluated envs ``rows`` and their evaluation against the leader
    ``lead`` they see now (held messages of a delayed or lossy link read ``bank``)."""

    def __init__(self, config: FleetConfig, layout: ObservationLayout, state: KernelState,
                 discs: np.ndarray, bank: LeaderBank, rows: np.ndarray, lead: LeaderSample
                 ) -> None:
        self.config, self.layout, self.bank, self.rows = config, layout, bank, rows
        self.lead = lead
        self.steps = state.step_index[rows]
        self.est = state.estimate_index[rows]
        self.keys = state.noise_keys[rows]
        self.status = state.status[rows]
        self.discs = discs[rows]
        self.live = self.status == LIVE
        self.n_live = self.live.sum(axis=-1)
        self.formation = state.formation[rows]
        self.slot_mode = self.formation[:, 0] > 0.0
        self.offsets = state.slot_offsets[rows]
        self.message = (np.broadcast_to(self.steps[:, None], self.status.shape)
                        if config.fleet.perfect_link else state.message_step[rows])

    def evaluate(self, x: np.ndarray, plant: PlantParams, tau: np.ndarray, raw: np.ndarray,
                 out: Outputs, episode_steps: int) -> None:
        """Observations, table and episode ends of the rows (SPEC §3.1, §7.3 and
        docs/fleet_management.md); truncation at ``episode_steps``."""
        cfg, steps = self.config, self.steps
        p = x[..., :2]
        offsets, dist = pair_geometry(p)
        absent = self.status == ABSENT
        dist = np.where(absent[:, None, :] | absent[:, :, None], np.inf, dist)
        lead = self.lead
        position = lead.position
        d_c = np.linalg.norm(p - position[:, None, :], axis=-1)
        radius = self.formation[:, 1:2]
        slot = position[:, None, :] + rotate_by(self.offsets, lead.heading[:, None, :])
        slot_error = np.linalg.norm(p - slot, axis=-1)
        error = np.where(self.slot_mode[:, None], slot_error, d_c - radius)
        gap = np.minimum(dist - cfg.formation_side, 0.0)
        share = 0.5 * cfg.center_gain * error**2 + 0.5 * (0.5 * cfg.agent_gain * gap**2).sum(-1)
        to_leader = np.linalg.norm(p - lead.true_position[:, None, :], axis=-1)
        collisions = (dist < cfg.collision_distance).sum(-1) + (to_leader < cfg.collision_distance)
        touching, clearance = obstacle_contacts(p, self.discs, cfg.body_radius)
        effort = -cfg.effort_weight * np.einsum("...k,...k->...", tau, tau)
        age = (steps[:, None] - self.message) * cfg.control_dt
        shape_error, spacing_error = self._shape_fit(p, position, radius[:, 0])
        columns = {
            "radius_error": d_c - radius, "spacing_error": spacing_error,
            "shape_error": shape_error, "min_pair_distance": dist.min(axis=-1),
            **{key: np.broadcast_to(lead.reported[:, j][:, None], d_c.shape)
               for j, key in enumerate(LEADER_REPORT_KEYS)},
            "kinetic_energy": kinetic_energy(x[..., 3:5], plant),
            "potential_energy": share, "formation_error": np.where(
                self.slot_mode[:, None], slot_error, shape_error),
            "live_followers": np.broadcast_to(self.n_live[:, None], d_c.shape),
            "broadcast_age": age,
            "obstacle_collisions": touching, "min_obstacle_distance": clearance,
            "reward_potential": -cfg.potential_weight * share, "reward_effort": effort,
            "reward_collision": -cfg.collision_penalty * (collisions + touching),
            "collisions": collisions,
            "clipped_torques": (tau != raw).sum(axis=-1),
            "reward": (-cfg.potential_weight * share + effort
                       - cfg.collision_penalty * (collisions + touching)),
        }
        table = np.stack([np.asarray(columns[name], dtype=np.float64) for name in TABLE_COLUMNS],
                         axis=-1)
        obs = self._observations(x, offsets, dist, age)
        idle = ~self.live
        table[idle] = 0.0
        table[..., TABLE_COLUMNS.index("live_followers")] = self.n_live[:, None]
        obs[idle] = 0.0
        out.table[self.rows] = table
        out.observations[self.rows] = obs
        ended = ((np.abs(x[..., 3:5]) > cfg.runaway_speed).any(-1) & self.live).any(-1)
        ended |= self.n_live == 0
        if cfg.terminate_on_collision:
            ended |= ((collisions + touching) * self.live).sum(axis=-1) > 0
        out.ends[0, self.rows] = ended
        out.ends[1, self.rows] = (steps >= episode_steps) & ~ended

    def _shape_fit(self, p: np.ndarray, position: np.ndarray, radius: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """SPEC §7.3 shape and spacing errors of the live followers' polygon (radius r of
        their count), zero for the others; envs with all followers live in one batch."""
        side = self.config.formation_side
        shape = np.zeros(p.shape[:-1])
        spacing = np.zeros(p.shape[:-1])
        full = self.live.all(axis=-1)
        if full.any():
            _, spacing[full], shape[full], _ = formation_errors(
                p[full], position[full], radius[full][:, None], side)
        for b in np.flatnonzero(~full & (self.n_live > 0)):
            live = self.live[b]
            _, spacing[b, live], shape[b, live], _ = formation_errors(
                p[b, live], position[b], radius[b], side)
        return shape, spacing

    def _observations(self, x: np.ndarray, offsets: np.ndarray, dist: np.ndarray,
                      age: np.ndarray) -> np.ndarray:
        """The observation of the held messages (tasks.ObservationLayout with its fleet
        blocks), clipped to the bounds."""
        cfg, layout, lead = self.config, self.layout, self.lead
        obs = build_observations(layout, x, (offsets, dist), lead.position, lead.velocity,
                                 lead.acceleration, layout.bounds(), self.discs)
        held = self._held()
        obs[..., layout.relative_position] = x[..., :2] - held.position
        obs[..., layout.leader_velocity] = held.velocity
        obs[..., layout.leader_acceleration] = held.acceleration
        obs[..., layout.circumradius] = self.formation[:, 1:2]
        noise = cfg.fleet.neighbor_noise
        if noise > 0.0:
            near, mask = nearest_neighbors(offsets, dist, layout.n_neighbors, layout.sensing_range)
            k = layout.n_neighbors
            normals = counter_normals(self.keys ^ NEIGHBOR_SALT, self.steps.astype(np.uint64),
                                      (x.shape[1], k, 2))
            near = near + noise * normals * mask[..., None]
            obs[..., layout.neighbors] = near.reshape(near.shape[:-2] + (2 * k,))
        if layout.slots:
            world = rotate_by(self.offsets, held.heading) * self.slot_mode[:, None, None]
            obs[..., layout.slot.start] = self.slot_mode[:, None]
            obs[..., layout.slot.start + 1:layout.slot.stop] = world
        if layout.link:
            obs[..., layout.broadcast_age] = age
        return np.clip(obs, *layout.bounds(), out=obs)

    def _held(self) -> LeaderSample:
        """The leader message each follower holds, (R, N, ...) fields: the current leader
        with a perfect link, else the bank at the held message's step."""
        if self.config.fleet.perfect_link:
            return LeaderSample(*(np.broadcast_to(v[:, None], (v.shape[0], self.status.shape[1])
                                                  + v.shape[1:]) for v in self.lead))
        rows = self.est[:, None], self.message
        bank = self.bank
        return LeaderSample(bank.position[rows], bank.velocity[rows], bank.acceleration[rows],
                            bank.reported[rows], bank.heading[rows],
                            bank.true_position[true_rows(bank, self.est)[:, None], self.message])
