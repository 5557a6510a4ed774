"""C1 and C1-FF: potential field + feedback linearisation with the nominal model.

C1 is the thesis's law (4.79) through FBL (4.5) (SPEC §4.1); C1-FF adds the leader-velocity
feedforward of SPEC §4.3. Both are memoryless and fully decentralized: each follower's torque
is a function of its own observation only (leader-estimate-relative position, heading, body
velocity, the leader estimate's velocity/acceleration and its sensed neighbours).
"""

from __future__ import annotations

import numpy as np

from baselines.policies.protocol import BatchedPolicy, EnvSpec
from fleet_env.control import (
    FormationGains,
    formation_acceleration,
    linearizing_torques,
    local_potential_gradient,
    nominal_inertia,
)


class PotentialFieldPolicy(BatchedPolicy):
    """Potential-field formation law with feedback linearisation (C1, or C1-FF).

    Uses the nominal Table 3.1 parameters for ``M_bar``, ``V_bar`` and ``B_bar``.
    """

    def __init__(self, spec: EnvSpec, gains: FormationGains | None = None) -> None:
        super().__init__(spec)
        self.gains = gains or FormationGains()
        self.name = "pf_fbl_ff" if self.gains.feedforward else "pf_fbl"
        self._inertia = nominal_inertia(spec.robot)
        self._damping = np.asarray(self.gains.damping)

    @property
    def potential_gains(self) -> tuple[float, float]:
        """``(K_c, K_a)`` of the law's potential U, the gains of its V~ (SPEC §4.1)."""
        return self.gains.center_gain, self.gains.agent_gain

    def _torques(self, view: dict[str, np.ndarray]) -> np.ndarray:
        gains, robot = self.gains, self.spec.robot
        gradient = local_potential_gradient(
            view["relative_position"], view["neighbors"], view["neighbor_mask"],
            radius=self.spec.radius, side=self.spec.side, center_gain=gains.center_gain,
            agent_gain=gains.agent_gain)
        nu, theta = view["body_velocity"], view["heading"]
        leader = ((view["leader_velocity"], view["leader_acceleration"]) if gains.feedforward
                  else (None, None))
        u = formation_acceleration(gradient, theta, nu, self._inertia, self._damping,
                                   robot.offset, *leader)
        return linearizing_torques(u, nu, robot)
