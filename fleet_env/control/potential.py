"""The formation potential's gradient from one follower's own observation, SPEC §3.1.

A decentralized follower sees only relative positions: ``p_i - x_c_hat`` (to the leader
estimate) and the offsets ``p_j - p_i`` of the (masked) neighbours it senses. That is exactly
what ``grad_{p_i} U`` of the once-counted potential needs (SPEC §3.1):

``grad_{p_i} U = K_c (d_ci - r)(p_i - x_c)/d_ci
+ sum_{j sensed, d_ij < L} K_a (d_ij - L)(p_i - p_j)/d_ij``.

Since ``V_a = 0`` for ``d_ij >= L`` and the sensing range is ``>= L``, the local gradient
equals :func:`fleet_env.formation.potential_gradient` whenever every neighbour closer than L
occupies one of the observed neighbour slots.

Slot targets [BEYOND THESIS] (SPEC §3.4 "To fix slots", issue 12): for a follower assigned a
slot ``s_i`` (a point that moves and turns with the leader), the centre spring is replaced by
the slot spring ``V_s = 1/2 K_c ||p_i - s_i||^2``, gradient ``K_c (p_i - s_i)``; the
inter-agent repulsion is unchanged. Its minimum is the slot itself (``V_a = 0`` there when the
slots are at least L apart), so the law of SPEC §4.1/§4.3 and the reference model of §6.4 carry
over with ``V_s`` in place of ``V_c``; the gain is K_c rather than SPEC §3.4's optional
``K_s ~ 0.1 K_c`` because here the slot spring *is* the centre term, not an addition to it.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9  # the direction is undefined at d = 0; magnitudes stay bounded (SPEC §3.1)


def _norm(vectors: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("...k,...k->...", vectors, vectors))


def local_potential_gradient(relative_position: np.ndarray, neighbor_offsets: np.ndarray,
                             neighbor_mask: np.ndarray, *, radius: float | np.ndarray,
                             side: float, center_gain: float, agent_gain: float,
                             slot: np.ndarray | None = None,
                             slot_active: np.ndarray | None = None) -> np.ndarray:
    """``grad_{p_i} U`` (..., 2) [N] from one follower's local view, SPEC §3.1 (and §3.4's
    slot spring where ``slot_active``).

    Parameters
    ----------
    relative_position : (..., 2) ``p_i - x_c`` [m]
    neighbor_offsets : (..., k, 2) ``p_j - p_i`` of the sensed neighbours [m]
    neighbor_mask : (..., k) bool, True where a slot holds a real neighbour
    radius : circumradius r [m], a float or per follower (...) (the observed r of a fleet
        whose size changes); side : polygon side L [m]
    center_gain, agent_gain : K_c, K_a [N/m]
    slot : (..., 2) assigned slot ``s_i - x_c`` [m], relative to the same leader point as
        ``relative_position``; slot_active : (...) bool, True where the target is the slot
        (the centre term is then ``K_c (p_i - s_i)``, else the polygon spring on r). Both or
        neither.
    """
    if (slot is None) != (slot_active is None):
        raise ValueError("local_potential_gradient needs both slot and slot_active, or neither")
    d_c = _norm(relative_position)
    center = (center_gain * (d_c - radius) / np.maximum(d_c, _EPS))[..., None] * relative_position
    if slot is not None:   # SPEC §3.4 slot spring: grad 1/2 K_c ||p_i - s_i||^2
        center = np.where(slot_active[..., None], center_gain * (relative_position - slot),
                          center)
    d = _norm(neighbor_offsets)
    # purely repulsive, C^1 at d = L (thesis 4.28); masked slots contribute nothing
    gap = np.where(neighbor_mask & (d < side), d - side, 0.0)
    # (p_i - p_j) = -offset; the once-counted force of SPEC §3.3 (no factor 2, erratum 35)
    pair = -(agent_gain * gap / np.maximum(d, _EPS))[..., None] * neighbor_offsets
    return center + pair.sum(axis=-2)
