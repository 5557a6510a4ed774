"""Leader scenarios of SPEC §7.1: waypoint paths, spline, hold-ramp-cruise-stop timing, and the
kinematic car that drives them (SPEC §5.6: the leader is a kinematic car, the followers are the
dynamic differential-drive robots).

The leader's formation reference point ``x_c`` is its rear-axle centre (SPEC §5.6). A scenario
is turned into a :class:`LeaderTrack`: the leader's true motion sampled at every env step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import splev, splprep

from fleet_env.config import FleetConfig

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


@dataclass(frozen=True)
class Scenario:
    """A leader path (or a parked leader) and where the followers start."""

    name: str
    waypoints: np.ndarray | None      # (K, 2) [m]; None for a parked leader
    smoothing: float                  # splprep smoothing factor s (0: interpolating)
    follower_center: tuple[float, float]   # c0 of the start ring (SPEC §7.1) [m]
    parked_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)


SCENARIO_SPECS = {
    # S1: interpolating cubic spline through the Fig. 4.5 waypoints; followers start at (1, 1).
    "thesis_s1": Scenario("thesis_s1", S1_WAYPOINTS, 0.0, (1.0, 1.0)),
    # S2: a smoothing spline (s = 0.1); the interpolating one reaches 4.8 1/m (SPEC §7.1).
    "thesis_s2": Scenario("thesis_s2", S2_WAYPOINTS, 0.1, (0.0, 1.0)),
    "static": Scenario("static", None, 0.0, (-1.0, 0.0)),
}


class PathSpline:
    """Arc-length parametrised cubic spline through waypoints (``scipy.interpolate.splprep``)."""

    def __init__(self, waypoints: np.ndarray, smoothing: float, samples: int = 20001) -> None:
        tck, _ = splprep(np.asarray(waypoints, dtype=float).T, s=smoothing, k=3)
        self._tck = tck
        u = np.linspace(0.0, 1.0, samples)
        dx, dy = splev(u, tck, der=1)
        speed = np.hypot(dx, dy)
        arc = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))))
        self._u, self._arc = u, arc
        self.length = float(arc[-1])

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
    x_c_dot and x_c_ddot (SPEC §5.6). ``moving_start``/``moving_end`` bound SPEC §7.3's windows.
    """

    time: np.ndarray          # (T+1,) [s]
    position: np.ndarray      # (T+1, 2) [m]
    heading: np.ndarray       # (T+1,) [rad]
    speed: np.ndarray         # (T+1,) [m/s]
    steering: np.ndarray      # (T+1,) [rad]
    velocity: np.ndarray      # (T+1, 2) [m/s]
    acceleration: np.ndarray  # (T+1, 2) [m/s^2]
    moving_start: float       # t_hold [s]
    moving_end: float         # T_end [s]
    params: LeaderParams

    @property
    def n_steps(self) -> int:
        return len(self.time) - 1


def _car_rate(pose: np.ndarray, speed: float, steering: float, wheelbase: float) -> np.ndarray:
    """Rear-axle kinematic car: x_dot = V cos phi, y_dot = V sin phi, phi_dot = V tan(alpha)/L_w."""
    return np.array([speed * math.cos(pose[2]), speed * math.sin(pose[2]),
                     speed * math.tan(steering) / wheelbase])


def build_leader_track(config: FleetConfig, params: LeaderParams | None = None) -> LeaderTrack:
    """Drive the configured scenario with the kinematic car and sample it at every env step.

    Steering follows the path curvature, ``alpha = atan(L_w kappa(s))`` saturated at
    ``max_steering`` (SPEC §5.6); the car is integrated with RK4 at ``config.physics_dt``.
    """
    params = params or LeaderParams()
    spec = SCENARIO_SPECS[config.scenario]
    dt, substeps = config.physics_dt, config.control_substeps
    if spec.waypoints is None:
        total = config.static_duration
        n_steps = int(round(total / config.control_dt))
        time = np.arange(n_steps + 1) * config.control_dt
        zeros = np.zeros(n_steps + 1)
        pose = np.asarray(spec.parked_pose, dtype=float)
        return LeaderTrack(time, np.tile(pose[:2], (n_steps + 1, 1)), zeros + pose[2], zeros,
                           zeros.copy(), np.zeros((n_steps + 1, 2)), np.zeros((n_steps + 1, 2)),
                           moving_start=total, moving_end=total, params=params)

    path = PathSpline(spec.waypoints, spec.smoothing)
    hold, ramp, cruise = config.hold_time, config.ramp_time, config.leader_speed
    moving_end = hold + 0.5 * ramp + path.length / cruise
    n_steps = int(math.ceil((moving_end + config.tail_time) / config.control_dt - 1e-9))
    n_fine = n_steps * substeps

    def inputs(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, v, v_rate = speed_profile(t, path.length, hold, ramp, cruise)
        steer = np.arctan(params.wheelbase * path.curvature(s))
        return v, np.clip(steer, -params.max_steering, params.max_steering), v_rate

    # Inputs at every RK4 stage time (k, k + 1/2, k + 1 of each physics step).
    t_half = np.arange(2 * n_fine + 1) * (0.5 * dt)
    v_half, steer_half, _ = inputs(t_half)
    pose = np.array([*path.position(np.array(0.0)), float(path.tangent_angle(np.array(0.0)))])
    poses = np.empty((n_steps + 1, 3))
    poses[0] = pose
    for i in range(n_fine):  # done once per environment construction, not per step
        a, b, c = 2 * i, 2 * i + 1, 2 * i + 2
        k1 = _car_rate(pose, v_half[a], steer_half[a], params.wheelbase)
        k2 = _car_rate(pose + 0.5 * dt * k1, v_half[b], steer_half[b], params.wheelbase)
        k3 = _car_rate(pose + 0.5 * dt * k2, v_half[b], steer_half[b], params.wheelbase)
        k4 = _car_rate(pose + dt * k3, v_half[c], steer_half[c], params.wheelbase)
        pose = pose + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if (i + 1) % substeps == 0:
            poses[(i + 1) // substeps] = pose

    time = np.arange(n_steps + 1) * config.control_dt
    speed, steering, speed_rate = inputs(time)
    heading = poses[:, 2]
    yaw_rate = speed * np.tan(steering) / params.wheelbase
    direction = np.stack((np.cos(heading), np.sin(heading)), axis=-1)
    normal = np.stack((-np.sin(heading), np.cos(heading)), axis=-1)
    velocity = speed[:, None] * direction
    acceleration = speed_rate[:, None] * direction + (speed * yaw_rate)[:, None] * normal
    return LeaderTrack(time, poses[:, :2].copy(), heading, speed, steering, velocity,
                       acceleration, moving_start=hold, moving_end=moving_end, params=params)


def start_poses(config: FleetConfig, rng: np.random.Generator | None) -> np.ndarray:
    """Follower starts of SPEC §7.1, (N, 3): a ring of radius rho_0 about c0 with phase 0.3,
    theta = 0, each perturbed by ``start_jitter`` / ``start_heading_jitter`` (uniform)."""
    n = config.n_followers
    center = np.asarray(SCENARIO_SPECS[config.scenario].follower_center)
    angles = 2.0 * np.pi * np.arange(n) / n + 0.3
    poses = np.zeros((n, 3))
    poses[:, :2] = center + config.start_radius * np.stack((np.cos(angles), np.sin(angles)), -1)
    if rng is not None:
        radius = config.start_jitter * np.sqrt(rng.uniform(size=n))
        angle = rng.uniform(0.0, 2.0 * np.pi, size=n)
        poses[:, :2] += radius[:, None] * np.stack((np.cos(angle), np.sin(angle)), -1)
        poses[:, 2] = rng.uniform(-config.start_heading_jitter, config.start_heading_jitter, n)
    return poses
