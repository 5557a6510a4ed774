"""Batched geometry of robots and disc obstacles (docs/obstacles.md "Geometry").

Every obstacle is a disc ``[x, y, radius]`` [m]; arrays of discs are ``(..., M, 3)`` with
leading dimensions that broadcast against the points' ``(..., N, ...)``. Padding rows (radius
0, centre far away, e.g. ``1e6``) are never hit by a ray and always masked: the functions
here test ``radius > 0`` explicitly, not only the distance.

Pure numpy; :mod:`fleet_env.world.kernel_sensor` computes the same values in compiled code.
"""

from __future__ import annotations

import numpy as np

__all__ = ["beam_angles", "lidar_ranges", "nearest_obstacle_points", "ray_disc_distances",
           "surface_distances"]


def surface_distances(points: np.ndarray, discs: np.ndarray) -> np.ndarray:
    """``|p - c| - r`` (..., N, M) from points (..., N, 2) to discs (..., M, 3) [m]: negative
    inside a disc; padding discs are far away, so huge."""
    dx = discs[..., None, :, 0] - points[..., :, None, 0]
    dy = discs[..., None, :, 1] - points[..., :, None, 1]
    return np.sqrt(dx * dx + dy * dy) - discs[..., None, :, 2]


def nearest_obstacle_points(points: np.ndarray, discs: np.ndarray, k: int, max_range: float
                            ) -> tuple[np.ndarray, np.ndarray]:
    """World-frame offsets (..., N, k, 2) from each point to the nearest surface point of
    each of its ``k`` nearest discs (by surface distance, nearest first; equal distances by
    disc index, a stable sort), and a mask (..., N, k). A slot is masked, and its offset
    zero, when the surface distance exceeds ``max_range``, the disc is padding (radius 0) or
    there are fewer than ``k`` discs.

    The nearest surface point of disc (c, r) from p is ``p + (c - p) (D - r) / D`` with
    ``D = |c - p|``: the offset has length ``|D - r|`` and points away from the centre when
    p is inside the disc (zero offset at the centre itself)."""
    points = np.asarray(points, dtype=float)
    discs = np.asarray(discs, dtype=float)
    dx = discs[..., None, :, 0] - points[..., :, None, 0]        # (..., N, M)
    dy = discs[..., None, :, 1] - points[..., :, None, 1]
    centre = np.sqrt(dx * dx + dy * dy)
    radius = np.broadcast_to(discs[..., None, :, 2], centre.shape)
    surface = centre - radius
    real = radius > 0.0
    key = np.where(real, surface, np.inf)
    m = min(k, key.shape[-1])
    order = np.argsort(key, axis=-1, kind="stable")[..., :m]
    near = np.take_along_axis(key, order, axis=-1)
    scale = np.take_along_axis(np.where(centre > 0.0, surface / np.where(centre > 0.0, centre,
                                                                          1.0), 0.0),
                               order, axis=-1)
    mask = near <= max_range
    ox = np.where(mask, np.take_along_axis(dx, order, axis=-1) * scale, 0.0)
    oy = np.where(mask, np.take_along_axis(dy, order, axis=-1) * scale, 0.0)
    offsets = np.stack((ox, oy), axis=-1)
    if m < k:
        pad = k - m
        offsets = np.concatenate((offsets, np.zeros(offsets.shape[:-2] + (pad, 2))), axis=-2)
        mask = np.concatenate((mask, np.zeros(mask.shape[:-1] + (pad,), dtype=bool)), axis=-1)
    return offsets, mask


def beam_angles(beams: int) -> np.ndarray:
    """Body-frame angles ``2 pi j / beams`` [rad] of the lidar's beams (beam 0 straight ahead,
    counter-clockwise)."""
    return 2.0 * np.pi * np.arange(beams) / beams


def ray_disc_distances(origins: np.ndarray, directions: np.ndarray, discs: np.ndarray
                       ) -> np.ndarray:
    """Distance along each ray to its first intersection with each disc (..., R, M): rays
    ``o + t u`` (origins (..., R, 2), unit directions (..., R, 2)), discs (..., M, 3).

    With ``f = o - c``, ``b = f . u`` and ``q = |f|^2 - r^2``, the ray meets the circle at
    ``t = -b - sqrt(b^2 - q)`` when ``b^2 >= q`` and that t >= 0; an origin inside or on the
    disc (``q <= 0``) gives 0; otherwise (a miss, a disc behind, padding) ``inf``."""
    fx = origins[..., :, None, 0] - discs[..., None, :, 0]
    fy = origins[..., :, None, 1] - discs[..., None, :, 1]
    r = discs[..., None, :, 2]
    b = fx * directions[..., :, None, 0] + fy * directions[..., :, None, 1]
    q = (fx * fx + fy * fy) - r * r
    disc = b * b - q
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    hit = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
    hit = np.where(q <= 0.0, 0.0, hit)
    return np.where(r > 0.0, hit, np.inf)


def lidar_ranges(origins: np.ndarray, headings: np.ndarray, beams: int, discs: np.ndarray,
                 max_range: float, robots: bool = True, robot_radius: float = 0.25,
                 visible: np.ndarray | None = None) -> np.ndarray:
    """Lidar ranges [m] (..., N, beams), from 0 to ``max_range``, of robots at ``origins``
    (..., N, 2) with ``headings`` (..., N) [rad] among ``discs`` (..., M, 3).

    Beam j points at body-frame angle ``2 pi j / beams`` (:func:`beam_angles`), i.e. at world
    angle ``heading + 2 pi j / beams``; its range is the first intersection with any disc
    (:func:`ray_disc_distances`) and, with ``robots``, with the other robots' body discs of
    radius ``robot_radius`` centred at their origins; ``max_range`` where nothing is hit
    within it. A robot never sees its own body; ``visible`` (..., N, N) bool, if given, says
    which robots j robot i can see at all (e.g. ``isfinite`` of the pair distances, whose
    diagonal and absent robots are infinite)."""
    origins = np.asarray(origins, dtype=float)
    headings = np.asarray(headings, dtype=float)
    angle = headings[..., :, None] + beam_angles(beams)            # (..., N, beams)
    directions = np.stack((np.cos(angle), np.sin(angle)), axis=-1)
    n = origins.shape[-2]
    rays_o = np.broadcast_to(origins[..., :, None, :], directions.shape)
    flat_shape = directions.shape[:-3] + (n * beams, 2)
    hits = ray_disc_distances(rays_o.reshape(flat_shape), directions.reshape(flat_shape),
                              np.asarray(discs, dtype=float))
    best = hits.min(axis=-1, initial=np.inf).reshape(directions.shape[:-1])
    if robots and n > 1:
        bodies = np.concatenate((origins, np.full(origins.shape[:-1] + (1,), robot_radius)),
                                axis=-1)                                   # (..., N, 3)
        seen = ray_disc_distances(rays_o.reshape(flat_shape), directions.reshape(flat_shape),
                                  bodies).reshape(directions.shape[:-1] + (n,))
        others = ~np.eye(n, dtype=bool)
        if visible is not None:
            others = others & np.asarray(visible, dtype=bool)
        seen = np.where(others[..., :, None, :], seen, np.inf)
        best = np.minimum(best, seen.min(axis=-1))
    return np.minimum(best, max_range)
