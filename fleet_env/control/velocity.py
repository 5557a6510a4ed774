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
    """:func:`velocity_loop_torques` with its constant matrices computed once, for the env's
    step (a few array operations per call whatever the batch).

    ``tau = (nu_cmd - nu) G^T + [omega^2, v omega] C^T`` with ``G = B_bar^-1 M_bar K`` and
    ``C = B_bar^-1 m d diag(-1, 1)``: the same law as :func:`velocity_loop_torques`
    (``tests/test_action_modes.py`` checks the two agree).
    """

    def __init__(self, gain: float, robot: RobotParams) -> None:
        half = 0.5 * robot.wheel_radius
        b_inverse = half * np.array([[1.0, 1.0 / robot.half_axle],
                                     [1.0, -1.0 / robot.half_axle]])
        self.gain_matrix = (b_inverse * (gain * nominal_inertia(robot))).T     # G^T
        md = robot.mass * robot.offset
        self.coupling_matrix = (b_inverse * np.array([-md, md])).T            # C^T

    def __call__(self, command: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Wheel torques (..., 2) [N m] for commands and body velocities (..., 2)."""
        omega = nu[..., 1:]
        coupling = np.concatenate((omega * omega, nu[..., :1] * omega), -1)
        return (command - nu) @ self.gain_matrix + coupling @ self.coupling_matrix
