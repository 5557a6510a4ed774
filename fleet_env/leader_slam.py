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
with the compiled filter (:mod:`fleet_env.slam.compiled`; equal to the numpy one to ~1e-14),
and so does every episode of a random path (``scenario="random"``).

``leader_navigation="estimate"`` closes the loop (:func:`navigated_realisation`): the leader's
steering uses its own estimate, so the true track is made together with the estimate, step by
step; a realisation is then a (track, estimate) pair, pooled in the same way for a fixed path.
Random and custom paths get a landmark world along the path (:func:`band_world`); the thesis
scenarios keep theirs over the path's bounding box (:func:`landmark_world`).

With ``slam.moving_landmarks`` the world also holds moving objects (:func:`episode_movers`,
drawn from a child of the realisation's generator so that every other draw is a static
world's) and the filter runs the track-and-reject rule ``slam.mover_rejection``; the estimate's
``mapped_movers`` counts the movers it mapped (docs/slam_moving.md).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np
from scipy.signal import lfilter, lfilter_zi
from scipy.spatial import cKDTree

from fleet_env import car
from fleet_env.config import SlamSettings
from fleet_env.localization import LeaderEstimate
from fleet_env.paths import PathSpline
from fleet_env.scenarios import (
    PATH_SCENARIOS,
    LeaderParams,
    LeaderTrack,
    TrackSpec,
    assemble_track,
    path_reference,
    readonly_track,
    scenario_path,
    track_for,
)
from fleet_env.slam import (
    EKFSLAM,
    SlamRun,
    WorldConfig,
    random_world,
    run_simulated_slam,
)
from fleet_env.slam.consistency import nees
from fleet_env.slam.ekf import Backend
from fleet_env.slam.laser import simulate_scan
from fleet_env.slam.models import CarLikeModel
from fleet_env.slam.movers import MovingObjects, random_movers
from fleet_env.slam.simulate import ScanTally, merge_scans

#: The leader's initial pose prior in the closed loop, that of
#: :func:`fleet_env.slam.run_simulated_slam`: diag(1 cm^2, 1 cm^2, (0.5 deg)^2).
INITIAL_POSE_COV = np.diag([0.01**2, 0.01**2, math.radians(0.5) ** 2])
#: Spacing [m] of the path samples a band world measures its distance to.
_BAND_SAMPLING = 0.05


def leader_model(track: LeaderTrack | LeaderParams) -> CarLikeModel:
    """The leader's car model for the filter (SPEC §5.1) from its track's (or its own)
    parameters. Its input check keeps the model's wide default steering bound: measured
    steering is the actuator's (saturated at 35 deg) plus noise."""
    p = track.params if isinstance(track, LeaderTrack) else track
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


def band_world(path: PathSpline, settings: SlamSettings, rng: np.random.Generator
               ) -> np.ndarray:
    """Landmarks (M, 2) in the band of half-width ``landmark_margin`` about ``path``: uniform
    over the band (rejection from its bounding box), ``landmark_density`` per m^2 of its area
    ``2 margin length + pi margin^2`` and at least ``landmark_spacing`` apart; a random or
    custom path's world follows the path wherever it goes."""
    margin = settings.landmark_margin
    samples = path.position(np.linspace(0.0, path.length,
                                        max(2, int(path.length / _BAND_SAMPLING) + 1)))
    tree = cKDTree(samples)
    count = max(1, int(round(settings.landmark_density
                             * (2.0 * margin * path.length + math.pi * margin**2))))
    low, high = samples.min(axis=0) - margin, samples.max(axis=0) + margin
    out = np.empty((count, 2))
    n, spacing2 = 0, settings.landmark_spacing**2
    for _ in range(1000):
        batch = rng.uniform(low, high, size=(256, 2))
        batch = batch[tree.query(batch)[0] <= margin]
        for c in batch:  # sequential acceptance is what rejection sampling means
            if n == 0 or np.min(np.sum((out[:n] - c) ** 2, axis=1)) >= spacing2:
                out[n] = c
                n += 1
                if n == count:
                    return out
    raise ValueError(f"slam.landmark_spacing {settings.landmark_spacing} m: only {n} of "
                     f"{count} landmarks fit in the path's band")


def episode_world(spec: TrackSpec, path: PathSpline | None, track: LeaderTrack,
                  settings: SlamSettings, rng: np.random.Generator) -> np.ndarray:
    """The landmark world of an episode: along the path for random and custom paths
    (:func:`band_world`), over the (planned) ``track``'s bounding box for the thesis
    scenarios (:func:`landmark_world`)."""
    if spec.scenario in PATH_SCENARIOS:
        return band_world(path, settings, rng)
    return landmark_world(track, settings, rng)


def episode_movers(world: np.ndarray, settings: SlamSettings, rng: np.random.Generator
                   ) -> MovingObjects | None:
    """``slam.moving_landmarks`` movers at ``slam.mover_speed`` bouncing in the bounding box of
    ``world`` (M, 2), drawn from ``rng.spawn(1)[0]`` (``rng``'s own draws are untouched);
    ``None`` without movers."""
    if not settings.moving_landmarks:
        return None
    return random_movers(settings.moving_landmarks, world.min(axis=0), world.max(axis=0),
                         settings.mover_speed, rng.spawn(1)[0])


def low_pass(signal: np.ndarray, dt: float, time_constant: float) -> tuple[np.ndarray, np.ndarray]:
    """First-order low-pass ``y' = (u - y)/tau`` (exact discretisation for a held input,
    y(0) = u(0)) of a signal (T,) sampled every ``dt``; returns y and its rate y'."""
    gain = 1.0 - np.exp(-dt / time_constant)
    b, a = [gain], [1.0, gain - 1.0]          # y[k] = y[k-1] + gain (u[k] - y[k-1])
    out, _ = lfilter(b, a, signal, zi=lfilter_zi(b, a) * signal[0])
    return out, (signal - out) / time_constant


def run_leader_slam(track: LeaderTrack, settings: SlamSettings, dt: float,
                    rng: np.random.Generator, world: np.ndarray | None = None, *,
                    backend: Backend = "compiled") -> tuple[SlamRun, np.ndarray]:
    """One EKF-SLAM run over the whole track: a world (unless given), odometry and laser
    noise from ``rng`` (``backend`` of :func:`~fleet_env.slam.run_simulated_slam`).

    Returns the run (poses of the laser point) and the world's landmarks.
    """
    model = leader_model(track)
    axle = np.column_stack((track.position, track.heading))
    true_poses = model.laser_pose(axle)
    inputs = track.odometry
    world = landmark_world(track, settings, rng) if world is None else world
    run = run_simulated_slam(true_poses, inputs, dt, world, settings.laser, settings.odometry,
                             rng, association=settings.association, motion=model,
                             scan_every=max(1, int(round(settings.laser_period / dt))),
                             gates=settings.gates, backend=backend,
                             movers=episode_movers(world, settings, rng),
                             mover_rejection=settings.filter_rejection)
    return run, world


def axle_covariance(model: CarLikeModel, heading: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """The rear-axle pose covariance ``G P G^T`` (T, 3, 3) from the laser-pose ones ``covs``,
    G the Jacobian of the laser-to-axle offset at the axle ``heading`` (T,) [rad]."""
    c, s = np.cos(heading), np.sin(heading)
    a, b = model.laser_forward, model.laser_left
    jac = np.zeros((len(heading), 3, 3))
    jac[:, 0, 0] = jac[:, 1, 1] = jac[:, 2, 2] = 1.0
    jac[:, 0, 2] = a * s + b * c         # d x_c / d phi of x_c = x - a cos + b sin
    jac[:, 1, 2] = -a * c + b * s        # d y_c / d phi of y_c = y - a sin - b cos
    return jac @ covs @ np.swapaxes(jac, 1, 2)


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
    cov = axle_covariance(model, heading, run.pose_covs)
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
        map_landmarks=run.landmarks[np.argsort(run.landmark_ids)], true_landmarks=world,
        mapped_movers=run.n_mapped_movers)


def episode_estimate(track: LeaderTrack, settings: SlamSettings, dt: float,
                     rng: np.random.Generator, world: np.ndarray | None = None, *,
                     backend: Backend = "compiled") -> LeaderEstimate:
    """A fresh SLAM estimate of the leader for one episode (truth navigation), drawn with
    ``rng`` (its world too, unless given); the compiled filter by default, ``backend="numpy"``
    runs the numpy reference."""
    run, world = run_leader_slam(track, settings, dt, rng, world, backend=backend)
    return estimate_from_run(track, run, world, dt, settings.velocity_filter_time)


def navigated_realisation(spec: TrackSpec, path: PathSpline, settings: SlamSettings,
                          rng: np.random.Generator, params: LeaderParams | None = None
                          ) -> tuple[LeaderTrack, LeaderEstimate]:
    """The leader navigating by its own SLAM (``leader_navigation="estimate"``): the true
    track and the estimate of one closed-loop run along ``path``, drawn with ``rng``.

    At every env step k the steering ``alpha_k`` (:func:`fleet_env.car.steering`: curvature
    feedforward plus lateral and heading feedback about the reference point s(t_k)) is
    computed from the *estimated* rear-axle pose and held over the step's RK4 substeps
    (:func:`fleet_env.car.drive_held`); the odometer reports the step's mean speed and
    ``alpha_k`` plus noise, the laser scans from the *true* pose every ``laser_period``, and
    the filter predicts and updates (:func:`_slam_step`). The world is drawn first, about
    the planned path (:func:`episode_world`, the truth-navigated track for its extent).
    """
    params = params or LeaderParams()
    model = leader_model(params)
    reference = path_reference(spec, path)
    world = episode_world(spec, path, _planned(spec, params, path), settings, rng)
    movers = episode_movers(world, settings, rng)
    n_steps, substeps = reference.n_steps, spec.control_substeps
    dt, control_dt = spec.physics_dt, spec.control_dt
    scan_every = scan_period(settings, control_dt)
    pose = reference.ref[0, :3].copy()
    slam = start_filter(model, pose, settings, rng)
    poses = np.empty((n_steps + 1, 3))
    steering = np.empty(n_steps + 1)
    odometry = np.empty((n_steps, 2))
    measured = np.empty((n_steps, 2))
    estimates = np.empty((n_steps + 1, 3))
    covs = np.empty((n_steps + 1, 3, 3))
    mapped = np.zeros(n_steps + 1, dtype=np.int64)
    poses[0], estimates[0], covs[0] = pose, slam.pose, slam.pose_cov
    tally = ScanTally()
    lw, limit = params.wheelbase, params.max_steering
    for k in range(n_steps):   # the closed loop: step k+1 depends on the estimate at k
        nav = model.axle_pose(estimates[k])
        j = 2 * k * substeps
        steering[k] = car.steering(nav[0], nav[1], nav[2], *reference.ref[j], lw, limit)
        pose, odometry[k] = car.drive_held(pose, steering[k],
                                           reference.speed[j:j + 2 * substeps + 1], dt, lw)
        poses[k + 1] = pose
        measured[k] = sense_and_filter(slam, tally, model, pose, odometry[k], world,
                                       settings, rng, control_dt, (k + 1) % scan_every == 0,
                                       movers, (k + 1) * control_dt)
        estimates[k + 1], covs[k + 1], mapped[k + 1] = slam.pose, slam.pose_cov, slam.n_landmarks
    nav = model.axle_pose(estimates[-1])
    steering[-1] = car.steering(nav[0], nav[1], nav[2], *reference.ref[-1], lw, limit)
    track = assemble_track(spec, params, reference, poses, steering, odometry)
    ids = slam.landmark_ids
    run = SlamRun(poses=estimates, pose_covs=covs, nees=nees(model.laser_pose(poses),
                                                               estimates, covs),
                  n_landmarks=mapped, landmarks=slam.landmarks, landmark_ids=ids,
                  landmark_truth=np.array([tally.truth_of[i] for i in ids.tolist()],
                                          dtype=np.int64),
                  scan_steps=np.arange(scan_every, n_steps + 1, scan_every),
                  nis=np.concatenate(tally.nis) if tally.nis else np.zeros(0),
                  n_wrong_associations=int(tally.n_wrong), measured_inputs=measured,
                  n_mapped_movers=tally.mapped_movers(world.shape[0]),
                  n_rejected_tracks=0 if slam.tentative is None else slam.tentative.n_rejected)
    return track, estimate_from_run(track, run, world, control_dt,
                                    settings.velocity_filter_time)


def _planned(spec: TrackSpec, params: LeaderParams, path: PathSpline) -> LeaderTrack | None:
    """The truth-navigated track of a path, the plan the world is laid out about (cached
    for a fixed path; random and custom paths use the path itself, see episode_world)."""
    if spec.scenario in PATH_SCENARIOS:
        return None
    return track_for(spec, params)


def scan_period(settings: SlamSettings, control_dt: float) -> int:
    """Env steps between two laser scans (``laser_period`` rounded, at least 1)."""
    return max(1, int(round(settings.laser_period / control_dt)))


def start_filter(model: CarLikeModel, pose: np.ndarray, settings: SlamSettings,
                 rng: np.random.Generator) -> EKFSLAM:
    """The leader's filter at the start pose ``pose`` (3,) [x, y, phi] of its rear axle: the
    laser pose drawn from the prior :data:`INITIAL_POSE_COV` about the truth, no map."""
    x0 = model.laser_pose(pose) + np.linalg.cholesky(INITIAL_POSE_COV) @ rng.standard_normal(3)
    return EKFSLAM(motion=model, x0=x0, P0=INITIAL_POSE_COV, Q=settings.odometry.Q,
                   R=settings.laser.R, association=settings.association,
                   sensor=settings.laser.limits, gates=settings.gates,
                   mover_rejection=settings.filter_rejection)


def sense_and_filter(slam: EKFSLAM, tally: ScanTally, model: CarLikeModel, pose: np.ndarray,
                     odometry: np.ndarray, world: np.ndarray, settings: SlamSettings,
                     rng: np.random.Generator, dt: float, scan: bool,
                     movers: MovingObjects | None = None, time: float = 0.0) -> np.ndarray:
    """One env step of the leader's sensing and filter, after the car reached the true
    ``pose`` (3,) with true odometry ``odometry`` (2,) = [V, alpha] over the step of ``dt``
    [s]: the odometer's noisy reading, a laser scan of ``world`` (and of the ``movers`` at
    ``time`` [s], drawn after it, ids after the world's) from the true laser pose if
    ``scan``, then predict and update (:func:`_slam_step`). Returns the measured odometry."""
    measured = odometry + rng.standard_normal(2) * np.sqrt(np.diag(settings.odometry.Q))
    z = simulate_scan(model.laser_pose(pose), world, settings.laser, rng) if scan else None
    if scan and movers is not None:
        laser = replace(settings.laser, clutter_rate=0.0)
        zm, im = simulate_scan(model.laser_pose(pose), movers.positions(np.array([time]))[0], laser, rng)
        z = merge_scans((z[0], z[1], np.array([0, z[0].shape[0]])), (zm, im, np.array([0, zm.shape[0]])),
                        world.shape[0])[:2]
    _slam_step(slam, tally, measured, dt, z, settings.association)
    return measured


def _slam_step(slam: EKFSLAM, tally: ScanTally, u: np.ndarray, dt: float,
               scan: tuple[np.ndarray, np.ndarray] | None, association: str) -> None:
    """One env step of the leader's filter: predict over the odometry ``u`` (2,) of ``dt``
    [s], then update with the ``scan`` (z (k, 2), true ids (k,)) if one was taken (the
    per-step SLAM calls of the closed loop, all here)."""
    slam.predict(u, dt)
    if scan is not None:
        tally.add(slam, scan[0], scan[1], association)


@functools.lru_cache(maxsize=512)
def pooled_estimate(spec: TrackSpec, settings: SlamSettings, k: int) -> LeaderEstimate:
    """Realisation ``k`` of the leader's SLAM on the track of ``spec`` (memoised; truth
    navigation)."""
    rng = np.random.default_rng([settings.seed, k])
    track = track_for(spec)
    world = episode_world(spec, scenario_path(spec), track, settings, rng)
    # the numpy filter: the compiled one agrees only to rounding (~1e-14 m), and the pooled
    # realisations feed the default env, whose rollouts stay bit for bit
    return episode_estimate(track, settings, spec.control_dt, rng, world, backend="numpy")


@functools.lru_cache(maxsize=64)
def pooled_realisation(spec: TrackSpec, settings: SlamSettings, k: int
                       ) -> tuple[LeaderTrack, LeaderEstimate]:
    """Realisation ``k`` of the estimate-navigated leader on the fixed path of ``spec``
    (memoised; seeded by ``(settings.seed, k)``): a pure function of (path, settings, k)."""
    rng = np.random.default_rng([settings.seed, k])
    track, estimate = navigated_realisation(spec, scenario_path(spec), settings, rng)
    return readonly_track(track), estimate
