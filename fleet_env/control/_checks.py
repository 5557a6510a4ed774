"""Validation of controller gains: ``ValueError`` naming the offending field."""

from __future__ import annotations

import math
from typing import Any


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def check_gains(owner: str, *, positive: dict[str, Any] = (), nonnegative: dict[str, Any] = (),
                positive_pairs: dict[str, Any] = ()) -> None:
    """Raise ``ValueError("owner.field ...")`` unless every value has the required sign.

    ``positive``/``nonnegative`` hold scalars; ``positive_pairs`` hold 2-tuples (diagonal
    gains such as ``K_v = diag(k1, k2)``).
    """
    for name, value in dict(positive).items():
        if not (_is_number(value) and value > 0):
            raise ValueError(f"invalid {owner}.{name}: must be a finite number > 0, got {value!r}")
    for name, value in dict(nonnegative).items():
        if not (_is_number(value) and value >= 0):
            raise ValueError(f"invalid {owner}.{name}: must be a finite number >= 0, "
                             f"got {value!r}")
    for name, value in dict(positive_pairs).items():
        if not (isinstance(value, tuple) and len(value) == 2
                and all(_is_number(v) and v > 0 for v in value)):
            raise ValueError(f"invalid {owner}.{name}: must be a tuple of two finite numbers "
                             f"> 0 (a diagonal gain), got {value!r}")
