"""Shared fixtures: the robot and seeded random states near the working range."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from etsc_gym.model import Robot, load_robot

N_RANDOM = 20


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_robot()


def random_state(
    robot: Robot, seed: int, joint_spread: float = 0.3
) -> tuple[np.ndarray, np.ndarray]:
    """A pinocchio (q, v): standing pose plus noise, random base pose and random velocity."""
    rng = np.random.default_rng(seed)
    q = robot.q_stand.copy()
    q[0:3] += rng.normal(scale=0.3, size=3)
    q[3:7] = pin.Quaternion(pin.exp3(rng.normal(scale=0.5, size=3))).coeffs()
    q[7:] += rng.uniform(-joint_spread, joint_spread, size=robot.n)
    v = rng.normal(scale=1.0, size=robot.nv)
    return q, v


@pytest.fixture(params=range(N_RANDOM), ids=lambda s: f"seed{s}")
def state_seed(request: pytest.FixtureRequest) -> int:
    return int(request.param)


def assert_identical(a: Any, b: Any) -> None:
    """Nested arrays, tuples, lists, dicts and scalars are equal bit for bit (same dtypes)."""
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_identical(x, y)
    elif isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_identical(a[k], b[k])
    else:
        assert a == b, (a, b)
