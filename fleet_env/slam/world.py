"""Random point-landmark worlds with a minimum spacing, SPEC §5.6 and §7.4 (rejection sampling)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.validation import check_count, check_number, check_positive

__all__ = ["WorldConfig", "random_world"]


@dataclass(frozen=True, kw_only=True)
class WorldConfig:
    """Landmark world; defaults are SPEC §5.6: 40 landmarks in [−1, 13] × [−3, 5] m, ≥ 1 m apart.

    Parameters
    ----------
    n_landmarks : int
        Number of landmarks.
    x_range, y_range : tuple of float
        Bounds [m] of the uniform distribution.
    min_spacing : float
        Smallest distance [m] between two landmarks (0 for plain uniform sampling).
    max_draws : int
        Candidate draws before giving up (``ValueError``: the spacing cannot be met).
    """

    n_landmarks: int = 40
    x_range: tuple[float, float] = (-1.0, 13.0)
    y_range: tuple[float, float] = (-3.0, 5.0)
    min_spacing: float = 1.0
    max_draws: int = 100_000

    def __post_init__(self) -> None:
        check_count("n_landmarks", self.n_landmarks)
        check_count("max_draws", self.max_draws)
        for name in ("x_range", "y_range"):
            lo, hi = (check_number(name, v) for v in getattr(self, name))
            if not lo < hi:
                raise ValueError(f"{name} must be (low, high) with low < high, got {getattr(self, name)}")
        check_positive("min_spacing", self.min_spacing, allow_zero=True)


def random_world(config: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    """Draw landmark positions (N, 2) [m] uniformly, rejecting candidates closer than ``min_spacing``.

    Raises
    ------
    ValueError
        If ``max_draws`` candidates do not yield ``n_landmarks`` landmarks.
    """
    lo = np.array([config.x_range[0], config.y_range[0]])
    hi = np.array([config.x_range[1], config.y_range[1]])
    out = np.empty((config.n_landmarks, 2))
    n, drawn = 0, 0
    spacing2 = config.min_spacing**2
    while n < config.n_landmarks:
        if drawn >= config.max_draws:
            raise ValueError(
                f"min_spacing {config.min_spacing} m: only {n} of {config.n_landmarks} landmarks fit "
                f"after {config.max_draws} draws (max_draws)"
            )
        batch = rng.uniform(lo, hi, size=(min(256, config.max_draws - drawn), 2))
        drawn += batch.shape[0]
        for c in batch:  # sequential acceptance is what rejection sampling means
            if n == config.n_landmarks:
                break
            if n == 0 or np.min(np.sum((out[:n] - c) ** 2, axis=1)) >= spacing2:
                out[n] = c
                n += 1
    return out
