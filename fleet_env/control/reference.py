"""Outer formation loop of the NN controller: one virtual holonomic agent per follower,
SPEC §6.4 (thesis 3.49, with the leader feedforward [BEYOND THESIS]).

``p_d_ddot_i = -(1/m) grad_{p_i} U - (K_v1/m)(p_d_dot_i - x_c_dot) + x_c_ddot``.

The follower only observes positions relative to the leader estimate, so the virtual agent
is kept in leader-relative coordinates ``delta_i = p_d_i - x_c``; then the feedforward model
is autonomous, ``delta_ddot = -(grad U + K_v1 delta_dot)/m``, and ``p_d_ddot = delta_ddot +
x_c_ddot``. The thesis-faithful (3.49) model (``feedforward=False``) damps the absolute
velocity: ``delta_ddot = -(grad U + K_v1 (delta_dot + x_c_dot))/m - x_c_ddot``.

Where ``grad_{p_i} U`` is evaluated is the ``variant`` (SPEC §6.4 and the decision recorded in
:class:`ReferenceGains`).

A slot target [BEYOND THESIS] (issue 12) that moves relative to the leader (it turns with the
leader's heading) has its own leader-relative velocity ``s_dot`` and acceleration ``s_ddot``;
the feedforward model then damps relative to the slot and feeds its acceleration forward,
``delta_ddot = -(grad U + K_v1 (delta_dot - s_dot))/m + s_ddot``, which keeps
``W_ref = U + sum 1/2 m ||delta_dot - s_dot||^2`` non-increasing for the slot spring
``U = 1/2 K_c ||delta - s||^2`` (the §6.4 algebra with ``s`` in place of ``x_c``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.formation import PotentialGains
from fleet_env.validation import check_choice, check_flag, check_positive

REFERENCE_VARIANTS = ("hybrid", "closed", "open")


@dataclass(frozen=True, kw_only=True)
class ReferenceGains(PotentialGains):
    """Gains and variant of the reference model, SPEC §6.4 / §7.2 (controller C2).

    Attributes
    ----------
    center_gain, agent_gain : inherited from :class:`~fleet_env.formation.PotentialGains`
        (K_c, K_a [N/m]); K_c also sets the outer bandwidth below
    damping : K_v1, damping of the virtual agent [N s/m]
    mass : m of the virtual agent [kg] (a design value, not the robot's: C2 knows no
        dynamic parameters); outer bandwidth ``omega_o = sqrt(K_c / m)``
    feedforward : use the leader feedforward variant (default) or the thesis's (3.49)
    variant : where ``grad_{p_i} U`` is evaluated:

        * ``"hybrid"`` (default, decentralized): at the follower's own virtual point
          ``p_d_i``, with the neighbours' *observed actual* positions. SPEC's "open" variant
          needs the other followers' virtual points, which a decentralized follower does not
          observe; the hybrid keeps the own centre spring open-loop (smooth, noise-filtering)
          while the repulsion closes through the neighbours' real motion, which makes it
          closer to the "closed" variant for the pair terms.
        * ``"closed"`` (decentralized): at the actual positions (the follower's and its
          neighbours'); the outer loop closes through the tracking loop (SPEC §6.4).
        * ``"open"`` (centralized, for comparison only): at every follower's virtual point;
          needs the whole fleet's reference states, so a policy using it is not
          decentralized.
    """

    damping: float = 10.0
    mass: float = 10.0
    feedforward: bool = True
    variant: str = "hybrid"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("damping", "mass"):
            check_positive(f"ReferenceGains.{name}", getattr(self, name))
        check_flag("ReferenceGains.feedforward", self.feedforward)
        check_choice("ReferenceGains.variant", self.variant, REFERENCE_VARIANTS)

    @property
    def outer_bandwidth(self) -> float:
        """``omega_o = sqrt(K_c / m)`` [rad/s], SPEC §6.4."""
        return float(np.sqrt(self.center_gain / self.mass))


def reference_acceleration(gradient: np.ndarray, relative_velocity: np.ndarray,
                           leader_velocity: np.ndarray, leader_acceleration: np.ndarray,
                           gains: ReferenceGains, slot_velocity: np.ndarray | None = None,
                           slot_acceleration: np.ndarray | None = None) -> np.ndarray:
    """Leader-relative acceleration ``delta_ddot`` (..., 2) [m/s^2] of the virtual agent.

    Parameters
    ----------
    gradient : (..., 2) ``grad_{p_i} U`` at the variant's evaluation points [N]
    relative_velocity : (..., 2) ``delta_dot = p_d_dot - x_c_dot`` [m/s]
    leader_velocity, leader_acceleration : (..., 2) ``x_c_dot``, ``x_c_ddot``
    slot_velocity, slot_acceleration : (..., 2) leader-relative ``s_dot``, ``s_ddot`` of a
        moving slot target (both or neither; used by the feedforward model only)
    """
    if (slot_velocity is None) != (slot_acceleration is None):
        raise ValueError("reference_acceleration needs both slot_velocity and "
                         "slot_acceleration, or neither")
    if gains.feedforward:
        if slot_velocity is not None:
            return (slot_acceleration
                    - (gradient + gains.damping * (relative_velocity - slot_velocity))
                    / gains.mass)
        return -(gradient + gains.damping * relative_velocity) / gains.mass
    absolute_velocity = relative_velocity + leader_velocity
    return -(gradient + gains.damping * absolute_velocity) / gains.mass - leader_acceleration


def reference_energy(potential: np.ndarray, relative_velocity: np.ndarray, mass: float
                     ) -> np.ndarray:
    """``W_ref = U(p_d) + sum_i 1/2 m ||p_d_dot_i - x_c_dot||^2`` (...) [J] from ``U`` (...)
    and ``delta_dot`` (..., N, 2); non-increasing for the open feedforward model (SPEC §6.4)."""
    return potential + 0.5 * mass * np.einsum("...nk,...nk->...", relative_velocity,
                                              relative_velocity)
