"""Filter consistency measures, SPEC §5.5: NEES, NIS and their χ² acceptance bands."""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

from fleet_env.slam.models import wrap_angle

__all__ = ["average_nees_band", "mean_nis_band", "nees"]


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
