"""Typed, validated options of the frame renderer (size, view, toggles, colours).

Pure configuration: importing this module loads no drawing library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

VIEWS = ("follow", "track", "fixed")
CORNERS = ("top-left", "top-right", "bottom-left", "bottom-right")

Color = tuple[int, int, int]


def _require(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise ValueError(f"invalid render config field {name!r}: {message}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_color(value: Any) -> bool:
    return (isinstance(value, tuple) and len(value) == 3
            and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255
                    for c in value))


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
    followers: tuple[Color, ...] = ((31, 119, 180), (255, 127, 14), (23, 190, 207),
                                    (188, 189, 34), (227, 119, 194), (140, 86, 75))

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "followers":
                _require(isinstance(value, tuple) and len(value) >= 1
                         and all(_is_color(c) for c in value), "palette.followers",
                         f"must be a non-empty tuple of (r, g, b) ints in 0..255, got {value!r}")
            else:
                _require(_is_color(value), f"palette.{f.name}",
                         f"must be an (r, g, b) tuple of ints in 0..255, got {value!r}")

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
    body_scale : drawn size of the robots relative to their true size (R = 0.5 m, d = 0.8 m,
        the leader car); below 1 the robots no longer hide the formation polygon.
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
    trail_length: int = 600
    body_scale: float = 1.0
    covariance_sigma: float = 3.0
    controller_name: str | None = None
    font_size: int = 18
    text_corner: str = "top-left"
    palette: Palette = field(default_factory=Palette)

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            _require(isinstance(value, int) and not isinstance(value, bool)
                     and 32 <= value <= 4096, name, f"must be an int in 32..4096, got {value!r}")
        _require(self.view in VIEWS, "view", f"must be one of {VIEWS}, got {self.view!r}")
        if self.view == "fixed":
            box = self.world_box
            _require(isinstance(box, tuple) and len(box) == 4 and all(map(_is_number, box))
                     and box[0] < box[1] and box[2] < box[3], "world_box",
                     f"view='fixed' needs (x_min, x_max, y_min, y_max) with x_min < x_max and "
                     f"y_min < y_max, got {box!r}")
        else:
            _require(self.world_box is None, "world_box",
                     f"is only used with view='fixed' (view is {self.view!r})")
        _require(_is_number(self.margin) and self.margin >= 0, "margin",
                 f"must be a finite number >= 0, got {self.margin!r}")
        for name in ("min_span", "covariance_sigma", "body_scale"):
            value = getattr(self, name)
            _require(_is_number(value) and value > 0, name,
                     f"must be a finite number > 0, got {value!r}")
        for name in ("show_sensing", "show_trails", "show_landmarks", "show_covariance",
                     "show_formation", "show_paths", "show_grid", "show_text"):
            _require(isinstance(getattr(self, name), bool), name,
                     f"must be a bool, got {getattr(self, name)!r}")
        for name, low in (("trail_length", 0), ("font_size", 6)):
            value = getattr(self, name)
            _require(isinstance(value, int) and not isinstance(value, bool) and value >= low,
                     name, f"must be an int >= {low}, got {value!r}")
        _require(self.text_corner in CORNERS, "text_corner",
                 f"must be one of {CORNERS}, got {self.text_corner!r}")
        _require(self.controller_name is None or isinstance(self.controller_name, str),
                 "controller_name", f"must be a str or None, got {self.controller_name!r}")
        _require(isinstance(self.palette, Palette), "palette",
                 f"must be a Palette, got {type(self.palette).__name__}")
