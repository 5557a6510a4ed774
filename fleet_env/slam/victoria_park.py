"""Victoria Park data set: loader, EKF-SLAM run and GPS scoring, SPEC §5.1 and §5.6 (constants).

The ACFR truck logs encoder speed ``v_e`` (rear-left wheel) and steering ``α`` at 40 Hz; tree
trunks detected in the laser scans (``derived/VictoriaParkSinSincronizar.mat``, ACFR's
``detectTreesI16``) are the landmarks. GPS is used only to score the estimate (and, optionally,
to pick the initial heading from the first metres of travel; see :class:`VictoriaParkConfig`).
The tracked point of the filter is the laser, which is also where the GPS antenna sits.

Conventions: the data set's bearings run 0…π with π/2 straight ahead; :func:`load_victoria_park`
converts them to ours (``β − π/2``: 0 ahead, positive to the left), so the filter runs with
``bearing_offset = 0`` (SPEC §5.2 with β0 = π/2 applied in the loader).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fleet_env.datasets import dataset_dir
from fleet_env.slam.association import AssociationConfig
from fleet_env.slam.consistency import best_rotation, rigid_align_rms
from fleet_env.slam.ekf import EKFSLAM, Backend
from fleet_env.slam.models import CarLikeModel, SensorLimits
from fleet_env.slam.prediction import apply_increment, preintegrate
from fleet_env.validation import check_instance, check_number, check_positive

__all__ = [
    "VP_CAR",
    "GpsScore",
    "VictoriaParkConfig",
    "VictoriaParkData",
    "VictoriaParkRun",
    "estimated_trajectory",
    "gps_spikes",
    "initial_heading_from_gps",
    "load_victoria_park",
    "run_victoria_park",
    "score_against_gps",
]

#: ACFR truck (``info.txt``, ``car.bmp``): L = 2.83 m, H = 0.76 m, laser a = L + 0.95 = 3.78 m ahead
#: of the rear axle and b = 0.50 m left (SPEC §5.6).
VP_CAR = CarLikeModel(wheelbase=2.83, laser_forward=2.83 + 0.95, laser_left=0.50, encoder_offset=0.76)


@dataclass(frozen=True)
class VictoriaParkData:
    """The Victoria Park run, times in seconds on the data set's clock.

    Attributes
    ----------
    odo_time : ndarray, shape (n,)
        Odometry sample times [s] (40 Hz).
    odometry : ndarray, shape (n, 2)
        ``(v_e [m/s], α [rad])``: rear-left encoder speed and steering.
    scan_time : ndarray, shape (S,)
        Laser scan times [s].
    scans : list of ndarray, each (k, 3)
        Per scan: range [m], bearing [rad] in our convention (0 ahead, + left), trunk diameter [m].
    gps_time : ndarray, shape (G,)
        GPS fix times [s].
    gps : ndarray, shape (G, 2)
        GPS fixes (east, north) [m] in the data set's local frame.
    """

    odo_time: np.ndarray
    odometry: np.ndarray
    scan_time: np.ndarray
    scans: list[np.ndarray]
    gps_time: np.ndarray
    gps: np.ndarray


def load_victoria_park(path: str | Path | None = None, *, download: bool = False
                       ) -> VictoriaParkData:
    """Load odometry, tree detections and GPS of the Victoria Park run.

    Parameters
    ----------
    path : str or Path, optional
        Folder of the data set; default ``fleet_env.datasets.dataset_dir("victoria_park")``.
    download : bool
        Without ``path``: fetch the data set into the user cache when it is found nowhere.

    Raises
    ------
    FileNotFoundError
        If the folder or one of its files is missing
        (:class:`fleet_env.datasets.DatasetNotFoundError` without ``path``).
    """
    import scipy.io

    folder = Path(path) if path is not None else dataset_dir("victoria_park", download=download)
    files = {
        "dr": folder / "aa3_dr.mat",
        "gps": folder / "aa3_gpsx.mat",
        "det": folder / "derived" / "VictoriaParkSinSincronizar.mat",
    }
    for f in files.values():
        if not f.is_file():
            raise FileNotFoundError(f"Victoria Park file missing: {f}")
    dr = scipy.io.loadmat(files["dr"])
    gps = scipy.io.loadmat(files["gps"])
    det = scipy.io.loadmat(files["det"])
    scans = []
    for cell in det["zt"].ravel():
        z = np.asarray(cell, dtype=np.float64).reshape(3, -1).T.copy()
        # SPEC §5.2, β0 = π/2: the scanner's 0…π bearing has π/2 straight ahead.
        z[:, 1] -= math.pi / 2
        scans.append(z)
    return VictoriaParkData(
        odo_time=dr["time"].ravel().astype(np.float64) / 1000.0,
        odometry=np.column_stack([dr["speed"].ravel(), dr["steering"].ravel()]).astype(np.float64),
        scan_time=det["TLsr"].ravel().astype(np.float64),
        scans=scans,
        gps_time=gps["timeGps"].ravel().astype(np.float64) / 1000.0,
        gps=np.column_stack([gps["Lo_m"].ravel(), gps["La_m"].ravel()]).astype(np.float64),
    )


@dataclass(frozen=True, kw_only=True)
class VictoriaParkConfig:
    """Filter settings for Victoria Park; see ``benchmarks/results/victoria_park.md`` for why.

    Parameters
    ----------
    sigma_speed : float
        Std of the encoder speed [m/s].
    sigma_steer : float
        Std of the steering angle [rad].
    sigma_range : float
        Std of a trunk range [m].
    sigma_bearing : float
        Std of a trunk bearing [rad].
    max_range : float
        Detections farther than this are not used [m].
    min_range : float
        Detections closer than this are not used [m].
    min_diameter : float
        Detections of trunks thinner than this are not used [m].
    gates : AssociationConfig
        χ² gates and tentative-landmark rule.
    model_noise : tuple of float
        Std per √s of additive (forward [m], left [m], heading [rad]) model error (SPEC §5.1 ``Q_f``).
    initial_heading : float or None
        Heading [rad] of the start pose (at the first GPS fix); ``None`` computes it with
        :func:`initial_heading_from_gps` over the first ``heading_distance`` metres.
    heading_distance : float
        See ``initial_heading`` [m].
    """

    sigma_speed: float = 0.5
    sigma_steer: float = math.radians(2.0)
    sigma_range: float = 0.5
    sigma_bearing: float = math.radians(2.0)
    max_range: float = math.inf
    min_range: float = 1.0
    min_diameter: float = 0.0
    gates: AssociationConfig = AssociationConfig()
    model_noise: tuple[float, float, float] = (0.05, 0.05, math.radians(0.2))
    initial_heading: float | None = None
    heading_distance: float = 30.0

    def __post_init__(self) -> None:
        for name in ("sigma_speed", "sigma_steer", "sigma_range", "sigma_bearing", "heading_distance"):
            check_positive(name, getattr(self, name))
        check_positive("max_range", self.max_range, allow_inf=True)
        check_positive("min_range", self.min_range, allow_zero=True)
        check_positive("min_diameter", self.min_diameter, allow_zero=True)
        if len(self.model_noise) != 3:
            raise ValueError("model_noise must have 3 entries (forward, left, heading)")
        for v in self.model_noise:
            check_positive("model_noise", v, allow_zero=True)
        if self.initial_heading is not None:
            check_number("initial_heading", self.initial_heading)
        check_instance("gates", self.gates, AssociationConfig)


@dataclass(frozen=True)
class VictoriaParkRun:
    """Estimate of one Victoria Park run.

    Attributes
    ----------
    times : ndarray, shape (n,)
        Times [s] of the estimate (odometry samples and scan times).
    poses : ndarray, shape (n, 3)
        Estimated laser-point pose ``[x [m], y [m], φ [rad]]`` in the GPS frame.
    landmarks : ndarray, shape (N, 2)
        Final tree estimates [m] (empty for dead reckoning).
    landmark_hits : ndarray of int, shape (N,)
        Scans in which each tree was observed.
    n_scans : int
        Scans processed with at least one usable detection.
    n_associated, n_new, n_rejected : int
        Detection counts over the run.
    wall_time : float
        Seconds spent in the filter loop.
    """

    times: np.ndarray
    poses: np.ndarray
    landmarks: np.ndarray
    landmark_hits: np.ndarray
    n_scans: int
    n_associated: int
    n_new: int
    n_rejected: int
    wall_time: float


def initial_heading_from_gps(data: VictoriaParkData, distance: float = 30.0) -> float:
    """Heading [rad] that best aligns the dead-reckoned start of the run with GPS.

    Dead reckoning from the first fix with heading 0 is rotated about that fix onto the GPS fixes
    (spikes removed) of the first ``distance`` metres of travel (closed-form 2-D Procrustes).
    Only this short stretch of GPS is used, once, to orient the map in the GPS frame; a heading
    error δ otherwise shows up as an error of about δ·(distance from the start) everywhere.
    """
    dr = run_victoria_park(data, VictoriaParkConfig(initial_heading=0.0), use_laser=False)
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dr.poses[:, :2], axis=0).T))])
    t, gps = data.gps_time, data.gps
    use = (t >= dr.times[0]) & (np.interp(t, dr.times, travelled) <= distance) & ~gps_spikes(t, gps)
    a = np.column_stack([np.interp(t[use], dr.times, dr.poses[:, i]) for i in range(2)]) - gps[0]
    return best_rotation(a, gps[use] - gps[0])


def _timeline(data: VictoriaParkData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Merge odometry and scan times: per prediction step ``(u, dt)``, the step times, and the step index of each scan."""
    t0 = data.odo_time[0]
    scan_t = np.maximum(data.scan_time, t0)  # the few scans before the first odometry sample: at t0
    grid = np.unique(np.concatenate([data.odo_time, scan_t]))
    # zero-order hold: u of the latest odometry sample at or before the start of each step
    held = np.searchsorted(data.odo_time, grid[:-1], side="right") - 1
    u = data.odometry[held]
    dt = np.diff(grid)
    scan_step = np.searchsorted(grid, scan_t)  # estimate index (0 = t0) at which each scan arrives
    return u, dt, grid, scan_step


def _blocks(u: np.ndarray, dt: np.ndarray, bounds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pack the steps between consecutive ``bounds`` into (B, L) blocks padded with T = 0 steps."""
    lengths = np.diff(bounds)
    L = max(int(lengths.max()), 1)
    B = lengths.size
    col = np.arange(L)
    src = bounds[:-1, None] + col
    mask = col < lengths[:, None]
    u_b = np.zeros((B, L, 2))
    dt_b = np.zeros((B, L))
    u_b[mask] = u[src[mask]]
    dt_b[mask] = dt[src[mask]]
    return u_b, dt_b


def run_victoria_park(
    data: VictoriaParkData, config: VictoriaParkConfig | None = None, *, use_laser: bool = True,
    backend: Backend = "compiled",
) -> VictoriaParkRun:
    """Run EKF-SLAM (or, with ``use_laser=False``, dead reckoning) over the whole Victoria Park run.

    Odometry is pre-integrated between scans (:func:`fleet_env.slam.prediction.preintegrate`) and
    each scan is one stacked update with nearest-neighbour association (SPEC §5.4–5.5).

    Parameters
    ----------
    data : VictoriaParkData
        From :func:`load_victoria_park`.
    config : VictoriaParkConfig, optional
        Filter settings (defaults as documented there).
    use_laser : bool
        False: predict only (dead reckoning with the same model).
    backend : {"compiled", "numpy"}
        Filter backend of :class:`~fleet_env.slam.ekf.EKFSLAM` (same associations and RMS).
    """
    config = config if config is not None else VictoriaParkConfig()
    u, dt, grid, scan_step = _timeline(data)
    n = grid.size
    Q = np.diag([config.sigma_speed**2, config.sigma_steer**2])
    Q_f = np.diag(np.square(config.model_noise)) if any(config.model_noise) else None
    heading = config.initial_heading if config.initial_heading is not None else initial_heading_from_gps(data, config.heading_distance)
    x0 = np.array([data.gps[0, 0], data.gps[0, 1], heading])
    bounds = np.concatenate([[0], scan_step, [n - 1]])
    started = time.perf_counter()
    u_b, dt_b = _blocks(u, dt, bounds)
    VP_CAR.check_input(u_b)
    inc = preintegrate(VP_CAR, u_b, dt_b, Q, Q_f)
    lengths = np.diff(bounds)
    poses = np.empty((n, 3))
    poses[0] = x0
    slam = EKFSLAM(
        motion=VP_CAR, x0=x0, P0=np.zeros((3, 3)), Q=Q, R=np.diag([config.sigma_range**2, config.sigma_bearing**2]),
        association="nearest", model_noise=Q_f, capacity=512,
        sensor=SensorLimits(max_range=config.max_range, min_range=config.min_range, half_fov=math.pi / 2),
        gates=config.gates, backend=backend,
    )
    counts = np.zeros(3, dtype=np.int64)
    n_scans = 0
    x_v, P_vv = x0, np.zeros((3, 3))
    for b in range(lengths.size):  # one pre-integrated block, then one scan
        L = int(lengths[b])
        if L:
            if use_laser:
                block_poses, _ = slam.predict_increment(inc[b, :L])
            else:
                block_poses, _, _ = apply_increment(x_v, P_vv, inc[b, :L])
                x_v = block_poses[-1]
            poses[bounds[b] + 1 : bounds[b + 1] + 1] = block_poses
        if b == lengths.size - 1 or not use_laser:
            continue
        z = data.scans[b]
        keep = z[:, 2] >= config.min_diameter
        if not np.any(keep):
            continue
        info = slam.update(z[keep, :2])
        n_scans += 1
        counts += (info.n_associated, info.n_new, info.n_rejected)
        poses[bounds[b + 1]] = slam.pose
    wall = time.perf_counter() - started
    return VictoriaParkRun(
        times=grid,
        poses=poses,
        landmarks=slam.landmarks if use_laser else np.zeros((0, 2)),
        landmark_hits=slam.landmark_hits if use_laser else np.zeros(0, dtype=np.int64),
        n_scans=n_scans,
        n_associated=int(counts[0]),
        n_new=int(counts[1]),
        n_rejected=int(counts[2]),
        wall_time=wall,
    )


@dataclass(frozen=True)
class GpsScore:
    """Position error of an estimate against GPS at the GPS times.

    Attributes
    ----------
    times : ndarray, shape (M,)
        GPS times compared [s] (spikes removed, inside the estimate's time span).
    estimate : ndarray, shape (M, 2)
        Estimate interpolated at ``times`` [m].
    gps : ndarray, shape (M, 2)
        The GPS fixes compared [m].
    n_spikes : int
        Fixes rejected by the spike rule (:func:`gps_spikes`).
    """

    times: np.ndarray
    estimate: np.ndarray
    gps: np.ndarray
    n_spikes: int

    @property
    def errors(self) -> np.ndarray:
        """Distance [m] between estimate and fix, shape (M,)."""
        return np.hypot(*(self.estimate - self.gps).T)

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.errors**2)))

    @property
    def max(self) -> float:
        return float(self.errors.max())

    def rms_between(self, start: float = -math.inf, stop: float = math.inf) -> float:
        """RMS [m] over the fixes with ``start < t <= stop``."""
        e = self.errors[(self.times > start) & (self.times <= stop)]
        return float(np.sqrt(np.mean(e**2)))

    @property
    def aligned_rms(self) -> float:
        """RMS [m] after the best rigid motion (rotation + translation) of the estimate onto GPS."""
        return rigid_align_rms(self.estimate, self.gps)


def gps_spikes(times: np.ndarray, gps: np.ndarray, *, max_speed: float = 7.0, margin: float = 1.0) -> np.ndarray:
    """Mask of GPS spikes: fixes farther than ``max_speed·Δt + margin`` [m] from both neighbours.

    The truck never exceeds 6.63 m/s (encoder), so a fix that jumps away from its predecessor and
    back to its successor faster than ``max_speed`` [m/s], beyond ``margin`` [m] of GPS noise, is
    a spike. A fix next to a GPS gap is judged with the gap's Δt, so slow drift during outages is
    kept (it counts against the estimate).
    """
    step = np.hypot(*np.diff(gps, axis=0).T)
    bound = max_speed * np.diff(times) + margin
    jump = step > bound
    spike = np.zeros(times.size, dtype=bool)
    spike[1:-1] = jump[:-1] & jump[1:]
    return spike


def score_against_gps(
    run: VictoriaParkRun, data: VictoriaParkData, *, reject_spikes: bool = True
) -> GpsScore:
    """Compare the laser-point estimate with GPS (the antenna is at the laser, ``car.bmp``).

    The estimate (at every odometry sample) is linearly interpolated at the GPS times; GPS gaps
    simply contribute no comparisons. With ``reject_spikes``, fixes flagged by :func:`gps_spikes`
    are left out. The comparison is in the GPS frame, without any alignment.
    """
    inside = (data.gps_time >= run.times[0]) & (data.gps_time <= run.times[-1])
    spikes = gps_spikes(data.gps_time, data.gps) if reject_spikes else np.zeros(data.gps_time.size, dtype=bool)
    use = inside & ~spikes
    t = data.gps_time[use]
    est = np.column_stack([np.interp(t, run.times, run.poses[:, i]) for i in range(2)])
    return GpsScore(times=t, estimate=est, gps=data.gps[use], n_spikes=int(np.count_nonzero(inside & spikes)))


def estimated_trajectory(
    data: VictoriaParkData | None = None, config: VictoriaParkConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The EKF-SLAM estimate of the Victoria Park run as a path (e.g. a leader path, once scaled).

    Returns
    -------
    times : ndarray, shape (n,)
        [s] from the start of the run.
    poses : ndarray, shape (n, 3)
        Laser-point pose ``[x [m], y [m], φ [rad]]`` in the GPS frame.
    """
    run = run_victoria_park(data if data is not None else load_victoria_park(), config)
    return run.times - run.times[0], run.poses
