"""Typed, validated options of the frame renderer (size, view, toggles, colours).

Pure configuration: importing this module loads no drawing library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from fleet_env.validation import (
    check_choice,
    check_count,
    check_flag,
    check_instance,
    check_positive,
    fail,
    is_integer,
    is_number,
)

VIEWS = ("follow", "track", "fixed")
#: ``body_scale=None``: a drawn robot fits in a circle of this fraction of the formation's
#: smallest spacing (radius about its reference point), so neighbours keep a clear gap.
CLEAR_FRACTION = 0.4
CORNERS = ("top-left", "top-right", "bottom-left", "bottom-right")

Color = tuple[int, int, int]


def _is_color(value: Any) -> bool:
    return (isinstance(value, tuple) and len(value) == 3
            and all(is_integer(c) and 0 <= c <= 255 for c in value))


@dataclass(frozen=True, kw_only=True)
class Palette:
    """RGB colours (0-255) of the drawn elements; ``followers`` is cycled over the agents."""

    background: Color = (250, 250, 247)
    grid: Color = (226, 226, 222)
    text: Color = (30, 30, 30)
    panel: Color = (255, 255, 255)
    leader: Color = (20, 20, 20)
    estimate: Color = (214, 39, 40)
    covariance: Color = (214, 39, 40)
    route: Color = (225, 225, 225)
    leader_path: Color = (120, 120, 120)
    estimate_path: Color = (240, 150, 150)
    formation: Color = (44, 160, 44)
    sensing: Color = (200, 210, 235)
    true_landmark: Color = (150, 150, 150)
    mapped_landmark: Color = (148, 103, 189)
    wheel: Color = (40, 40, 40)
    failed: Color = (170, 170, 170)     # a follower whose robot failed (an obstacle)
    obstacle: Color = (120, 112, 100)   # a static obstacle disc (docs/obstacles.md)
    mover: Color = (196, 120, 60)       # a moving obstacle
    contact: Color = (214, 39, 40)      # the body outline of a follower touching an obstacle
    lidar: Color = (180, 200, 160)      # lidar rays
    followers: tuple[Color, ...] = ((31, 119, 180), (255, 127, 14), (23, 190, 207),
                                    (188, 189, 34), (227, 119, 194), (140, 86, 75))

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "followers":
                if not (isinstance(value, tuple) and value and all(map(_is_color, value))):
                    fail("palette.followers",
                         "must be a non-empty tuple of (r, g, b) ints in 0..255", value)
            elif not _is_color(value):
                fail(f"palette.{f.name}", "must be an (r, g, b) tuple of ints in 0..255", value)

    def follower(self, index: int) -> Color:
        return self.followers[index % len(self.followers)]


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    """Options of :class:`fleet_env.render.FrameRenderer`.

    Attributes
    ----------
    width, height : frame size [pixels]; frames are ``(height, width, 3)`` uint8.
    view : ``"follow"`` frames the fleet at every frame (auto-framing), ``"track"`` shows the
        whole leader path of the scenario (a fixed box), ``"fixed"`` shows ``world_box``.
    world_box : ``(x_min, x_max, y_min, y_max)`` [m], required by (only by) ``view="fixed"``.
    margin : free space around what the view must contain [m].
    min_span : smallest visible extent of the shorter side in ``"follow"`` view [m].
    show_sensing, show_trails, show_landmarks, show_covariance, show_formation, show_paths,
    show_grid, show_text : toggles of the drawn layers.
    trail_length : follower trail points kept (one per rendered frame).
    body_scale : drawn size of the robots relative to their physical size (followers: half
        axle R = 0.5 m, the CoM d = 0.8 m ahead of the axle; the leader car). ``None``
        (default): each robot is drawn to fit a circle of :data:`CLEAR_FRACTION` times the
        formation's smallest spacing around its reference point (the smaller of the
        leader-follower distance r and the side L), so robots in formation never hide each
        other: at physical size (``1.0``) the 1 m wide followers of the default n = 3
        formation (r = 0.87 m) overlap each other and the leader.
    covariance_sigma : the leader-estimate ellipse is this many standard deviations.
    controller_name : shown in the text panel when given (e.g. ``"C1-FF"``).
    font_size : text panel font size [pixels]; ``text_corner`` : where the panel sits, one of
        ``"top-left"``, ``"top-right"``, ``"bottom-left"``, ``"bottom-right"``.
    palette : colours, see :class:`Palette`.
    """

    width: int = 640
    height: int = 640
    view: str = "follow"
    world_box: tuple[float, float, float, float] | None = None
    margin: float = 1.0
    min_span: float = 5.0
    show_sensing: bool = True
    show_trails: bool = True
    show_landmarks: bool = True
    show_covariance: bool = True
    show_formation: bool = True
    show_paths: bool = True
    show_grid: bool = True
    show_text: bool = True
    show_obstacles: bool = True
    show_lidar: bool = True
    trail_length: int = 600
    body_scale: float | None = None
    covariance_sigma: float = 3.0
    controller_name: str | None = None
    font_size: int = 18
    text_corner: str = "top-left"
    palette: Palette = field(default_factory=Palette)

    def __post_init__(self) -> None:
        for name, low in (("width", 32), ("height", 32), ("trail_length", 0), ("font_size", 6)):
            # stored as Python ints (np.int64 sizes are accepted)
            object.__setattr__(self, name, check_count(name, getattr(self, name), low))
        for name in ("width", "height"):
            if getattr(self, name) > 4096:
                fail(name, "must be an int in 32..4096", getattr(self, name))
        check_choice("view", self.view, VIEWS)
        if self.view == "fixed":
            box = self.world_box
            if not (isinstance(box, tuple) and len(box) == 4
                    and all(is_number(v) and math.isfinite(v) for v in box)
                    and box[0] < box[1] and box[2] < box[3]):
                fail("world_box", "view='fixed' needs (x_min, x_max, y_min, y_max) with "
                     "x_min < x_max and y_min < y_max", box)
        elif self.world_box is not None:
            fail("world_box", f"is only used with view='fixed' (view is {self.view!r})",
                 self.world_box)
        check_positive("margin", self.margin, allow_zero=True)
        for name in ("min_span", "covariance_sigma"):
            check_positive(name, getattr(self, name))
        if self.body_scale is not None:
            check_positive("body_scale", self.body_scale)
        for name in ("show_sensing", "show_trails", "show_landmarks", "show_covariance",
                     "show_formation", "show_paths", "show_grid", "show_text",
                     "show_obstacles", "show_lidar"):
            check_flag(name, getattr(self, name))
        check_choice("text_corner", self.text_corner, CORNERS)
        if not (self.controller_name is None or isinstance(self.controller_name, str)):
            fail("controller_name", "must be a str or None", self.controller_name)
        check_instance("palette", self.palette, Palette)
