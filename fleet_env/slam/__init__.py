"""Standalone EKF-SLAM for the leader, SPEC §5 (thesis §3.3, (3.17)–(3.47), corrected).

Estimation layer: imports numpy, scipy, numba and the bottom of :mod:`fleet_env` (validation,
geometry; :mod:`fleet_env.datasets` to find the Victoria Park files) only, never the simulator or
the env adapters.

Quick start::

    import numpy as np
    from fleet_env.slam import EKFSLAM, UnicycleModel

    slam = EKFSLAM(motion=UnicycleModel(), x0=np.zeros(3), P0=np.zeros((3, 3)),
                   Q=np.diag([0.02**2, 0.01**2]), R=np.diag([0.05**2, np.radians(1) ** 2]),
                   association="nearest")
    slam.predict(u=(0.5, 0.1), dt=0.05)          # (v [m/s], ω [rad/s]) for UnicycleModel
    info = slam.update(np.array([[2.0, 0.3]]))   # (range [m], bearing [rad]); ids=... for "known"
    slam.pose, slam.pose_cov, slam.landmarks, slam.landmark_ids, info.nis

Conventions: bearings are relative to the heading, 0 straight ahead, positive counter-clockwise,
wrapped to (−π, π] by :func:`fleet_env.geometry.wrap_angle` (``bearing_offset`` β0 = 0 of SPEC §5.2). ``Q`` is the covariance of one
odometry input sample, ``R`` of one (range, bearing) observation.

Public API
----------
``EKFSLAM(*, motion, x0, P0, Q, R, association="known" | "nearest", bearing_offset=0.0,
sensor=SensorLimits(), gates=AssociationConfig(), model_noise=None, invalid="drop",
backend="compiled" | "numpy")``
    ``.predict(u, dt)``, ``.predict_many(u (n, 2), dt) -> (poses, covs)``,
    ``.predict_increment(OdometryIncrement)``, ``.update(z (k, 2), ids=None) -> UpdateInfo``;
    ``.pose``, ``.pose_cov``, ``.landmarks``, ``.landmark_ids``, ``.landmark_covs``, ``.last_update``.
``UnicycleModel()``, ``CarLikeModel(*, wheelbase, laser_forward=0, laser_left=0, encoder_offset=0)``
    Motion models, input ``(v, ω)`` and ``(v_e, α)``; ``SMALL_CAR`` is the SPEC §5.6 leader.
``run_simulated_slam(true_poses (T+1, 3), true_inputs (T, 2), dt, world (N, 2), laser, noise, rng,
*, association, motion=SMALL_CAR, scan_every=4, initial_cov=None, gates=None,
backend="compiled") -> SlamRun``
    A whole simulated episode; ``slam_metrics(runs, true_poses, worlds)`` gives SPEC §7.3 item 9.
``LaserConfig``, ``simulate_scans``, ``WorldConfig``, ``random_world``, ``OdometryNoise``
    Simulation of the sensor, the landmark world and the odometry noise.
``fleet_env.slam.victoria_park``
    ``load_victoria_park()``, ``run_victoria_park(data, config)``, ``score_against_gps(run, data)``,
    ``estimated_trajectory() -> (times, poses)`` (a real path to reuse, scaled, as a leader path).

Backends: ``backend="compiled"`` (the default) runs the filter in the numba core
:mod:`.compiled` (here: ``predict`` 50-90x faster, ``update`` 8-11x at 15 landmarks and
about 2x at 200, a whole simulated episode ~10x, Victoria Park ~2x: ``python -m
benchmarks.slam_speed``, ``benchmarks/results/slam_speed.md``); ``backend="numpy"`` is the
vectorised numpy reference the tests compare it with. Both take the same input checks and give
the same associations and numbers to rounding (about 1e-14 m over a whole episode), not bit for
bit. The core is compiled on first use only (numba ``cache=True``: once per machine, 38-45 s
on an empty cache on the loaded 2-core machine of the benchmark); the default env's pooled leader
realisations run the numpy filter, so the env's results and cold start do not change. The core's
functions take plain arrays and can be called from other njit code (signatures in
:mod:`.compiled`; :func:`.compiled_run.run_episode` is the whole-episode loop).

Modules: :mod:`.models` (process/observation models and Jacobians), :mod:`.prediction`
(closed-form many-step prediction), :mod:`.ekf` (the filter), :mod:`.compiled` and
:mod:`.compiled_run` (the numba core and its episode loop), :mod:`.association`,
:mod:`.consistency` (NEES/NIS bands, metrics), :mod:`.laser` and :mod:`.world` (simulation),
:mod:`.movers` (moving objects) and :mod:`.tentative` (the track-and-reject rule that keeps them
out of the map, ``EKFSLAM(mover_rejection=MoverRejection())``),
:mod:`.simulate` (a whole simulated episode), :mod:`.victoria_park` (real data; imported on demand).
"""

from fleet_env.slam.association import AssociationConfig, ObsStatus
from fleet_env.slam.consistency import SlamMetrics, average_nees_band, mean_nis_band, nees, slam_metrics
from fleet_env.slam.ekf import EKFSLAM, UpdateInfo
from fleet_env.slam.laser import LaserConfig, simulate_scan, simulate_scans
from fleet_env.slam.models import CarLikeModel, MotionModel, SensorLimits, UnicycleModel
from fleet_env.slam.simulate import SMALL_CAR, OdometryNoise, SlamRun, run_simulated_slam, simulate_trajectory
from fleet_env.slam.world import WorldConfig, random_world
from fleet_env.slam.movers import MovingObjects, random_movers
from fleet_env.slam.tentative import MoverRejection

__all__ = [
    "EKFSLAM",
    "SMALL_CAR",
    "AssociationConfig",
    "CarLikeModel",
    "LaserConfig",
    "MotionModel",
    "MoverRejection",
    "MovingObjects",
    "ObsStatus",
    "OdometryNoise",
    "SensorLimits",
    "SlamMetrics",
    "SlamRun",
    "UnicycleModel",
    "UpdateInfo",
    "WorldConfig",
    "average_nees_band",
    "mean_nis_band",
    "nees",
    "random_movers",
    "random_world",
    "run_simulated_slam",
    "simulate_scan",
    "simulate_scans",
    "simulate_trajectory",
    "slam_metrics",
]
