"""Checks of user-given numbers, shared by the configs and the environments.

Each returns the value as a float (pair) or raises a ValueError that names the argument, the
valid interval and the value given; bools are not numbers here.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

__all__ = ["finite_pair", "finite_real"]


def _interval(lo: float, hi: float, hi_open: bool) -> str:
    return f"[{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _in(x: Any, lo: float, hi: float, hi_open: bool) -> bool:
    if not isinstance(x, Real) or isinstance(x, bool) or not math.isfinite(float(x)):
        return False
    v = float(x)
    return v >= lo and (v < hi if hi_open else v <= hi)


def finite_real(name: str, value: Any, lo: float, hi: float, hi_open: bool = False) -> float:
    """A finite number in [lo, hi] ([lo, hi) if `hi_open`)."""
    if not _in(value, lo, hi, hi_open):
        raise ValueError(
            f"{name} must be a finite number in {_interval(lo, hi, hi_open)}, got {value!r}"
        )
    return float(value)


def finite_pair(
    name: str, value: Any, lo: float, hi: float, hi_open: bool = False
) -> tuple[float, float]:
    """A pair (a, b) of finite numbers with lo <= a <= b <= hi (< hi if `hi_open`)."""
    ok = isinstance(value, (tuple, list)) and len(value) == 2
    ok = ok and all(_in(x, lo, hi, hi_open) for x in value)
    ok = ok and float(value[0]) <= float(value[1])
    if not ok:
        raise ValueError(
            f"{name} must be a pair (lo, hi) of finite numbers with lo <= hi, both in "
            f"{_interval(lo, hi, hi_open)}, got {value!r}"
        )
    return float(value[0]), float(value[1])
