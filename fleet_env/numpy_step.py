"""The batched step in plain numpy, built from the configuration: the check on the kernel.

:class:`NumpyStep` has the effects and the status contract of the compiled kernel's
:func:`fleet_env.kernel.run_serial`, but shares none of its internals: it checks its inputs
itself, reads every gain, limit and step length from the :class:`~fleet_env.config.FleetConfig`
(not from the kernel's packed parameters) and composes the documented numpy functions:
:func:`fleet_env.dynamics.rk4_step` (SPEC §1.3-§1.4), :func:`fleet_env.noise.counter_normals`,
:func:`fleet_env.tasks.build_observations`, :func:`fleet_env.tasks.compute_rewards` and
:func:`fleet_env.formation.formation_errors` (SPEC §3.1, §7.3). So a mistake in how
:mod:`fleet_env.sim` packs the kernel's parameters shows as a difference between the backends.
``FleetSimulator(..., backend="numpy")`` runs it. It is slow (about a microsecond per numpy
operation) and meant for checking, not for training.
"""

from __future__ import annotations

import numpy as np

from fleet_env.config import FleetConfig
from fleet_env.dynamics import PlantParams, generalized_forces, kinetic_energy, rk4_step
from fleet_env.fleet.link import receive_messages
from fleet_env.formation import formation_errors
from fleet_env.kernel import (
    ABSENT,
    ADVANCE,
    BAD_ESTIMATE_INDEX,
    DIVERGED,
    LIVE,
    NONFINITE_TORQUE,
    OK,
    PAST_EPISODE_DATA,
    SKIP,
    KernelState,
    LeaderBank,
    Outputs,
    Plant,
)
from fleet_env.leader_clock import (
    CLOCK,
    ERROR,
    LeaderSample,
    advance_clock,
    reactive_steps,
    retimed_sample,
    scripted_sample,
)
from fleet_env.noise import counter_normals
from fleet_env.numpy_fleet import FleetView
from fleet_env.tasks import (
    LEADER_REPORT_KEYS,
    TABLE_COLUMNS,
    build_observations,
    compute_rewards,
    observation_layout,
    pair_geometry,
)
from fleet_env.world.contact import ContactModel, obstacle_contacts

Status = tuple[int, int, int, int]


def check_inputs(state: KernelState, bank: LeaderBank, torques: np.ndarray,
                 modes: np.ndarray, step_limit: int | None = None) -> Status:
    """The first problem (in env order) with the inputs of the envs that are not skipped: a
    bank row outside the bank, a step without leader data (the next step's, for an advancing
    env; up to ``step_limit`` for a reactive leader, else the bank's last step), a non-finite
    torque of an advancing env. ``(OK, -1, -1, -1)`` if none."""
    n_rows, last_step = bank.position.shape[:2]
    last_step = last_step - 1 if step_limit is None else step_limit
    row, step = state.estimate_index, state.step_index
    active = modes != SKIP
    advance = modes == ADVANCE
    bad_row = active & ((row < 0) | (row >= n_rows))
    past = active & np.where(advance, step >= last_step, (step < 0) | (step > last_step))
    bad_torque = advance[:, None, None] & ~np.isfinite(torques)
    bad = bad_row | past | bad_torque.any(axis=(1, 2))
    if not bad.any():
        return OK, -1, -1, -1
    b = int(np.argmax(bad))
    if bad_row[b]:
        return BAD_ESTIMATE_INDEX, b, int(row[b]), -1
    if past[b]:
        return PAST_EPISODE_DATA, b, int(step[b]), -1
    agent, component = divmod(int(np.argmax(bad_torque[b].reshape(-1))), 2)
    return NONFINITE_TORQUE, b, agent, component


class NumpyStep:
    """One step of every env of a batch with the task of ``config``, in numpy."""

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        self.radius = config.circumradius
        self.layout = observation_layout(config)
        self.bounds = self.layout.bounds()
        unknown = config.dynamics == "unknown"
        self.noise_std = np.asarray(config.plant.disturbance_noise_std if unknown else (0.0, 0.0))

    def step_limit(self, bank: LeaderBank) -> int:
        """The last step an env may reach: the track's end, or the reactive time limit."""
        track_steps = bank.position.shape[1] - 1
        cfg = self.config
        return (reactive_steps(track_steps, cfg.reactive_time_limit) if cfg.reactive
                else track_steps)

    def episode_steps(self, bank: LeaderBank) -> int:
        """Truncation step: :meth:`step_limit`, or ``max_cycles`` if that comes first."""
        limit = self.step_limit(bank)
        cycles = self.config.max_cycles
        return limit if cycles is None else min(cycles, limit)

    def leader(self, state: KernelState, bank: LeaderBank, rows: np.ndarray) -> LeaderSample:
        """The leader the envs ``rows`` see: the bank at their steps, or re-timed at their
        clocks (:mod:`fleet_env.leader_clock`)."""
        est = state.estimate_index[rows]
        if self.config.reactive:
            return retimed_sample(bank, est, state.leader_clock[rows], self.config.control_dt)
        return scripted_sample(bank, est, state.step_index[rows])

    def __call__(self, state: KernelState, discs: np.ndarray, plant: Plant, bank: LeaderBank,
                 torques: np.ndarray, modes: np.ndarray, out: Outputs) -> Status:
        """Same effects and return value as :func:`fleet_env.kernel.run_serial` given the
        fields of these structures and the obstacle ``discs`` (B, M, 3)."""
        cfg = self.config
        status = check_inputs(state, bank, torques, modes,
                              self.step_limit(bank) if cfg.reactive else None)
        if status[0] != OK:
            return status
        rows = np.flatnonzero(modes != SKIP)
        advance = modes[rows] == ADVANCE
        robot = cfg.robot
        params = PlantParams(**{name: value[rows] for name, value in plant._asdict().items()},
                             offset=robot.offset, wheel_radius=robot.wheel_radius,
                             half_axle=robot.half_axle,
                             coulomb_smoothing=cfg.plant.coulomb_smoothing)
        tau = np.clip(torques[rows], -robot.torque_limit, robot.torque_limit)
        x = self._advance(state, discs, params, tau, rows, advance)
        steps = state.step_index[rows]
        diverged = int((~np.isfinite(x).all(axis=(-2, -1)) & advance).sum())
        if cfg.reactive:
            clock = state.leader_clock[rows[advance]]
            advance_clock(clock, cfg.reactive_resume_error, cfg.reactive_stop_error,
                          cfg.reactive_rate_step, bank.position.shape[1] - 1)
            state.leader_clock[rows[advance]] = clock
        lead = self.leader(state, bank, rows)
        if cfg.fleet_management:
            view = FleetView(cfg, self.layout, state, discs, bank, rows, lead)
            view.evaluate(x, params, tau, torques[rows], out, self.episode_steps(bank))
        else:
            self._evaluate(x, steps, lead, params, tau, torques[rows], rows, out,
                           self.episode_steps(bank), discs[rows])
        if cfg.reactive:   # the rate law's input at the next step; a finished leader truncates
            formation = TABLE_COLUMNS.index("formation_error")
            state.leader_clock[rows, ERROR] = out.table[rows, :, formation].max(axis=-1)
            finished = state.leader_clock[rows, CLOCK] >= bank.position.shape[1] - 1
            out.ends[1, rows] |= finished & ~out.ends[0, rows]
        if diverged:
            return DIVERGED, diverged, -1, -1
        due = 0
        if cfg.fleet_management:    # envs that reached their next fleet event
            due = int((advance & (steps >= state.next_event[rows])).sum())
        return OK, -1, -1, due

    def _advance(self, state: KernelState, discs: np.ndarray, plant: PlantParams,
                 tau: np.ndarray, rows: np.ndarray, advance: np.ndarray) -> np.ndarray:
        """``control_substeps`` RK4 steps (SPEC §1.3-§1.4, zero-order hold) of the advancing
        rows; writes the state and step counters back, returns the rows' states."""
        cfg = self.config
        x = state.follower_states[rows]
        steps = state.step_index[rows]
        keys = state.noise_keys[rows]
        n = x.shape[1]
        moved = x.copy()
        dt, substeps = cfg.physics_dt, cfg.control_substeps
        forces = generalized_forces(tau, plant.wheel_radius, plant.half_axle)
        t = (steps * cfg.control_dt)[:, None]
        contact = None
        if cfg.world.solid:
            status = state.status[rows] if cfg.fleet_management else np.full(x.shape[:2], LIVE)
            world = cfg.world
            contact = ContactModel(discs[rows], status != ABSENT, status == LIVE, x,
                                   cfg.body_radius, world.contact_stiffness,
                                   world.contact_damping, plant.offset)
        for j in range(substeps):
            noise = 0.0
            if np.any(self.noise_std > 0):
                counter = (steps * substeps + j).astype(np.uint64)
                noise = self.noise_std * counter_normals(keys, counter, (n, 2))
            moved = rk4_step(moved, forces, t + j * dt, dt, plant, noise, contact)
        if cfg.fleet_management:    # absent and failed robots stand still
            moved = np.where((state.status[rows] == LIVE)[..., None], moved, x)
        x = np.where(advance[:, None, None], moved, x)
        state.follower_states[rows] = x
        state.step_index[rows] = steps + advance
        fleet = cfg.fleet
        if cfg.fleet_management and not fleet.perfect_link:
            held = receive_messages(state.message_step[rows], steps + 1, keys,
                                    fleet.delay_steps(cfg.control_dt),
                                    fleet.period_steps(cfg.control_dt), fleet.broadcast_dropout)
            state.message_step[rows] = np.where(advance[:, None], held,
                                                state.message_step[rows])
        return x

    def _evaluate(self, x: np.ndarray, steps: np.ndarray, lead: LeaderSample,
                  plant: PlantParams, tau: np.ndarray, raw: np.ndarray, rows: np.ndarray,
                  out: Outputs, episode_steps: int, discs: np.ndarray) -> None:
        """Observations, table and episode ends of the rows (SPEC §3.1, §7.3) against the
        leader ``lead`` they see, with the obstacle ``discs`` (rows, M, 3); truncation at
        ``episode_steps``."""
        cfg = self.config
        position = lead.position
        p = x[..., :2]
        pairs = pair_geometry(p)
        touching, clearance = obstacle_contacts(p, discs, cfg.body_radius)
        rewards = compute_rewards(
            p, pairs[1], lead.true_position, position, tau, radius=self.radius,
            side=cfg.formation_side, center_gain=cfg.center_gain, agent_gain=cfg.agent_gain,
            potential_weight=cfg.potential_weight, effort_weight=cfg.effort_weight,
            collision_distance=cfg.collision_distance, collision_penalty=cfg.collision_penalty,
            obstacle_collisions=touching)
        out.observations[rows] = build_observations(
            self.layout, x, pairs, position, lead.velocity, lead.acceleration, self.bounds,
            discs)
        radius_error, spacing_error, shape_error, _ = formation_errors(
            p, position, self.radius, cfg.formation_side)
        columns = {
            "radius_error": radius_error,
            "spacing_error": spacing_error,
            "shape_error": shape_error,
            "min_pair_distance": pairs[1].min(axis=-1),
            **{key: np.broadcast_to(lead.reported[:, j][:, None], radius_error.shape)
               for j, key in enumerate(LEADER_REPORT_KEYS)},
            "kinetic_energy": kinetic_energy(x[..., 3:5], plant),
            "potential_energy": rewards.potential_energy,
            "formation_error": shape_error,
            "live_followers": np.full(radius_error.shape, float(cfg.n_followers)),
            "broadcast_age": np.zeros(radius_error.shape),
            "obstacle_collisions": touching,
            "min_obstacle_distance": clearance,
            "reward_potential": rewards.potential,
            "reward_effort": rewards.effort,
            "reward_collision": rewards.collision,
            "collisions": rewards.collisions,
            "clipped_torques": (tau != raw).sum(axis=-1),
            "reward": rewards.total,
        }
        out.table[rows] = np.stack([columns[name] for name in TABLE_COLUMNS], axis=-1)
        ended = (np.abs(x[..., 3:5]) > cfg.runaway_speed).any(axis=(-1, -2))
        if cfg.terminate_on_collision:
            ended |= (rewards.collisions + touching).sum(axis=-1) > 0
        out.ends[0, rows] = ended
        out.ends[1, rows] = (steps >= episode_steps) & ~ended
