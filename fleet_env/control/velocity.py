"""Body-velocity tracking through feedback linearisation, SPEC §2 / thesis (4.5)
[BEYOND THESIS: the velocity loop].

A velocity command ``nu_cmd = [v_cmd, omega_cmd]`` is tracked by the proportional law
``u = K (nu_cmd - nu)`` in the linearised coordinates ``nu_dot = u`` and turned into wheel
torques by (4.5) with the *nominal* Table 3.1 model,
``tau = B_bar^-1 (M_bar u + V_bar nu)``. On the nominal plant the closed loop is
``nu_dot = K (nu_cmd - nu)``; held over a control period ``dt`` (zero-order hold) it removes
the fraction ``K dt`` of the error per period (``K dt = 1``: one period, deadbeat), and a
constant command is a fixed point (``u = 0``, ``tau = B_bar^-1 V_bar nu_cmd`` balances the
coupling). On the unknown plant (SPEC §1.4) the model error (mass, friction, disturbance) is
not cancelled and leaves a tracking error of about ``F_friction / (m K)``.

:func:`equivalent_velocity_command` inverts the loop: the command whose torque is a given
``tau``, so that a torque controller can act through a velocity interface unchanged.
"""

from __future__ import annotations

import numba
import numpy as np

from fleet_env.config import RobotParams
from fleet_env.control.linearization import (linearized_acceleration, linearizing_torques,
                                             nominal_inertia)


def velocity_loop_torques(command: np.ndarray, nu: np.ndarray, gain: float,
                          robot: RobotParams) -> np.ndarray:
    """``tau = B_bar^-1 (M_bar K (nu_cmd - nu) + V_bar nu)`` (..., 2) [N m].

    Parameters
    ----------
    command : (..., 2) ``[v_cmd, omega_cmd]`` [m/s, rad/s]
    nu : (..., 2) body velocities ``[v, omega]`` [m/s, rad/s]
    gain : K [1/s]
    robot : the nominal parameters (Table 3.1)
    """
    return linearizing_torques(gain * (command - nu), nu, robot)


def equivalent_velocity_command(torques: np.ndarray, nu: np.ndarray, gain: float,
                                robot: RobotParams) -> np.ndarray:
    """``nu_cmd = nu + M_bar^-1 (B_bar tau - V_bar nu) / K`` (..., 2): the command for which
    :func:`velocity_loop_torques` gives ``torques`` (..., 2) [N m] back."""
    return nu + linearized_acceleration(torques, nu, robot) / gain


class VelocityLoop:
    """:func:`velocity_loop_torques` for the env's step: normalised actions in, wheel torques
    out, in one compiled pass over (B, N) (check, clip to [-1, 1], scale by the limits, the
    law) with the constant matrices computed once.

    ``tau_R,L = g_v e_v +- g_w e_omega + c_v omega^2 +- c_w v omega`` with ``e = nu_cmd - nu``,
    ``g_v = (r_w/2) m K``, ``g_w = (r_w/2)(I + m d^2) K / R``, ``c_v = -(r_w/2) m d`` and
    ``c_w = (r_w/2) m d / R``: (4.5) written out (SPEC §2) with ``u = K e``; the same law as
    :func:`velocity_loop_torques` (``tests/test_action_modes.py`` checks the two agree).
    """

    def __init__(self, gain: float, robot: RobotParams, limits: tuple[float, float]) -> None:
        half, md = 0.5 * robot.wheel_radius, robot.mass * robot.offset
        inertia = nominal_inertia(robot)
        self.coefficients = np.array([half * inertia[0] * gain,
                                      half * inertia[1] * gain / robot.half_axle,
                                      -half * md, half * md / robot.half_axle,
                                      float(limits[0]), float(limits[1])])
        self._all: dict[int, np.ndarray] = {}     # all-True advance masks by batch size

    def __call__(self, actions: np.ndarray, nu: np.ndarray,
                 advance: np.ndarray | None = None) -> tuple[np.ndarray, tuple[int, ...] | None]:
        """Torques (B, N, 2) [N m] for actions (B, N, 2) (clipped to [-1, 1]; zero where
        ``advance`` (B,) is False) and body velocities ``nu`` (B, N, 2), and the (env,
        follower, component) of the first non-finite action of an advancing env (then the
        torques are not meaningful), else None."""
        if advance is None:
            advance = self._all.get(actions.shape[0])
            if advance is None:
                advance = self._all[actions.shape[0]] = np.ones(actions.shape[0], np.bool_)
        out = np.empty(actions.shape)
        where = _velocity_loop(actions, nu, advance, self.coefficients, out)
        if where < 0:
            return out, None
        return out, tuple(int(k) for k in np.unravel_index(where, actions.shape))


@numba.njit(cache=True, error_model="numpy")
def _velocity_loop(actions, nu, advance, k, out):   # pragma: no cover (compiled)
    """The compiled pass of :class:`VelocityLoop`; returns -1 or the flat index of the first
    non-finite action of an advancing env."""
    for b in range(actions.shape[0]):
        if not advance[b]:
            continue
        for i in range(actions.shape[1]):
            for c in range(2):
                if not np.isfinite(actions[b, i, c]):
                    return (b * actions.shape[1] + i) * 2 + c
    for b in range(actions.shape[0]):
        for i in range(actions.shape[1]):
            if advance[b]:
                a_v = min(max(actions[b, i, 0], -1.0), 1.0)
                a_w = min(max(actions[b, i, 1], -1.0), 1.0)
            else:
                a_v = a_w = 0.0
            v, w = nu[b, i, 0], nu[b, i, 1]
            forward = k[0] * (a_v * k[4] - v) + k[2] * w * w
            turn = k[1] * (a_w * k[5] - w) + k[3] * v * w
            out[b, i, 0] = forward + turn
            out[b, i, 1] = forward - turn
    return -1
