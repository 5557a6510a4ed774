"""Formation geometry and artificial potential fields, SPEC §3.1 and §3.4 (thesis 4.12-4.30).

Planar potentials only (SPEC §3.2 explains why the thesis's (x, y, theta) version is not
used), each follower pair counted once (SPEC §3.3, errata 34-36):

``U = sum_i V_c(d_ci) + sum_{i<j} V_a(d_ij)`` with
``V_c(d) = 1/2 K_c (d - r)^2`` (4.15) and ``V_a(d) = 1/2 K_a (d - L)^2`` for d < L, else 0 (4.28).

Arrays: follower points ``p`` shaped (..., N, 2), leader reference point ``x_c`` (..., 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleet_env.geometry import pairwise_deltas
from fleet_env.validation import check_positive

_EPS = 1e-9  # guards the undefined direction at d = 0 (SPEC §3.1)

SHAPE_NAMES = {3: "star", 4: "square", 5: "pentagon"}


@dataclass(frozen=True, kw_only=True)
class PotentialGains:
    """Gains of the formation potential U, SPEC §3.1 / §7.2 (thesis (4.15), (4.28)).

    The one declaration of K_c and K_a: the reward's potential (``FleetConfig.potential``)
    holds one, and the controllers' gain types (:class:`fleet_env.control.FormationGains`,
    :class:`fleet_env.control.ReferenceGains`) extend it, so the type, defaults and checks
    live here even where a controller chooses other values than the reward.

    Attributes
    ----------
    center_gain : K_c of the centre spring V_c, > 0 [N/m]
    agent_gain : K_a of the inter-agent repulsion V_a, >= 0 [N/m]
    """

    center_gain: float = 10.0
    agent_gain: float = 30.0

    def __post_init__(self) -> None:
        owner = type(self).__name__   # errors name the subclass a user constructed
        # stored as Python floats (np.float32(20) is accepted, and kept as 20.0)
        object.__setattr__(self, "center_gain",
                           check_positive(f"{owner}.center_gain", self.center_gain))
        object.__setattr__(self, "agent_gain", check_positive(
            f"{owner}.agent_gain", self.agent_gain, allow_zero=True))


def circumradius(n: int, side: float) -> float:
    """``r = L / (2 sin(pi/n))``, thesis (4.12) / SPEC §3.4 [m]."""
    if n < 2:
        raise ValueError(f"a formation needs n >= 2 followers, got {n}")
    return side / (2.0 * math.sin(math.pi / n))


def shape_name(n: int) -> str:
    """Thesis name of the regular n-gon: star (3), square (4), pentagon (5), else circle."""
    return SHAPE_NAMES.get(n, "circle")


def polygon_offsets(n: int, side: float, phase: float = 0.0) -> np.ndarray:
    """Vertices of the regular n-gon of side L about the origin, (n, 2), counter-clockwise."""
    angles = phase + 2.0 * np.pi * np.arange(n) / n
    return circumradius(n, side) * np.stack((np.cos(angles), np.sin(angles)), axis=-1)


def _center_terms(p: np.ndarray, x_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    delta = p - x_c[..., None, :]
    return delta, np.sqrt(np.einsum("...k,...k->...", delta, delta))


def _pair_terms(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    delta = pairwise_deltas(p)
    dist = np.sqrt(np.einsum("...k,...k->...", delta, delta))
    return delta, dist


def potential_shares(p: np.ndarray, x_c: np.ndarray, radius: float, side: float,
                     center_gain: float, agent_gain: float) -> np.ndarray:
    """Each follower's share of ``U``: ``V_c(d_ci) + 1/2 sum_{j != i} V_a(d_ij)`` (..., N) [J].

    The shares sum to the once-counted ``U`` of SPEC §3.1.
    """
    _, d_c = _center_terms(p, x_c)
    _, d = _pair_terms(p)
    gap = np.minimum(d - side, 0.0)           # zero beyond L, and on the diagonal (d = 0 < L)
    n = p.shape[-2]
    gap[..., np.arange(n), np.arange(n)] = 0.0
    pair = 0.5 * agent_gain * gap**2
    return 0.5 * center_gain * (d_c - radius) ** 2 + 0.5 * pair.sum(axis=-1)


def formation_potential(p: np.ndarray, x_c: np.ndarray, radius: float, side: float,
                        center_gain: float, agent_gain: float) -> np.ndarray:
    """Once-counted formation potential ``U`` (..., ) [J], SPEC §3.1."""
    return potential_shares(p, x_c, radius, side, center_gain, agent_gain).sum(axis=-1)


def potential_gradient(p: np.ndarray, x_c: np.ndarray, radius: float, side: float,
                       center_gain: float, agent_gain: float) -> np.ndarray:
    """``grad_{p_i} U`` (..., N, 2), SPEC §3.1 (corrected thesis (4.26)/(4.30), errata 27, 35):

    ``K_c (d_ci - r)(p_i - x_c)/d_ci + sum_{j != i, d_ij < L} K_a (d_ij - L)(p_i - p_j)/d_ij``.
    """
    delta_c, d_c = _center_terms(p, x_c)
    delta, d = _pair_terms(p)
    gap = np.minimum(d - side, 0.0)
    n = p.shape[-2]
    gap[..., np.arange(n), np.arange(n)] = 0.0
    center = (center_gain * (d_c - radius) / np.maximum(d_c, _EPS))[..., None] * delta_c
    pair = (agent_gain * gap / np.maximum(d, _EPS))[..., None] * delta
    return center + pair.sum(axis=-2)


def angular_order(p: np.ndarray, x_c: np.ndarray) -> np.ndarray:
    """Indices sorting followers by polar angle about ``x_c`` (..., N), SPEC §7.3."""
    delta = p - x_c[..., None, :]
    return np.argsort(np.arctan2(delta[..., 1], delta[..., 0]), axis=-1, kind="stable")


def formation_errors(p: np.ndarray, x_c: np.ndarray, radius: float, side: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-follower formation errors of SPEC §7.3, each (..., N) [m], and the phase (...,).

    Returns
    -------
    radius_error : ``||p_i - x_c|| - r``
    spacing_error : ``||p_i - p_next|| - L`` with ``next`` the cyclic neighbour in angular order
    shape_error : ``|z_k - r e^{i(phi* + 2 pi k/n)}|`` of the rotation-invariant fit
        ``phi* = arg sum_k z_k e^{-i 2 pi k/n}``; the fleet's E_shape is the RMS over followers
    phase : ``phi*``, the fitted polygon orientation [rad]
    """
    n = p.shape[-2]
    delta, d_c = _center_terms(p, x_c)
    order = angular_order(p, x_c)
    z = delta[..., 0] + 1j * delta[..., 1]
    z_sorted = np.take_along_axis(z, order, axis=-1)
    k = np.arange(n)
    phase = np.angle(np.sum(z_sorted * np.exp(-2j * np.pi * k / n), axis=-1))
    fit = radius * np.exp(1j * (phase[..., None] + 2.0 * np.pi * k / n))
    shape_sorted = np.abs(z_sorted - fit)
    spacing_sorted = np.abs(np.roll(z_sorted, -1, axis=-1) - z_sorted) - side
    # scatter the per-rank values back to follower indices
    shape_error = np.empty_like(shape_sorted)
    spacing_error = np.empty_like(spacing_sorted)
    np.put_along_axis(shape_error, order, shape_sorted, axis=-1)
    np.put_along_axis(spacing_error, order, spacing_sorted, axis=-1)
    return d_c - radius, spacing_error, shape_error, phase
