"""The pure-numpy reference step: the batched core's step composed from the reference functions.

:func:`run_reference` has the signature and the output contract of the compiled kernel's
:func:`fleet_env.kernel.run_serial`, but every value comes from the documented numpy functions:
:func:`fleet_env.dynamics.rk4_step` (SPEC §1.3-§1.4), :func:`fleet_env.noise.counter_normals`,
:func:`fleet_env.tasks.build_observations`, :func:`fleet_env.tasks.compute_rewards` and
:func:`fleet_env.formation.formation_errors` (SPEC §3.1, §7.3). ``FleetSimulator(...,
backend="numpy")`` runs it; the tests compare the kernel against it. It is slow (about a
microsecond per numpy operation) and meant for checking, not for training.
"""

from __future__ import annotations

import numpy as np

from fleet_env import kernel as k
from fleet_env.dynamics import PlantParams, generalized_forces, kinetic_energy, rk4_step
from fleet_env.formation import formation_errors
from fleet_env.noise import counter_normals
from fleet_env.tasks import (LEADER_REPORT_KEYS, TABLE_COLUMNS, ObservationLayout,
                             build_observations, compute_rewards, pair_geometry)


def run_reference(state, step_index, torques, modes, mass, inertia, viscous, coulomb, amplitude,
                  keys, est_index, est_position, est_velocity, est_acceleration, est_error,
                  leader_true, prm, obs, table, ends, spans):
    """Same arguments, effects and return value as :func:`fleet_env.kernel.run_serial`."""
    status = k._check(state, step_index, torques, modes, est_index, est_position)
    if status[0] != k.OK:
        return status
    rows = np.flatnonzero(modes != k.SKIP)
    advance = modes[rows] == k.ADVANCE
    n = state.shape[1]
    limit = prm[k.P_TORQUE_LIMIT]
    plant = PlantParams(mass=mass[rows], inertia=inertia[rows], viscous=viscous[rows],
                        coulomb=coulomb[rows], disturbance_amplitude=amplitude[rows],
                        offset=prm[k.P_OFFSET], wheel_radius=prm[k.P_WHEEL_RADIUS],
                        half_axle=prm[k.P_HALF_AXLE], coulomb_smoothing=prm[k.P_SMOOTHING])
    tau = np.clip(torques[rows], -limit, limit)
    x = state[rows]
    steps = step_index[rows]

    moved = x.copy()
    dt, substeps = prm[k.P_DT], int(prm[k.P_SUBSTEPS])
    forces = generalized_forces(tau, plant.wheel_radius, plant.half_axle)
    t = (steps * prm[k.P_CONTROL_DT])[:, None]
    noise_std = prm[[k.P_NOISE_STD_V, k.P_NOISE_STD_W]]
    for j in range(substeps):
        noise = 0.0
        if np.any(noise_std > 0):
            counter = (steps * substeps + j).astype(np.uint64)
            noise = noise_std * counter_normals(keys[rows], counter, (n, 2))
        moved = rk4_step(moved, forces, t + j * dt, dt, plant, noise)
    x = np.where(advance[:, None, None], moved, x)
    steps = steps + advance
    state[rows] = x
    step_index[rows] = steps
    diverged = int((~np.isfinite(x).all(axis=(-2, -1)) & advance).sum())

    est = est_index[rows]
    position = est_position[est, steps]
    radius, side = prm[k.P_RADIUS], prm[k.P_SIDE]
    layout = ObservationLayout((obs.shape[-1] - 12) // 3, sensing_range=prm[k.P_SENSING_RANGE],
                               radius=radius, side=side)
    p = x[..., :2]
    pairs = pair_geometry(p)
    rewards = compute_rewards(
        p, pairs[1], leader_true[steps], position, tau, radius=radius, side=side,
        center_gain=prm[k.P_CENTER_GAIN], agent_gain=prm[k.P_AGENT_GAIN],
        potential_weight=prm[k.P_POTENTIAL_WEIGHT], effort_weight=prm[k.P_EFFORT_WEIGHT],
        collision_distance=prm[k.P_COLLISION_DISTANCE],
        collision_penalty=prm[k.P_COLLISION_PENALTY])
    size = obs.shape[-1]
    low = prm[k.N_SCALARS + 2 * n:][:size].astype(np.float32)
    high = prm[k.N_SCALARS + 2 * n + size:][:size].astype(np.float32)
    obs[rows] = build_observations(layout, x, pairs, position, est_velocity[est, steps],
                                   est_acceleration[est, steps], (low, high))
    radius_error, spacing_error, shape_error, _ = formation_errors(p, position, radius, side)
    columns = {
        "radius_error": radius_error,
        "spacing_error": spacing_error,
        "shape_error": shape_error,
        "min_pair_distance": pairs[1].min(axis=-1),
        **{key: np.broadcast_to(est_error[est, steps, j][:, None], radius_error.shape)
           for j, key in enumerate(LEADER_REPORT_KEYS)},
        "kinetic_energy": kinetic_energy(x[..., 3:5], plant),
        "potential_energy": rewards.potential_energy,
        "reward_potential": rewards.potential,
        "reward_effort": rewards.effort,
        "reward_collision": rewards.collision,
        "collisions": rewards.collisions,
        "clipped_torques": (tau != torques[rows]).sum(axis=-1),
        "reward": rewards.total,
    }
    table[rows] = np.stack([columns[name] for name in TABLE_COLUMNS], axis=-1)
    ended = (np.abs(x[..., 3:5]) > prm[k.P_RUNAWAY]).any(axis=(-1, -2))
    if prm[k.P_TERMINATE] != 0.0:
        ended |= rewards.collisions.sum(axis=-1) > 0
    ends[0, rows] = ended
    ends[1, rows] = (steps >= prm[k.P_N_STEPS]) & ~ended
    if diverged:
        return k.DIVERGED, diverged, -1, -1
    return k.OK, -1, -1, -1
