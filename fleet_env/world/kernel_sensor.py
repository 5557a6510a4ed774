"""The followers' obstacle sensor in compiled code (numba), for :mod:`fleet_env.kernel`.

Value for value what :func:`fleet_env.tasks.write_sensor` computes with
:func:`fleet_env.world.geometry.lidar_ranges` and
:func:`fleet_env.world.geometry.nearest_obstacle_points` (the tests compare them), for one
follower ``i`` of env ``b`` at a time, from plain arrays: the discs ``(B, M, 3)``, the follower
states ``(B, N, 5)`` and the env's pair distances ``(N, N)`` (infinite on the diagonal and for
robots not in the world, as the kernel's scratch holds them).

The lidar costs one distance test per disc, and ``O(beams)`` multiply-adds (no
transcendental but a square root per hit) for each disc within reach; the beam directions are
turned from the heading by repeated rotation (four trig calls per scan). The ranges agree with
the numpy reference to a few ulp.

The moving obstacles are placed by :meth:`fleet_env.world.field.ObstacleField.update` before
each step (numpy, shared by both backends).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["insert_nearest", "lidar_batch", "lidar_scan", "nearest_batch",
           "write_lidar", "write_nearest"]

@njit(cache=True, inline="always", error_model="numpy")
def _disc_hits(ox, oy, cx, cy, r, beams, max_range, ranges, dx, dy):
    """Lower ``ranges`` (beams,) to the first intersection of each beam (unit directions
    ``dx``, ``dy`` (beams,), world frame) with the disc (cx, cy, r); all zero if the origin
    is inside it. A beam pointing away from the centre (``b >= 0``) cannot hit it."""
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
    for j in range(beams):
        b = fx * dx[j] + fy * dy[j]
        if b >= 0.0:
            continue
        disc = b * b - q
        if disc >= 0.0:
            t = -b - math.sqrt(disc)
            if t < ranges[j]:
                ranges[j] = t


@njit(cache=True, inline="always", error_model="numpy")
def _beam_directions(heading, beams, dx, dy):
    """World-frame unit directions of the beams at ``heading + 2 pi j / beams``, by repeated
    rotation (four trig calls per scan, not two per beam; the rounding grows by an ulp per
    beam)."""
    cos_h = math.cos(heading)
    sin_h = math.sin(heading)
    step = 2.0 * math.pi / beams
    cos_s = math.cos(step)
    sin_s = math.sin(step)
    for j in range(beams):
        dx[j] = cos_h
        dy[j] = sin_h
        cos_h, sin_h = cos_h * cos_s - sin_h * sin_s, sin_h * cos_s + cos_h * sin_s


@njit(cache=True, error_model="numpy")
def lidar_scan(discs, x, b, i, dist, beams, max_range, robots, robot_radius, scratch):
    """Ranges [m] into ``scratch[:beams]`` of follower ``i`` of env ``b`` (states ``x``
    (B, N, 5)) among ``discs`` (B, M, 3) and, with ``robots``, the body discs (radius
    ``robot_radius``) of the followers j with a finite ``dist[i, j]``; as
    :func:`fleet_env.world.geometry.lidar_ranges`. ``scratch`` (3 beams,) also holds the
    beam directions. O(beams) per disc within reach, after one distance test per disc."""
    ranges = scratch[:beams]
    dx = scratch[beams:2 * beams]
    dy = scratch[2 * beams:3 * beams]
    ox = x[b, i, 0]
    oy = x[b, i, 1]
    _beam_directions(x[b, i, 2], beams, dx, dy)
    for j in range(beams):
        ranges[j] = max_range
    for m in range(discs.shape[1]):
        r = discs[b, m, 2]
        if r > 0.0:
            _disc_hits(ox, oy, discs[b, m, 0], discs[b, m, 1], r, beams, max_range, ranges,
                       dx, dy)
    if robots:
        for j in range(x.shape[1]):
            if j != i and dist[i, j] < np.inf:
                _disc_hits(ox, oy, x[b, j, 0], x[b, j, 1], robot_radius, beams, max_range,
                           ranges, dx, dy)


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
def write_lidar(obs, b, i, start, discs, x, dist, beams, max_range, robot_radius, scratch,
                low, high):
    """The lidar block (ranges / max_range, the other followers' bodies seen) of follower
    ``i`` of env ``b`` at ``obs[b, i, start:start + beams]``, clipped to ``low``/``high``
    (the layout's bounds); ``scratch`` (3 beams,) is :func:`lidar_scan`'s."""
    lidar_scan(discs, x, b, i, dist, beams, max_range, True, robot_radius, scratch)
    for j in range(beams):
        _put(obs, b, i, start + j, scratch[j] / max_range, low, high)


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
    scratch = np.empty(3 * beams)
    for b in range(n_env):
        for i in range(n):
            lidar_scan(discs, x, b, i, dist[b], beams, max_range, robots, robot_radius,
                       scratch)
            out[b, i] = scratch[:beams]
    return out


@njit(cache=True, error_model="numpy")
def nearest_batch(obs, start, discs, x, k, max_range, low, high):
    """:func:`write_nearest` for every follower of every env, for tests and timing."""
    near_d = np.empty(k)
    near_m = np.empty(k, dtype=np.int64)
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            write_nearest(obs, b, i, start, discs, x, k, max_range, near_d, near_m, low, high)
