"""Small planar-geometry helpers shared by every model (numpy only)."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (-pi, pi] [rad]."""
    wrapped = np.mod(np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def heading_vectors(theta: np.ndarray) -> np.ndarray:
    """Unit vectors [cos theta, sin theta] with shape ``theta.shape + (2,)``."""
    return np.stack((np.cos(theta), np.sin(theta)), axis=-1)


def pairwise_deltas(points: np.ndarray) -> np.ndarray:
    """Differences ``p_i - p_j`` of points shaped (..., n, 2), returned as (..., n, n, 2)."""
    return points[..., :, None, :] - points[..., None, :, :]


def pairwise_distances(points: np.ndarray) -> np.ndarray:
    """Distances ``||p_i - p_j||`` shaped (..., n, n); the diagonal is 0."""
    delta = pairwise_deltas(points)
    return np.sqrt(np.einsum("...k,...k->...", delta, delta))
