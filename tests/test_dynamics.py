"""Physics of SPEC §1.3-§1.4: energy, friction dissipation, batched vs naive reference."""

import numpy as np
import pytest

from fleet_env.config import FleetConfig
from fleet_env.dynamics import (PlantParams, generalized_forces, input_matrix, kinetic_energy,
                                rk4_step, sample_plant, state_derivative)


def naive_derivative(x, tau, t, m, inertia, d, r_w, half, fv, fc, eps, amp):
    """Per-robot reference written with the explicit matrices of SPEC §1.3."""
    theta, nu = x[2], x[3:5]
    v, w = nu
    S = np.array([[np.cos(theta), -d * np.sin(theta)],
                  [np.sin(theta), d * np.cos(theta)],
                  [0.0, 1.0]])
    M_bar = np.array([[m, 0.0], [0.0, inertia + m * d * d]])
    V_bar = np.array([[0.0, -m * d * w], [m * d * w, 0.0]])
    B_bar = np.array([[1.0, 1.0], [half, -half]]) / r_w
    F_bar = fv * nu + fc * np.tanh(nu / eps)
    tau_d = amp * np.array([np.sin(0.5 * t), np.sin(0.7 * t + 1.0)])
    nu_dot = np.linalg.solve(M_bar, B_bar @ tau - V_bar @ nu - F_bar - tau_d)
    return np.concatenate((S @ nu, nu_dot))


def naive_rk4(x, tau, t, dt, *params):
    k1 = naive_derivative(x, tau, t, *params)
    k2 = naive_derivative(x + dt / 2 * k1, tau, t + dt / 2, *params)
    k3 = naive_derivative(x + dt / 2 * k2, tau, t + dt / 2, *params)
    k4 = naive_derivative(x + dt * k3, tau, t + dt, *params)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def random_plant(rng, shape):
    cfg = FleetConfig(dynamics="unknown", randomize_dynamics=True)
    return sample_plant(cfg, shape, rng)


def test_batched_step_matches_naive_reference(rng):
    b, n = 3, 4
    plant = random_plant(rng, (b, n))
    x = rng.normal(size=(b, n, 5))
    tau = rng.uniform(-5, 5, size=(b, n, 2))
    forces = generalized_forces(tau, plant.wheel_radius, plant.half_axle)
    t = 1.7
    out = rk4_step(x, forces, t, 0.01, plant)
    for e in range(b):
        for i in range(n):
            ref = naive_rk4(x[e, i], tau[e, i], t, 0.01, plant.mass[e, i], plant.inertia[e, i],
                            plant.offset, plant.wheel_radius, plant.half_axle,
                            plant.viscous[e, i], plant.coulomb[e, i], plant.coulomb_smoothing,
                            plant.disturbance_amplitude[e, i])
            np.testing.assert_allclose(out[e, i], ref, rtol=1e-12, atol=1e-12)


def test_generalized_forces_equal_input_matrix(rng):
    tau = rng.normal(size=(7, 2))
    B_bar = input_matrix(0.05, 0.5)
    np.testing.assert_allclose(generalized_forces(tau, 0.05, 0.5), tau @ B_bar.T)
    np.testing.assert_allclose(B_bar, [[20, 20], [10, -10]])


def test_mass_matrix_is_spec_value():
    plant = PlantParams.nominal(FleetConfig(), (1,))
    np.testing.assert_allclose(plant.mass_matrix_diagonal(), [[10.0, 11.4]])


def test_kinetic_energy_conserved_without_torque_or_friction():
    plant = PlantParams.nominal(FleetConfig(), (1, 3))
    x = np.zeros((1, 3, 5))
    x[..., 3] = [0.5, -0.3, 1.0]
    x[..., 4] = [1.2, 0.8, -2.0]
    e0 = kinetic_energy(x[..., 3:5], plant)
    forces = np.zeros((1, 3, 2))
    for k in range(1000):  # 10 s at 0.01 s
        x = rk4_step(x, forces, 0.01 * k, 0.01, plant)
    e1 = kinetic_energy(x[..., 3:5], plant)
    np.testing.assert_allclose(e1, e0, rtol=1e-6)
    assert not np.allclose(x[..., 3], [0.5, -0.3, 1.0])  # energy moves between v and omega


def test_energy_never_increases_with_friction(rng):
    cfg = FleetConfig(dynamics="unknown")
    plant = sample_plant(cfg, (2, 3), None)
    plant.disturbance_amplitude[:] = 0.0
    x = np.zeros((2, 3, 5))
    x[..., 3:5] = rng.normal(scale=1.5, size=(2, 3, 2))
    forces = np.zeros((2, 3, 2))
    energy = [kinetic_energy(x[..., 3:5], plant)]
    for k in range(500):
        x = rk4_step(x, forces, 0.01 * k, 0.01, plant)
        energy.append(kinetic_energy(x[..., 3:5], plant))
    energy = np.array(energy)
    assert (np.diff(energy, axis=0) <= 1e-12).all()
    assert (energy[-1] < 0.5 * energy[0]).all()


def test_power_balance_matches_input_power(rng):
    """d/dt (1/2 nu^T M nu) = nu^T B_bar tau for the known plant (V_bar is skew)."""
    plant = PlantParams.nominal(FleetConfig(), (5,))
    x = rng.normal(size=(5, 5))
    tau = rng.uniform(-5, 5, size=(5, 2))
    forces = generalized_forces(tau, plant.wheel_radius, plant.half_axle)
    x_dot = state_derivative(x, forces, 0.0, plant)
    diag = plant.mass_matrix_diagonal()
    power = np.sum(diag * x[:, 3:5] * x_dot[:, 3:5], axis=-1)
    np.testing.assert_allclose(power, np.sum(x[:, 3:5] * forces, axis=-1), rtol=1e-12)


def test_constraint_no_side_slip(rng):
    """A(q) q_dot = 0 with A = [-sin, cos, -d] (SPEC §1.1)."""
    plant = PlantParams.nominal(FleetConfig(), (6,))
    x = rng.normal(size=(6, 5))
    q_dot = state_derivative(x, np.zeros((6, 2)), 0.0, plant)[:, :3]
    a = np.stack((-np.sin(x[:, 2]), np.cos(x[:, 2]), -plant.offset * np.ones(6)), -1)
    np.testing.assert_allclose(np.sum(a * q_dot, -1), 0.0, atol=1e-12)


def test_randomized_plant_is_seeded_and_in_range():
    cfg = FleetConfig(dynamics="unknown", randomize_dynamics=True)
    a = sample_plant(cfg, (4,), np.random.default_rng(3))
    b = sample_plant(cfg, (4,), np.random.default_rng(3))
    np.testing.assert_array_equal(a.mass, b.mass)
    assert ((a.mass >= 10) & (a.mass <= 14)).all()
    assert len(set(a.mass.tolist())) == 4


@pytest.mark.parametrize("dynamics, mass", [("known", 10.0), ("unknown", 12.0)])
def test_plant_by_dynamics(dynamics, mass):
    plant = sample_plant(FleetConfig(dynamics=dynamics), (2,), None)
    assert (plant.mass == mass).all()
    assert (plant.viscous > 0).all() == (dynamics == "unknown")
