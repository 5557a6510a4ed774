"""Field checks shared by every configuration type and argument check (numpy only).

Each check takes the field's ``name`` (as the user should read it, e.g. ``"robot.mass"`` or
``"FormationGains.damping"``) and its ``value``, and returns the value in canonical form
(Python ``float``/``int``/``bool``/``tuple``, or a float64 array) or raises an error whose
message starts ``invalid <name>:``.

* A value of the wrong *type* raises :class:`FieldTypeError`, which is both a ``TypeError``
  (what it is) and a ``ValueError`` (what every config promises: "invalid values raise
  ``ValueError`` naming the field").
* A value of the right type outside its range raises ``ValueError``.

Numbers: Python and numpy integer and floating scalars (``3``, ``np.int64(3)``,
``np.float32(1.5)``) and 0-d numeric arrays are numbers; ``bool`` (``True``, ``np.True_``) is
not, so ``True`` never passes as 1. Integer fields take integers only (``3.0`` is rejected).
NaN is never a valid number; infinity only where a check says ``allow_inf``.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from typing import Any, TypeVar

import numpy as np

__all__ = [
    "FieldTypeError", "check_array", "check_choice", "check_count", "check_counts",
    "check_covariance", "check_flag", "check_instance", "check_interval", "check_number",
    "check_pair", "check_positive", "check_probability", "fail", "is_integer", "is_number",
]

T = TypeVar("T")


class FieldTypeError(TypeError, ValueError):
    """A field holds a value of the wrong type (a ``TypeError`` and a ``ValueError``)."""


def fail(name: str, requirement: str, value: Any, *, error: type[Exception] = ValueError
         ) -> None:
    """Raise ``error("invalid <name>: <requirement>, got <value!r>")``."""
    raise error(f"invalid {name}: {requirement}, got {value!r}")


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real number in the sense of this module (NaN and inf included)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def is_integer(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer (not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_number(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """A real number (not bool, not NaN; finite unless ``allow_inf``) as a Python float."""
    if not is_number(value):
        fail(name, "must be a number", value, error=FieldTypeError)
    number = float(value)
    if math.isnan(number) or (math.isinf(number) and not allow_inf):
        fail(name, "must be a finite number" if not allow_inf else "must not be NaN", value)
    return number


def check_positive(name: str, value: Any, *, allow_zero: bool = False,
                   allow_inf: bool = False) -> float:
    """A number > 0 (``>= 0`` with ``allow_zero``), finite unless ``allow_inf``."""
    number = check_number(name, value, allow_inf=allow_inf)
    if not (number >= 0.0 if allow_zero else number > 0.0):
        bound = ">= 0" if allow_zero else "> 0"
        fail(name, f"must be a {'finite ' if not allow_inf else ''}number {bound}", value)
    return number


def check_probability(name: str, value: Any, *, allow_zero: bool = True) -> float:
    """A probability in [0, 1] (in (0, 1] without ``allow_zero``)."""
    number = check_number(name, value)
    if not ((0.0 <= number if allow_zero else 0.0 < number) and number <= 1.0):
        fail(name, f"must lie in {'[0' if allow_zero else '(0'}, 1]", value)
    return number


def check_count(name: str, value: Any, minimum: int = 0) -> int:
    """An integer (Python or numpy, not bool) >= ``minimum``, as a Python int."""
    if not is_integer(value):
        fail(name, f"must be an integer >= {minimum}", value, error=FieldTypeError)
    if value < minimum:
        fail(name, f"must be an integer >= {minimum}", value)
    return int(value)


def check_counts(name: str, value: Any, minimum: int = 1) -> tuple[int, ...]:
    """A non-empty tuple (or list) of integers >= ``minimum`` (e.g. hidden layer sizes)."""
    if not isinstance(value, (tuple, list)) or not value or not all(map(is_integer, value)):
        fail(name, f"must be a non-empty tuple of integers >= {minimum}", value,
             error=FieldTypeError)
    if min(value) < minimum:
        fail(name, f"must be a non-empty tuple of integers >= {minimum}", value)
    return tuple(int(v) for v in value)


def check_pair(name: str, value: Any, *, allow_zero: bool = True) -> tuple[float, float]:
    """A 2-tuple (or list) of finite numbers >= 0 (> 0 without ``allow_zero``), e.g. a
    diagonal gain ``diag(k1, k2)``."""
    bound = ">= 0" if allow_zero else "> 0"
    if not isinstance(value, (tuple, list)) or len(value) != 2 or not all(map(is_number, value)):
        fail(name, f"must be a tuple of two finite numbers {bound}", value, error=FieldTypeError)
    pair = tuple(float(v) for v in value)
    if not all(math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0) for v in pair):
        fail(name, f"must be a tuple of two finite numbers {bound}", value)
    return pair


def check_interval(name: str, value: Any, *, allow_zero: bool = True) -> tuple[float, float]:
    """A range ``(low, high)`` of finite numbers with ``0 <= low <= high`` (``0 < low``
    without ``allow_zero``)."""
    low, high = check_pair(name, value, allow_zero=allow_zero)
    if low > high:
        fail(name, "must be a range (low, high) with low <= high", value)
    return low, high


def check_flag(name: str, value: Any) -> bool:
    """A bool (Python or numpy), as a Python bool; 0 and 1 are not flags."""
    if not isinstance(value, (bool, np.bool_)):
        fail(name, "must be a bool", value, error=FieldTypeError)
    return bool(value)


def check_choice(name: str, value: Any, options: Collection[T]) -> T:
    """One of ``options``."""
    if value not in options:
        fail(name, f"must be one of {tuple(options)}", value)
    return value


def check_instance(name: str, value: Any, cls: type[T]) -> T:
    """An instance of ``cls``."""
    if not isinstance(value, cls):
        raise FieldTypeError(f"invalid {name}: must be a {cls.__name__}, "
                             f"got {type(value).__name__}")
    return value


def check_array(name: str, value: Any, shape: Sequence[int], *, finite: bool = True
                ) -> np.ndarray:
    """``value`` as a float64 array of exactly ``shape`` (a copy), every entry finite unless
    ``finite=False`` (for callers that name the non-finite entry themselves)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise FieldTypeError(f"invalid {name}: must be a numeric array of shape "
                             f"{tuple(shape)} ({error})") from None
    if arr.shape != tuple(shape):
        raise ValueError(f"invalid {name}: must have shape {tuple(shape)}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"invalid {name}: must be finite, entry {index} is {arr[index]}")
    return arr


def check_covariance(name: str, value: Any, dim: int, *, definite: bool = False) -> np.ndarray:
    """A symmetric positive semi-definite (or ``definite``) ``dim x dim`` covariance, returned
    symmetrised; symmetry to a relative 1e-9, eigenvalues >= -1e-12 of the largest entry."""
    arr = check_array(name, value, (dim, dim))
    scale = max(float(np.max(np.abs(arr))), 1e-300)
    if np.max(np.abs(arr - arr.T)) > 1e-9 * scale:
        raise ValueError(f"invalid {name}: must be symmetric")
    eig_min = float(np.linalg.eigvalsh(arr).min())
    if eig_min < -1e-12 * scale or (definite and eig_min <= 0.0):
        kind = "positive definite" if definite else "positive semi-definite"
        raise ValueError(f"invalid {name}: must be {kind} (smallest eigenvalue {eig_min:.3g})")
    return 0.5 * (arr + arr.T)
