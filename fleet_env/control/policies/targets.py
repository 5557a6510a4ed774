"""A follower's formation target from its own observation, shared by the reference policies.

:func:`follower_target` turns an unpacked observation (:meth:`ObservationLayout.unpack`) into
what the laws of :mod:`fleet_env.control` need, with the fleet features of issue 12:

* ``relative_position``, ``leader_velocity``: brought forward by the message age when the
  layout has the leader-link entry (:func:`fleet_env.control.extrapolate_leader`); the slot
  is left as observed, because it is relative to the same message pose that the prediction
  moves (``s_i_pred - x_c_now = R(psi_msg) o_i = slot``), except for the leader's turn over
  the age when ``turn_feedforward`` is on;
* ``radius``: the observed circumradius (it changes when followers fail or arrive), exactly
  ``spec.radius`` while the observation equals it;
* ``slot``, ``slot_active`` and the slot's own motion relative to the leader
  (``slot_velocity``, ``slot_acceleration``: the turn with the leader, estimated from the
  leader's velocity and acceleration), all ``None`` without the slot block.

With the default layout (no slot block, no link) the first three are the observation's own
arrays and the radius is ``spec.radius``, so today's laws see exactly today's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.control import (
    extrapolate_leader,
    leader_turn_rate,
    observed_radius,
    rotate,
    slot_motion,
)
from fleet_env.tasks import ObservationLayout

#: How long a leader message's acceleration is trusted when predicting the leader [s].
LEADER_HORIZON = 2.0


@dataclass(frozen=True)
class FollowerTarget:
    """Per-follower inputs of the formation laws (arrays (..., 2) or (...))."""

    relative_position: np.ndarray      # p_i - x_c (predicted now) [m]
    leader_velocity: np.ndarray        # x_c_dot (predicted now) [m/s]
    leader_acceleration: np.ndarray    # x_c_ddot [m/s^2]
    radius: np.ndarray | float         # polygon r [m]
    slot: np.ndarray | None = None     # s_i - x_c [m]
    slot_active: np.ndarray | None = None
    slot_velocity: np.ndarray | None = None       # d/dt (s_i - x_c) [m/s]
    slot_acceleration: np.ndarray | None = None   # d2/dt2 (s_i - x_c) [m/s^2]

    @property
    def target_velocity(self) -> np.ndarray:
        """Velocity of the point the follower tracks, ``x_c_dot (+ slot velocity)`` [m/s]."""
        if self.slot_velocity is None:
            return self.leader_velocity
        return self.leader_velocity + self.slot_velocity

    @property
    def target_acceleration(self) -> np.ndarray:
        """Its acceleration, ``x_c_ddot (+ slot acceleration)`` [m/s^2]."""
        if self.slot_acceleration is None:
            return self.leader_acceleration
        return self.leader_acceleration + self.slot_acceleration


def follower_target(view: dict[str, np.ndarray], layout: ObservationLayout, radius: float, *,
                    horizon: float = LEADER_HORIZON, turn_feedforward: bool = True
                    ) -> FollowerTarget:
    """The :class:`FollowerTarget` of unpacked observations ``view`` of ``layout``.

    ``radius`` is the configured r (``EnvSpec.radius``); ``horizon`` bounds the trust in the
    message's acceleration [s]; ``turn_feedforward`` adds the slot's turn with the leader
    (velocity, acceleration and the turn over the message age).
    """
    relative = view["relative_position"]
    velocity, acceleration = view["leader_velocity"], view["leader_acceleration"]
    age = view["broadcast_age"] if layout.link else None
    if age is not None:
        relative, velocity = extrapolate_leader(relative, velocity, acceleration, age,
                                                horizon)
    target = FollowerTarget(relative, velocity, acceleration,
                            observed_radius(view["circumradius"], radius))
    if not layout.slots:
        return target
    active, slot = view["slot_active"], view["slot"]
    if not turn_feedforward:
        return FollowerTarget(relative, velocity, acceleration, target.radius, slot, active)
    turn = np.where(active, leader_turn_rate(velocity, acceleration), 0.0)
    if age is not None:   # the slot turned with the leader since the message
        slot = rotate(slot, turn * np.minimum(age, horizon))
    slot_velocity, slot_acceleration = slot_motion(slot, turn)
    return FollowerTarget(relative, velocity, acceleration, target.radius, slot, active,
                          slot_velocity, slot_acceleration)
