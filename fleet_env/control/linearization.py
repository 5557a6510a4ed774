"""Feedback linearisation of the reduced dynamics, SPEC §1.3 and §2 (thesis 4.3-4.6).

The reduced dynamics ``M_bar nu_dot + V_bar(omega) nu = B_bar tau`` (SPEC §1.3, known
dynamics) are cancelled by thesis (4.5):

``tau = (M_bar^-1 B_bar)^-1 (u + M_bar^-1 V_bar nu) = B_bar^-1 (M_bar u + V_bar nu)``,

so that ``nu_dot = u`` (SPEC check 2.4). ``M_bar = diag(m, I + m d^2)``,
``V_bar nu = [-m d omega^2, m d v omega]`` and ``B_bar = (1/r_w) [[1, 1], [R, -R]]``;
``det B_bar = -2R / r_w^2 != 0``. Arrays are ``(..., 2)``: ``nu = [v, omega]``,
``tau = [tau_right, tau_left]`` (SPEC §0: tau_1 is the right wheel).
"""

from __future__ import annotations

import numpy as np

from fleet_env.config import RobotParams


def nominal_inertia(robot: RobotParams) -> np.ndarray:
    """Diagonal of ``M_bar = diag(m, I + m d^2)`` (2,) [kg, kg m^2], SPEC §1.3, from the
    nominal Table 3.1 parameters (10, 11.4 by default)."""
    return np.array([robot.mass, robot.inertia + robot.mass * robot.offset**2])


def velocity_coupling(nu: np.ndarray, mass: float, offset: float) -> np.ndarray:
    """``V_bar(omega) nu = [-m d omega^2, m d v omega]`` (..., 2) [N, N m], SPEC §1.3.

    ``V_bar = [[0, -m d omega], [m d omega, 0]]`` is skew, so ``nu^T V_bar nu = 0``.
    """
    v, omega = nu[..., 0], nu[..., 1]
    md = mass * offset
    return np.stack((-md * omega**2, md * v * omega), -1)


def wheel_torques(generalized_force: np.ndarray, wheel_radius: float, half_axle: float
                  ) -> np.ndarray:
    """``tau = B_bar^-1 [F, M]`` (..., 2) [N m]: the wheel torques that produce the body
    force ``F`` [N] and yaw moment ``M`` [N m]; ``B_bar^-1 = (r_w/2) [[1, 1/R], [1, -1/R]]``."""
    force, moment = generalized_force[..., 0], generalized_force[..., 1]
    return 0.5 * wheel_radius * np.stack((force + moment / half_axle,
                                          force - moment / half_axle), -1)


def linearizing_torques(u: np.ndarray, nu: np.ndarray, robot: RobotParams) -> np.ndarray:
    """Thesis (4.5): ``tau = B_bar^-1 (M_bar u + V_bar nu)`` (..., 2) [N m].

    Written out (SPEC §2): ``tau_1,2 = (r_w/2)[m(u1 - d omega^2) +- ((I + m d^2)u2 + m d v
    omega)/R]``. With the nominal parameters and no friction it gives ``nu_dot = u``.

    Parameters
    ----------
    u : (..., 2) commanded body acceleration ``[v_dot, omega_dot]`` [m/s^2, rad/s^2]
    nu : (..., 2) body velocities ``[v, omega]`` [m/s, rad/s]
    robot : the nominal parameters the controller assumes (Table 3.1)
    """
    force = nominal_inertia(robot) * u + velocity_coupling(nu, robot.mass, robot.offset)
    return wheel_torques(force, robot.wheel_radius, robot.half_axle)


def body_forces(torques: np.ndarray, wheel_radius: float, half_axle: float) -> np.ndarray:
    """``B_bar tau = (1/r_w) [tau_R + tau_L, R (tau_R - tau_L)]`` (..., 2) [N, N m]: the body
    force and yaw moment of wheel torques (..., 2), the inverse of :func:`wheel_torques`."""
    right, left = torques[..., 0], torques[..., 1]
    return np.stack((right + left, half_axle * (right - left)), -1) / wheel_radius


def linearized_acceleration(torques: np.ndarray, nu: np.ndarray, robot: RobotParams
                            ) -> np.ndarray:
    """The inverse of (4.5): ``u = M_bar^-1 (B_bar tau - V_bar nu)`` (..., 2) [m/s^2,
    rad/s^2], the body acceleration that :func:`linearizing_torques` turns into ``tau``."""
    force = (body_forces(torques, robot.wheel_radius, robot.half_axle)
             - velocity_coupling(nu, robot.mass, robot.offset))
    return force / nominal_inertia(robot)
