"""Slot formations in the leader's body frame, docs/fleet_management.md §F.1 (issue 12).

The thesis's formation is the regular n-gon of SPEC §3.4, held by potentials and free to
rotate about the leader (``"polygon"``, no slots). The slot shapes fix each follower's place
relative to the leader's pose instead: a slot is an offset ``(x, y)`` [m] in the leader's
body frame, x forward along its heading and y to its left, so a shape turns with the leader
(a wedge points where the leader drives).

Every named shape of side L satisfies (tested for n = 1..12):

* neighbouring slots are exactly L apart and no two slots are closer than L;
* every slot is at least L from the leader (the origin);
* every slot is behind or beside the leader, ``x <= 0``.

Slots are ordered left before right (larger y first) and front before back; the exact order
of each shape is given in :func:`slot_offsets`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fleet_env.validation import (FieldTypeError, check_choice, check_count, check_positive,
                                  fail, is_number)

__all__ = ["FORMATIONS", "SLOT_SHAPES", "check_slot_array", "slot_offsets", "slot_pairs"]

#: The named slot shapes (body-frame offsets scaled by the side L).
SLOT_SHAPES = ("line", "column", "wedge", "grid")
#: Every named formation: the thesis's potential-held polygon, then the slot shapes.
FORMATIONS = ("polygon",) + SLOT_SHAPES

_HALF_SQRT2 = math.sqrt(0.5)   # cos 45 deg = sin 45 deg


def _row(count: int, side: float) -> np.ndarray:
    """Lateral offsets ``y`` of ``count`` slots centred on y = 0, L apart, left first [m]."""
    return ((count - 1) / 2.0 - np.arange(count)) * side


def slot_offsets(shape: str, n: int, side: float) -> np.ndarray:
    """Slots of a named shape in the leader's body frame, (n, 2) float64 [m], §F.1.

    Parameters
    ----------
    shape : one of :data:`SLOT_SHAPES`
    n : number of slots (the live followers), >= 1
    side : L, the spacing of neighbouring slots [m], > 0

    Shapes (slot k, k = 0..n-1)
    ---------------------------
    ``"line"``
        line abreast one row behind the leader: ``(-L, ((n-1)/2 - k) L)``, left to right.
    ``"column"``
        single file behind the leader: ``(-(k+1) L, 0)``.
    ``"wedge"``
        a V with the leader at its apex: slots alternate left and right arm, 45 deg behind
        the leader; slot k sits on arm ``j = k // 2 + 1`` at ``j L (-cos 45, +sin 45)`` for
        even k (left) and ``j L (-cos 45, -sin 45)`` for odd k (right). Slots 2i and 2i+1 are
        mirror images; an odd n leaves the left arm one slot longer.
    ``"grid"``
        ``c = ceil(sqrt(n))`` columns, rows ``r = 0, 1, ...`` at ``x = -(r+1) L``, filled row by
        row, front row first and left to right within a row; each row (the last, shorter one
        included) is centred on y = 0 with spacing L.
    """
    check_choice("shape", shape, SLOT_SHAPES)
    n = check_count("n", n, 1)
    side = check_positive("side", side)
    k = np.arange(n)
    slots = np.zeros((n, 2))
    if shape == "line":
        slots[:, 0] = -side
        slots[:, 1] = _row(n, side)
    elif shape == "column":
        slots[:, 0] = -(k + 1) * side
    elif shape == "wedge":
        arm = (k // 2 + 1) * side * _HALF_SQRT2
        slots[:, 0] = -arm
        slots[:, 1] = np.where(k % 2 == 0, arm, -arm)
    else:  # grid
        columns = math.isqrt(n - 1) + 1          # ceil(sqrt(n)) exactly, for integers
        for start in range(0, n, columns):
            count = min(columns, n - start)
            slots[start:start + count, 0] = -(start // columns + 1) * side
            slots[start:start + count, 1] = _row(count, side)
    return slots


def slot_pairs(name: str, value: Any, count: int | None = None) -> np.ndarray:
    """An array-like of (x, y) pairs [m] as an (m, 2) float64 array (a copy), m >= 1.

    ``value`` is a list/tuple of pairs or a numeric array; bools are not numbers and
    non-finite slots are rejected, naming the slot. With ``count`` the shape must be exactly
    ``(count, 2)``. Errors are ``ValueError`` ``invalid <name>: ...`` (a type error is a
    :class:`fleet_env.validation.FieldTypeError`).
    """
    shape = f"({count}, 2)" if count is not None else "(m, 2) with m >= 1"
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            fail(name, f"must be a numeric array of shape {shape}", value,
                 error=FieldTypeError)
        arr = np.array(value, dtype=np.float64)
    else:
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or not all(
                isinstance(row, (list, tuple, np.ndarray)) and len(row) == 2
                and all(map(is_number, row)) for row in value):
            fail(name, f"must be a sequence of (x, y) number pairs of shape {shape}", value,
                 error=FieldTypeError)
        arr = np.array([[float(x), float(y)] for x, y in value], dtype=np.float64)
        arr = arr.reshape(-1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1 or (
            count is not None and arr.shape[0] != count):
        fail(name, f"must have shape {shape}", arr.shape)
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if bad.size:
        fail(name, f"slot {int(bad[0])} must be finite", tuple(arr[bad[0]].tolist()))
    return arr


def check_slot_array(name: str, slots: Any, n: int, collision_distance: float
                     ) -> tuple[tuple[float, float], ...]:
    """A user's slot array checked against the fleet, as a hashable tuple of (x, y) [m].

    ``slots`` (list or array, body frame of the leader) must have shape exactly ``(n, 2)``
    with n the number of followers, finite entries, no two slots closer than
    ``collision_distance`` [m] (coincident slots included) and no slot closer than
    ``collision_distance`` to the leader at the origin. A violation raises ``ValueError``
    ``invalid <name>: ...`` naming the offending slot indices (the first offence found).
    """
    n = check_count("n_followers", n, 1)
    collision_distance = check_positive("collision_distance", collision_distance)
    arr = slot_pairs(name, slots, n)
    to_leader = np.hypot(arr[:, 0], arr[:, 1])
    near = np.flatnonzero(to_leader < collision_distance)
    if near.size:
        i = int(near[0])
        fail(name, f"slot {i} is {to_leader[i]:.6g} m from the leader, closer than "
             f"collision_distance = {collision_distance:g} m", tuple(arr[i].tolist()))
    delta = arr[:, None, :] - arr[None, :, :]
    dist = np.hypot(delta[..., 0], delta[..., 1])
    close = np.argwhere(np.triu(dist < collision_distance, k=1))
    if close.size:
        i, j = (int(v) for v in close[0])
        what = ("coincide" if dist[i, j] == 0.0 else
                f"are {dist[i, j]:.6g} m apart, closer than collision_distance = "
                f"{collision_distance:g} m")
        fail(name, f"slots {i} and {j} {what}", (tuple(arr[i].tolist()), tuple(arr[j].tolist())))
    return tuple((float(x), float(y)) for x, y in arr)
