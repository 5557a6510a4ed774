"""The followers' obstacle sensor in compiled code (numba), for :mod:`fleet_env.kernel`.

Value for value what :func:`fleet_env.tasks.write_sensor` computes with
:func:`fleet_env.world.geometry.lidar_ranges` and
:func:`fleet_env.world.geometry.nearest_obstacle_points` (the tests compare them), for one
follower ``i`` of env ``b`` at a time, from plain arrays: the discs ``(B, M, 3)``, the follower
states ``(B, N, 5)`` and the env's pair distances ``(N, N)`` (infinite on the diagonal and for
robots not in the world, as the kernel's scratch holds them).

The lidar costs O(M + N + hits) per follower, not O(M x beams): a disc whose nearest point
is beyond ``max_range`` is skipped after one distance test, and a disc in range only visits
the beams inside its angular interval ``bearing +- asin(r / D)`` (widened by
:data:`ANGLE_SLACK`; each visited beam is then tested exactly, so the slack only costs a
test). The floating-point operations follow the numpy reference's order.

The moving obstacles are placed by :meth:`fleet_env.world.field.ObstacleField.update` before
each step (numpy, shared by both backends).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["ANGLE_SLACK", "insert_nearest", "lidar_batch", "lidar_scan", "nearest_batch",
           "write_lidar", "write_nearest"]

#: Widening of a disc's angular interval [rad] so that rounding never drops a grazing beam.
ANGLE_SLACK = 1e-9


@njit(cache=True, inline="always", error_model="numpy")
def _disc_hits(ox, oy, heading, cx, cy, r, beams, max_range, ranges):
    """Lower ``ranges`` (beams,) to the first intersection of each beam with the disc
    (cx, cy, r); all zero if the origin is inside it."""
    fx = ox - cx
    fy = oy - cy
    d2 = fx * fx + fy * fy
    reach = max_range + r
    if d2 > reach * reach:
        return
    q = d2 - r * r
    if q <= 0.0:
        for j in range(beams):
            ranges[j] = 0.0
        return
    step = 2.0 * math.pi / beams
    bearing = math.atan2(-fy, -fx) - heading
    half = math.asin(min(r / math.sqrt(d2), 1.0)) + ANGLE_SLACK
    lo = int(math.ceil((bearing - half) / step))
    hi = int(math.floor((bearing + half) / step))
    if hi - lo >= beams:
        hi = lo + beams - 1
    for jj in range(lo, hi + 1):
        j = jj % beams
        angle = heading + (2.0 * math.pi * j) / beams
        b = fx * math.cos(angle) + fy * math.sin(angle)
        disc = b * b - q
        if disc >= 0.0:
            t = -b - math.sqrt(disc)
            if t >= 0.0 and t < ranges[j]:
                ranges[j] = t


@njit(cache=True, error_model="numpy")
def lidar_scan(discs, x, b, i, dist, beams, max_range, robots, robot_radius, ranges):
    """Ranges (beams,) [m] into ``ranges`` of follower ``i`` of env ``b`` (states ``x``
    (B, N, 5)) among ``discs`` (B, M, 3) and, with ``robots``, the body discs (radius
    ``robot_radius``) of the followers j with a finite ``dist[i, j]``; as
    :func:`fleet_env.world.geometry.lidar_ranges`."""
    ox = x[b, i, 0]
    oy = x[b, i, 1]
    heading = x[b, i, 2]
    for j in range(beams):
        ranges[j] = max_range
    for m in range(discs.shape[1]):
        r = discs[b, m, 2]
        if r > 0.0:
            _disc_hits(ox, oy, heading, discs[b, m, 0], discs[b, m, 1], r, beams, max_range,
                       ranges)
    if robots:
        for j in range(x.shape[1]):
            if j != i and dist[i, j] < np.inf:
                _disc_hits(ox, oy, heading, x[b, j, 0], x[b, j, 1], robot_radius, beams,
                           max_range, ranges)


@njit(cache=True, inline="always", error_model="numpy")
def insert_nearest(near_d, near_i, count, k, key, index):
    """Insert ``key`` (for ``index``) into the ascending ``near_d[:count]`` (and ``near_i``)
    kept to its ``k`` smallest; strict comparisons keep the earlier index first among equal
    keys (a stable selection). Returns the new count."""
    if count == k and not key < near_d[k - 1]:
        return count
    pos = count if count < k else k - 1
    while pos > 0 and near_d[pos - 1] > key:
        near_d[pos] = near_d[pos - 1]
        near_i[pos] = near_i[pos - 1]
        pos -= 1
    near_d[pos] = key
    near_i[pos] = index
    return count + 1 if count < k else count


@njit(cache=True, inline="always", error_model="numpy")
def _put(obs, b, i, s, value, low, high):
    """float32 entry clipped to the Box bounds (cast first, as numpy does)."""
    v32 = np.float32(value)
    obs[b, i, s] = min(max(v32, np.float32(low[s])), np.float32(high[s]))


@njit(cache=True, error_model="numpy")
def write_lidar(obs, b, i, start, discs, x, dist, beams, max_range, robot_radius, ranges,
                low, high):
    """The lidar block (ranges / max_range, the other followers' bodies seen) of follower
    ``i`` of env ``b`` at ``obs[b, i, start:start + beams]``, clipped to ``low``/``high``
    (the layout's bounds); ``ranges`` (beams,) is scratch."""
    lidar_scan(discs, x, b, i, dist, beams, max_range, True, robot_radius, ranges)
    for j in range(beams):
        _put(obs, b, i, start + j, ranges[j] / max_range, low, high)


@njit(cache=True, error_model="numpy")
def write_nearest(obs, b, i, start, discs, x, k, max_range, near_d, near_m, low, high):
    """The nearest-obstacle block of follower ``i`` of env ``b`` at ``obs[b, i, start:]``:
    offsets (2k) to the nearest surface points of the k nearest discs by surface distance
    (a stable selection: ties to the lower disc index), zero where masked, then the mask
    (k); as :func:`fleet_env.world.geometry.nearest_obstacle_points`. ``near_d`` (k,)
    float64 and ``near_m`` (k,) int64 are scratch."""
    px = x[b, i, 0]
    py = x[b, i, 1]
    count = 0
    for m in range(discs.shape[1]):
        dx = discs[b, m, 0] - px
        dy = discs[b, m, 1] - py
        key = math.sqrt(dx * dx + dy * dy) - discs[b, m, 2]
        if not discs[b, m, 2] > 0.0:
            key = np.inf
        count = insert_nearest(near_d, near_m, count, k, key, m)
    for slot in range(k):
        valid = slot < count and near_d[slot] <= max_range
        ox = 0.0
        oy = 0.0
        if valid:
            m = near_m[slot]
            dx = discs[b, m, 0] - px
            dy = discs[b, m, 1] - py
            centre = math.sqrt(dx * dx + dy * dy)
            scale = (centre - discs[b, m, 2]) / centre if centre > 0.0 else 0.0
            ox = dx * scale
            oy = dy * scale
        _put(obs, b, i, start + 2 * slot, ox, low, high)
        _put(obs, b, i, start + 2 * slot + 1, oy, low, high)
        _put(obs, b, i, start + 2 * k + slot, 1.0 if valid else 0.0, low, high)


@njit(cache=True, error_model="numpy")
def lidar_batch(discs, x, dist, beams, max_range, robots, robot_radius):
    """Ranges (B, N, beams) of every follower (``dist`` (B, N, N) pair distances): the
    batched form of :func:`lidar_scan`, for tests and timing."""
    n_env, n = x.shape[0], x.shape[1]
    out = np.empty((n_env, n, beams))
    for b in range(n_env):
        for i in range(n):
            lidar_scan(discs, x, b, i, dist[b], beams, max_range, robots, robot_radius,
                       out[b, i])
    return out


@njit(cache=True, error_model="numpy")
def nearest_batch(obs, start, discs, x, k, max_range, low, high):
    """:func:`write_nearest` for every follower of every env, for tests and timing."""
    near_d = np.empty(k)
    near_m = np.empty(k, dtype=np.int64)
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            write_nearest(obs, b, i, start, discs, x, k, max_range, near_d, near_m, low, high)
