"""Argument checks shared by the SLAM configs and classes; each raises ``ValueError`` naming the field."""

from __future__ import annotations

import math

import numpy as np


def check_finite(name: str, value: float) -> float:
    """Return ``float(value)``; raise ``ValueError`` naming ``name`` if it is NaN or infinite."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def check_positive(name: str, value: float, *, allow_zero: bool = False, allow_inf: bool = False) -> float:
    """Return ``float(value)``; raise ``ValueError`` naming ``name`` unless it is > 0 (or >= 0)."""
    value = float(value)
    ok = value >= 0.0 if allow_zero else value > 0.0
    if math.isnan(value) or not ok or (math.isinf(value) and not allow_inf):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value}")
    return value


def check_probability(name: str, value: float) -> float:
    """Return ``float(value)``; raise ``ValueError`` naming ``name`` unless it lies in [0, 1]."""
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {value}")
    return value


def check_array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a finite float64 array of ``shape``; raise ``ValueError`` naming ``name``."""
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def check_covariance(name: str, value: object, dim: int, *, definite: bool = False) -> np.ndarray:
    """Return a symmetric positive semi-definite (or definite) ``dim x dim`` covariance.

    Raises ``ValueError`` naming ``name`` if the shape is wrong, an entry is not finite, the
    matrix is not symmetric (relative tolerance 1e-9) or an eigenvalue is negative (or not
    positive, with ``definite``).
    """
    arr = check_array(name, value, (dim, dim))
    scale = max(float(np.max(np.abs(arr))), 1e-300)
    if np.max(np.abs(arr - arr.T)) > 1e-9 * scale:
        raise ValueError(f"{name} must be symmetric")
    eig_min = float(np.linalg.eigvalsh(arr).min())
    if eig_min < -1e-12 * scale or (definite and eig_min <= 0.0):
        kind = "positive definite" if definite else "positive semi-definite"
        raise ValueError(f"{name} must be {kind} (smallest eigenvalue {eig_min:.3g})")
    return 0.5 * (arr + arr.T)


def check_count(name: str, value: object, minimum: int = 0) -> int:
    """Return ``int(value)``; raise ``ValueError`` naming ``name`` unless it is an integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
