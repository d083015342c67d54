"""Checks of the plan's inputs: finite numbers, arrays, rotations and (left, right) pairs.

Each returns the checked value or raises a ValueError naming ``owner.name``.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

import numpy as np

ROT_TOL = 1e-6  # tolerance on R^T R = I and det R = 1 of a rotation


def finite_float(owner: str, name: str, value: Any) -> float:
    """``value`` as a finite float, or ValueError naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ValueError(f"{owner}.{name} must be a finite real number, got {value!r}")
    return float(value)


def float_array(owner: str, name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a read-only finite float array of ``shape``, or ValueError."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{owner}.{name} must be a finite float array of shape {shape}, got {value!r}"
        ) from exc
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{owner}.{name} must be a finite float array of shape {shape}, got {value!r}"
        )
    arr.flags.writeable = False
    return arr


def rotation_matrix(owner: str, name: str, value: Any) -> np.ndarray:
    """``value`` as a read-only rotation matrix (orthonormal, det +1), or ValueError."""
    R = float_array(owner, name, value, (3, 3))
    if not np.allclose(R.T @ R, np.eye(3), atol=ROT_TOL) or abs(np.linalg.det(R) - 1.0) > ROT_TOL:
        raise ValueError(
            f"{owner}.{name} must be a rotation matrix (R^T R = I, det R = +1 within "
            f"{ROT_TOL}), got {value!r}"
        )
    return R


def left_right(owner: str, name: str, value: Any) -> tuple[Any, Any]:
    """``value`` as a 2-tuple (left, right), or ValueError."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{owner}.{name} must be a (left, right) pair, got {value!r}")
    return value[0], value[1]
