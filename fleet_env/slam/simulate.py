"""Run the leader's EKF-SLAM over a whole simulated episode, SPEC §5.6 (small-scale leader) and §7.3 item 9.

The episode is given as the true trajectory of the tracked point (the laser, ``a`` ahead and ``b``
left of the rear-axle centre) sampled at the odometry rate, with the true inputs; this module
adds odometry noise, simulates the laser every ``scan_every`` steps and runs :class:`EKFSLAM`.

With ``backend="compiled"`` (the default) the whole filter loop is one numba call
(:func:`fleet_env.slam.compiled_run.run_episode`); the noise is drawn before it exactly as on the
numpy path (same generator calls in the same order), so both backends see the same noise and
agree to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fleet_env.slam.association import AssociationConfig, ObsStatus
from fleet_env.slam.consistency import nees
from fleet_env.slam import compiled as _core
from fleet_env.slam.ekf import EKFSLAM, Association, Backend
from fleet_env.slam.laser import LaserConfig, simulate_scans_flat
from fleet_env.slam.models import CarLikeModel, MotionModel
from fleet_env.slam.movers import MovingObjects
from fleet_env.slam.tentative import MoverRejection
from fleet_env.slam.prediction import preintegrate
from fleet_env.validation import check_count, check_covariance, check_positive

__all__ = ["SMALL_CAR", "OdometryNoise", "ScanTally", "SlamRun", "merge_scans", "run_simulated_slam",
           "simulate_trajectory"]

#: The small-scale car leader of SPEC §5.6: L_w = 0.6 m, a = 0.3 m, b = 0.1 m, H = 0.
SMALL_CAR = CarLikeModel(wheelbase=0.6, laser_forward=0.3, laser_left=0.1, encoder_offset=0.0)


@dataclass(frozen=True, kw_only=True)
class OdometryNoise:
    """Odometry noise of the leader, SPEC §5.6: ``σ_V = 0.02 m/s``, ``σ_α = 2°``.

    Parameters
    ----------
    sigma_speed : float
        Standard deviation of the measured speed input [m/s].
    sigma_steer : float
        Standard deviation of the second input [rad] (steering, or yaw rate [rad/s] for a unicycle).
    """

    sigma_speed: float = 0.02
    sigma_steer: float = math.radians(2.0)

    def __post_init__(self) -> None:
        check_positive("sigma_speed", self.sigma_speed, allow_zero=True)
        check_positive("sigma_steer", self.sigma_steer, allow_zero=True)

    @property
    def Q(self) -> np.ndarray:
        """Input covariance ``Q_u = diag(σ_V², σ_α²)``, SPEC §5.1."""
        return np.diag([self.sigma_speed**2, self.sigma_steer**2])


@dataclass(frozen=True)
class SlamRun:
    """Result of :func:`run_simulated_slam`; arrays indexed like ``true_poses`` (T + 1 samples).

    Attributes
    ----------
    poses : ndarray, shape (T + 1, 3)
        Estimated pose of the tracked point after each odometry step (after the update at scan steps).
    pose_covs : ndarray, shape (T + 1, 3, 3)
        Its covariance.
    nees : ndarray, shape (T + 1,)
        Pose NEES ``eᵀ P⁻¹ e`` (3 dof), SPEC §5.5.
    n_landmarks : ndarray of int, shape (T + 1,)
        Map size.
    landmarks : ndarray, shape (N, 2)
        Final landmark estimates [m].
    landmark_ids : ndarray of int, shape (N,)
        Filter ids of ``landmarks``.
    landmark_truth : ndarray of int, shape (N,)
        True id of the observation that created each landmark (−1: clutter).
    scan_steps : ndarray of int, shape (S,)
        Steps at which a scan was processed.
    nis : ndarray, shape (M,)
        NIS of every associated observation (2 dof).
    n_wrong_associations : int
        Associated observations whose true id differs from their landmark's (clutter included).
    measured_inputs : ndarray, shape (T, 2)
        The noisy odometry the filter was given (``true_inputs`` plus noise).
    n_mapped_movers : int
        Moving objects that were put into the map at least once (a landmark created from one
        of their returns, even if pruned later): wrongly mapped movers.
    n_rejected_tracks : int
        Tentative tracks the track-and-reject rule rejected as moving (0 without the rule).
    """

    poses: np.ndarray
    pose_covs: np.ndarray
    nees: np.ndarray
    n_landmarks: np.ndarray
    landmarks: np.ndarray
    landmark_ids: np.ndarray
    landmark_truth: np.ndarray
    scan_steps: np.ndarray
    nis: np.ndarray
    n_wrong_associations: int
    measured_inputs: np.ndarray
    n_mapped_movers: int = 0
    n_rejected_tracks: int = 0

    @property
    def n_duplicate_landmarks(self) -> int:
        """Landmarks beyond the first created for the same true landmark (clutter-born ones excluded)."""
        real = self.landmark_truth[self.landmark_truth >= 0]
        return int(real.size - np.unique(real).size)


def simulate_trajectory(motion: MotionModel, x0: np.ndarray, inputs: np.ndarray, dt: float) -> np.ndarray:
    """Integrate the process model (SPEC (3.46), noise-free) from ``x0`` (3,) over ``inputs`` (T, 2); returns (T + 1, 3)."""
    poses = np.empty((inputs.shape[0] + 1, 3))
    poses[0] = x0
    for k in range(inputs.shape[0]):  # reference trajectory only; not on the filter's hot path
        poses[k + 1] = motion.step(poses[k], inputs[k], dt)
    return poses


def run_simulated_slam(
    true_poses: np.ndarray,
    true_inputs: np.ndarray,
    dt: float,
    world: np.ndarray,
    laser: LaserConfig,
    noise: OdometryNoise,
    rng: np.random.Generator,
    *,
    association: Association = "known",
    motion: MotionModel = SMALL_CAR,
    scan_every: int = 4,
    initial_cov: np.ndarray | None = None,
    gates: AssociationConfig | None = None,
    backend: Backend = "compiled",
    movers: MovingObjects | None = None,
    mover_rejection: MoverRejection | None = None,
) -> SlamRun:
    """Run EKF-SLAM over one simulated episode, SPEC §5 with the constants of §5.6.

    Parameters
    ----------
    true_poses : ndarray, shape (T + 1, 3)
        True pose of the tracked point at times ``k dt``.
    true_inputs : ndarray, shape (T, 2)
        True inputs, ``true_inputs[k]`` held over ``[k dt, (k + 1) dt)``.
    dt : float
        Odometry period [s] (0.05 s at 20 Hz).
    world : ndarray, shape (N, 2)
        True landmarks [m].
    laser : LaserConfig
        Laser model (also gives the filter's ``R`` and sensor limits).
    noise : OdometryNoise
        Odometry noise added to ``true_inputs`` (also the filter's ``Q``).
    rng : numpy.random.Generator
        Source of all randomness (initial error, odometry noise, laser).
    association : {"known", "nearest"}
        Filter association mode. With ``"known"`` clutter (id −1) is not passed to the filter.
    motion : MotionModel
        Process model of the filter and of ``true_inputs`` (default :data:`SMALL_CAR`).
    scan_every : int
        Odometry steps per laser scan (4: 5 Hz laser over 20 Hz odometry); scans at steps
        ``scan_every, 2 scan_every, …``.
    initial_cov : ndarray, shape (3, 3), optional
        Positive-definite prior of the pose; the initial estimate is drawn from
        ``N(true_poses[0], initial_cov)``. Default ``diag(0.01², 0.01², (0.5°)²)``.
    gates : AssociationConfig, optional
        Gates for ``"nearest"``.
    backend : {"compiled", "numpy"}
        ``"compiled"``: one numba loop over the episode (for :class:`CarLikeModel` and
        :class:`UnicycleModel`; other models, and ``mover_rejection``, run :class:`EKFSLAM`
        scan by scan with its compiled core); ``"numpy"``: the :class:`EKFSLAM` numpy
        reference, step by step. Same random draws; results equal to rounding.
    movers : MovingObjects, optional
        Moving objects the laser also sees (true ids ``N, N + 1, …`` after the N landmarks of
        ``world``), at their positions at each scan time ``k dt``. With none (or zero movers)
        the random draws are those of a static world.
    mover_rejection : MoverRejection, optional
        The filter's track-and-reject rule (:mod:`fleet_env.slam.tentative`; ``"nearest"`` only).

    Returns
    -------
    SlamRun
    """
    true_poses, true_inputs, P0 = _checked_episode(true_poses, true_inputs, dt, scan_every,
                                                   initial_cov)
    if backend not in ("compiled", "numpy"):
        raise ValueError(f"backend must be one of ('compiled', 'numpy'), got {backend!r}")
    T = true_inputs.shape[0]
    x0 = true_poses[0] + np.linalg.cholesky(P0) @ rng.standard_normal(3)
    u_meas = true_inputs + rng.standard_normal((T, 2)) * np.sqrt(np.diag(noise.Q))
    scan_steps = np.arange(scan_every, T + 1, scan_every)
    world = np.asarray(world, dtype=np.float64).reshape(-1, 2)
    z_all, id_all, offsets = simulate_scans_flat(true_poses[scan_steps], world, laser, rng)
    if movers is not None and movers.count:
        # the movers' returns are drawn after the static world's, which keep their draws
        moving = simulate_scans_flat(true_poses[scan_steps], movers.positions(scan_steps * float(dt)),
                                     replace(laser, clutter_rate=0.0), rng)
        z_all, id_all, offsets = merge_scans((z_all, id_all, offsets), moving, world.shape[0])

    slam = EKFSLAM(
        motion=motion, x0=x0, P0=P0, Q=noise.Q, R=laser.R, association=association,
        sensor=laser.limits, gates=gates, backend=backend, mover_rejection=mover_rejection,
    )
    if backend == "compiled" and _core.model_params(motion) is not None and mover_rejection is None:
        poses, covs, n_lm, landmarks, landmark_ids, tally = _filter_episode_compiled(
            slam, motion, u_meas, dt, noise, (z_all, id_all, offsets), scan_every, association)
    else:
        scans = list(zip(np.split(z_all, offsets[1:-1]), np.split(id_all, offsets[1:-1])))
        poses, covs, n_lm, tally = _filter_episode(slam, motion, u_meas, dt, noise, scan_steps, scans,
                                                   scan_every, association)
        landmarks, landmark_ids = slam.landmarks, slam.landmark_ids
    return SlamRun(
        poses=poses,
        pose_covs=covs,
        nees=nees(true_poses, poses, covs),
        n_landmarks=n_lm,
        landmarks=landmarks,
        landmark_ids=landmark_ids,
        landmark_truth=np.array([tally.truth_of[i] for i in landmark_ids.tolist()], dtype=np.int64),
        scan_steps=scan_steps,
        nis=np.concatenate(tally.nis) if tally.nis else np.zeros(0),
        n_wrong_associations=int(tally.n_wrong),
        measured_inputs=u_meas,
        n_mapped_movers=tally.mapped_movers(world.shape[0]),
        n_rejected_tracks=0 if slam.tentative is None else slam.tentative.n_rejected,
    )


def _filter_episode(slam: EKFSLAM, motion: MotionModel, u_meas: np.ndarray, dt: float,
                    noise: OdometryNoise, scan_steps: np.ndarray, scans: list, scan_every: int,
                    association: Association
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, "ScanTally"]:
    """Predict over the measured odometry ``u_meas`` (T, 2) (preintegrated between scans,
    SPEC §5.2) and update at every scan (SPEC §5.3-5.4): the pose estimates (T + 1, 3), their
    covariances (T + 1, 3, 3), the map size (T + 1,) at every step, and the scans' tally."""
    T = u_meas.shape[0]
    poses = np.empty((T + 1, 3))
    covs = np.empty((T + 1, 3, 3))
    n_lm = np.zeros(T + 1, dtype=np.int64)
    poses[0], covs[0] = slam.pose, slam.pose_cov
    S = scan_steps.size
    motion.check_input(u_meas)
    blocks = preintegrate(
        motion, u_meas[: S * scan_every].reshape(S, scan_every, 2), np.full((S, scan_every), float(dt)), noise.Q
    )
    tally = ScanTally()
    for s, (k, (z, ids)) in enumerate(zip(scan_steps.tolist(), scans)):
        poses[k - scan_every + 1 : k + 1], covs[k - scan_every + 1 : k + 1] = slam.predict_increment(blocks[s])
        n_lm[k - scan_every + 1 : k + 1] = slam.n_landmarks
        tally.add(slam, z, ids, association)
        poses[k], covs[k], n_lm[k] = slam.pose, slam.pose_cov, slam.n_landmarks
    start = S * scan_every
    if start < T:
        poses[start + 1 :], covs[start + 1 :] = slam.predict_many(u_meas[start:], dt)
        n_lm[start + 1 :] = slam.n_landmarks
    return poses, covs, n_lm, tally


def _filter_episode_compiled(slam: EKFSLAM, motion: MotionModel, u_meas: np.ndarray, dt: float,
                             noise: OdometryNoise, scans: tuple[np.ndarray, np.ndarray, np.ndarray],
                             scan_every: int, association: Association
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, "ScanTally"]:
    """:func:`_filter_episode` as one compiled loop (:func:`~fleet_env.slam.compiled_run.run_episode`)
    with ``slam``'s settings and start, over the stacked scans ``(z, ids, offsets)`` of
    :func:`~fleet_env.slam.laser.simulate_scans_flat`; also returns the final map (N, 2) and its ids (N,)."""
    from fleet_env.slam.compiled_run import BAD_PREDICTION, run_episode

    z_all, true_ids, offsets = scans
    S = offsets.size - 1
    motion.check_input(u_meas)
    blocks = preintegrate(
        motion, u_meas[: S * scan_every].reshape(S, scan_every, 2), np.full((S, scan_every), float(dt)), noise.Q
    )
    known = association == "known"
    if known:  # with known association clutter (id -1) is not passed to the filter
        real = true_ids >= 0
        offsets = np.concatenate([[0], np.cumsum(real)])[offsets]
        z_all, true_ids = z_all[real], true_ids[real]
    filter_ids = true_ids if known else np.zeros(true_ids.size, dtype=np.int64)
    capacity = max(1, min(int(offsets[-1]), 64))
    code, where, poses, covs, n_lm, status, landmark_id, nis, n_nis, x, lm, meta = run_episode(
        slam._model, slam.pose, slam.pose_cov, slam.Q, slam.R, slam._sensor, slam._gates, known,
        np.ascontiguousarray(blocks.poses), np.ascontiguousarray(blocks.covs),
        np.ascontiguousarray(u_meas[S * scan_every:]), float(dt), np.ascontiguousarray(z_all, dtype=np.float64),
        filter_ids.astype(np.int64), offsets, capacity)
    if code == BAD_PREDICTION:
        raise ValueError(f"predict: the odometry of step {where} makes the pose or its covariance non-finite")
    if code != _core.OK:
        raise ValueError(f"update: scan {where} makes the state, covariance or a new landmark non-finite")
    tally = ScanTally()
    new = status == ObsStatus.NEW
    tally.truth_of.update(zip(landmark_id[new].tolist(), true_ids[new].tolist()))
    used = status == ObsStatus.ASSOCIATED
    truth = np.array([tally.truth_of[i] for i in landmark_id[used].tolist()], dtype=np.int64)
    tally.n_wrong = int(np.count_nonzero(truth != true_ids[used]))
    tally.nis.append(nis[:n_nis])
    N = (int(meta[0]) - 3) // 2
    return poses, covs, n_lm, x[3: 3 + 2 * N].reshape(N, 2).copy(), lm[_core.IDS, :N].copy(), tally


def merge_scans(first: tuple[np.ndarray, np.ndarray, np.ndarray],
                second: tuple[np.ndarray, np.ndarray, np.ndarray], id_shift: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stacked scans ``(z, ids, offsets)`` of :func:`~fleet_env.slam.laser.simulate_scans_flat`
    over the same S poses, merged scan by scan: ``first``'s rows, then ``second``'s with their
    ids (those >= 0) shifted by ``id_shift``."""
    (z1, i1, o1), (z2, i2, o2) = first, second
    offsets = o1 + o2
    n1, n2 = np.diff(o1), np.diff(o2)
    scan1, scan2 = np.repeat(np.arange(n1.size), n1), np.repeat(np.arange(n2.size), n2)
    rows1 = offsets[scan1] + np.arange(z1.shape[0]) - o1[scan1]
    rows2 = offsets[scan2] + n1[scan2] + np.arange(z2.shape[0]) - o2[scan2]
    z = np.empty((int(offsets[-1]), 2))
    ids = np.empty(int(offsets[-1]), dtype=np.int64)
    z[rows1], ids[rows1] = z1, i1
    z[rows2], ids[rows2] = z2, np.where(i2 >= 0, i2 + id_shift, i2)
    return z, ids, offsets


def _checked_episode(true_poses: np.ndarray, true_inputs: np.ndarray, dt: float, scan_every: int,
                     initial_cov: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arguments of :func:`run_simulated_slam` checked: poses (T + 1, 3), inputs (T, 2)
    and the pose prior ``P0`` (3, 3)."""
    true_poses = np.asarray(true_poses, dtype=np.float64)
    true_inputs = np.asarray(true_inputs, dtype=np.float64)
    T = true_inputs.shape[0]
    if true_inputs.ndim != 2 or true_inputs.shape[1] != 2:
        raise ValueError(f"true_inputs must have shape (T, 2), got {true_inputs.shape}")
    if true_poses.shape != (T + 1, 3):
        raise ValueError(f"true_poses must have shape (T + 1, 3) = {(T + 1, 3)}, got {true_poses.shape}")
    check_positive("dt", dt)
    check_count("scan_every", scan_every, 1)
    P0 = check_covariance(
        "initial_cov", np.diag([0.01**2, 0.01**2, math.radians(0.5) ** 2]) if initial_cov is None else initial_cov, 3,
        definite=True,
    )
    return true_poses, true_inputs, P0


@dataclass
class ScanTally:
    """What the scans of a simulated run tell about association: the true landmark behind each
    map landmark, the NIS of every associated observation, and the wrong associations."""

    truth_of: dict[int, int] = field(default_factory=dict)
    nis: list[np.ndarray] = field(default_factory=list)
    n_wrong: int = 0

    def add(self, slam: EKFSLAM, z: np.ndarray, ids: np.ndarray, association: Association) -> None:
        """Update ``slam`` with one scan ``z`` whose true landmark ids are ``ids`` (-1:
        clutter, which known association does not pass to the filter) and tally it."""
        if association == "known":
            real = ids >= 0
            info = slam.update(z[real], ids[real])
            ids = ids[real]
        else:
            info = slam.update(z)
        new = info.status == ObsStatus.NEW
        self.truth_of.update(zip(info.landmark_id[new].tolist(), ids[new].tolist()))
        used = info.status == ObsStatus.ASSOCIATED
        self.n_wrong += sum(self.truth_of[lid] != tid
                            for lid, tid in zip(info.landmark_id[used].tolist(), ids[used].tolist()))
        self.nis.append(info.nis)

    def mapped_movers(self, n_landmarks: int) -> int:
        """Distinct moving objects (true ids >= ``n_landmarks``, the static world's size) that
        created a landmark."""
        return len({t for t in self.truth_of.values() if t >= n_landmarks})
