"""Small planar-geometry helpers shared by every model (numpy only)."""

from __future__ import annotations

import math

import numpy as np

_TWO_PI = 2.0 * math.pi


def rotate_by(vectors: np.ndarray, cos_sin: np.ndarray) -> np.ndarray:
    """``R(theta) v`` of planar vectors (..., 2) for rotations given as ``(cos theta, sin
    theta)`` pairs (..., 2) (broadcast against each other)."""
    c, s = cos_sin[..., 0], cos_sin[..., 1]
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack((c * x - s * y, s * x + c * y), axis=-1)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to (-pi, pi] [rad]: the one wrapping function of the package.

    An angle already in (-pi, pi] is returned unchanged, bit for bit; -pi maps to pi; other
    angles become ``angle - 2 pi ceil((angle - pi) / 2 pi)``. Returns a float64 array of the
    input's shape (a numpy scalar for a scalar); NaN and +-inf give NaN
    (for arrays with numpy's invalid-value warning on inf).
    """
    angle = np.asarray(angle, dtype=np.float64)
    if angle.ndim == 0:   # scalars (the filter's heading) without array overhead
        a = float(angle)
        if -math.pi < a <= math.pi:
            return np.float64(a)
        if not math.isfinite(a):
            return np.float64(math.nan)
        wrapped = a - _TWO_PI * math.ceil((a - math.pi) / _TWO_PI)
        # rounding can leave the formula one ulp outside (-pi, pi]
        return np.float64(wrapped - _TWO_PI if wrapped > math.pi else
                          wrapped + _TWO_PI if wrapped <= -math.pi else wrapped)
    wrapped = angle - _TWO_PI * np.ceil((angle - math.pi) / _TWO_PI)
    # Exact for in-range angles (ceil gives 0) except where rounding makes ceil -1 near -pi,
    # which leaves the result just above pi; one cheap test finds every such entry.
    if wrapped.size and not np.abs(wrapped).max() < math.pi:
        inside = (angle > -math.pi) & (angle <= math.pi)
        wrapped = np.where(inside, angle, np.where(
            wrapped > math.pi, wrapped - _TWO_PI,
            np.where(wrapped <= -math.pi, wrapped + _TWO_PI, wrapped)))
    return wrapped


def pairwise_deltas(points: np.ndarray) -> np.ndarray:
    """Differences ``p_i - p_j`` of points shaped (..., n, 2), returned as (..., n, n, 2)."""
    return points[..., :, None, :] - points[..., None, :, :]
