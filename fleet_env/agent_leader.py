"""The leader as an agent (``leader_mode="agent"``, docs/leader.md): its commands drive the car.

A user's or a learned policy commands ``[speed, steering]`` every env step; the leader's
kinematic car (:func:`fleet_env.car.drive_held`, the car of the scripted leader: rear-axle
model, :class:`~fleet_env.scenarios.LeaderParams`' wheelbase and steering limit, RK4 over the
``control_substeps`` physics steps, both commands held over the step) integrates them, and its
estimate is updated online: the truth with ``localization="truth"``, one EKF-SLAM predict and
(every ``laser_period``) update with ``"ekf_slam"`` (the per-step pieces of
:func:`fleet_env.leader_slam.navigated_realisation`: the same odometer, laser and filter). The
simulator writes the new bank row before the followers' evaluation reads it, so the followers
see the agent leader as they see a scripted one.

One env per :class:`AgentLeader` (the PettingZoo views have one); no gymnasium or pettingzoo
here: the env adapters translate.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fleet_env import car
from fleet_env.config import FleetConfig
from fleet_env.geometry import wrap_angle
from fleet_env.leader_slam import (
    axle_covariance,
    episode_movers,
    episode_world,
    leader_model,
    scan_period,
    sense_and_filter,
    start_filter,
)
from fleet_env.localization import LeaderEstimate
from fleet_env.paths import PathSpline
from fleet_env.scenarios import (
    PATH_SCENARIOS,
    SCENARIO_SPECS,
    LeaderParams,
    LeaderTrack,
    TrackSpec,
    track_for,
)
from fleet_env.slam.consistency import nees
from fleet_env.slam.simulate import ScanTally

__all__ = ["ACTION_FIELDS", "OBSERVATION_FIELDS", "AgentLeader", "LeaderStep",
           "action_from_command", "command_from_action", "leader_action_bounds",
           "observation_bounds"]

#: The leader's action, both in [-1, 1].
ACTION_FIELDS = ("speed", "steering")
#: The leader's observation entries, in order (docs/leader.md).
OBSERVATION_FIELDS = ("x", "y", "cos_heading", "sin_heading", "vx", "vy", "map_size",
                      "max_formation_error", "mean_formation_error", "path_progress",
                      "remaining_distance")
#: Bound [m] of the estimate's position in the observation (values beyond are clipped).
POSITION_LIMIT = 1.0e4
#: Bound [m] of the formation errors and of the map size [landmarks] in the observation.
ERROR_LIMIT = 1.0e3
MAP_LIMIT = 1.0e6
#: Spacing [m] of the path samples the progress is projected on, and the least window [m] of
#: the search about the last projection (at least twice ``leader_max_speed * control_dt``, the
#: farthest the car moves in a step).
PATH_SAMPLING = 0.01
PATH_WINDOW = 0.1


def leader_action_bounds() -> tuple[np.ndarray, np.ndarray]:
    """The Box bounds of the leader's action, (2,) float32 each: [-1, 1]^2."""
    return -np.ones(2, dtype=np.float32), np.ones(2, dtype=np.float32)


def command_from_action(action: np.ndarray, max_speed: float,
                        params: LeaderParams) -> tuple[float, float]:
    """``[speed, steering]`` in [-1, 1] (finite values outside are clipped) -> speed
    ``(a_0 + 1) / 2 * max_speed`` [m/s] in [0, max_speed] and steering angle
    ``a_1 * max_steering`` [rad]."""
    a = np.clip(action, -1.0, 1.0)
    return 0.5 * (float(a[0]) + 1.0) * max_speed, float(a[1]) * params.max_steering


def action_from_command(speed: float, steering: float, max_speed: float,
                        params: LeaderParams) -> np.ndarray:
    """The inverse of :func:`command_from_action`: the (2,) float64 action of a command."""
    return np.array([2.0 * speed / max_speed - 1.0, steering / params.max_steering])


def observation_bounds(config: FleetConfig, path_length: float | None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The Box bounds of the leader's observation (:data:`OBSERVATION_FIELDS`), float32."""
    v = 2.0 * config.leader_max_speed
    remaining = 0.0 if path_length is None else path_length
    low = [-POSITION_LIMIT, -POSITION_LIMIT, -1, -1, -v, -v, 0, 0, 0, 0, 0]
    high = [POSITION_LIMIT, POSITION_LIMIT, 1, 1, v, v, MAP_LIMIT, ERROR_LIMIT, ERROR_LIMIT,
            1, remaining]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


class LeaderStep(NamedTuple):
    """One step's leader bookkeeping: the arc-length progress ``ds`` [m] and the reward."""

    progress: float
    reward: float


class AgentLeader:
    """The online leader of one env: its car, its estimate and its progress along the path.

    ``track`` and ``estimate`` hold the episode's rows (T + 1), filled up to the current step
    (later rows repeat the start until reached); the simulator copies row ``k + 1`` into its
    bank after each :meth:`advance`.
    """

    def __init__(self, config: FleetConfig, spec: TrackSpec, n_steps: int) -> None:
        self.config, self.spec, self.n_steps = config, spec, n_steps
        self.params = LeaderParams()
        self.model = leader_model(self.params)
        self.slam_on = config.localization == "ekf_slam"
        self.scan_every = scan_period(config.slam, config.control_dt)
        gain = 1.0 - math.exp(-config.control_dt / config.slam.velocity_filter_time)
        self._filter_gain = gain
        reach = max(PATH_WINDOW, 2.0 * config.leader_max_speed * config.control_dt)
        self._window = int(math.ceil(reach / PATH_SAMPLING))
        self.step = 0
        self.path: PathSpline | None = None

    # ------------------------------------------------------------------ reset
    def reset(self, rng: np.random.Generator, path: PathSpline | None
              ) -> tuple[LeaderTrack, LeaderEstimate]:
        """A new episode from the start of ``path`` (the parked pose without one), drawing the
        SLAM world and the filter's start with ``rng`` (the odometer and the laser draw from
        it at every step). Returns the episode's track and estimate, every row at the start
        (at rest)."""
        self.path, self.step, self._rng = path, 0, rng
        if path is None:
            start = np.asarray(SCENARIO_SPECS[self.spec.scenario].parked_pose, dtype=float)
        else:
            start = np.array([*path.position(0.0), path.tangent_angle(0.0)])
            count = int(math.ceil(path.length / PATH_SAMPLING)) + 1
            self._arc = np.minimum(np.arange(count) * PATH_SAMPLING, path.length)
            self._samples = path.position(self._arc)
            tangents = np.gradient(self._samples, axis=0)
            self._tangents = tangents / np.linalg.norm(tangents, axis=1, keepdims=True)
        self._at, self._s = 0, 0.0        # nearest path sample, arc length of the projection
        self.pose = start.copy()
        self.track = self._start_track(start)
        self._filtered = np.zeros(2)      # low-passed measured [speed, yaw rate]
        self._filter_rate = np.zeros(2)   # and its rate
        if self.slam_on:
            planned = None if self.spec.scenario in PATH_SCENARIOS else track_for(self.spec)
            self.world = episode_world(self.spec, path, planned, self.config.slam, rng)
            self.movers = episode_movers(self.world, self.config.slam, rng)
            self.slam = start_filter(self.model, start, self.config.slam, rng)
            self.tally = ScanTally()
        else:
            self.world = np.zeros((0, 2))
        self.estimate = self._start_estimate()
        self._write_estimate(0)
        self.estimate.position[1:] = self.estimate.position[0]
        self.estimate.heading[1:] = self.estimate.heading[0]
        self.estimate.pose_covariance[1:] = self.estimate.pose_covariance[0]
        return self.track, self.estimate

    def _start_track(self, start: np.ndarray) -> LeaderTrack:
        rows = self.n_steps + 1
        time = np.arange(rows) * self.config.control_dt
        zeros = np.zeros(rows)
        return LeaderTrack(time, np.tile(start[:2], (rows, 1)), zeros + start[2], zeros.copy(),
                           zeros.copy(), np.zeros((rows, 2)), np.zeros((rows, 2)),
                           np.zeros((self.n_steps, 2)), moving_start=0.0,
                           moving_end=float(time[-1]), params=self.params)

    def _start_estimate(self) -> LeaderEstimate:
        rows = self.n_steps + 1
        return LeaderEstimate(
            position=np.zeros((rows, 2)), heading=np.zeros(rows), velocity=np.zeros((rows, 2)),
            acceleration=np.zeros((rows, 2)), position_error=np.zeros(rows),
            nees=np.full(rows, np.nan) if not self.slam_on else np.zeros(rows),
            map_size=np.zeros(rows, dtype=np.int64), pose_covariance=np.zeros((rows, 3, 3)),
            map_landmarks=np.zeros((0, 2)), true_landmarks=self.world)

    # ------------------------------------------------------------------ step
    def advance(self, speed: float, steering: float) -> float:
        """Drive one env step with ``speed`` [m/s] and ``steering`` [rad] held, update the
        estimate, and return the progress ``ds`` [m] along the path (without a path: the
        distance driven, ``speed * control_dt``). Rows ``k`` (the steering applied) and
        ``k + 1`` of ``track`` and ``estimate`` are written; the step index moves on."""
        k, cfg, track = self.step, self.config, self.track
        if k >= self.n_steps:
            raise RuntimeError(f"the leader is at step {k}, the end of its episode; reset first")
        speeds = np.full(2 * self.spec.control_substeps + 1, speed)
        self.pose, odometry = car.drive_held(self.pose, steering, speeds, self.spec.physics_dt,
                                             self.params.wheelbase)
        previous = track.speed[k]
        track.position[k + 1], track.heading[k + 1] = self.pose[:2], wrap_angle(self.pose[2])
        track.speed[k + 1], track.steering[k], track.steering[k + 1] = speed, steering, steering
        track.odometry[k] = odometry
        direction, normal = _frame(track.heading[k + 1])
        rate = (speed - previous) / cfg.control_dt
        yaw_rate = speed * math.tan(steering) / self.params.wheelbase
        track.velocity[k + 1] = speed * direction
        track.acceleration[k + 1] = rate * direction + speed * yaw_rate * normal
        self.step = k + 1
        if self.slam_on:
            measured = sense_and_filter(self.slam, self.tally, self.model, self.pose, odometry,
                                        self.world, cfg.slam, self._rng, cfg.control_dt,
                                        (k + 1) % self.scan_every == 0, self.movers,
                                        (k + 1) * cfg.control_dt)
            self._filter(measured)
        self._write_estimate(k + 1)
        return self._progress(speed)

    def _filter(self, measured: np.ndarray) -> None:
        """One step of the low-pass of the measured [speed, yaw rate] (the filter of
        :func:`fleet_env.leader_slam.low_pass`, causal: the step's own reading)."""
        u = np.array([self.model.axle_speed(measured[None])[0],
                      self.model.twist(measured[None])[0, 2]])
        self._filtered = self._filtered + self._filter_gain * (u - self._filtered)
        self._filter_rate = (u - self._filtered) / self.config.slam.velocity_filter_time

    def _write_estimate(self, k: int) -> None:
        """Row ``k`` of the estimate: the truth, or the filter's axle pose, covariance and
        NEES, with the low-passed odometry for velocity and acceleration (SPEC §5.6)."""
        est, track = self.estimate, self.track
        if not self.slam_on:
            est.position[k], est.heading[k] = track.position[k], track.heading[k]
            est.velocity[k], est.acceleration[k] = track.velocity[k], track.acceleration[k]
            return
        axle = self.model.axle_pose(self.slam.pose)
        est.position[k], est.heading[k] = axle[:2], axle[2]
        est.pose_covariance[k] = axle_covariance(self.model, axle[2:3], self.slam.pose_cov[None])[0]
        true = np.array([*track.position[k], track.heading[k]])
        est.nees[k] = nees(self.model.laser_pose(true), self.slam.pose, self.slam.pose_cov)
        est.position_error[k] = math.hypot(*(axle[:2] - track.position[k]))
        est.map_size[k] = self.slam.n_landmarks
        if k > 0:
            (speed, yaw_rate), (speed_rate, _) = self._filtered, self._filter_rate
            direction, normal = _frame(axle[2])
            est.velocity[k] = speed * direction
            est.acceleration[k] = speed_rate * direction + speed * yaw_rate * normal

    def _progress(self, speed: float) -> float:
        """Arc-length progress [m] of the last step: the change of the leader's projection
        on the path (the nearest path sample within the search window of the last one,
        refined along its tangent by at most one sample spacing, within [0, length]), or
        ``speed * control_dt`` without a path."""
        if self.path is None:
            return speed * self.config.control_dt
        window = self._window
        low, high = max(self._at - window, 0), min(self._at + window + 1, len(self._arc))
        position = self.track.position[self.step]
        gaps = self._samples[low:high] - position
        at = low + int(np.argmin(gaps[:, 0] * gaps[:, 0] + gaps[:, 1] * gaps[:, 1]))
        along = float(np.dot(position - self._samples[at], self._tangents[at]))
        along = min(max(along, -PATH_SAMPLING), PATH_SAMPLING)
        s = min(max(float(self._arc[at]) + along, 0.0), self.path.length)
        before, self._at, self._s = self._s, at, float(s)
        return self._s - before

    # ------------------------------------------------------------------ views
    @property
    def path_position(self) -> float:
        """The arc length [m] of the leader's projection on its path (0 without a path)."""
        return 0.0 if self.path is None else self._s

    def reward(self, progress: float, formation_error: np.ndarray) -> LeaderStep:
        """``leader_progress_weight * ds - leader_error_weight * mean(formation_error)``."""
        cfg = self.config
        mean = float(formation_error.mean())
        return LeaderStep(progress, cfg.leader_progress_weight * progress
                          - cfg.leader_error_weight * mean)

    def observation(self, formation_error: np.ndarray, low: np.ndarray, high: np.ndarray
                    ) -> np.ndarray:
        """The leader's observation (:data:`OBSERVATION_FIELDS`) now, float32, clipped to the
        Box ``low``/``high``: its estimate's pose and velocity, the map size, the largest and
        mean follower ``formation_error`` [m] (``formation_error`` (N,) of the followers' last
        evaluation), the fraction of the path done and the distance left [m] (0, 0 without
        a path)."""
        est, k = self.estimate, self.step
        heading = est.heading[k]
        if self.path is None:
            done = remaining = 0.0
        else:
            s = self.path_position
            done, remaining = s / self.path.length, self.path.length - s
        position, velocity = est.position[k].tolist(), est.velocity[k].tolist()
        values = np.array([*position, math.cos(heading), math.sin(heading), *velocity,
                           est.map_size[k], formation_error.max(), formation_error.mean(),
                           done, remaining])
        return np.minimum(np.maximum(values, low), high).astype(np.float32)


def _frame(heading: float) -> tuple[np.ndarray, np.ndarray]:
    """The unit heading ``[cos, sin]`` and its left normal ``[-sin, cos]``."""
    c, s = math.cos(heading), math.sin(heading)
    return np.array([c, s]), np.array([-s, c])
