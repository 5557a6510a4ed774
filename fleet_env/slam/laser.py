"""Simulated range–bearing laser that detects point landmarks, SPEC §5.2 and §5.6 (constants).

Readings follow the simulation convention of SPEC §5.2 (β0 = 0): bearing 0 straight ahead,
positive counter-clockwise, wrapped to (−π, π].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleet_env.validation import check_positive, check_probability
from fleet_env.geometry import wrap_angle
from fleet_env.slam.models import SensorLimits, observe

__all__ = ["LaserConfig", "simulate_scan", "simulate_scans", "simulate_scans_flat"]


@dataclass(frozen=True, kw_only=True)
class LaserConfig:
    """Laser model; the defaults are the small-scale leader's of SPEC §5.6.

    Parameters
    ----------
    max_range : float
        Largest reported range [m] (4 m).
    min_range : float
        Smallest reported range [m].
    half_fov : float
        Half the field of view [rad] (π/2, i.e. ±90°).
    sigma_range : float
        Range noise standard deviation ``σ_ρ`` [m] (0.05 m).
    sigma_bearing : float
        Bearing noise standard deviation ``σ_β`` [rad] (1°).
    detection_prob : float
        Probability that a landmark inside the limits is reported.
    clutter_rate : float
        Mean number of false detections per scan (Poisson), uniform in range and bearing over
        the field of view; their id is −1.
    """

    max_range: float = 4.0
    min_range: float = 0.0
    half_fov: float = math.pi / 2
    sigma_range: float = 0.05
    sigma_bearing: float = math.radians(1.0)
    detection_prob: float = 1.0
    clutter_rate: float = 0.0

    def __post_init__(self) -> None:
        self.limits  # validates max_range, min_range, half_fov
        check_positive("sigma_range", self.sigma_range, allow_zero=True)
        check_positive("sigma_bearing", self.sigma_bearing, allow_zero=True)
        check_probability("detection_prob", self.detection_prob)
        check_positive("clutter_rate", self.clutter_rate, allow_zero=True)
        if self.clutter_rate > 0 and not math.isfinite(self.max_range):
            raise ValueError("max_range must be finite when clutter_rate > 0")

    @property
    def limits(self) -> SensorLimits:
        """The sensor limits, for :class:`~fleet_env.slam.ekf.EKFSLAM`."""
        return SensorLimits(max_range=self.max_range, min_range=self.min_range, half_fov=self.half_fov)

    @property
    def R(self) -> np.ndarray:
        """Observation covariance ``diag(σ_ρ², σ_β²)``, SPEC §5.2."""
        return np.diag([self.sigma_range**2, self.sigma_bearing**2])


def simulate_scans(
    poses: np.ndarray, landmarks: np.ndarray, config: LaserConfig, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Simulate one scan per sensor pose, vectorised over poses and landmarks.

    A landmark is reported if its *noisy* reading lies inside the limits and a detection draw
    succeeds; clutter is appended after the true detections.

    Parameters
    ----------
    poses : ndarray, shape (S, 3)
        Sensor poses ``[x [m], y [m], φ [rad]]``.
    landmarks : ndarray, shape (N, 2) or (S, N, 2)
        True landmark positions [m], the same for every scan or one set per scan (moving
        objects, :mod:`fleet_env.slam.movers`); their row index is the id.
    config : LaserConfig
        Sensor model.
    rng : numpy.random.Generator
        Source of all randomness.

    Returns
    -------
    list of (z, ids)
        Per scan: ``z`` (k, 2) = (range [m], bearing [rad]) and ``ids`` (k,) int64 (−1 = clutter).
    """
    z, ids, offsets = simulate_scans_flat(poses, landmarks, config, rng)
    bounds = offsets[1:-1]
    return list(zip(np.split(z, bounds), np.split(ids, bounds)))


def simulate_scans_flat(
    poses: np.ndarray, landmarks: np.ndarray, config: LaserConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`simulate_scans` with the scans stacked: the same draws, in the same order.

    Returns
    -------
    z : ndarray, shape (M, 2)
        All readings (range [m], bearing [rad]); scan s is rows ``offsets[s]:offsets[s + 1]``,
        its true detections (by landmark id) first, then its clutter.
    ids : ndarray of int64, shape (M,)
        Landmark id of each reading (−1 = clutter).
    offsets : ndarray of int64, shape (S + 1,)
    """
    poses = np.asarray(poses, dtype=np.float64)
    landmarks = np.asarray(landmarks, dtype=np.float64)
    if landmarks.ndim != 3:
        landmarks = landmarks.reshape(1, -1, 2)
    elif landmarks.shape[0] != poses.shape[0] or landmarks.shape[2] != 2:
        raise ValueError(f"per-scan landmarks must have shape (S, N, 2) with S = {poses.shape[0]} poses, "
                         f"got {landmarks.shape}")
    S, N = poses.shape[0], landmarks.shape[1]
    z = observe(poses[:, None, :], landmarks)  # (S, N, 2)
    z += rng.standard_normal((S, N, 2)) * np.array([config.sigma_range, config.sigma_bearing])
    z[..., 1] = wrap_angle(z[..., 1])
    seen = config.limits.contains(z) & (z[..., 0] > 0.0) & (rng.random((S, N)) < config.detection_prob)
    n_clutter = rng.poisson(config.clutter_rate, size=S) if config.clutter_rate > 0 else np.zeros(S, dtype=np.int64)
    n_true = seen.sum(axis=1)
    offsets = np.concatenate([[0], np.cumsum(n_true + n_clutter)]).astype(np.int64)
    out_z = np.empty((int(offsets[-1]), 2))
    out_ids = np.full(int(offsets[-1]), -1, dtype=np.int64)
    scan, lm = np.nonzero(seen)  # row-major: by scan, then by id
    rank = np.arange(scan.size) - np.concatenate([[0], np.cumsum(n_true)])[scan]
    out_z[offsets[scan] + rank] = z[scan, lm]
    out_ids[offsets[scan] + rank] = lm
    for s in np.flatnonzero(n_clutter).tolist():  # per scan, as the stream has always drawn them
        rho = rng.uniform(config.min_range, config.max_range, n_clutter[s])
        beta = rng.uniform(-config.half_fov, config.half_fov, n_clutter[s])
        start = offsets[s] + n_true[s]
        out_z[start : start + n_clutter[s]] = np.column_stack([rho, beta])
    return out_z, out_ids, offsets


def simulate_scan(
    pose: np.ndarray, landmarks: np.ndarray, config: LaserConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate one scan from ``pose`` (3,); see :func:`simulate_scans`. Returns ``(z (k, 2), ids (k,))``."""
    return simulate_scans(np.asarray(pose, dtype=np.float64)[None], landmarks, config, rng)[0]
