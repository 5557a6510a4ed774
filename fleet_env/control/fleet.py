"""What a follower infers about its target from a late leader message and a turning slot
(issue 12, [BEYOND THESIS]; pure, batched over (...)).

* **Stale broadcast.** The follower holds the leader message of age ``a`` [s]: the leader
  estimate's position ``x_c_hat(t - a)`` (as ``relative_position = p_i(t) - x_c_hat(t - a)``),
  velocity and acceleration. It predicts the leader *now* with the message's acceleration held
  (:func:`extrapolate_leader`): ``x_c(t) ~ x_c(t - a) + v a + 1/2 a_c a^2`` and
  ``x_c_dot(t) ~ v + a_c a``, exact for a constant acceleration. ``horizon`` bounds how long
  the acceleration is trusted (beyond it the prediction goes on at constant velocity), since a
  noisy acceleration grows like ``a^2`` in the prediction.
* **Slots that turn with the leader.** A slot ``s_i = x_c + R(psi_c) o_i`` (body-frame
  offset ``o_i``) moves with ``x_c_dot + omega_c x (s_i - x_c)`` and accelerates with
  ``x_c_ddot - omega_c^2 (s_i - x_c)`` (+ ``omega_c_dot x (s_i - x_c)``, taken as 0). The
  observation carries no leader yaw rate; a car-like leader drives along its heading, so
  ``omega_c`` is the turn rate of its velocity, ``(v x a_c) / ||v||^2``
  (:func:`leader_turn_rate`), regularised below ``min_speed``.
"""

from __future__ import annotations

import numpy as np

from fleet_env.geometry import rotate_by


def extrapolate_leader(relative_position: np.ndarray, leader_velocity: np.ndarray,
                       leader_acceleration: np.ndarray, age: np.ndarray | float,
                       horizon: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """The leader message brought forward by its age: ``(p_i - x_c_now, x_c_dot_now)``.

    With the acceleration held for ``h = min(age, horizon)`` and the velocity after that:
    ``x_c_now - x_c_msg = v age + a_c (h age - h^2 / 2)`` (``= v age + 1/2 a_c age^2`` for
    ``age <= horizon``, exact for a constant acceleration) and ``x_c_dot_now = v + a_c h``.

    Parameters
    ----------
    relative_position : (..., 2) ``p_i(now) - x_c_hat(message time)`` [m]
    leader_velocity, leader_acceleration : (..., 2) of the message [m/s], [m/s^2]
    age : (...) or float, age of the message [s] (>= 0)
    horizon : how long the message's acceleration is trusted [s] (default: always)

    Returns
    -------
    relative_position_now : (..., 2) ``p_i(now) - x_c(now)`` predicted [m]
    leader_velocity_now : (..., 2) predicted ``x_c_dot(now)`` [m/s]
    """
    age = np.asarray(age, dtype=np.float64)[..., None]
    held = np.minimum(age, horizon)
    shift = leader_velocity * age + leader_acceleration * (held * age - 0.5 * held * held)
    return relative_position - shift, leader_velocity + leader_acceleration * held


def leader_turn_rate(leader_velocity: np.ndarray, leader_acceleration: np.ndarray,
                     min_speed: float = 0.05) -> np.ndarray:
    """``omega_c ~ (v x a_c) / max(||v||, min_speed)^2`` (...) [rad/s]: the turn rate of the
    leader's velocity, which is its yaw rate for a car-like leader driving forward; bounded by
    ``||a_c|| / min_speed`` near standstill (0 for a static leader)."""
    cross = (leader_velocity[..., 0] * leader_acceleration[..., 1]
             - leader_velocity[..., 1] * leader_acceleration[..., 0])
    speed2 = np.einsum("...k,...k->...", leader_velocity, leader_velocity)
    return cross / np.maximum(speed2, min_speed * min_speed)


def rotate(vectors: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``R(angle) vectors`` (..., 2) for angles (...) [rad]."""
    return rotate_by(vectors, np.stack((np.cos(angle), np.sin(angle)), -1))


def slot_motion(slot: np.ndarray, turn_rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocity ``omega x s`` [m/s] and acceleration ``-omega^2 s`` [m/s^2] (each (..., 2)) of a
    leader-relative slot ``s = s_i - x_c`` (..., 2) that turns with the leader at ``omega``
    (...) [rad/s] (constant turn rate: the ``omega_dot x s`` term is dropped)."""
    omega = turn_rate[..., None]
    velocity = omega * np.stack((-slot[..., 1], slot[..., 0]), -1)
    return velocity, -omega * omega * slot


def observed_radius(circumradius: np.ndarray, nominal: float) -> np.ndarray:
    """The polygon radius r (...) [m] a follower should hold: the observed one (with fleet
    events it is the live followers' polygon's), except that an observation equal to the
    float32 rounding of ``nominal`` means ``nominal`` itself (so a fixed fleet keeps the exact
    float64 radius of its config)."""
    return np.where(circumradius == np.float32(nominal), nominal, circumradius)


def is_present(heading: np.ndarray) -> np.ndarray:
    """True (...) where an observation's heading ``(cos theta, sin theta)`` (..., 2) is a unit
    vector; absent or failed followers of fixed-shape views observe all zeros."""
    return np.einsum("...k,...k->...", heading, heading) > 0.25
