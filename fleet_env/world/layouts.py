"""Obstacle layouts along the leader's path and moving obstacles (docs/obstacles.md "Layouts").

Every obstacle is a disc ``[x, y, radius]`` [m] in the world frame; a wall is a chain of discs
of radius ``wall_radius`` whose centres are :data:`WALL_SPACING` x ``wall_radius`` apart (so
neighbours overlap). A vector env needs the same number of rows in every env, so a layout is
padded to :func:`layout_capacity` rows with :data:`PADDING` discs (radius 0, far away) that
never collide, are never seen by a ray and are always masked.

The layouts are built per episode from the leader's *planned true* track (T, 2), a dense
polyline that may repeat points where the leader holds still:

* ``"forest"``: ``round(forest_density * L)`` discs (L the path's arc length [m]), radii
  uniform in ``forest_radius``, centres at a point uniform in arc length along the path,
  offset along the path's normal by a distance uniform in ``forest_band`` to a random side.
  A draw is rejected and redrawn when its disc comes closer than ``path_clearance`` to any
  point of the path (centre closer than ``path_clearance + radius``) or overlaps an earlier
  disc; after :data:`FOREST_ATTEMPTS` draws per disc the rest stays padding.
* ``"corridor"``: two walls along the middle third of the path's arc length, their discs'
  centres offset along the path's normals by ``+-(corridor_width / 2 + wall_radius)``, so the
  inner surfaces are ``corridor_width`` apart at the disc centres (the scallops between discs
  widen it by at most ``(2 - sqrt 3) wall_radius``). The walls follow the path's curvature;
  the centres are evenly spaced along the path, at most one ``wall_radius`` apart, so on the
  outside of a bend of radius R the spacing grows by ``1 + h / R`` (h the offset) and the
  wall stays closed while ``h / R < 1``.
* ``"gate"``: a straight wall across the path at the middle of its arc length, perpendicular
  to the path's local direction, reaching :data:`GATE_ARM` [m] to each side, with a gap of
  ``gate_width`` [m] (surface to surface) centred on the path.
* an (m, 3) array: the user's discs as given.

A track of zero length (a parked leader) has no direction: it is taken as the world x axis
(normal +y) at the leader's position.

Moving obstacles go back and forth on a straight *beat* of half-length :data:`MOVER_HALF_BEAT`
[m] centred on a point of the path (uniform in arc length), at an angle within
+-:data:`MOVER_ANGLE` of the path's normal there, at ``mover_speed`` [m/s]; the phase puts
each one at an end of its beat when the leader passes its crossing point
(:func:`mover_positions` has the triangle wave).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleet_env.world.settings import ObstacleWorld

__all__ = ["FOREST_ATTEMPTS", "GATE_ARM", "MOVER_ANGLE", "MOVER_HALF_BEAT", "PADDING",
           "WALL_SPACING", "MoverPaths", "current_discs", "layout_capacity",
           "max_obstacle_radius", "mover_discs", "mover_paths", "mover_positions",
           "pad_discs", "static_obstacles", "track_length"]

#: A padding row: radius 0, far away.
PADDING = (1.0e6, 1.0e6, 0.0)
#: Wall disc centres are this many wall radii apart along the path.
WALL_SPACING = 1.0
#: Length of each arm of the gate's wall from the path [m].
GATE_ARM = 6.0
#: Draws per forest disc before giving up (the rest of the rows stay padding): a forest too
#: dense for its band and gap costs at most this many candidates per disc at each reset.
FOREST_ATTEMPTS = 20
#: Half-length of a mover's beat [m].
MOVER_HALF_BEAT = 3.0
#: Largest angle between a mover's beat and the path's normal [rad].
MOVER_ANGLE = math.radians(30.0)


# ---------------------------------------------------------------- the path
@dataclass(frozen=True)
class _Path:
    """A track as a polyline without repeated points: vertices (P, 2), cumulative arc
    length (P,) [m]."""

    points: np.ndarray
    arc: np.ndarray

    @classmethod
    def of(cls, track: np.ndarray) -> "_Path":
        track = np.asarray(track, dtype=float).reshape(-1, 2)
        step = np.linalg.norm(np.diff(track, axis=0), axis=1)
        keep = np.concatenate(([True], step > 0.0))
        points = track[keep]
        arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0),
                                                              axis=1))))
        return cls(points, arc)

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 2) and unit left normals (n, 2) at arc lengths ``s`` (n,)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if len(self.points) < 2:
            return (np.broadcast_to(self.points[0], s.shape + (2,)).copy(),
                    np.broadcast_to((0.0, 1.0), s.shape + (2,)).copy())
        seg = np.clip(np.searchsorted(self.arc, s, side="right") - 1, 0, len(self.arc) - 2)
        a, b = self.points[seg], self.points[seg + 1]
        w = ((s - self.arc[seg]) / (self.arc[seg + 1] - self.arc[seg]))[:, None]
        tangent = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
        return a + w * (b - a), np.stack((-tangent[:, 1], tangent[:, 0]), axis=1)

    def distances(self, points: np.ndarray) -> np.ndarray:
        """Distance (n,) from each point (n, 2) to the polyline [m]."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(self.points) < 2:
            return np.linalg.norm(points - self.points[0], axis=1)
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        rel = points[:, None, :] - a[None]
        w = np.clip(np.einsum("nsk,sk->ns", rel, ab) / np.einsum("sk,sk->s", ab, ab), 0.0, 1.0)
        return np.linalg.norm(rel - w[..., None] * ab, axis=-1).min(axis=1)


def track_length(track: np.ndarray) -> float:
    """The arc length [m] of a track (T, 2) (repeated points where the leader holds still
    add nothing)."""
    return _Path.of(track).length


# ---------------------------------------------------------------- static layouts
def _wall_count(length: float, radius: float) -> int:
    """Discs of a wall ``length`` [m] long with centres ``WALL_SPACING * radius`` apart."""
    return int(math.ceil(max(length, 0.0) / (WALL_SPACING * radius) - 1e-9)) + 1


def _gate_arm_count(world: ObstacleWorld) -> int:
    first = world.gate_width / 2 + world.wall_radius
    return _wall_count(max(GATE_ARM - first, 0.0), world.wall_radius)


def layout_capacity(world: ObstacleWorld, path_length: float) -> int:
    """The fixed number of static rows of ``world`` for a leader path of arc length
    ``path_length`` [m]: forest ``round(forest_density * path_length)``; corridor two walls
    of ``path_length / 3``; gate two arms; an array its rows; ``"none"`` 0."""
    layout = world.obstacles
    if not isinstance(layout, str):
        return len(layout)
    if layout == "forest":
        return int(round(world.forest_density * path_length))
    if layout == "corridor":
        return 2 * _wall_count(path_length / 3.0, world.wall_radius)
    if layout == "gate":
        return 2 * _gate_arm_count(world)
    return 0


def pad_discs(discs: np.ndarray, rows: int) -> np.ndarray:
    """``discs`` (m, 3) followed by :data:`PADDING` rows up to ``rows``."""
    discs = np.asarray(discs, dtype=float).reshape(-1, 3)
    if len(discs) > rows:
        raise ValueError(f"rows: {len(discs)} discs do not fit in {rows} rows")
    return np.concatenate((discs, np.tile(PADDING, (rows - len(discs), 1))), axis=0)


def static_obstacles(world: ObstacleWorld, track: np.ndarray, rng: np.random.Generator | None,
                     path_length: float | None = None, rows: int | None = None) -> np.ndarray:
    """The static discs of one episode for the leader's planned true track (T, 2) [m]
    (module docstring); ``rng`` draws the forest (unused by the other layouts).

    The layout has :func:`layout_capacity` rows for ``path_length`` [m] (default: the track's
    arc length; pass the planned path's, e.g. :func:`fleet_env.scenarios.path_length`, so that
    the count does not depend on how densely the track is sampled), padded with
    :data:`PADDING` to ``rows`` if given (a vector env whose envs drive paths of different
    lengths pads every env to the capacity of the longest); ``ValueError`` if ``rows`` is
    smaller than the layout."""
    path = _Path.of(track)
    count = layout_capacity(world, path.length if path_length is None else path_length)
    layout = world.obstacles
    if not isinstance(layout, str):
        discs = np.asarray(layout, dtype=float).reshape(-1, 3)
    elif layout == "forest":
        discs = _forest(world, path, count, rng)
    elif layout == "corridor":
        discs = _corridor(world, path, count // 2)
    elif layout == "gate":
        discs = _gate(world, path)
    else:
        discs = np.zeros((0, 3))
    return pad_discs(discs, count if rows is None else rows)


def _forest(world: ObstacleWorld, path: _Path, count: int, rng: np.random.Generator
            ) -> np.ndarray:
    """Rejection-sampled forest discs (module docstring), at most ``count``: candidates are
    drawn in batches, tested against the path and the placed discs at once, and the
    survivors taken in draw order (each against the earlier survivors of its batch)."""
    placed = np.zeros((0, 3))
    batch = 64
    budget = FOREST_ATTEMPTS * count
    while len(placed) < count and budget > 0:
        size = min(batch, budget)
        budget -= size
        s = rng.uniform(0.0, path.length, size)
        radius = rng.uniform(*world.forest_radius, size)
        offset = rng.uniform(*world.forest_band, size) * rng.choice((-1.0, 1.0), size)
        base, normal = path.at(s)
        centres = base + offset[:, None] * normal
        ok = path.distances(centres) >= world.path_clearance + radius
        gap = (np.linalg.norm(centres[:, None] - placed[None, :, :2], axis=-1)
               - radius[:, None] - placed[None, :, 2])
        ok &= (gap >= world.forest_gap).all(axis=1)
        for j in np.flatnonzero(ok):
            if len(placed) == count:
                break
            others = placed[:, :2] - centres[j]
            if np.all(np.hypot(others[:, 0], others[:, 1]) - placed[:, 2] - radius[j]
                      >= world.forest_gap):
                placed = np.concatenate((placed, [(centres[j, 0], centres[j, 1], radius[j])]))
    return placed


def _corridor(world: ObstacleWorld, path: _Path, per_wall: int) -> np.ndarray:
    """Two walls along the middle third of the path, offset by the normals."""
    length = path.length
    s = np.linspace(length / 3.0, 2.0 * length / 3.0, per_wall)   # at most WALL_SPACING r apart
    base, normal = path.at(s)
    h = world.corridor_width / 2 + world.wall_radius
    walls = [base + side * h * normal for side in (1.0, -1.0)]
    centres = np.concatenate(walls, axis=0)
    return np.concatenate((centres, np.full((len(centres), 1), world.wall_radius)), axis=1)


def _gate(world: ObstacleWorld, path: _Path) -> np.ndarray:
    """A straight wall across the path at its middle, with the gap centred on the path."""
    base, normal = path.at(np.array([path.length / 2.0]))
    count = _gate_arm_count(world)
    first = world.gate_width / 2 + world.wall_radius
    along = first + WALL_SPACING * world.wall_radius * np.arange(count)
    along = np.concatenate((along, -along))
    centres = base + along[:, None] * normal
    return np.concatenate((centres, np.full((len(centres), 1), world.wall_radius)), axis=1)


def max_obstacle_radius(world: ObstacleWorld) -> float:
    """The largest radius of any obstacle ``world`` can hold [m] (0 for an empty world)."""
    radii = [0.0]
    layout = world.obstacles
    if not isinstance(layout, str):
        radii += [row[2] for row in layout]
    elif layout == "forest":
        radii.append(world.forest_radius[1])
    elif layout in ("corridor", "gate"):
        radii.append(world.wall_radius)
    if world.moving_obstacles > 0:
        radii.append(world.mover_radius)
    return float(max(radii))


# ---------------------------------------------------------------- moving obstacles
@dataclass(frozen=True)
class MoverPaths:
    """The beats of K movers (arrays (..., K, ...), leading dims of stacked episodes).

    ``centre`` (..., K, 2) the crossing point on the path [m], ``direction`` (..., K, 2) the
    unit direction of the beat, ``half_length`` (..., K) [m], ``speed`` (..., K) [m/s],
    ``phase`` (..., K) [m] (the distance travelled at t = 0, mod one period ``4 h``) and
    ``radius`` (..., K) [m]. :func:`mover_positions` gives the positions."""

    centre: np.ndarray
    direction: np.ndarray
    half_length: np.ndarray
    speed: np.ndarray
    phase: np.ndarray
    radius: np.ndarray

    @property
    def count(self) -> int:
        return self.half_length.shape[-1]

    @classmethod
    def stack(cls, paths: list["MoverPaths"]) -> "MoverPaths":
        """Episodes' beats stacked into leading dim (envs, K, ...)."""
        return cls(*(np.stack([getattr(p, name) for p in paths]) for name in
                     ("centre", "direction", "half_length", "speed", "phase", "radius")))


def _passing_times(track: np.ndarray, times: np.ndarray, s: np.ndarray) -> np.ndarray:
    """When the leader first reaches arc length ``s`` along its track [s]."""
    track = np.asarray(track, dtype=float).reshape(-1, 2)
    arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(track, axis=0), axis=1))))
    j = np.clip(np.searchsorted(arc, s, side="left"), 1, max(len(arc) - 1, 1))
    if len(arc) < 2:
        return np.full(np.shape(s), float(times[0]))
    span = arc[j] - arc[j - 1]
    w = np.where(span > 0.0, (s - arc[j - 1]) / np.where(span > 0.0, span, 1.0), 1.0)
    return times[j - 1] + np.clip(w, 0.0, 1.0) * (times[j] - times[j - 1])


def mover_paths(world: ObstacleWorld, track: np.ndarray, times: np.ndarray,
                rng: np.random.Generator) -> MoverPaths:
    """The beats of ``world.moving_obstacles`` movers for one episode (module docstring),
    from the leader's planned true track (T, 2) [m] at ``times`` (T,) [s]: each crossing
    point is uniform in arc length, the beat's direction within +-:data:`MOVER_ANGLE` of the
    path's normal, and the phase puts the mover at a (random) end of its beat at the time the
    leader first reaches its crossing point."""
    k = world.moving_obstacles
    path = _Path.of(track)
    s = rng.uniform(0.0, path.length, k)
    centre, normal = path.at(s) if k else (np.zeros((0, 2)), np.zeros((0, 2)))
    tilt = rng.uniform(-MOVER_ANGLE, MOVER_ANGLE, k)
    cos_t, sin_t = np.cos(tilt), np.sin(tilt)
    direction = np.stack((cos_t * normal[:, 0] - sin_t * normal[:, 1],
                          sin_t * normal[:, 0] + cos_t * normal[:, 1]), axis=1)
    h = np.full(k, MOVER_HALF_BEAT)
    speed = np.full(k, world.mover_speed)
    passing = _passing_times(track, np.asarray(times, dtype=float), s)
    end = rng.integers(0, 2, k) * 2.0 * h            # travelled distance 0: +h end, 2h: -h end
    phase = np.mod(end - speed * passing, 4.0 * h)
    return MoverPaths(centre, direction, h, speed, phase, np.full(k, world.mover_radius))


def mover_positions(paths: MoverPaths, t: np.ndarray) -> np.ndarray:
    """Positions (..., K, 2) [m] of the movers at times ``t`` (...,) [s] (one per env).

    The triangle wave: with the travelled distance ``u = (phase + speed t) mod 4h``, the
    mover is at ``centre + (|u - 2h| - h) direction``: at the ``+h`` end for u = 0, at the
    ``-h`` end for u = 2h, moving at ``speed`` in between."""
    t = np.asarray(t, dtype=float)[..., None]
    h = paths.half_length
    u = np.mod(paths.phase + paths.speed * t, 4.0 * h)
    q = np.abs(u - 2.0 * h) - h
    return paths.centre + q[..., None] * paths.direction


def mover_discs(paths: MoverPaths, t: np.ndarray) -> np.ndarray:
    """The movers as discs (..., K, 3) at times ``t`` (...,)."""
    position = mover_positions(paths, t)
    radius = np.broadcast_to(paths.radius, position.shape[:-1])
    return np.concatenate((position, radius[..., None]), axis=-1)


def current_discs(static: np.ndarray, paths: MoverPaths | None, t: np.ndarray) -> np.ndarray:
    """Every disc of the world at times ``t`` (envs,): the static rows (envs, m, 3), then the
    movers' (envs, K, 3)."""
    static = np.asarray(static, dtype=float)
    if paths is None or paths.count == 0:
        return static
    movers = mover_discs(paths, t)
    static = np.broadcast_to(static, movers.shape[:-2] + static.shape[-2:])
    return np.concatenate((static, movers), axis=-2)
