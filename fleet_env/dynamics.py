"""Dynamic model of the differential-drive followers, SPEC §1.3-§1.4 (thesis 3.1-3.16, 4.1-4.2).

The consistent centre-of-mass model of SPEC §1.3 is used (the thesis's (3.8)-(3.9) are
inconsistent, SPEC §1.2 / errata 3-7). Per robot, state ``X = [x, y, theta, v, omega]``:

* kinematics ``q_dot = S(q) nu`` with ``S`` of thesis (3.5) (the reference point sits ``d``
  ahead of the wheel-axle midpoint),
* reduced dynamics ``M_bar nu_dot + V_bar(omega) nu + F_bar(nu) + tau_d = B_bar tau`` with
  ``M_bar = diag(m, I + m d^2)``, ``V_bar = [[0, -m d omega], [m d omega, 0]]`` (skew) and
  ``B_bar = (1/r_w) [[1, 1], [R, -R]]``.

All functions are pure and batched: arrays are shaped ``(..., n_robots, k)`` with any leading
batch dimensions (typically ``(n_envs, n_robots, k)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fleet_env.config import FleetConfig


@dataclass
class PlantParams:
    """True (simulated) plant parameters, one entry per robot.

    Arrays broadcast against the robot axis: ``mass``/``inertia`` shaped ``(..., N)``,
    ``viscous``/``coulomb``/``disturbance_amplitude`` shaped ``(..., N, 2)``. The kinematic
    constants are shared by all robots. The arrays may be rewritten in place when a batched
    environment resets some of its sub-environments.
    """

    mass: np.ndarray                   # m [kg]
    inertia: np.ndarray                # I about the CoM [kg m^2]
    viscous: np.ndarray                # F_v diagonal [N s/m, N m s/rad]
    coulomb: np.ndarray                # F_c diagonal [N, N m]
    disturbance_amplitude: np.ndarray  # amplitudes of tau_d(t) [N, N m]
    offset: float                      # d [m]
    wheel_radius: float                # r_w [m]
    half_axle: float                   # R [m]
    coulomb_smoothing: float           # eps of tanh(nu/eps) [m/s, rad/s]

    @classmethod
    def nominal(cls, config: FleetConfig, batch_shape: tuple[int, ...]) -> "PlantParams":
        """Known-dynamics plant (Table 3.1, no friction, no disturbance) of ``batch_shape``."""
        robot = config.robot
        return cls(
            mass=np.full(batch_shape, robot.mass),
            inertia=np.full(batch_shape, robot.inertia),
            viscous=np.zeros(batch_shape + (2,)),
            coulomb=np.zeros(batch_shape + (2,)),
            disturbance_amplitude=np.zeros(batch_shape + (2,)),
            offset=robot.offset,
            wheel_radius=robot.wheel_radius,
            half_axle=robot.half_axle,
            coulomb_smoothing=config.plant.coulomb_smoothing,
        )

    def write(self, index: int | np.ndarray, other: "PlantParams") -> None:
        """Copy ``other``'s per-robot arrays into entry ``index`` of this batch."""
        for name in ("mass", "inertia", "viscous", "coulomb", "disturbance_amplitude"):
            getattr(self, name)[index] = getattr(other, name)

    def mass_matrix_diagonal(self) -> np.ndarray:
        """Diagonal of ``M_bar = diag(m, I + m d^2)``, SPEC §1.3, shaped (..., N, 2)."""
        return np.stack((self.mass, self.inertia + self.mass * self.offset**2), axis=-1)


def sample_plant(config: FleetConfig, batch_shape: tuple[int, ...],
                 rng: np.random.Generator | None) -> PlantParams:
    """Plant of one episode: nominal for ``"known"``, SPEC §1.4 for ``"unknown"`` dynamics.

    With ``config.randomize_dynamics`` each robot's true mass, inertia, friction scale and
    disturbance scale are drawn uniformly from the configured ranges using ``rng``.
    """
    plant = PlantParams.nominal(config, batch_shape)
    if config.dynamics == "known":
        return plant
    unknown = config.plant
    mass = np.full(batch_shape, unknown.mass)
    inertia = np.full(batch_shape, unknown.inertia)
    friction_scale = np.ones(batch_shape)
    disturbance_scale = np.ones(batch_shape)
    if config.randomize_dynamics:
        if rng is None:
            raise ValueError("randomize_dynamics=True needs a random generator")
        mass = rng.uniform(*config.mass_range, size=batch_shape)
        inertia = rng.uniform(*config.inertia_range, size=batch_shape)
        friction_scale = rng.uniform(*config.friction_scale_range, size=batch_shape)
        disturbance_scale = rng.uniform(*config.disturbance_scale_range, size=batch_shape)
    plant.mass = mass
    plant.inertia = inertia
    plant.viscous = friction_scale[..., None] * np.asarray(unknown.viscous)
    plant.coulomb = friction_scale[..., None] * np.asarray(unknown.coulomb)
    plant.disturbance_amplitude = disturbance_scale[..., None] * np.asarray(
        unknown.disturbance_amplitude)
    return plant


def input_matrix(wheel_radius: float, half_axle: float) -> np.ndarray:
    """``B_bar = S^T B = (1/r_w) [[1, 1], [R, -R]]``, thesis (3.11) / SPEC §1.3."""
    return np.array([[1.0, 1.0], [half_axle, -half_axle]]) / wheel_radius


def generalized_forces(tau: np.ndarray, wheel_radius: float, half_axle: float) -> np.ndarray:
    """``B_bar tau`` for wheel torques ``tau = [tau_right, tau_left]`` (..., 2) -> [N, N m]."""
    total = tau[..., 0] + tau[..., 1]
    difference = tau[..., 0] - tau[..., 1]
    return np.stack((total, half_axle * difference), axis=-1) / wheel_radius


def friction(nu: np.ndarray, plant: PlantParams) -> np.ndarray:
    """``F_bar(nu) = F_v nu + F_c tanh(nu / eps)``, SPEC §1.4 (zero for known dynamics)."""
    return plant.viscous * nu + plant.coulomb * np.tanh(nu / plant.coulomb_smoothing)


def disturbance(t: float | np.ndarray, amplitude: np.ndarray) -> np.ndarray:
    """Deterministic part of ``tau_d(t) = [a1 sin(0.5 t), a2 sin(0.7 t + 1)]``, SPEC §1.4.

    ``t`` is a scalar or an array broadcasting against ``amplitude.shape[:-1]`` [s].
    """
    t = np.asarray(t, dtype=float)
    return amplitude * np.stack((np.sin(0.5 * t), np.sin(0.7 * t + 1.0)), axis=-1)


def state_derivative(state: np.ndarray, forces: np.ndarray, t: float, plant: PlantParams,
                     noise: np.ndarray | float = 0.0) -> np.ndarray:
    """Right-hand side ``X_dot`` of SPEC §1.3: ``q_dot = S(q) nu`` (3.5) and
    ``nu_dot = M_bar^-1 (B_bar tau - V_bar nu - F_bar(nu) - tau_d)`` (3.15).

    Parameters
    ----------
    state : (..., N, 5) ``[x, y, theta, v, omega]`` [m, m, rad, m/s, rad/s]
    forces : (..., N, 2) ``B_bar tau`` [N, N m], held constant over the step
    t : time [s] (for the disturbance), scalar or broadcasting against (..., N)
    plant : true plant parameters
    noise : (..., N, 2) white part of the disturbance, held over the step [N, N m]
    """
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    nu = state[..., 3:5]
    d = plant.offset
    md = plant.mass * d
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    resist = friction(nu, plant) + disturbance(t, plant.disturbance_amplitude) + noise
    # -V_bar nu = [+m d omega^2, -m d v omega]
    v_dot = (forces[..., 0] + md * omega**2 - resist[..., 0]) / plant.mass
    omega_dot = (forces[..., 1] - md * v * omega - resist[..., 1]) / (plant.inertia + md * d)
    return np.stack((v * cos_t - d * omega * sin_t,
                     v * sin_t + d * omega * cos_t,
                     omega, v_dot, omega_dot), axis=-1)


def rk4_step(state: np.ndarray, forces: np.ndarray, t: float, dt: float, plant: PlantParams,
             noise: np.ndarray | float = 0.0,
             external: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """One classical Runge-Kutta step of :func:`state_derivative` with zero-order-hold forces.

    ``external``: state-dependent generalized forces (..., N, 2) [N, N m] added to ``forces``
    at each stage point (the contact forces of :mod:`fleet_env.world.contact`)."""
    def derivative(x: np.ndarray, time: float | np.ndarray) -> np.ndarray:
        total = forces if external is None else forces + external(x)
        return state_derivative(x, total, time, plant, noise)

    k1 = derivative(state, t)
    k2 = derivative(state + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = derivative(state + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = derivative(state + dt * k3, t + dt)
    return state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def kinetic_energy(nu: np.ndarray, plant: PlantParams) -> np.ndarray:
    """``1/2 nu^T M_bar nu`` of each robot with its true parameters [J], shaped (..., N)."""
    return 0.5 * np.einsum("...k,...k->...", plant.mass_matrix_diagonal(), nu * nu)
