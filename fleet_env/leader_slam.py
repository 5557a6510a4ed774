"""The leader's EKF-SLAM navigation unit in the loop (SPEC §5.6): ``localization="ekf_slam"``.

The leader (the small car of SPEC §5.6) runs EKF-SLAM (:mod:`fleet_env.slam`) from its noisy
odometry (every env step, 20 Hz by default) and laser (every ``laser_period``) in a landmark
world drawn for the episode; the followers see the estimate of its rear-axle centre x_c. The
leader does not react to the followers, so a whole episode's estimate is computed at reset.

Realisations are pooled: realisation ``k`` of a track is a pure function of
``(track, settings, k)`` (its generator is seeded by ``(settings.seed, k)``), computed once and
memoised, so the cost is paid at most ``pool_size`` times per track however many episodes or
sub-environments use it (with the numpy filter, which the default env's numbers come from).
With ``pool_size=None`` each episode runs its own SLAM from the episode's generator instead,
with the compiled filter (:mod:`fleet_env.slam.compiled`; equal to the numpy one to ~1e-14).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.signal import lfilter, lfilter_zi

from fleet_env.config import SlamSettings
from fleet_env.localization import LeaderEstimate
from fleet_env.scenarios import LeaderTrack, TrackSpec, track_for
from fleet_env.slam import SlamRun, WorldConfig, random_world, run_simulated_slam
from fleet_env.slam.ekf import Backend
from fleet_env.slam.models import CarLikeModel


def leader_model(track: LeaderTrack) -> CarLikeModel:
    """The leader's car model for the filter (SPEC §5.1) from its track parameters. Its input
    check keeps the model's wide default steering bound: measured steering is the actuator's
    (saturated at 35 deg) plus noise."""
    p = track.params
    return CarLikeModel(wheelbase=p.wheelbase, laser_forward=p.laser_forward,
                        laser_left=p.laser_left, encoder_offset=p.encoder_offset)


def landmark_world(track: LeaderTrack, settings: SlamSettings, rng: np.random.Generator
                   ) -> np.ndarray:
    """Landmarks (M, 2) uniform over the path's bounding box grown by ``landmark_margin``,
    ``landmark_density`` per m^2 and at least ``landmark_spacing`` apart (SPEC §5.6)."""
    low = track.position.min(axis=0) - settings.landmark_margin
    high = track.position.max(axis=0) + settings.landmark_margin
    count = max(1, int(round(settings.landmark_density * float(np.prod(high - low)))))
    config = WorldConfig(n_landmarks=count, x_range=(float(low[0]), float(high[0])),
                         y_range=(float(low[1]), float(high[1])),
                         min_spacing=settings.landmark_spacing)
    return random_world(config, rng)


def low_pass(signal: np.ndarray, dt: float, time_constant: float) -> tuple[np.ndarray, np.ndarray]:
    """First-order low-pass ``y' = (u - y)/tau`` (exact discretisation for a held input,
    y(0) = u(0)) of a signal (T,) sampled every ``dt``; returns y and its rate y'."""
    gain = 1.0 - np.exp(-dt / time_constant)
    b, a = [gain], [1.0, gain - 1.0]          # y[k] = y[k-1] + gain (u[k] - y[k-1])
    out, _ = lfilter(b, a, signal, zi=lfilter_zi(b, a) * signal[0])
    return out, (signal - out) / time_constant


def run_leader_slam(track: LeaderTrack, settings: SlamSettings, dt: float,
                    rng: np.random.Generator, *, backend: Backend = "compiled"
                    ) -> tuple[SlamRun, np.ndarray]:
    """One EKF-SLAM run over the whole track: a world, odometry and laser noise from ``rng``
    (``backend`` of :func:`~fleet_env.slam.run_simulated_slam`).

    Returns the run (poses of the laser point) and the world's landmarks.
    """
    model = leader_model(track)
    axle = np.column_stack((track.position, track.heading))
    true_poses = model.laser_pose(axle)
    inputs = track.odometry
    world = landmark_world(track, settings, rng)
    run = run_simulated_slam(true_poses, inputs, dt, world, settings.laser, settings.odometry,
                             rng, association=settings.association, motion=model,
                             scan_every=max(1, int(round(settings.laser_period / dt))),
                             gates=settings.gates, backend=backend)
    return run, world


def estimate_from_run(track: LeaderTrack, run: SlamRun, world: np.ndarray, dt: float,
                      velocity_filter_time: float) -> LeaderEstimate:
    """The followers' view of the leader from a SLAM run (SPEC §5.6).

    * x_c_hat: the rear-axle centre of the estimated laser pose, with its covariance
      ``G P G^T`` (G the Jacobian of the laser-to-axle offset);
    * x_c_hat_dot = V_f [cos, sin](phi_hat), x_c_hat_ddot = V_f_dot [cos, sin] +
      V_f phi_dot_f [-sin, cos], with V and phi_dot = V tan(alpha)/L_w from the *measured*
      odometry, low-pass filtered (time constant ``velocity_filter_time``).
    """
    model = leader_model(track)
    axle = model.axle_pose(run.poses)
    heading = axle[:, 2]
    c, s = np.cos(heading), np.sin(heading)
    a, b = model.laser_forward, model.laser_left
    jac = np.zeros((len(heading), 3, 3))
    jac[:, 0, 0] = jac[:, 1, 1] = jac[:, 2, 2] = 1.0
    jac[:, 0, 2] = a * s + b * c         # d x_c / d phi of x_c = x - a cos + b sin
    jac[:, 1, 2] = -a * c + b * s        # d y_c / d phi of y_c = y - a sin - b cos
    cov = jac @ run.pose_covs @ np.swapaxes(jac, 1, 2)
    measured = np.vstack((run.measured_inputs, run.measured_inputs[-1:]))
    speed_m = model.axle_speed(measured)
    yaw_rate_m = model.twist(measured)[:, 2]
    (speed, yaw_rate), (speed_rate, _) = zip(*(
        low_pass(x, dt, velocity_filter_time) for x in (speed_m, yaw_rate_m)))
    direction = np.stack((c, s), axis=-1)
    normal = np.stack((-s, c), axis=-1)
    return LeaderEstimate(
        position=axle[:, :2], heading=heading, velocity=speed[:, None] * direction,
        acceleration=speed_rate[:, None] * direction + (speed * yaw_rate)[:, None] * normal,
        position_error=np.linalg.norm(axle[:, :2] - track.position, axis=1), nees=run.nees,
        map_size=run.n_landmarks, pose_covariance=cov,
        map_landmarks=run.landmarks[np.argsort(run.landmark_ids)], true_landmarks=world)


def episode_estimate(track: LeaderTrack, settings: SlamSettings, dt: float,
                     rng: np.random.Generator, *, backend: Backend = "compiled") -> LeaderEstimate:
    """A fresh SLAM estimate of the leader for one episode, drawn with ``rng`` (the compiled
    filter by default; ``backend="numpy"`` runs the numpy reference)."""
    run, world = run_leader_slam(track, settings, dt, rng, backend=backend)
    return estimate_from_run(track, run, world, dt, settings.velocity_filter_time)


@functools.lru_cache(maxsize=512)
def pooled_estimate(spec: TrackSpec, settings: SlamSettings, k: int) -> LeaderEstimate:
    """Realisation ``k`` of the leader's SLAM on the track of ``spec`` (memoised)."""
    rng = np.random.default_rng([settings.seed, k])
    # the numpy filter: the compiled one agrees only to rounding (~1e-14 m), and the pooled
    # realisations feed the default env, whose rollouts stay bit for bit
    return episode_estimate(track_for(spec), settings, spec.control_dt, rng, backend="numpy")
