"""C1 and C1-FF: potential field + feedback linearisation with the nominal model.

C1 is the thesis's law (4.79) through FBL (4.5) (SPEC §4.1); C1-FF adds the leader-velocity
feedforward of SPEC §4.3. Both are memoryless and fully decentralized: each follower's torque
is a function of its own observation only (leader-estimate-relative position, heading, body
velocity, the leader estimate's velocity/acceleration and its sensed neighbours).

Fleet tasks (issue 12, :mod:`fleet_env.control.policies.targets`): a follower with an active slot
replaces the centre spring by the slot spring ``1/2 K_c ||p_i - s_i||^2`` (SPEC §3.4,
:func:`fleet_env.control.local_potential_gradient`); otherwise it holds the polygon of the
*observed* r. A late leader message is brought forward by its age. C1-FF's feedforward then
tracks the slot's own velocity and acceleration (the leader's, plus the slot's turn with the
leader): the argument of SPEC §4.3 holds for any target point whose velocity and acceleration
are fed forward (``e~ = nu - J^-1 s_dot``, ``W = V_s + sum 1/2 e~^T M_bar e~``).

Obstacles [BEYOND THESIS] (issue 13, :mod:`fleet_env.control.avoidance`): the FIRAS repulsion
``F_rep = -grad_p U_rep`` adds to ``-grad_p U``, i.e. the law runs on ``U + U_rep`` and
``J^T`` maps the force at the controlled point to the body force and yaw moment (the moment
``d e_perp . F_rep`` is what turns the robot away). For static obstacles the (capped) repulsion
is a gradient, so V~ (and W) stay non-increasing with ``U + U_rep`` in place of U.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fleet_env.control import (
    FormationGains,
    formation_acceleration,
    linearizing_torques,
    local_potential_gradient,
    nominal_inertia,
)
from fleet_env.control.avoidance import AvoidanceGains
from fleet_env.control.policies.base import BatchedPolicy, EnvSpec
from fleet_env.control.policies.targets import LEADER_HORIZON, follower_target


class PotentialFieldPolicy(BatchedPolicy):
    """Potential-field formation law with feedback linearisation (C1, or C1-FF).

    Uses the nominal Table 3.1 parameters for ``M_bar``, ``V_bar`` and ``B_bar``.
    ``leader_horizon`` [s] bounds the trust in a late leader message's acceleration and
    ``turn_feedforward`` feeds forward a slot's turn with the leader (fleet tasks only, see
    :func:`fleet_env.control.policies.targets.follower_target`). ``obstacles`` (a source of
    :mod:`fleet_env.control.policies.obstacles`) and ``avoidance`` add the obstacle
    repulsion (module docstring); without them the law is exactly the empty world's.
    """

    def __init__(self, spec: EnvSpec, gains: FormationGains | None = None, *,
                 leader_horizon: float = LEADER_HORIZON, turn_feedforward: bool = True,
                 obstacles: Any = None, avoidance: AvoidanceGains | None = None) -> None:
        super().__init__(spec, obstacles=obstacles, avoidance=avoidance)
        self.gains = gains or FormationGains()
        self.leader_horizon = leader_horizon
        self.turn_feedforward = turn_feedforward
        self.name = "pf_fbl_ff" if self.gains.feedforward else "pf_fbl"
        self._inertia = nominal_inertia(spec.robot)
        self._damping = np.asarray(self.gains.damping)

    def law_settings(self) -> tuple:
        """Name, gains, ``leader_horizon`` and ``turn_feedforward``."""
        return (self.name, self.gains, self.leader_horizon, self.turn_feedforward,
                *self.avoidance_settings())

    @property
    def potential_gains(self) -> tuple[float, float]:
        """``(K_c, K_a)`` of the law's potential U, the gains of its V~ (SPEC §4.1)."""
        return self.gains.center_gain, self.gains.agent_gain

    def _torques(self, view: dict[str, np.ndarray]) -> np.ndarray:
        gains, robot = self.gains, self.spec.robot
        target = follower_target(view, self.spec.layout, self.spec.radius,
                                 horizon=self.leader_horizon,
                                 turn_feedforward=self.turn_feedforward)
        gradient = local_potential_gradient(
            target.relative_position, view["neighbors"], view["neighbor_mask"],
            radius=target.radius, side=self.spec.side, center_gain=gains.center_gain,
            agent_gain=gains.agent_gain, slot=target.slot, slot_active=target.slot_active)
        gradient = self._obstacle_force(view, gradient)   # grad (U + U_rep) = grad U - F_rep
        nu, theta = view["body_velocity"], view["heading"]
        leader = ((target.target_velocity, target.target_acceleration) if gains.feedforward
                  else (None, None))
        u = formation_acceleration(gradient, theta, nu, self._inertia, self._damping,
                                   robot.offset, *leader)
        return linearizing_torques(u, nu, robot)
