"""Field checks of the settings dataclasses of :mod:`baselines` (``ValueError`` naming the
field)."""

from __future__ import annotations

from typing import Any


def positive_int(value: Any, name: str, minimum: int = 1) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"invalid field {name!r}: must be an int >= {minimum}, got {value!r}")


def positive(value: Any, name: str) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
        raise ValueError(f"invalid field {name!r}: must be a number > 0, got {value!r}")


def unit_interval(value: Any, name: str) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0.0 < value <= 1.0:
        raise ValueError(f"invalid field {name!r}: must be in (0, 1], got {value!r}")


def layer_sizes(value: Any, name: str) -> None:
    if (not isinstance(value, tuple) or not value
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value)):
        raise ValueError(f"invalid field {name!r}: must be a non-empty tuple of ints >= 1, "
                         f"got {value!r}")
