"""Contact between the followers' bodies, the obstacles and each other (docs/obstacles.md).

A follower's body is a disc of radius ``rho_b`` centred on its tracked point ``p = (x, y)``
(the point ``d`` ahead of the wheel axle that the thesis's collision distance is measured
between, SPEC §7.3). Every obstacle is a disc ``[x, y, radius]``. Contact is a Kelvin-Voigt
spring-damper along the normal of the two circles, with no tension (Hunt & Crossley 1975,
"Coefficient of restitution interpreted as damping in vibroimpact", J. Appl. Mech. 42: the
linear spring-damper with the force clamped at zero so that separating bodies do not pull):

    delta = rho_b + r - ||p - c||   (penetration, contact iff delta > 0)
    f = max(0, k delta + c_d delta_dot) n,   n = (p - c) / ||p - c||,   delta_dot = -p_dot . n

and equal and opposite between two followers (``delta = 2 rho_b - ||p_i - p_j||`` with the
relative velocity). The force acts at ``p``, whose velocity is ``p_dot = S(theta) nu``
(thesis (3.5)), so by virtual work its generalized force on ``nu = [v, omega]`` is
``Q = S^T f = [f . (cos, sin), d f . (-sin, cos)]``; it joins ``B_bar tau`` in the reduced
dynamics (3.15) at every RK4 stage. The spring is conservative and the damper and the
clamp only take energy out, so contact creates no energy (up to the integrator's error;
tests/test_contact.py checks it). With the defaults (k = 2e4 N/m on a 10 kg robot, natural
frequency 45 rad/s, 0.45 rad per 0.01 s physics step) RK4 is stable and a robot at full
torque (200 N of wheel force) penetrates k-limited ~1 cm.

Moving obstacles are driven: they move on their own paths whatever they touch, and are held
at their position of the step's start over a control period (their own velocity is not in
the damper). Padding rows (radius 0, far away) never touch anything.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: ``min_obstacle_distance`` of a follower with no obstacle nearer than this (an empty world,
#: padding rows) [m]: a finite number, so infos stay finite.
FAR_CLEARANCE = 1000.0

__all__ = ["FAR_CLEARANCE", "ContactModel", "clearances", "contact_generalized_forces", "obstacle_contacts"]


def clearances(points: np.ndarray, discs: np.ndarray, body_radius: float) -> np.ndarray:
    """Clearance ``||p - c|| - r - rho_b`` (..., N, M) [m] between each body disc at
    ``points`` (..., N, 2) and each obstacle ``discs`` (..., M, 3); negative = penetration."""
    delta = points[..., :, None, :] - discs[..., None, :, :2]
    distance = np.sqrt(np.einsum("...k,...k->...", delta, delta))
    return distance - discs[..., None, :, 2] - body_radius


def _normal_forces(offsets: np.ndarray, overlap_radius: np.ndarray | float,
                   relative_velocity: np.ndarray, stiffness: float, damping: float) -> np.ndarray:
    """Spring-damper forces (..., 2) on the first body of each pair, from the offsets
    ``p - c`` (..., 2), the sum of radii and ``p_dot - c_dot`` (..., 2)."""
    dist = np.sqrt(np.einsum("...k,...k->...", offsets, offsets))
    delta = overlap_radius - dist
    touching = (delta > 0.0) & (dist > 0.0)
    normal = offsets / np.where(touching, dist, 1.0)[..., None]
    delta_dot = -np.einsum("...k,...k->...", relative_velocity, normal)
    magnitude = np.where(touching, np.maximum(stiffness * delta + damping * delta_dot, 0.0), 0.0)
    return magnitude[..., None] * normal


def contact_generalized_forces(state: np.ndarray, discs: np.ndarray, present: np.ndarray,
                               body_radius: float, stiffness: float, damping: float,
                               offset: float) -> np.ndarray:
    """``Q = S(theta)^T f`` (..., N, 2) [N, N m] of the contact forces on each follower of
    ``state`` (..., N, 5) from the obstacle discs (..., M, 3) and from the other followers
    that are in the world (``present`` (..., N) bool; a follower that is not present feels
    and exerts nothing)."""
    p = state[..., :2]
    theta, v, w = state[..., 2], state[..., 3], state[..., 4]
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    p_dot = np.stack((v * cos_t - offset * w * sin_t, v * sin_t + offset * w * cos_t), -1)
    to_discs = p[..., :, None, :] - discs[..., None, :, :2]
    force = _normal_forces(to_discs, body_radius + discs[..., None, :, 2],
                           p_dot[..., :, None, :], stiffness, damping).sum(axis=-2)
    n = p.shape[-2]
    to_robots = p[..., :, None, :] - p[..., None, :, :]
    relative = p_dot[..., :, None, :] - p_dot[..., None, :, :]
    pair = _normal_forces(to_robots, 2.0 * body_radius, relative, stiffness, damping)
    both = present[..., :, None] & present[..., None, :] & ~np.eye(n, dtype=bool)
    force = force + np.where(both[..., None], pair, 0.0).sum(axis=-2)
    force = np.where(present[..., None], force, 0.0)
    return np.stack((force[..., 0] * cos_t + force[..., 1] * sin_t,
                     offset * (force[..., 1] * cos_t - force[..., 0] * sin_t)), -1)


@dataclass
class ContactModel:
    """The contact forces of one step's world: obstacle ``discs`` (B, M, 3) held over the
    step, the followers ``present`` (B, N) in the world, those that ``move`` (B, N; the
    others are braked: they stay at ``held`` (B, N, 5) with zero velocity) and the
    spring-damper constants. Called on a state (B, N, 5) it returns the generalized forces
    (B, N, 2) for :func:`fleet_env.dynamics.rk4_step`'s ``external``."""

    discs: np.ndarray
    present: np.ndarray
    move: np.ndarray
    held: np.ndarray
    body_radius: float
    stiffness: float
    damping: float
    offset: float

    def __post_init__(self) -> None:
        self.held = self.held.copy()
        self.held[..., 3:] = 0.0

    def __call__(self, state: np.ndarray) -> np.ndarray:
        state = np.where(self.move[..., None], state, self.held)
        return contact_generalized_forces(state, self.discs, self.present, self.body_radius,
                                          self.stiffness, self.damping, self.offset)


def obstacle_contacts(points: np.ndarray, discs: np.ndarray, body_radius: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The ``obstacle_collisions`` (obstacles in contact, clearance < 0) and
    ``min_obstacle_distance`` (the smallest clearance [m], negative = penetration depth, at
    most :data:`FAR_CLEARANCE`: an empty world reads that) of each body at ``points``
    (..., N, 2), both (..., N) float."""
    gap = clearances(points, discs, body_radius)
    nearest = np.minimum(gap.min(axis=-1, initial=FAR_CLEARANCE), FAR_CLEARANCE)
    return (gap < 0.0).sum(axis=-1).astype(float), nearest
