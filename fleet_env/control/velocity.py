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
from fleet_env.control.linearization import linearized_acceleration, linearizing_torques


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
