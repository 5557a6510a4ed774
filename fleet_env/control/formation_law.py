"""The thesis's formation law (4.79) and the leader-velocity feedforward of SPEC §4.3.

After feedback linearisation (``nu_dot = u``, :mod:`fleet_env.control.linearization`):

* (4.79), SPEC §4.1: ``u_i = M_bar^-1 (-J_i^T grad_{p_i} U - K_v nu_i)``. For a static leader
  ``V~ = U + sum_i 1/2 nu_i^T M_bar nu_i`` has ``V~_dot = -sum_i nu_i^T K_v nu_i <= 0``
  (SPEC check 4.1). With a moving leader the extra term ``-sum_i grad V_ci . x_c_dot`` is
  sign-indefinite and the followers lag by about ``K_v1 V_c / K_c`` (SPEC §4.2).
* Feedforward, SPEC §4.3 [BEYOND THESIS]: with ``nu_ff = J^-1 x_c_dot``,
  ``nu_ff_dot = omega (dJ^-1/dtheta) x_c_dot + J^-1 x_c_ddot`` and ``e~ = nu - nu_ff``,
  ``u_i = nu_ff_dot + M_bar^-1 (-J_i^T grad_{p_i} U - K_v e~_i)`` makes
  ``W = U + sum_i 1/2 e~^T M_bar e~`` non-increasing (check 4.5). For a static leader it is
  exactly (4.79).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.control.filter import (apply_filter_inverse, apply_filter_inverse_derivative,
                                      apply_filter_transpose)
from fleet_env.formation import PotentialGains
from fleet_env.validation import check_flag, check_pair


@dataclass(frozen=True, kw_only=True)
class FormationGains(PotentialGains):
    """Gains of the potential-field law (4.79), SPEC §7.2 (controller C1 / C1-FF).

    Attributes
    ----------
    center_gain, agent_gain : K_c, K_a of the formation potential, as in
        :class:`~fleet_env.formation.PotentialGains` (defaults and checks there) [N/m]
    damping : diagonal of K_v [N s/m, N m s/rad]
    feedforward : add the leader-velocity feedforward of SPEC §4.3 (C1-FF); off in C1
    """

    damping: tuple[float, float] = (10.0, 6.0)
    feedforward: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        check_pair("FormationGains.damping", self.damping, allow_zero=False)
        check_flag("FormationGains.feedforward", self.feedforward)


def feedforward_velocity(theta: np.ndarray, omega: np.ndarray, leader_velocity: np.ndarray,
                         leader_acceleration: np.ndarray, offset: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``nu_ff = J^-1 x_c_dot`` and ``nu_ff_dot = omega (dJ^-1/dtheta) x_c_dot + J^-1 x_c_ddot``
    (each (..., 2)), SPEC §4.3: the body velocity that moves the reference point with the
    leader, and its rate along the robot's own heading motion."""
    nu_ff = apply_filter_inverse(theta, leader_velocity, offset)
    nu_ff_dot = (omega[..., None] * apply_filter_inverse_derivative(theta, leader_velocity, offset)
                 + apply_filter_inverse(theta, leader_acceleration, offset))
    return nu_ff, nu_ff_dot


def formation_acceleration(gradient: np.ndarray, theta: np.ndarray, nu: np.ndarray,
                           inertia: np.ndarray, damping: np.ndarray, offset: float,
                           leader_velocity: np.ndarray | None = None,
                           leader_acceleration: np.ndarray | None = None) -> np.ndarray:
    """Body acceleration ``u`` (..., 2) of thesis (4.79), or of SPEC §4.3 with feedforward.

    Parameters
    ----------
    gradient : (..., 2) ``grad_{p_i} U`` [N]
    theta : (...) heading [rad]; nu : (..., 2) ``[v, omega]`` [m/s, rad/s]
    inertia : (2,) diagonal of the nominal ``M_bar`` [kg, kg m^2]
    damping : (2,) diagonal of ``K_v`` [N s/m, N m s/rad]
    offset : d [m]
    leader_velocity, leader_acceleration : (..., 2) ``x_c_dot`` [m/s], ``x_c_ddot`` [m/s^2];
        both ``None`` gives the thesis law (4.79), both given the feedforward law.
    """
    # S^T grad_q U = J^T grad_p U for a planar U (SPEC §4.1)
    force = -apply_filter_transpose(theta, gradient, offset)
    if leader_velocity is None and leader_acceleration is None:
        return (force - damping * nu) / inertia
    if leader_velocity is None or leader_acceleration is None:
        raise ValueError("the feedforward law needs both leader_velocity and "
                         "leader_acceleration (SPEC §4.3)")
    nu_ff, nu_ff_dot = feedforward_velocity(theta, nu[..., 1], leader_velocity,
                                            leader_acceleration, offset)
    return nu_ff_dot + (force - damping * (nu - nu_ff)) / inertia
