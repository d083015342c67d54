"""Defects a new user hit: reset noise, pickling, time limits, tick consistency."""

from __future__ import annotations

import copy
import math
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

from etsc_gym.control.config import ControllerConfig
from etsc_gym.envs.march import ETSCMarchEnv
from etsc_gym.envs.registration import register_envs
from etsc_gym.model.robot import load_robot
from etsc_gym.sim.randomization import MIN_SOLE_CLEARANCE, draw_reset_state, sole_clearance
from etsc_gym.sim.simulation import MarchSimulation, SimConfig
from tests.conftest import assert_identical, step_actions

register_envs()
SHORT = 1.4  # [s] the shortest plan


# ------------------------------------------------------------------------------ reset noise
def test_largest_reset_noise_never_raises() -> None:
    """At the largest reset_noise_scale (0.5) reset() never raises and the episode steps."""
    env = ETSCMarchEnv(reset_noise_scale=0.5, episode_duration=SHORT)
    for seed in range(60):
        env.reset(seed=seed)
        for _ in range(2):
            _, reward, terminated, _, _ = env.step(env.baseline_action())
            assert math.isfinite(reward)
            if terminated:
                break


def test_reset_noise_keeps_soles_apart_and_feasible_draws_unchanged() -> None:
    """Noise draws keep the soles laterally apart; a draw that already did is used as drawn."""
    robot = load_robot()
    data = robot.model.createData()
    shrunk = 0
    for seed in range(200):
        q, v = draw_reset_state(robot, np.random.default_rng(seed), 0.5, data)
        assert sole_clearance(robot, data, q) >= MIN_SOLE_CLEARANCE
        rng = np.random.default_rng(seed)  # the plain draw, as drawn
        q_raw = robot.q_stand.copy()
        q_raw[7:] += rng.uniform(-0.5, 0.5, size=robot.n)
        assert np.array_equal(v[6:], rng.uniform(-0.5, 0.5, size=robot.n))
        if sole_clearance(robot, data, q_raw) >= MIN_SOLE_CLEARANCE:
            assert np.array_equal(q[3:], q_raw[3:])
        else:
            shrunk += 1
            assert not np.array_equal(q[7:], q_raw[7:])
    assert 0 < shrunk < 200  # both branches ran


# ------------------------------------------------------------------------------ pickle, copy


@pytest.mark.parametrize("env_id", ["ETSCMarch-v0", "ETSCMarchPush-v0"])
def test_pickle_env_gymnasium_style(env_id: str) -> None:
    """Gymnasium's test_pickle_env: a pickled made env resets and steps like the original."""
    env = gym.make(env_id, episode_duration=SHORT)
    pickled = pickle.loads(pickle.dumps(env))
    data_equivalence(env.reset(seed=0), pickled.reset(seed=0))
    action = env.action_space.sample()
    data_equivalence(env.step(action), pickled.step(action))
    assert isinstance(pickle.dumps(env.unwrapped), bytes)
    env.close()
    pickled.close()


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
@pytest.mark.parametrize("action_mode", ["residual", "select"])
def test_copy_mid_episode_is_bitwise_the_original(how: str, action_mode: str) -> None:
    """A copy made mid-episode steps bitwise like the original (obs, rewards, infos)."""
    env = ETSCMarchEnv(
        action_mode=action_mode,
        episode_duration=SHORT,
        push_force=80.0,
        push_interval=(0.3, 0.5),
        mass_randomization=0.1,
        friction_range=(0.5, 1.0),
        touchdown_velocity_range=(-0.8, -0.3),
        observation_noise=0.01,
        reset_noise_scale=0.05,
    )
    rng = np.random.default_rng(7)
    env.reset(seed=1)  # a first episode, so the copy cannot lean on a fresh env's state
    step_actions(env, [rng.uniform(-0.05, 0.05, env.action_space.shape) for _ in range(10)])
    env.reset(seed=2)
    step_actions(env, [rng.uniform(-0.05, 0.05, env.action_space.shape) for _ in range(25)])
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    actions = [rng.uniform(-0.05, 0.05, env.action_space.shape) for _ in range(45)]
    a, b = step_actions(env, actions), step_actions(twin, actions)
    assert len(a) == len(b) >= 10
    for x, y in zip(a, b, strict=True):
        assert_identical(x, y)
    assert np.array_equal(env.sim.data.qpos, twin.sim.data.qpos)
    assert env.np_random.random() == twin.np_random.random()


# ------------------------------------------------------------------------------ time limits
@pytest.mark.parametrize(
    ("kwargs", "steps"),
    [({"control_ticks_per_step": 5}, 600), ({"episode_duration": 10.0}, 500)],
)
def test_time_limit_follows_the_plan(kwargs: dict[str, Any], steps: int) -> None:
    """gym.make with another step length or duration runs the whole plan, then truncates."""
    env = gym.make("ETSCMarch-v0", **kwargs)
    unwrapped: Any = env.unwrapped
    assert unwrapped.n_steps == steps
    env.reset(seed=0)
    zero = unwrapped.baseline_action()
    for i in range(steps):
        _, _, terminated, truncated, info = env.step(zero)
        assert not terminated and truncated == (i == steps - 1), i
    duration = kwargs.get("episode_duration", 6.0)
    assert info["time"] == pytest.approx(duration)
    env.close()


# ------------------------------------------------------------------------------ tick length
@pytest.mark.parametrize(("decimation", "control_dt"), [(4, 0.002), (2, 0.004), (1, 0.002)])
def test_tick_and_control_dt_must_agree(decimation: int, control_dt: float) -> None:
    """A control tick (decimation x timestep) other than control_dt is a ValueError naming both."""
    with pytest.raises(ValueError, match=r"control_decimation.*control_dt"):
        MarchSimulation(
            ControllerConfig(control_dt=control_dt),
            sim=SimConfig(control_decimation=decimation),
            log=False,
        )


def test_consistent_tick_lengths_are_accepted() -> None:
    """decimation x 1 ms == control_dt is valid (4 ms ticks with a 4 ms controller run)."""
    sim = MarchSimulation(
        ControllerConfig(control_dt=0.004), sim=SimConfig(control_decimation=4), log=False
    )
    assert sim.dt == pytest.approx(0.004)
    assert sim.control_step() is not None
