"""The number checks every perception config shares: one rule and one message.

``check_number("padding", 0.2, 0.5, 4.0)`` raises
``ValueError("padding must be a number in [0.5, 4.0], got 0.2")``.
"""

from __future__ import annotations

import math

import numpy as np


def check_number(
    name: str,
    value: object,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    integer: bool = False,
) -> None:
    """Raise ``ValueError`` naming ``name``, the range and ``value`` unless ``value`` is a
    finite number (an integer if ``integer``; numpy scalars count, booleans do not) in
    ``[low, high]``, or ``(low, high]`` if ``low_open``."""
    kinds = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    ok = isinstance(value, kinds) and not isinstance(value, (bool, np.bool_))
    if ok:
        v = float(value)  # type: ignore[arg-type]
        ok = math.isfinite(v) and (low < v if low_open else low <= v) and v <= high
    if not ok:
        kind = "an integer" if integer else "a number"
        bracket = "(" if low_open else "["
        raise ValueError(f"{name} must be {kind} in {bracket}{low}, {high}], got {value!r}")
