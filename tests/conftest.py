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


def com_residual(t: float, nv: int, window: tuple[float, float]) -> np.ndarray | None:
    """A residual on the CoM rows of ẍ_E^ref while t [s] is in `window`, else None."""
    if not window[0] <= t < window[1]:
        return None
    r = np.zeros(nv)
    r[0:3] = 0.3 * np.sin(20.0 * t) * np.array([1.0, -0.5, 0.2])
    return r


def step_actions(env: Any, actions: list[np.ndarray]) -> list[Any]:
    """``env.step`` of each action in turn, up to and including the first terminated step."""
    out = []
    for a in actions:
        out.append(env.step(a))
        if out[-1][2]:
            break
    return out
