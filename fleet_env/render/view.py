"""Which part of the world a frame shows, and the world-to-pixel map (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleet_env.render.config import RenderConfig
from fleet_env.render.snapshot import SceneSnapshot


@dataclass(frozen=True)
class ScreenTransform:
    """Uniform-scale map from world [m] to pixels: x to the right, y up (pixel rows down).

    ``center`` (world point at the frame centre) [m], ``scale`` [pixels/m], frame ``size``
    ``(width, height)`` [pixels].
    """

    center: tuple[float, float]
    scale: float
    size: tuple[int, int]

    @classmethod
    def fit(cls, box: tuple[float, float, float, float], size: tuple[int, int]
            ) -> "ScreenTransform":
        """The largest scale showing all of ``box = (x_min, x_max, y_min, y_max)``, centred."""
        x_min, x_max, y_min, y_max = box
        if not (x_max > x_min and y_max > y_min):
            raise ValueError(f"box must have x_min < x_max and y_min < y_max, got {box}")
        scale = min(size[0] / (x_max - x_min), size[1] / (y_max - y_min))
        return cls((0.5 * (x_min + x_max), 0.5 * (y_min + y_max)), float(scale),
                   (int(size[0]), int(size[1])))

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 2) [m] to pixel coordinates (..., 2) [column, row] (float)."""
        p = np.asarray(points, dtype=float)
        column = (p[..., 0] - self.center[0]) * self.scale + 0.5 * self.size[0]
        row = 0.5 * self.size[1] - (p[..., 1] - self.center[1]) * self.scale
        return np.stack((column, row), axis=-1)

    def visible_box(self) -> tuple[float, float, float, float]:
        """World box covered by the whole frame [m]."""
        half_w, half_h = 0.5 * self.size[0] / self.scale, 0.5 * self.size[1] / self.scale
        return (self.center[0] - half_w, self.center[0] + half_w,
                self.center[1] - half_h, self.center[1] + half_h)


def _padded_box(points: np.ndarray, pad: float, min_span: float
                ) -> tuple[float, float, float, float]:
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    middle, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 0.5 * min_span)
    return (float(middle[0] - half[0]), float(middle[0] + half[0]),
            float(middle[1] - half[1]), float(middle[1] + half[1]))


def view_box(scene: SceneSnapshot, config: RenderConfig) -> tuple[float, float, float, float]:
    """The world box a frame must show, per ``config.view`` [m].

    ``"follow"``: the followers, the leader (true and estimated) and the desired polygon,
    padded by ``margin`` (each side at least ``min_span``). ``"track"``: the whole scenario
    path and the fleet around it. ``"fixed"``: ``config.world_box``.
    """
    if config.view == "fixed":
        return config.world_box
    if config.view == "track":
        x_min, x_max, y_min, y_max = scene.track_bounds
        corners = np.array([[x_min, y_min], [x_max, y_max]])
        return _padded_box(corners, scene.radius + config.margin, config.min_span)
    points = np.concatenate((scene.followers[:, :2], scene.slots,
                             scene.leader_pose[None, :2], scene.estimate_pose[None, :2]))
    return _padded_box(points, config.margin + scene.half_axle, config.min_span)
