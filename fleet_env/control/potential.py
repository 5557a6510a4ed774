"""The formation potential's gradient from one follower's own observation, SPEC §3.1.

A decentralized follower sees only relative positions: ``p_i - x_c_hat`` (to the leader
estimate) and the offsets ``p_j - p_i`` of the (masked) neighbours it senses. That is exactly
what ``grad_{p_i} U`` of the once-counted potential needs (SPEC §3.1):

``grad_{p_i} U = K_c (d_ci - r)(p_i - x_c)/d_ci
+ sum_{j sensed, d_ij < L} K_a (d_ij - L)(p_i - p_j)/d_ij``.

Since ``V_a = 0`` for ``d_ij >= L`` and the sensing range is ``>= L``, the local gradient
equals :func:`fleet_env.formation.potential_gradient` whenever every neighbour closer than L
occupies one of the observed neighbour slots.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9  # the direction is undefined at d = 0; magnitudes stay bounded (SPEC §3.1)


def _norm(vectors: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...k,...k->...", vectors, vectors))


def local_potential_gradient(relative_position: np.ndarray, neighbor_offsets: np.ndarray,
                             neighbor_mask: np.ndarray, *, radius: float, side: float,
                             center_gain: float, agent_gain: float) -> np.ndarray:
    """``grad_{p_i} U`` (..., 2) [N] from one follower's local view, SPEC §3.1.

    Parameters
    ----------
    relative_position : (..., 2) ``p_i - x_c`` [m]
    neighbor_offsets : (..., k, 2) ``p_j - p_i`` of the sensed neighbours [m]
    neighbor_mask : (..., k) bool, True where a slot holds a real neighbour
    radius, side : circumradius r and polygon side L [m]
    center_gain, agent_gain : K_c, K_a [N/m]
    """
    d_c = _norm(relative_position)
    center = (center_gain * (d_c - radius) / np.maximum(d_c, _EPS))[..., None] * relative_position
    d = _norm(neighbor_offsets)
    # purely repulsive, C^1 at d = L (thesis 4.28); masked slots contribute nothing
    gap = np.where(neighbor_mask & (d < side), d - side, 0.0)
    # (p_i - p_j) = -offset; the once-counted force of SPEC §3.3 (no factor 2, erratum 35)
    pair = -(agent_gain * gap / np.maximum(d, _EPS))[..., None] * neighbor_offsets
    return center + pair.sum(axis=-2)
