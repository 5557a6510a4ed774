"""Leader paths: the arc-length spline, a user's own waypoints and random paths (SPEC §7.1).

A path is a cubic spline through waypoints (``scipy.interpolate.splprep``), parametrised by
arc length. The thesis scenarios give fixed waypoints (:mod:`fleet_env.scenarios`);
``leader_path=`` gives a user's own (checked by :func:`check_leader_path`); ``scenario="random"``
draws a fresh path per episode from the episode's generator (:func:`random_path`, the
distribution of :class:`RandomPaths`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import splev, splprep

from fleet_env.validation import check_count, check_positive, fail

__all__ = ["RANDOM_START", "PathSpline", "RandomPaths", "check_leader_path", "max_curvature",
           "random_path", "random_waypoints"]

#: Where every random path starts: S2's first waypoint, heading along +x (the followers'
#: start ring is then 1 m behind it, as S2's c0 = (0, 1) is behind its start (1, 1)).
RANDOM_START = (1.0, 1.0)
#: Arc-length samples at which a path's curvature is checked [1/m].
_CURVATURE_SAMPLES = 4001


class PathSpline:
    """Arc-length parametrised cubic spline through waypoints (``scipy.interpolate.splprep``).

    ``length`` [m]: the spline's arc length, or ``length`` if given (the path then ends
    there; ``ValueError`` if the spline is shorter).
    """

    def __init__(self, waypoints: np.ndarray, smoothing: float, samples: int = 20001,
                 length: float | None = None) -> None:
        tck, _ = splprep(np.asarray(waypoints, dtype=float).T, s=smoothing, k=3)
        self._tck = tck
        u = np.linspace(0.0, 1.0, samples)
        dx, dy = splev(u, tck, der=1)
        speed = np.hypot(dx, dy)
        arc = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))))
        self._u, self._arc = u, arc
        self.length = float(arc[-1])
        if length is not None:
            if length > self.length:
                raise ValueError(f"the spline is {self.length:.4g} m long, shorter than the "
                                 f"requested length {length:.4g} m")
            self.length = float(length)

    def _param(self, s: np.ndarray) -> np.ndarray:
        return np.interp(np.clip(s, 0.0, self.length), self._arc, self._u)

    def position(self, s: np.ndarray) -> np.ndarray:
        """Point at arc length s, shaped s.shape + (2,) [m]."""
        x, y = splev(self._param(s), self._tck)
        return np.stack((x, y), axis=-1)

    def tangent_angle(self, s: np.ndarray) -> np.ndarray:
        dx, dy = splev(self._param(s), self._tck, der=1)
        return np.arctan2(dy, dx)

    def curvature(self, s: np.ndarray) -> np.ndarray:
        """Signed curvature kappa(s) [1/m]."""
        u = self._param(s)
        dx, dy = splev(u, self._tck, der=1)
        ddx, ddy = splev(u, self._tck, der=2)
        return (dx * ddy - dy * ddx) / np.power(dx * dx + dy * dy, 1.5)

    def frame(self, s: np.ndarray) -> np.ndarray:
        """``[x, y, psi, kappa]`` at arc lengths s, shaped s.shape + (4,): position [m], tangent
        angle [rad] and signed curvature [1/m], as :meth:`position`, :meth:`tangent_angle`
        and :meth:`curvature` give them (one parametrisation, each derivative once)."""
        u = self._param(s)
        x, y = splev(u, self._tck)
        dx, dy = splev(u, self._tck, der=1)
        ddx, ddy = splev(u, self._tck, der=2)
        kappa = (dx * ddy - dy * ddx) / np.power(dx * dx + dy * dy, 1.5)
        return np.stack((x, y, np.arctan2(dy, dx), kappa), axis=-1)

    def max_curvature(self) -> float:
        """max |kappa| over the path [1/m] (sampled every length / 4000)."""
        return float(np.abs(self.curvature(np.linspace(0.0, self.length,
                                                       _CURVATURE_SAMPLES))).max())


def max_curvature(wheelbase: float, max_steering: float) -> float:
    """The tightest curvature the kinematic car can drive, ``tan(alpha_max) / L_w`` [1/m]
    (1.167 1/m for the SPEC §5.6 leader: 35 deg on a 0.6 m wheelbase)."""
    return math.tan(max_steering) / wheelbase


@dataclass(frozen=True, kw_only=True)
class RandomPaths:
    """The distribution of ``scenario="random"`` paths, one per episode.

    Waypoints are a random walk from :data:`RANDOM_START` heading +x: ``spacing`` apart, each
    turning the heading by a uniform angle in ``[-max_turn, max_turn]`` (the first segment
    does not turn), ``ceil(length / spacing) + 3`` of them. They are smoothed by the same
    spline as S2 (``splprep`` with ``s = smoothing * waypoints``) and the path is cut at arc
    length ``length``. A path whose curvature exceeds ``curvature_margin`` times the car's
    ``tan(alpha_max) / L_w`` anywhere (0.70 1/m, a 1.43 m radius, with the defaults) is
    rejected and redrawn, at most ``max_redraws`` times (``RuntimeError`` then).

    Attributes
    ----------
    length : arc length of every path [m] (S2's is 10.47 m), so every episode lasts
        ``hold + ramp / 2 + length / V_c + tail`` (152.5 s = 3,050 steps with the defaults;
        S2: 157.2 s).
    spacing : waypoint spacing [m]; max_turn : largest heading change per waypoint [rad].
    smoothing : spline smoothing per waypoint [m^2] (S2: 0.1 over 18 waypoints). With the
        defaults 93 % of the draws are accepted and the median path's largest curvature is
        0.39 1/m (a 2.5 m radius).
    curvature_margin : the accepted fraction of the car's tightest curvature.
    max_redraws : rejected draws before giving up.
    """

    length: float = 10.0
    spacing: float = 1.0
    max_turn: float = math.radians(40.0)
    smoothing: float = 0.02
    curvature_margin: float = 0.6
    max_redraws: int = 1000

    def __post_init__(self) -> None:
        for name in ("length", "spacing", "max_turn", "curvature_margin"):
            object.__setattr__(self, name, check_positive(f"random_path.{name}",
                                                          getattr(self, name)))
        object.__setattr__(self, "smoothing", check_positive(
            "random_path.smoothing", self.smoothing, allow_zero=True))
        object.__setattr__(self, "max_redraws", check_count("random_path.max_redraws",
                                                            self.max_redraws, 1))
        if self.max_turn >= math.pi / 2:
            fail("random_path.max_turn", "must be < pi/2 rad (a path must not fold back)",
                 self.max_turn)
        if self.curvature_margin > 1.0:
            fail("random_path.curvature_margin", "must be <= 1 (a path the car can follow)",
                 self.curvature_margin)

    @property
    def n_waypoints(self) -> int:
        return math.ceil(self.length / self.spacing) + 3


def random_waypoints(settings: RandomPaths, rng: np.random.Generator) -> np.ndarray:
    """One random walk of waypoints (``settings.n_waypoints``, 2) [m], see :class:`RandomPaths`."""
    m = settings.n_waypoints
    turns = rng.uniform(-settings.max_turn, settings.max_turn, m - 1)
    turns[0] = 0.0
    heading = np.cumsum(turns)
    steps = settings.spacing * np.stack((np.cos(heading), np.sin(heading)), axis=-1)
    return np.asarray(RANDOM_START) + np.concatenate((np.zeros((1, 2)), np.cumsum(steps, 0)))


def random_path(settings: RandomPaths, bound: float, rng: np.random.Generator) -> PathSpline:
    """A random path of :class:`RandomPaths` whose curvature stays below
    ``settings.curvature_margin * bound`` [1/m] (``bound``: the car's :func:`max_curvature`),
    drawn with ``rng`` (rejected draws consume the generator too)."""
    limit = settings.curvature_margin * bound
    for _ in range(settings.max_redraws):
        waypoints = random_waypoints(settings, rng)
        path = PathSpline(waypoints, settings.smoothing * len(waypoints))
        if path.length < settings.length:    # a walk that curls up: too short
            continue
        path.length = settings.length        # the path ends there (as length= would cut it)
        if path.max_curvature() < limit:
            return path
    raise RuntimeError(f"no random path with curvature below {limit:.3g} 1/m in "
                       f"{settings.max_redraws} draws; lower random_path.max_turn or raise "
                       f"random_path.spacing")


def check_leader_path(waypoints: object, smoothing: float, bound: float) -> np.ndarray:
    """A user's ``leader_path`` waypoints as a float (m, 2) array [m], checked: finite, at
    least 4 points with no two consecutive equal (a cubic spline needs them), and a spline
    (``leader_path_smoothing`` = ``smoothing``) whose curvature stays within ``bound`` [1/m]
    (the car's :func:`max_curvature`). ``ValueError`` naming the field otherwise."""
    try:
        points = np.array(waypoints, dtype=float)
    except (TypeError, ValueError):
        fail("leader_path", "must be an (m, 2) array of waypoints [m]", waypoints)
    if points.ndim != 2 or points.shape[1] != 2:
        fail("leader_path", f"must be an (m, 2) array of waypoints [m], got shape "
             f"{points.shape}", waypoints)
    if not np.isfinite(points).all():
        fail("leader_path", "must be finite (no NaN or inf)", waypoints)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=-1)
    if (steps == 0.0).any():
        fail("leader_path", f"repeats waypoint {int(np.argmax(steps == 0.0))} (consecutive "
             f"waypoints must differ)", waypoints)
    if len(points) < 4:
        fail("leader_path", f"needs at least 4 waypoints for a cubic spline, got "
             f"{len(points)}", waypoints)
    try:
        path = PathSpline(points, smoothing)
    except ValueError as error:   # splprep's own complaints about the points
        fail("leader_path", f"has no spline with leader_path_smoothing = {smoothing}: "
             f"{error}", waypoints)
    curvature = path.max_curvature()
    if curvature > bound:
        fail("leader_path", f"is too tight for the car: its spline reaches a curvature of "
             f"{curvature:.3g} 1/m, above tan(max_steering) / wheelbase = {bound:.3g} 1/m; "
             f"space the waypoints out or raise leader_path_smoothing", waypoints)
    return points
