"""Filter consistency and accuracy measures, SPEC §5.5 (NEES, NIS, χ² bands) and §7.3 item 9."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import chi2

from fleet_env.geometry import wrap_angle

if TYPE_CHECKING:
    from fleet_env.slam.simulate import SlamRun

__all__ = ["SlamMetrics", "average_nees_band", "best_rotation", "mean_nis_band", "nees", "rigid_align_rms", "slam_metrics"]


def nees(true_poses: np.ndarray, est_poses: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Pose NEES ``ε = eᵀ P_vv⁻¹ e``, ``e = x_true − x̂`` with the heading wrapped, SPEC §5.5.

    Parameters
    ----------
    true_poses, est_poses : ndarray, shape (..., 3)
        ``[x [m], y [m], φ [rad]]``.
    covs : ndarray, shape (..., 3, 3)
        Positive-definite pose covariances.

    Returns
    -------
    ndarray, shape (...)
    """
    e = np.asarray(true_poses, dtype=np.float64) - np.asarray(est_poses, dtype=np.float64)
    e[..., 2] = wrap_angle(e[..., 2])
    return np.einsum("...i,...i->...", e, np.linalg.solve(covs, e[..., None])[..., 0])


def average_nees_band(n_runs: int, dim: int = 3, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the NEES averaged over ``n_runs`` runs: ``χ²_{dim·N}(α/2, 1 − α/2) / N``.

    ``(2.024, 4.165)`` for N = 20 and dim = 3 (SPEC §5.5).
    """
    tail = 0.5 * (1.0 - confidence)
    dof = dim * n_runs
    return float(chi2.ppf(tail, dof) / n_runs), float(chi2.ppf(1.0 - tail, dof) / n_runs)


def mean_nis_band(n_samples: int, dim: int = 2, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the mean of ``n_samples`` NIS values of ``dim`` dof, SPEC §5.5 (e.g. (1.222, 2.967) for N = 20)."""
    return average_nees_band(n_samples, dim, confidence)


def best_rotation(a: np.ndarray, b: np.ndarray) -> float:
    """Angle [rad] of the rotation R minimising Σ‖R aᵢ − bᵢ‖² for point sets (M, 2) (2-D Procrustes)."""
    return math.atan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))


def rigid_align_rms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS distance [m] between point sets (M, 2) after the best rotation + translation of ``a`` onto ``b``."""
    a = a - a.mean(axis=0)
    b = b - b.mean(axis=0)
    th = best_rotation(a, b)
    c, s = math.cos(th), math.sin(th)
    return float(np.sqrt(np.mean(np.sum((a @ np.array([[c, s], [-s, c]]) - b) ** 2, axis=1))))


@dataclass(frozen=True)
class SlamMetrics:
    """SLAM metrics of SPEC §7.3 item 9 over N Monte-Carlo runs of one episode.

    Attributes
    ----------
    pose_rmse : float
        RMS position error [m] over runs and steps.
    anees : ndarray, shape (T + 1,)
        NEES averaged over the runs, per step.
    anees_in_band : float
        Fraction of steps with ``anees`` inside the two-sided 95 % χ² band for N runs.
    mean_nis : float
        Mean NIS of all associated observations (2 dof; 2 if consistent).
    n_wrong_associations : int
        Summed over runs.
    map_rmse : float
        RMS landmark error [m] after the best rigid alignment, averaged over runs.
    """

    pose_rmse: float
    anees: np.ndarray
    anees_in_band: float
    mean_nis: float
    n_wrong_associations: int
    map_rmse: float


def slam_metrics(runs: Sequence[SlamRun], true_poses: np.ndarray, worlds: Sequence[np.ndarray]) -> SlamMetrics:
    """SPEC §7.3 item 9 for runs of :func:`~fleet_env.slam.simulate.run_simulated_slam` on one trajectory.

    ``worlds[i]`` are the true landmarks (N_i, 2) of run i; each estimated landmark is matched to the
    true landmark that created it (clutter-born ones are left out).
    """
    lo, hi = average_nees_band(len(runs))
    anees = np.mean([r.nees for r in runs], axis=0)
    err = np.concatenate([np.hypot(*(r.poses[:, :2] - true_poses[:, :2]).T) for r in runs])
    map_rms = []
    for r, world in zip(runs, worlds):
        real = r.landmark_truth >= 0
        if np.count_nonzero(real) >= 2:
            map_rms.append(rigid_align_rms(r.landmarks[real], world[r.landmark_truth[real]]))
    nis = np.concatenate([r.nis for r in runs])
    return SlamMetrics(
        pose_rmse=float(np.sqrt(np.mean(err**2))),
        anees=anees,
        anees_in_band=float(np.mean((anees >= lo) & (anees <= hi))),
        mean_nis=float(nis.mean()) if nis.size else math.nan,
        n_wrong_associations=int(sum(r.n_wrong_associations for r in runs)),
        map_rmse=float(np.mean(map_rms)) if map_rms else math.nan,
    )
