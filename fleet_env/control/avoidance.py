"""Obstacle repulsion of the reference controllers [BEYOND THESIS: issue 13, docs/obstacles.md].

Khatib's FIRAS potential (Khatib 1986, "Real-time obstacle avoidance for manipulators and
mobile robots", IJRR 5(1)) on the clearance ``rho = ||o - p|| - b`` between the follower's
body disc (centre ``p``, the point the laws control, radius ``b``) and an obstacle point ``o``
(the nearest surface point of a disc, or a lidar return):

``U_rep(rho) = 1/2 eta (1/rho - 1/rho_0)^2`` for ``rho < rho_0``, else 0,

``F = -grad_p U_rep = f(rho) (p - o)/||p - o||`` with ``f(rho) = eta (1/rho - 1/rho_0)/rho^2``,

pointing away from the obstacle. ``f`` is capped at ``max_repulsion`` (below the clearance
:attr:`AvoidanceGains.cap_distance`, and for ``rho <= 0``): the capped force is still a
function of ``rho`` only along ``p - o``, so it is the gradient of a capped potential
(:func:`repulsion_potential`, continued linearly with slope ``-max_repulsion``) and the Lyapunov
arguments of SPEC §4.1/§4.3/§6.4 carry over for static obstacles with ``U + sum U_rep``.

Many points per obstacle (lidar beams): :func:`lidar_points` keeps only the beams whose range
is a local minimum of the scan (over the circular beam order). The range along the rays that
hit one disc is unimodal in the beam angle, so each disc gives one point, close to its nearest
surface point, whatever the beam count: the total force does not grow with ``lidar_beams``.

Local minima: where the formation's pull ``-grad U`` points through an obstacle the two
forces can cancel in front of it, and a follower then waits (or, when the pull exceeds the
cap, presses) there. :func:`avoidance_force` adds to each point's repulsion a tangential
companion of ``circulation`` times its magnitude, turned to the side the pull points to: a
vortex field (De Luca & Oriolo 1994, "Local incremental planning for nonholonomic mobile
robots", ICRA), which slides the follower round the obstacle. It does no work along the
normal and vanishes with the repulsion beyond ``rho_0``; it is not a gradient, so the
Lyapunov argument above holds for ``circulation = 0`` only.

Arrays: obstacle offsets ``o - p`` (..., P, 2) [m] with a mask (..., P); forces (..., 2) [N].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.validation import check_positive

__all__ = ["AvoidanceGains", "avoidance_force", "lidar_points", "point_forces",
           "repulsion_force", "repulsion_potential"]

_EPS = 1e-9   # the direction is undefined at ||o - p|| = 0 (that of potential.py)


@dataclass(frozen=True, kw_only=True)
class AvoidanceGains:
    """Gains of the FIRAS repulsion (module docstring; docs/obstacles.md "Avoidance").

    Attributes
    ----------
    repulsion_gain : eta [N m^3]. 0.1: the repulsion balances the centre spring's pull of one metre
        of formation error (K_c * 1 m = 10 N, SPEC §7.2) at 0.185 m clearance, and stores
        1.8 J at the cap, 37 times a follower's kinetic energy at the 0.1 m/s cruise.
    influence_distance : rho_0 [m]. 0.5: a third of the formation side L = 1.5 m; below
        ``L - 2 b = 1.0 m``, the clearance between two followers of the polygon, so a lidar
        that sees the neighbours' bodies leaves the formation's equilibrium unchanged; a
        1 m gate (b = 0.25 m) gives 3.2 N from each side at its centre, which cancel.
    max_repulsion : cap of ``f`` per obstacle point [N]. 60 N: applied at the offset point
        it costs at most ``r_w/2 (1 + d/R) 60 = 3.9 N m`` per wheel, within the 5 N m limit,
        and it exceeds the formation's bounded pulls (K_a L = 45 N is shared among the
        neighbours; K_c times the error). 40 N let a follower catching up with the formation
        graze a tree in 2 of 6 forest episodes.
    circulation : the tangential companion's magnitude over the repulsion's (module
        docstring; 0: FIRAS alone). 1.0: on the forest tasks FIRAS alone left 1 in 4
        episodes with a follower held against a tree by the formation's pull.
    """

    repulsion_gain: float = 0.1
    influence_distance: float = 0.5
    max_repulsion: float = 60.0
    circulation: float = 1.0

    def __post_init__(self) -> None:
        for name in ("repulsion_gain", "influence_distance", "max_repulsion"):
            object.__setattr__(self, name,
                               check_positive(f"AvoidanceGains.{name}", getattr(self, name)))
        object.__setattr__(self, "circulation", check_positive(
            "AvoidanceGains.circulation", self.circulation, allow_zero=True))

    @property
    def cap_distance(self) -> float:
        """The clearance [m] below which ``f`` is capped: the root in (0, rho_0) of
        ``max_repulsion rho_0 rho^3 + eta rho - eta rho_0 = 0`` (``f`` decreases there)."""
        roots = np.roots([self.max_repulsion * self.influence_distance, 0.0, self.repulsion_gain,
                          -self.repulsion_gain * self.influence_distance])
        real = roots[np.abs(roots.imag) < 1e-9].real
        return float(real[(real > 0.0) & (real < self.influence_distance)][0])


def _magnitude(clearance: np.ndarray, gains: AvoidanceGains) -> np.ndarray:
    """Capped ``f(rho)`` (...) [N]: 0 beyond rho_0, ``max_repulsion`` for rho <= cap."""
    rho0, cap = gains.influence_distance, gains.max_repulsion
    safe = np.maximum(clearance, _EPS)
    f = gains.repulsion_gain * (1.0 / safe - 1.0 / rho0) / safe**2
    return np.where(clearance >= rho0, 0.0, np.where(clearance <= 0.0, cap, np.minimum(f, cap)))


def repulsion_potential(clearance: np.ndarray, gains: AvoidanceGains) -> np.ndarray:
    """The capped FIRAS potential (...) [J] of clearances (...) [m], whose negative
    derivative is :func:`point_forces`' magnitude: ``1/2 eta (1/rho - 1/rho_0)^2`` above the
    cap distance ``rho_c``, continued as ``U(rho_c) + max_repulsion (rho_c - rho)`` below it."""
    rho0, rho_c = gains.influence_distance, gains.cap_distance
    rho = np.maximum(clearance, rho_c)
    firas = 0.5 * gains.repulsion_gain * (1.0 / rho - 1.0 / rho0) ** 2
    firas = firas + gains.max_repulsion * (rho_c - np.minimum(clearance, rho_c))
    return np.where(clearance >= rho0, 0.0, firas)


def point_forces(offsets: np.ndarray, mask: np.ndarray, body_radius: float,
                 gains: AvoidanceGains) -> np.ndarray:
    """FIRAS force of each obstacle point on the follower (..., P, 2) [N] (module docstring).

    Parameters
    ----------
    offsets : (..., P, 2) ``o - p``, obstacle point minus the follower's position [m]
    mask : (..., P) bool, True where the point is real (masked points give zero)
    body_radius : b, the follower's body disc [m]; the clearance is ``||o - p|| - b``
    gains : eta, rho_0 and the cap
    """
    distance = np.sqrt(np.einsum("...k,...k->...", offsets, offsets))
    f = np.where(mask, _magnitude(distance - body_radius, gains), 0.0)
    # away from the obstacle: along p - o = -offset
    return -(f / np.maximum(distance, _EPS))[..., None] * offsets


def repulsion_force(offsets: np.ndarray, mask: np.ndarray, body_radius: float,
                    gains: AvoidanceGains) -> np.ndarray:
    """The total repulsion ``-sum_P grad_p U_rep`` (..., 2) [N] of the points (see
    :func:`point_forces`); it adds to ``-grad_p U`` of the formation laws."""
    return point_forces(offsets, mask, body_radius, gains).sum(axis=-2)


def avoidance_force(offsets: np.ndarray, mask: np.ndarray, body_radius: float,
                    gains: AvoidanceGains, pull: np.ndarray) -> np.ndarray:
    """The repulsion ``F`` (..., 2) [N] plus its tangential companion (module docstring):
    ``circulation * R(+-90 deg) F``, turned to the side of ``pull`` (..., 2), the
    formation's ``-grad U`` (counter-clockwise when the pull is normal to it). One side per
    follower, from the total: a follower wedged between two discs slides along both."""
    total = repulsion_force(offsets, mask, body_radius, gains)
    if gains.circulation == 0.0:
        return total
    tangent = np.stack((-total[..., 1], total[..., 0]), axis=-1)
    side = np.where(np.einsum("...k,...k->...", tangent, pull) < 0.0, -1.0, 1.0)
    return total + gains.circulation * side[..., None] * tangent


def lidar_points(ranges: np.ndarray, heading: np.ndarray, max_range: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """World-frame obstacle points of a lidar scan, one per local range minimum.

    Parameters
    ----------
    ranges : (..., beams) ``range / max_range`` in [0, 1], beam j at body angle
        ``2 pi j / beams`` (0 straight ahead); 1 means no return within range
    heading : (...) theta [rad], turning the body-frame beams into the world frame
    max_range : the lidar's range [m]

    Returns
    -------
    offsets : (..., beams, 2) ``o - p`` of every beam's endpoint [m]
    mask : (..., beams) True for a return (< 1) that is a local minimum of the circular scan
        (``<=`` its predecessor, ``<`` its successor: a plateau keeps its last beam)
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    beams = ranges.shape[-1]
    angle = heading[..., None] + 2.0 * np.pi * np.arange(beams) / beams
    distance = ranges * max_range
    offsets = np.stack((distance * np.cos(angle), distance * np.sin(angle)), axis=-1)
    hit = ranges < 1.0
    if beams == 1:
        return offsets, hit
    before, after = np.roll(ranges, 1, axis=-1), np.roll(ranges, -1, axis=-1)
    return offsets, hit & (ranges <= before) & (ranges < after)
