"""The command line's shared argument checks: numeric types and the Ray flags.

Every numeric option of ``etsc-gym`` (and of its sub-commands in other modules, such as
``etsc-gym benchmark``) is checked when it is parsed, with a message naming the valid range;
:func:`ray_flags_problem` checks the ``--serial`` / ``--address`` / ``--workers`` combination
of the commands that run on Ray.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

__all__ = [
    "negative_float",
    "nonnegative_float",
    "nonnegative_int",
    "number_type",
    "positive_float",
    "positive_int",
    "ray_flags_problem",
    "unit_float",
]


def number_type(
    kind: type, low: float | None, high: float | None, low_open: bool, high_open: bool
) -> Any:
    """An argparse type: a finite int/float within the bounds, else a message naming them."""
    if low is not None and high is not None:
        valid = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    elif low is not None:
        valid = f"{'>' if low_open else '>='} {low:g}"
    elif high is not None:
        valid = f"{'<' if high_open else '<='} {high:g}"
    else:
        valid = "finite"
    name = "an int" if kind is int else "a number"

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {name} {valid}, got {text!r}") from None
        ok = math.isfinite(value)
        if ok and low is not None:
            ok = value > low if low_open else value >= low
        if ok and high is not None:
            ok = value < high if high_open else value <= high
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {name} {valid}, got {text!r}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in "invalid <type> value"
    return parse


positive_int = number_type(int, 1, None, False, False)
nonnegative_int = number_type(int, 0, None, False, False)
positive_float = number_type(float, 0.0, None, True, False)
nonnegative_float = number_type(float, 0.0, None, False, False)
negative_float = number_type(float, None, 0.0, False, True)
unit_float = number_type(float, -1.0, 1.0, False, False)


def ray_flags_problem(serial: bool, address: str | None, workers: int | None) -> str | None:
    """What is wrong with --serial / --address / --workers together, or None when nothing is."""
    if serial and (address is not None or workers is not None):
        return "--serial runs without Ray; drop --address/--workers"
    if address is not None and workers is not None:
        return "--workers sets the local Ray instance; with --address the cluster decides"
    if workers is not None and workers < 1:
        return f"--workers must be >= 1, got {workers}"
    return None
