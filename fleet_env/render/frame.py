"""Draws a :class:`SceneSnapshot` into an RGB frame with pygame (imported lazily).

Works without a display: frames are drawn on an off-screen ``pygame.Surface``; only the
``"human"`` window of :mod:`fleet_env.render.viewer` needs a video driver.
"""

from __future__ import annotations

import math
import os
from collections import deque

import numpy as np

from fleet_env.fleet import ABSENT, LIVE
from fleet_env.formation import angular_order
from fleet_env.render.config import CLEAR_FRACTION, RenderConfig
from fleet_env.render.snapshot import SceneSnapshot
from fleet_env.render.view import ScreenTransform, view_box

_PIXEL_LIMIT = 30000.0         # pygame.gfxdraw takes 16-bit coordinates
_GRID_STEPS = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0)
_ELLIPSE_POINTS = 48


def import_pygame():
    """pygame with its drawing add-ons, or an ImportError saying which extra to install."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
        import pygame.gfxdraw  # noqa: F401  (anti-aliased primitives)
    except ImportError as error:  # pragma: no cover - depends on the installation
        raise ImportError("rendering needs pygame: pip install 'fleet-env[render]'") from error
    return pygame


def _unit(angle: float) -> tuple[np.ndarray, np.ndarray]:
    forward = np.array([math.cos(angle), math.sin(angle)])
    return forward, np.array([-forward[1], forward[0]])


def body_outline(reference: np.ndarray, heading: float, back: float, front: float,
                 half_width: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle along ``heading``, from ``back`` behind ``reference`` to
    ``front`` ahead of it, ``half_width`` to each side [m]."""
    forward, left = _unit(heading)
    return np.array([reference + front * forward + half_width * left,
                     reference - back * forward + half_width * left,
                     reference - back * forward - half_width * left,
                     reference + front * forward - half_width * left])


def covariance_ellipse(center: np.ndarray, covariance: np.ndarray, sigma: float,
                       points: int = _ELLIPSE_POINTS) -> np.ndarray | None:
    """Boundary (points, 2) of the ``sigma``-standard-deviation ellipse of a 2x2 covariance,
    or None when the covariance is zero, not finite or not positive semi-definite."""
    cov = 0.5 * (covariance + covariance.T)
    if not np.isfinite(cov).all():
        return None
    eigenvalues, eigenvectors = np.linalg.eigh(cov)
    if eigenvalues[-1] <= 1e-14 or eigenvalues[0] < -1e-9 * eigenvalues[-1]:
        return None
    angles = np.linspace(0.0, 2.0 * np.pi, points, endpoint=False)
    circle = np.stack((np.cos(angles), np.sin(angles)), axis=-1)
    axes = eigenvectors * (sigma * np.sqrt(np.clip(eigenvalues, 0.0, None)))
    return center + circle @ axes.T


class _Painter:
    """pygame primitives in world coordinates [m] on one surface."""

    def __init__(self, pygame, surface, transform: ScreenTransform) -> None:
        self.pg, self.surface, self.transform = pygame, surface, transform

    def pixels(self, points: np.ndarray) -> np.ndarray:
        return np.clip(self.transform.to_pixels(points), -_PIXEL_LIMIT, _PIXEL_LIMIT)

    def polyline(self, points: np.ndarray, color, closed: bool = False, width: int = 1) -> None:
        if len(points) < 2:
            return
        pixels = self.pixels(points).tolist()
        if width == 1:
            self.pg.draw.aalines(self.surface, color, closed, pixels)
        else:
            self.pg.draw.lines(self.surface, color, closed, pixels, width)

    def polygon(self, points: np.ndarray, fill, outline=None) -> None:
        pixels = np.rint(self.pixels(points)).astype(int).tolist()
        self.pg.gfxdraw.filled_polygon(self.surface, pixels, fill)
        self.pg.gfxdraw.aapolygon(self.surface, pixels, outline or fill)

    def circle(self, center: np.ndarray, radius: float, color) -> None:
        """Outline of a circle of ``radius`` [m]."""
        x, y = np.rint(self.pixels(center)).astype(int)
        r = int(round(radius * self.transform.scale))
        if 0 < r < _PIXEL_LIMIT:
            self.pg.gfxdraw.aacircle(self.surface, int(x), int(y), r, color)

    def disc(self, center: np.ndarray, radius: float, color) -> None:
        """A filled circle of ``radius`` [m]."""
        x, y = np.rint(self.pixels(center)).astype(int)
        r = int(round(radius * self.transform.scale))
        if 0 < r < _PIXEL_LIMIT:
            self.pg.gfxdraw.filled_circle(self.surface, int(x), int(y), r, color)
            self.pg.gfxdraw.aacircle(self.surface, int(x), int(y), r, color)

    def dot(self, center: np.ndarray, pixels: int, color) -> None:
        x, y = np.rint(self.pixels(center)).astype(int)
        self.pg.gfxdraw.filled_circle(self.surface, int(x), int(y), pixels, color)
        self.pg.gfxdraw.aacircle(self.surface, int(x), int(y), pixels, color)

    def cross(self, center: np.ndarray, pixels: int, color) -> None:
        x, y = self.pixels(center)
        for dx, dy in ((1, 1), (1, -1)):
            self.pg.draw.aaline(self.surface, color, (x - pixels * dx, y - pixels * dy),
                                (x + pixels * dx, y + pixels * dy))


class FrameRenderer:
    """Draws scenes into ``(height, width, 3)`` uint8 frames; keeps the follower trails.

    Trails hold one point per drawn frame (at most ``config.trail_length``) and restart when a
    scene's step goes back (a new episode). ``transform`` is the world-to-pixel map of the
    last frame.
    """

    def __init__(self, config: RenderConfig | None = None) -> None:
        if config is not None and not isinstance(config, RenderConfig):
            raise TypeError(f"config must be a RenderConfig, got {type(config).__name__}")
        self.config = config or RenderConfig()
        self.transform: ScreenTransform | None = None
        self._pygame = None
        self._surface = None
        self._font = None
        self._trails: list[deque] = []
        self._last_step: int | None = None

    @property
    def surface(self):
        """The pygame surface of the last frame (None before the first)."""
        return self._surface

    def draw(self, scene: SceneSnapshot) -> np.ndarray:
        """Draw ``scene``; returns the frame as a new ``(height, width, 3)`` uint8 array."""
        if not isinstance(scene, SceneSnapshot):
            raise TypeError(f"scene must be a SceneSnapshot, got {type(scene).__name__}")
        cfg, colors = self.config, self.config.palette
        pygame = self._pygame = self._pygame or import_pygame()
        if self._surface is None:
            self._surface = pygame.Surface((cfg.width, cfg.height))
        self._update_trails(scene)
        self.transform = ScreenTransform.fit(view_box(scene, cfg), (cfg.width, cfg.height))
        paint = _Painter(pygame, self._surface, self.transform)
        self._surface.fill(colors.background)
        if cfg.show_grid:
            self._draw_grid(paint)
        present = scene.status != ABSENT            # absent followers are not drawn
        live = scene.status == LIVE
        if cfg.show_sensing:
            for p in scene.followers[live, :2]:
                paint.circle(p, scene.sensing_range, colors.sensing)
        if cfg.show_landmarks:
            for m in scene.true_landmarks:
                paint.cross(m, 4, colors.true_landmark)
            for m in scene.mapped_landmarks:
                paint.dot(m, 3, colors.mapped_landmark)
        if cfg.show_paths:
            paint.polyline(scene.route, colors.route, width=3)
            paint.polyline(scene.leader_path, colors.leader_path)
            paint.polyline(scene.estimate_path, colors.estimate_path)
        if cfg.show_obstacles:
            self._draw_obstacles(paint, scene)
        if cfg.show_lidar:
            self._draw_lidar(paint, scene, present)
        if cfg.show_formation:
            self._draw_formation(paint, scene)
        if cfg.show_trails:
            for i, trail in enumerate(self._trails):
                paint.polyline(np.asarray(trail), colors.follower(i))
        if cfg.show_covariance:
            ellipse = covariance_ellipse(scene.estimate_pose[:2], scene.estimate_covariance,
                                         cfg.covariance_sigma)
            if ellipse is not None:
                paint.polyline(ellipse, colors.covariance, closed=True, width=2)
        self._draw_leader(paint, scene)
        for i, state in enumerate(scene.followers):
            if present[i]:
                color = colors.follower(i) if live[i] else colors.failed
                self._draw_follower(paint, scene, state, color)
                if cfg.show_obstacles and i < len(scene.touching) and scene.touching[i]:
                    paint.circle(state[:2], scene.body_radius, colors.contact)
        if cfg.show_text:
            self._draw_panel(scene)
        frame = pygame.surfarray.array3d(self._surface)        # (width, height, 3)
        return np.ascontiguousarray(frame.transpose(1, 0, 2), dtype=np.uint8)

    # ------------------------------------------------------------------ layers
    def _update_trails(self, scene: SceneSnapshot) -> None:
        n = scene.followers.shape[0]
        if len(self._trails) != n or (self._last_step is not None
                                      and scene.step < self._last_step):
            self._trails = [deque(maxlen=max(self.config.trail_length, 2)) for _ in range(n)]
        elif scene.step == self._last_step:
            return
        self._last_step = scene.step
        for trail, p in zip(self._trails, scene.followers[:, :2]):
            trail.append(p.copy())

    def _draw_obstacles(self, paint: _Painter, scene: SceneSnapshot) -> None:
        """The obstacle discs (docs/obstacles.md): static ones, then the movers."""
        colors = self.config.palette
        static = len(scene.obstacles) - scene.movers
        for j, (x, y, r) in enumerate(scene.obstacles):
            paint.disc(np.array([x, y]), r, colors.obstacle if j < static else colors.mover)

    def _draw_lidar(self, paint: _Painter, scene: SceneSnapshot, present: np.ndarray) -> None:
        """Each present follower's lidar rays to where they stop."""
        if scene.lidar.shape[-1] == 0:
            return
        beams = scene.lidar.shape[-1]
        angles = 2.0 * np.pi * np.arange(beams) / beams
        color = self.config.palette.lidar
        for i in np.flatnonzero(present):
            x, y, theta = scene.followers[i, :3]
            ends = np.stack((x + scene.lidar[i] * np.cos(theta + angles),
                             y + scene.lidar[i] * np.sin(theta + angles)), axis=-1)
            for end in ends:
                paint.polyline(np.array([[x, y], end]), color)

    def _draw_grid(self, paint: _Painter) -> None:
        x_min, x_max, y_min, y_max = self.transform.visible_box()
        span = max(x_max - x_min, y_max - y_min)
        step = next((s for s in _GRID_STEPS if span / s <= 16), _GRID_STEPS[-1])
        color = self.config.palette.grid
        for x in np.arange(math.ceil(x_min / step), math.floor(x_max / step) + 1) * step:
            paint.polyline(np.array([[x, y_min], [x, y_max]]), color)
        for y in np.arange(math.ceil(y_min / step), math.floor(y_max / step) + 1) * step:
            paint.polyline(np.array([[x_min, y], [x_max, y]]), color)

    def _draw_formation(self, paint: _Painter, scene: SceneSnapshot) -> None:
        colors = self.config.palette
        center = scene.estimate_pose[:2]
        live = np.flatnonzero(scene.status == LIVE)
        slots = scene.slots[live]
        if not scene.slot_mode and len(live):
            paint.circle(center, scene.radius, colors.formation)
            order = angular_order(slots, center)   # the polygon's vertices in turn
            paint.polyline(slots[order], colors.formation, closed=True, width=2)
        for i, slot in zip(live, slots):
            paint.polyline(np.stack((scene.followers[i, :2], slot)), colors.follower(i))
            paint.circle(slot, 0.08, colors.formation)

    def body_scale(self, scene: SceneSnapshot) -> float:
        """Drawn size over physical size of the robots: ``config.body_scale``, or (None) the
        scale at which the larger robot's extent about its reference point is
        :data:`~fleet_env.render.config.CLEAR_FRACTION` of the smallest spacing
        ``min(r, L)`` (never above physical size)."""
        if self.config.body_scale is not None:
            return self.config.body_scale
        follower = math.hypot(scene.offset + 0.2, scene.half_axle + 0.05)   # its back corner
        leader = math.hypot(scene.wheelbase + 0.15, 0.25)
        spacing = min(scene.radius, scene.side)
        return min(1.0, CLEAR_FRACTION * spacing / max(follower, leader))

    def _draw_leader(self, paint: _Painter, scene: SceneSnapshot) -> None:
        colors, k = self.config.palette, self.body_scale(scene)
        front, back, half = k * (scene.wheelbase + 0.15), k * 0.15, k * 0.25
        x, y, heading = scene.leader_pose
        paint.polygon(body_outline(np.array([x, y]), heading, back, front, half), colors.leader)
        ex, ey, est_heading = scene.estimate_pose
        estimate = body_outline(np.array([ex, ey]), est_heading, back, front, half)
        paint.polyline(estimate, colors.estimate, closed=True, width=2)
        forward, _ = _unit(est_heading)
        paint.polyline(np.stack(([ex, ey], np.array([ex, ey]) + (front + k * 0.2) * forward)),
                       colors.estimate, width=2)

    def _draw_follower(self, paint: _Painter, scene: SceneSnapshot, state: np.ndarray,
                       color) -> None:
        k, palette = self.body_scale(scene), self.config.palette
        p, heading = state[:2], float(state[2])
        forward, left = _unit(heading)
        offset, half_axle = k * scene.offset, k * scene.half_axle
        axle = p - offset * forward           # wheel-axle midpoint P0, d behind (x, y)
        body = body_outline(axle, heading, k * 0.2, offset + k * 0.15, 0.8 * half_axle)
        paint.polygon(body, color, palette.wheel)
        for side in (1.0, -1.0):
            wheel = body_outline(axle + side * half_axle * left, heading, k * 0.15, k * 0.15,
                                 k * 0.05)
            paint.polygon(wheel, palette.wheel)
        nose = np.stack((p + k * 0.15 * forward, p - k * (0.1 * forward - 0.12 * left),
                         p - k * (0.1 * forward + 0.12 * left)))
        paint.polygon(nose, palette.background, palette.wheel)

    def _draw_panel(self, scene: SceneSnapshot) -> None:
        cfg, pygame = self.config, self._pygame
        if self._font is None:
            pygame.font.init()
            self._font = pygame.font.Font(None, cfg.font_size)
        lines = [f"t = {scene.time:7.2f} s",
                 f"{'slot' if scene.slot_mode else 'shape'} error {scene.shape_error_rms:.3f} m",
                 f"radius error {scene.radius_error_rms:.3f} m"]
        if scene.estimate_error > 0 or np.any(scene.estimate_covariance):
            lines.append(f"leader estimate error {scene.estimate_error:.3f} m")
        if cfg.controller_name:
            lines.append(f"controller: {cfg.controller_name}")
        rendered = [self._font.render(text, True, cfg.palette.text) for text in lines]
        pad, height = 6, self._font.get_linesize()
        width = max(r.get_width() for r in rendered) + 2 * pad
        panel = pygame.Surface((width, height * len(lines) + 2 * pad), pygame.SRCALPHA)
        panel.fill((*cfg.palette.panel, 215))
        for i, text in enumerate(rendered):
            panel.blit(text, (pad, pad + i * height))
        corner, gap = cfg.text_corner, 8
        x = gap if corner.endswith("left") else cfg.width - panel.get_width() - gap
        y = gap if corner.startswith("top") else cfg.height - panel.get_height() - gap
        self._surface.blit(panel, (x, y))
