"""Moving point objects in a landmark world (issue 13 item 5, thesis future work 3).

Each mover goes in a straight line at a constant speed and bounces specularly off the walls
of a rectangle (the landmark area), so its position is a closed-form function of time:
``p(t) = fold(p0 + v t)``, with ``fold`` the reflection of each coordinate into
``[low, high]`` (a triangle wave of period ``2 (high - low)``). The laser sees a mover like a
landmark (same noise, range and field of view; :func:`fleet_env.slam.laser.simulate_scans_flat`
with per-scan positions); its true id follows the static landmarks' ids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.validation import check_count, check_positive

__all__ = ["MovingObjects", "random_movers"]


@dataclass(frozen=True)
class MovingObjects:
    """Bouncing constant-velocity point objects.

    Attributes
    ----------
    start : ndarray, shape (M, 2)
        Positions at ``t = 0`` [m], inside ``[low, high]``.
    velocity : ndarray, shape (M, 2)
        Constant velocities between bounces [m/s].
    low, high : ndarray, shape (2,)
        Corners of the rectangle the movers bounce in [m].
    """

    start: np.ndarray
    velocity: np.ndarray
    low: np.ndarray
    high: np.ndarray

    @property
    def count(self) -> int:
        return int(self.start.shape[0])

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Positions (T, M, 2) [m] at ``times`` (T,) [s]: ``fold(p0 + v t)`` into the rectangle."""
        t = np.asarray(times, dtype=np.float64)[:, None, None]
        width = self.high - self.low
        free = self.start - self.low + self.velocity * t  # unfolded offset from `low`
        phase = np.mod(free, 2.0 * width)
        return self.low + np.where(phase > width, 2.0 * width - phase, phase)


def random_movers(count: int, low: np.ndarray, high: np.ndarray, speed: float,
                  rng: np.random.Generator) -> MovingObjects:
    """``count`` movers uniform in ``[low, high]`` with uniform headings and speed ``speed`` [m/s].

    Draws ``rng.uniform`` for the starts (count, 2), then for the headings (count,).
    """
    count = check_count("moving_landmarks", count)
    speed = check_positive("mover_speed", speed)
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    if low.shape != (2,) or high.shape != (2,) or not np.all(high > low):
        raise ValueError(f"movers need a rectangle low < high, got {low.tolist()} and {high.tolist()}")
    start = rng.uniform(low, high, size=(count, 2))
    heading = rng.uniform(-np.pi, np.pi, size=count)
    velocity = speed * np.column_stack((np.cos(heading), np.sin(heading)))
    return MovingObjects(start=start, velocity=velocity, low=low, high=high)
