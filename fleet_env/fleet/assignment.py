"""Assignment of live followers to formation slots, docs/fleet_management.md §F.2 (issue 12).

SPEC §3.4 sketches fixed slots assigned once with ``scipy.optimize.linear_sum_assignment``;
here the assignment is redone at reset and at every fleet event (the env decides when), and
minimises the total Euclidean distance (not its square: the sum of the distances each
follower must drive).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from fleet_env.validation import check_array, check_choice

__all__ = ["ASSIGNMENTS", "assign_slots"]

#: ``"hungarian"``: minimum total distance; ``"fixed"``: follower j takes slot j.
ASSIGNMENTS = ("hungarian", "fixed")


def assign_slots(positions: np.ndarray, slots: np.ndarray, method: str) -> np.ndarray:
    """Slot index of each live follower, (m,) int64, §F.2.

    Parameters
    ----------
    positions : (m, 2) world positions of the m live followers, in their index order [m]
    slots : (k, 2) world positions of the k slots, ``m <= k`` [m]
    method : ``"hungarian"`` (the distinct slots minimising ``sum_j ||p_j - s_sigma(j)||``,
        Kuhn-Munkres via ``scipy.optimize.linear_sum_assignment``, rectangular when m < k,
        so k - m slots stay empty) or ``"fixed"`` (``sigma(j) = j``: slots in index order)

    Raises
    ------
    ValueError
        For an unknown method, arrays not shaped (m, 2) / (k, 2), non-finite entries or more
        followers than slots.
    """
    check_choice("method", method, ASSIGNMENTS)
    positions = np.asarray(positions, dtype=np.float64)
    slots = np.asarray(slots, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 2:
        raise ValueError(f"invalid positions: must have shape (m, 2), got {positions.shape}")
    if slots.ndim != 2 or slots.shape[1] != 2:
        raise ValueError(f"invalid slots: must have shape (k, 2), got {slots.shape}")
    m, k = positions.shape[0], slots.shape[0]
    if m > k:
        raise ValueError(f"invalid slots: {m} followers need at least {m} slots, got {k}")
    check_array("positions", positions, positions.shape)   # finite
    check_array("slots", slots, slots.shape)
    if method == "fixed" or m == 0:
        return np.arange(m, dtype=np.int64)
    delta = positions[:, None, :] - slots[None, :, :]
    cost = np.hypot(delta[..., 0], delta[..., 1])            # (m, k) [m]
    rows, columns = linear_sum_assignment(cost)
    # rows == arange(m) for m <= k (scipy returns them sorted), so columns is sigma
    assignment = np.empty(m, dtype=np.int64)
    assignment[rows] = columns
    return assignment
