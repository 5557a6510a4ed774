"""Leader scenarios of SPEC §7.1: waypoint paths, spline, hold-ramp-cruise-stop timing, and the
kinematic car that drives them (SPEC §5.6: the leader is a kinematic car, the followers are the
dynamic differential-drive robots).

The leader's formation reference point ``x_c`` is its rear-axle centre (SPEC §5.6). A scenario
is turned into a :class:`LeaderTrack`: the leader's true motion sampled at every env step.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from importlib import resources
from typing import NamedTuple

import numpy as np
from scipy.ndimage import gaussian_filter1d

from fleet_env import car
from fleet_env.config import FleetConfig
from fleet_env.geometry import wrap_angle
from fleet_env.paths import PathSpline, RandomPaths, max_curvature, random_path

__all__ = ["PATH_SCENARIOS", "S1_WAYPOINTS", "S2_WAYPOINTS", "SCENARIO_SPECS", "LeaderParams",
           "LeaderTrack", "PathSpline", "Reference", "Scenario", "TrackSpec", "assemble_track",
           "build_leader_track", "drive", "episode_duration", "episode_steps", "path_length",
           "path_reference", "random_track", "readonly_track", "scenario_path",
           "speed_profile", "start_poses", "track_for"]

S1_WAYPOINTS = np.array([(1.6, 1.7), (4.2, 2.7), (6.1, 4.4), (9.1, 4.8)])
S2_WAYPOINTS = np.array([
    (1, 1), (2, 1), (3, 1), (4.2, 1.1), (5, 1.5), (5.7, 1.5), (6.4, 2), (6.9, 2), (7.4, 2),
    (7.8, 1.6), (8.2, 1.6), (8.6, 1.2), (9, 1), (9.4, 1), (9.8, 1), (10.2, 0.7), (10.6, 0.7),
    (11, 0.5)], dtype=float)


@dataclass(frozen=True, kw_only=True)
class LeaderParams:
    """Small-scale car leader of SPEC §5.6 (laser offsets are used by the SLAM unit)."""

    wheelbase: float = 0.6            # L_w [m]
    laser_forward: float = 0.3        # a, ahead of the rear axle [m]
    laser_left: float = 0.1           # b, left of the centreline [m]
    encoder_offset: float = 0.0       # H [m]
    max_steering: float = math.radians(35.0)   # |alpha| limit [rad]

    @property
    def max_curvature(self) -> float:
        """tan(max_steering) / wheelbase [1/m]: the tightest path the car can drive."""
        return max_curvature(self.wheelbase, self.max_steering)


@dataclass(frozen=True)
class Scenario:
    """A leader path (or a parked leader) and where the followers start."""

    name: str
    waypoints: np.ndarray | None      # (K, 2) [m]; None for a parked leader or a data path
    smoothing: float                  # splprep smoothing factor s (0: interpolating)
    follower_center: tuple[float, float] | None   # c0 of the start ring (SPEC §7.1) [m];
    # None: 1 m behind the path's start, as S2's c0 = (0, 1) is behind its start (1, 1)
    parked_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)


SCENARIO_SPECS = {
    # S1: interpolating cubic spline through the Fig. 4.5 waypoints; followers start at (1, 1).
    "thesis_s1": Scenario("thesis_s1", S1_WAYPOINTS, 0.0, (1.0, 1.0)),
    # S2: a smoothing spline (s = 0.1); the interpolating one reaches 4.8 1/m (SPEC §7.1).
    "thesis_s2": Scenario("thesis_s2", S2_WAYPOINTS, 0.1, (0.0, 1.0)),
    "static": Scenario("static", None, 0.0, (-1.0, 0.0)),
    # The leader drives a scaled window of the Victoria Park EKF-SLAM trajectory.
    "victoria_park": Scenario("victoria_park", None, 0.0, None),
}
#: Scenarios whose path is not fixed by the name: ``"random"`` draws one per episode
#: (fleet_env.paths.RandomPaths, from S2's start), ``"custom"`` is the user's
#: ``leader_path``; the followers start 1 m behind the path's start.
PATH_SCENARIOS = ("random", "custom")

#: Smoothing of the Victoria Park path before scaling, as a Gaussian in arc length [m of the
#: real run]: it removes the filter's jitter and rounds the truck's tightest turns.
VICTORIA_PARK_SMOOTHING = 2.5
_VICTORIA_PARK_PATH = "victoria_park_path.csv"


def victoria_park_samples() -> np.ndarray:
    """The Victoria Park EKF-SLAM laser-point trajectory at 1 Hz, (n, 3) = [t [s], x, y [m]]
    in the GPS frame (package data written by ``benchmarks/victoria_park.py --leader-path``)."""
    with resources.files("fleet_env").joinpath("paths", _VICTORIA_PARK_PATH).open() as f:
        return np.loadtxt(f, delimiter=",", skiprows=1)


def victoria_park_waypoints(window: tuple[float, float], scale: float,
                            spacing: float = 0.5) -> np.ndarray:
    """Leader waypoints from the real run: the ``window`` [s] of the trajectory, smoothed by
    :data:`VICTORIA_PARK_SMOOTHING`, shifted to start at the origin, scaled by ``scale`` and
    resampled every ``spacing`` metres of the scaled path."""
    samples = victoria_park_samples()
    t = samples[:, 0]
    inside = (t >= window[0]) & (t <= window[1])
    if inside.sum() < 4:
        raise ValueError(f"victoria_park_window {window} holds fewer than 4 samples of the "
                         f"{t[-1]:.0f} s run")
    xy = samples[inside, 1:3]
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    step = 0.1   # [m] resampling of the real path before smoothing
    s = np.arange(0.0, arc[-1], step)
    dense = np.stack((np.interp(s, arc, xy[:, 0]), np.interp(s, arc, xy[:, 1])), axis=-1)
    dense = gaussian_filter1d(dense, VICTORIA_PARK_SMOOTHING / step, axis=0, mode="nearest")
    scaled = (dense - dense[0]) * scale
    every = max(1, int(round(spacing / (scale * step))))
    waypoints = scaled[::every]
    if np.linalg.norm(scaled[-1] - waypoints[-1]) > 0.25 * spacing:
        waypoints = np.concatenate((waypoints, scaled[-1:]))
    return waypoints


def speed_profile(t: np.ndarray, path_length: float, hold: float, ramp: float, cruise: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc length s(t), speed V(t) and its rate of SPEC §7.1's hold-ramp-cruise-stop timing.

    Hold until ``hold``, ramp linearly to ``cruise`` over ``ramp`` seconds, cruise, stop when
    the path ends at ``T_end = hold + ramp/2 + length/cruise``.
    """
    t = np.asarray(t, dtype=float)
    tau = np.clip(t - hold, 0.0, None)
    in_ramp = tau < ramp
    s = np.where(in_ramp, 0.5 * cruise * tau**2 / ramp, 0.5 * cruise * ramp + cruise * (tau - ramp))
    speed = np.where(in_ramp, cruise * tau / ramp, cruise)
    rate = np.where(in_ramp & (t > hold), cruise / ramp, 0.0)
    moving = (t > hold) & (s < path_length)
    return np.minimum(s, path_length), np.where(moving, speed, 0.0), np.where(moving, rate, 0.0)


@dataclass(frozen=True)
class LeaderTrack:
    """The leader's true motion at env steps k = 0..n_steps (arrays of length n_steps + 1).

    ``position`` is the rear-axle centre x_c (the formation centre), ``heading`` phi,
    ``speed`` V and ``steering`` alpha are the car's inputs, ``velocity``/``acceleration`` are
    x_c_dot and x_c_ddot (SPEC §5.6). ``odometry`` (T, 2) holds the true inputs [V, alpha]
    averaged over each env step (what a perfect odometer reports for that interval).
    ``moving_start``/``moving_end`` bound SPEC §7.3's windows.
    """

    time: np.ndarray          # (T+1,) [s]
    position: np.ndarray      # (T+1, 2) [m]
    heading: np.ndarray       # (T+1,) [rad]
    speed: np.ndarray         # (T+1,) [m/s]
    steering: np.ndarray      # (T+1,) [rad]
    velocity: np.ndarray      # (T+1, 2) [m/s]
    acceleration: np.ndarray  # (T+1, 2) [m/s^2]
    odometry: np.ndarray      # (T, 2) [m/s, rad]
    moving_start: float       # t_hold [s]
    moving_end: float         # T_end [s]
    params: LeaderParams

    @property
    def n_steps(self) -> int:
        return len(self.time) - 1


@dataclass(frozen=True)
class TrackSpec:
    """The configuration fields the leader's track depends on (the cache key of tracks).

    ``leader_path`` (waypoints as a tuple of (x, y) [m]) and ``leader_path_smoothing`` are
    the ``"custom"`` scenario's path; ``random_path`` the ``"random"`` scenario's
    distribution."""

    scenario: str
    physics_dt: float
    control_substeps: int
    leader_speed: float
    hold_time: float
    ramp_time: float
    tail_time: float
    static_duration: float
    victoria_park_window: tuple[float, float]
    victoria_park_scale: float
    leader_path: tuple[tuple[float, float], ...] | None = None
    leader_path_smoothing: float = 0.0
    random_path: RandomPaths = RandomPaths()

    @classmethod
    def of(cls, config: FleetConfig) -> "TrackSpec":
        return cls(config.scenario, config.physics_dt, config.control_substeps,
                   config.leader_speed, config.hold_time, config.ramp_time, config.tail_time,
                   config.static_duration, config.victoria_park_window,
                   config.victoria_park_scale, config.leader_path, config.leader_path_smoothing,
                   config.random_path)

    @property
    def control_dt(self) -> float:
        return self.physics_dt * self.control_substeps

    @property
    def random(self) -> bool:
        """The path is drawn per episode (``scenario="random"``)."""
        return self.scenario == "random"


def scenario_path(spec: TrackSpec) -> PathSpline | None:
    """The leader's path of a scenario (None for a parked leader), cached per path.
    ``ValueError`` for ``"random"``, whose path is drawn per episode (:func:`random_track`)."""
    if spec.random:
        raise ValueError("scenario 'random' draws a path per episode: see random_track()")
    if spec.scenario == "victoria_park":
        return _path(spec.scenario, spec.victoria_park_window, spec.victoria_park_scale)
    if spec.scenario == "custom":
        return _path(spec.scenario, spec.leader_path, spec.leader_path_smoothing)
    return _path(spec.scenario, None, None)


@functools.lru_cache(maxsize=16)
def _path(scenario: str, window: tuple | None, scale: float | None) -> PathSpline | None:
    """``window``/``scale``: Victoria Park's window and scale, or a custom path's waypoints
    and smoothing."""
    if scenario == "victoria_park":
        return PathSpline(victoria_park_waypoints(window, scale), 0.0)
    if scenario == "custom":
        return PathSpline(np.asarray(window, dtype=float), scale)
    spec = SCENARIO_SPECS[scenario]
    if spec.waypoints is None:
        return None
    return PathSpline(spec.waypoints, spec.smoothing)


def path_length(spec: TrackSpec) -> float | None:
    """The path's arc length [m] (None for a parked leader); for ``"random"`` the fixed
    ``random_path.length`` of every episode's path."""
    if spec.random:
        return spec.random_path.length
    path = scenario_path(spec)
    return None if path is None else path.length


def episode_duration(spec: TrackSpec) -> float:
    """Length [s] of the scenario's episode: ``static_duration`` for a parked leader, else
    ``T_end + tail_time`` with SPEC §7.1's ``T_end = hold + ramp/2 + length/V_c``. Cheap: it
    builds (and caches) the path, not the track."""
    length = path_length(spec)
    if length is None:
        return spec.static_duration
    return spec.hold_time + 0.5 * spec.ramp_time + length / spec.leader_speed + spec.tail_time


def episode_steps(spec: TrackSpec) -> float:
    """Env steps of the scenario's track (a float: it may be too large for an int), as
    :func:`build_leader_track` makes them."""
    duration, control_dt = episode_duration(spec), spec.control_dt
    if path_length(spec) is None:
        return float(round(duration / control_dt))
    return float(math.ceil(min(duration / control_dt - 1e-9, 1e300)))


def build_leader_track(config: FleetConfig, params: LeaderParams | None = None) -> LeaderTrack:
    """Drive the configured scenario with the kinematic car and sample it at every env step.

    Steering is the path-curvature feedforward ``alpha = atan(L_w kappa(s))`` (SPEC §5.6) plus
    a lateral/heading feedback about the reference point ``s(t)``, saturated at
    ``max_steering`` (:func:`fleet_env.car.steering`), on the car's true pose; the car is
    integrated with RK4 at ``physics_dt``. Tracks are cached per :class:`TrackSpec` and their
    arrays are read-only. ``"random"`` has no one track: :func:`random_track`.
    """
    return track_for(TrackSpec.of(config), params)


def track_for(spec: TrackSpec, params: LeaderParams | None = None) -> LeaderTrack:
    """The (cached, read-only) leader track of a :class:`TrackSpec`."""
    return _cached_track(spec, params or LeaderParams())


def random_track(spec: TrackSpec, rng: np.random.Generator,
                 params: LeaderParams | None = None) -> tuple[LeaderTrack, PathSpline]:
    """A fresh random path (:func:`fleet_env.paths.random_path`, drawn with ``rng``) and the
    car's track along it (truth navigation), read-only like :func:`track_for`'s."""
    params = params or LeaderParams()
    path = random_path(spec.random_path, params.max_curvature, rng)
    return readonly_track(drive(spec, params, path)), path


@functools.lru_cache(maxsize=32)
def _cached_track(spec: TrackSpec, params: LeaderParams) -> LeaderTrack:
    return readonly_track(drive(spec, params, scenario_path(spec)))


def readonly_track(track: LeaderTrack) -> LeaderTrack:
    """``track`` with its arrays made read-only (tracks are shared between envs)."""
    for value in vars(track).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return track


class Reference(NamedTuple):
    """The path reference of a track at every RK4 stage time ``j dt / 2``, j = 0..2 F (F the
    physics steps of the episode): ``ref`` (2 F + 1, 4) = [x, y, psi, kappa] at s(t), the
    speed V(t) [m/s] and its rate [m/s^2]; ``n_steps`` env steps, ``moving_end`` T_end [s]."""

    ref: np.ndarray
    speed: np.ndarray
    rate: np.ndarray
    n_steps: int
    moving_end: float


def path_reference(spec: TrackSpec, path: PathSpline) -> Reference:
    """SPEC §7.1's hold-ramp-cruise-stop reference along ``path`` (:func:`speed_profile`)."""
    hold, ramp, cruise = spec.hold_time, spec.ramp_time, spec.leader_speed
    n_steps = int(episode_steps(spec))
    n_fine = n_steps * spec.control_substeps
    t_half = np.arange(2 * n_fine + 1) * (0.5 * spec.physics_dt)
    s_half, v_half, rate_half = speed_profile(t_half, path.length, hold, ramp, cruise)
    # the spline once per distinct s (the hold and the tail repeat one point), pointwise as
    # over every stage time
    s_unique, inverse = np.unique(s_half, return_inverse=True)
    ref = path.frame(s_unique)[inverse]
    return Reference(ref, v_half, rate_half, n_steps, hold + 0.5 * ramp + path.length / cruise)


def drive(spec: TrackSpec, params: LeaderParams, path: PathSpline | None) -> LeaderTrack:
    """The car's track along ``path`` steering on its true pose
    (:func:`fleet_env.car.drive_on_truth`), or the parked leader's for None."""
    if path is None:
        return _parked(spec, params)
    reference = path_reference(spec, path)
    poses, steering, odometry = car.drive_on_truth(
        reference.ref, reference.speed, spec.physics_dt, spec.control_substeps,
        params.wheelbase, params.max_steering)
    return assemble_track(spec, params, reference, poses, steering, odometry)


def _parked(spec: TrackSpec, params: LeaderParams) -> LeaderTrack:
    total = spec.static_duration
    n_steps = int(round(total / spec.control_dt))
    time = np.arange(n_steps + 1) * spec.control_dt
    zeros = np.zeros(n_steps + 1)
    pose = np.asarray(SCENARIO_SPECS[spec.scenario].parked_pose, dtype=float)
    return LeaderTrack(time, np.tile(pose[:2], (n_steps + 1, 1)), zeros + pose[2], zeros,
                       zeros.copy(), np.zeros((n_steps + 1, 2)), np.zeros((n_steps + 1, 2)),
                       np.zeros((n_steps, 2)), moving_start=total, moving_end=total,
                       params=params)


def assemble_track(spec: TrackSpec, params: LeaderParams, reference: Reference,
                   poses: np.ndarray, steering: np.ndarray, odometry: np.ndarray
                   ) -> LeaderTrack:
    """A :class:`LeaderTrack` from the car's poses (T + 1, 3) and steering (T + 1,) at the
    env steps and its true odometry (T, 2): velocity and acceleration of x_c (SPEC §5.6)."""
    substeps, lw = spec.control_substeps, params.wheelbase
    time = np.arange(reference.n_steps + 1) * spec.control_dt
    speed = reference.speed[::2 * substeps]
    speed_rate = reference.rate[::2 * substeps]
    heading = wrap_angle(poses[:, 2])
    yaw_rate = speed * np.tan(steering) / lw
    direction = np.stack((np.cos(heading), np.sin(heading)), axis=-1)
    normal = np.stack((-np.sin(heading), np.cos(heading)), axis=-1)
    velocity = speed[:, None] * direction
    acceleration = speed_rate[:, None] * direction + (speed * yaw_rate)[:, None] * normal
    return LeaderTrack(time, poses[:, :2].copy(), heading, speed, steering, velocity,
                       acceleration, odometry, moving_start=spec.hold_time,
                       moving_end=reference.moving_end, params=params)


#: Rounds of redrawing the jitter of starts in collision before :func:`start_poses` gives up.
MAX_START_REDRAWS = 1000


def start_poses(config: FleetConfig, rng: np.random.Generator | None,
                start: np.ndarray | None = None) -> np.ndarray:
    """Follower starts of SPEC §7.1, (N, 3), about the leader's ``start`` pose (3,)
    [x, y, phi] (by default the scenario track's first): a ring of radius
    ``config.start_ring_radius``
    about c0 (:func:`start_center`) with phase 0.3, theta = 0, each perturbed by
    ``start_jitter`` / ``start_heading_jitter`` (uniform). A follower whose jittered start is
    closer than ``collision_distance`` to an earlier follower or to the leader gets its
    position jitter redrawn (:func:`_redraw_collisions`), so no start is a collision; starts
    drawn clear of collision use the generator exactly as without the redraw."""
    n = config.n_followers
    if start is None:
        track = build_leader_track(config)
        start = np.array([*track.position[0], track.heading[0]])
    leader = np.asarray(start[:2], dtype=float)
    poses = np.zeros((n, 3))
    poses[:, :2] = _ring(start_center(config, leader, float(start[2])),
                         config.start_ring_radius, n)
    if rng is not None:
        nominal = poses[:, :2].copy()
        poses[:, :2] += _disc_jitter(config.start_jitter, n, rng)
        poses[:, 2] = rng.uniform(-config.start_heading_jitter, config.start_heading_jitter, n)
        _redraw_collisions(poses, nominal, leader, config, rng)
    return poses


def _ring(center: np.ndarray, radius: float, n: int) -> np.ndarray:
    """The unjittered starts [m], (n, 2): ``n`` points of a ring, phase 0.3 (SPEC §7.1)."""
    angles = 2.0 * np.pi * np.arange(n) / n + 0.3
    return center + radius * np.stack((np.cos(angles), np.sin(angles)), -1)


def start_center(config: FleetConfig, leader: np.ndarray, heading: float) -> np.ndarray:
    """c0 [m], the start ring's centre: the scenario's (1 m behind the leader's start
    ``leader`` [m] with ``heading`` [rad] when it has none); if an unjittered start would
    then lie closer than ``collision_distance`` to the leader (a ring grown past
    ``start_radius``, n >= 6 with the defaults), c0 moves straight away from the leader
    until the whole ring is ``collision_distance`` from it."""
    center = (None if config.scenario in PATH_SCENARIOS
              else SCENARIO_SPECS[config.scenario].follower_center)
    if center is None:   # 1 m behind the leader's start
        center = leader - np.array([np.cos(heading), np.sin(heading)])
    center = np.asarray(center, dtype=float)
    rho, n = config.start_ring_radius, config.n_followers
    if np.linalg.norm(_ring(center, rho, n) - leader, axis=-1).min() >= config.collision_distance:
        return center
    away = center - leader   # every scenario's c0 is away from its leader's start (norm > 0)
    return leader + away * ((rho + config.collision_distance) / math.hypot(away[0], away[1]))


def _disc_jitter(radius: float, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` offsets uniform in a disc of ``radius`` [m], (count, 2)."""
    r = radius * np.sqrt(rng.uniform(size=count))
    angle = rng.uniform(0.0, 2.0 * np.pi, size=count)
    return r[:, None] * np.stack((np.cos(angle), np.sin(angle)), -1)


def _colliding(positions: np.ndarray, leader: np.ndarray, distance: float) -> np.ndarray:
    """Indices of the followers closer than ``distance`` to a lower-index follower or to the
    leader (the collision test of :func:`fleet_env.tasks.compute_rewards`)."""
    gaps = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
    pair = np.tril(gaps < distance, k=-1).any(axis=1)
    return np.flatnonzero(pair | (np.linalg.norm(positions - leader, axis=-1) < distance))


def _redraw_collisions(poses: np.ndarray, nominal: np.ndarray, leader: np.ndarray,
                       config: FleetConfig, rng: np.random.Generator) -> None:
    """Redraw, in place, the position jitter of followers in collision at the start until
    none is. The ring leaves room: neighbours are ``collision_distance + start_jitter`` apart
    and the leader ``collision_distance`` from the ring, so a follower's unjittered start is
    clear of the others' jittered ones and a redraw succeeds with a probability bounded
    away from 0 (a few redraws at most in practice)."""
    for _ in range(MAX_START_REDRAWS):
        bad = _colliding(poses[:, :2], leader, config.collision_distance)
        if bad.size == 0:
            return
        poses[bad, :2] = nominal[bad] + _disc_jitter(config.start_jitter, bad.size, rng)
    raise RuntimeError(f"no start clear of collision_distance = {config.collision_distance} "
                       f"in {MAX_START_REDRAWS} redraws of start_jitter = {config.start_jitter}")
