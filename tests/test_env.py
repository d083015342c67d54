"""ETSCMarch-v0: registration, API checkers, determinism, baseline equivalence, bad inputs."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers ETSCMarch-v0)
from etsc_gym.cli import add_evaluate_parser
from etsc_gym.control.config import ControllerConfig
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.envs.evaluate import evaluate_baseline, format_table
from etsc_gym.envs.march import (
    ACTION_MODES,
    GAIN_NAMES,
    OBSERVATION_FIELDS,
    REWARD_TERMS,
    ETSCMarchEnv,
)
from etsc_gym.envs.registration import env_specs, register_envs
from etsc_gym.sim.simulation import MarchSimulation
from tests.conftest import assert_identical

SHORT = 1.4  # [s] the shortest plan (settle + one double support + final)
#: The only checker warning left: a directly built env has no spec to make other render modes.
NO_SPEC_WARNING = "Not able to test alternative render modes"


def _messages(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught]


def _rollout(env: gym.Env, actions: list[np.ndarray], seed: int) -> list[Any]:
    out: list[Any] = [env.reset(seed=seed)]
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


# ------------------------------------------------------------------------------ registration
def test_import_is_light_and_registers() -> None:
    """`import etsc_gym` registers ETSCMarch-v0 without importing torch or stable_baselines3."""
    code = (
        "import sys, etsc_gym, gymnasium\n"
        "assert 'ETSCMarch-v0' in gymnasium.registry\n"
        "heavy = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_registration_idempotent() -> None:
    """Registering again (as a second import would) changes nothing and warns nothing."""
    before = gym.spec("ETSCMarch-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ids = register_envs()
        register_envs()
    assert "ETSCMarch-v0" in ids
    assert _messages(caught) == []
    assert gym.spec("ETSCMarch-v0") is before


def test_make_forms_and_spec() -> None:
    """Both make forms work; no TimeLimit in the spec, the env's own horizon is the plan's."""
    spec = gym.spec("ETSCMarch-v0")
    assert spec.max_episode_steps is None
    for env_id in ("ETSCMarch-v0", "etsc_gym:ETSCMarch-v0"):
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, ETSCMarchEnv)
        assert env.unwrapped.dt == pytest.approx(0.02)
        assert env.unwrapped.n_steps == 300
        assert env.metadata["render_fps"] == 50
        env.close()


def test_shipped_specs_consistent() -> None:
    """Each JSON spec leaves the horizon to the env (max_episode_steps null), 300 steps here."""
    specs = env_specs()
    assert [s["id"] for s in specs] == [
        "ETSCMarch-v0",
        "ETSCMarchG1-v0",
        "ETSCMarchG1Push-v0",
        "ETSCMarchPush-v0",
        "ETSCMarchPushHard-v0",
        "ETSCMarchPushLatency-v0",
        "ETSCMarchTalos-v0",
        "ETSCMarchTalosPush-v0",
    ]
    for spec in specs:
        assert spec["max_episode_steps"] is None
        env = gym.make(spec["id"])
        assert env.unwrapped.n_steps == 300  # type: ignore[attr-defined]
        env.close()


# ------------------------------------------------------------------------------ checkers
@pytest.mark.parametrize("mode", ACTION_MODES)
def test_gymnasium_check_env(mode: str) -> None:
    """Gymnasium's env checker passes in every action mode, with only the no-spec warning."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(ETSCMarchEnv(action_mode=mode, episode_duration=SHORT))
        # Made through the registry: render modes are checked in tests/test_env_render.py
        # ("human" needs a display).
        made = gym.make("ETSCMarch-v0", action_mode=mode, episode_duration=SHORT)
        check_env(made.unwrapped, skip_render_check=True)
    msgs = _messages(caught)
    assert len(msgs) == 1 and NO_SPEC_WARNING in msgs[0], msgs


@pytest.mark.parametrize("mode", ACTION_MODES)
def test_sb3_check_env(mode: str) -> None:
    """stable-baselines3's check_env passes in every action mode without any warning."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(ETSCMarchEnv(action_mode=mode, episode_duration=SHORT))
        check_env(gym.make("ETSCMarch-v0", action_mode=mode, episode_duration=SHORT))
    assert _messages(caught) == []


# ------------------------------------------------------------------------------ determinism
@pytest.mark.parametrize("mode", ACTION_MODES)
def test_same_seed_same_actions_identical(mode: str) -> None:
    """Same seed and actions: bitwise identical observations, rewards and infos (noisy reset)."""
    rng = np.random.default_rng(1)
    env = ETSCMarchEnv(action_mode=mode, reset_noise_scale=0.02)
    actions = [rng.uniform(-1, 1, env.action_space.shape).astype(np.float32) for _ in range(12)]
    first = _rollout(env, actions, seed=7)
    other = ETSCMarchEnv(action_mode=mode, reset_noise_scale=0.02)
    assert_identical(first, _rollout(other, actions, seed=7))
    # ... and the same env reset again with the seed reproduces it too.
    assert_identical(first, _rollout(env, actions, seed=7))
    # A different seed gives a different start when there is reset noise.
    obs_other, _ = env.reset(seed=8)
    assert not np.array_equal(obs_other, first[0][0])


def test_reset_restores_state() -> None:
    """Reset twice with one seed: identical first observations and trajectories (no noise)."""
    env = ETSCMarchEnv()
    zero = [np.zeros(28, np.float32)] * 8
    big = [np.full(28, 0.5, np.float32)] * 8
    a = _rollout(env, zero, seed=3)
    _rollout(env, big, seed=3)  # dirty the controller and simulation state
    assert_identical(a, _rollout(env, zero, seed=3))
    obs_unseeded, _ = env.reset()
    assert np.array_equal(obs_unseeded, a[0][0])  # noise 0: the start does not depend on seed


# ------------------------------------------------------------------------------ baseline
@pytest.mark.parametrize(
    ("mode", "kind"),
    [
        ("residual", "idc"),
        ("residual", "osc"),
        ("gains", "kdc"),
        ("select", "osc"),
        ("select", "kdc"),
    ],
)
def test_baseline_action_is_plain_simulation(mode: str, kind: str) -> None:
    """The baseline action reproduces MarchSimulation run alone, bitwise (qpos, qvel, time)."""
    steps = 25
    env = ETSCMarchEnv(action_mode=mode, controller=kind, episode_duration=3.0)
    env.reset(seed=123)
    action = env.baseline_action()
    if mode != "select":
        assert not action.any()
    for _ in range(steps):
        env.step(action)
    sim = MarchSimulation(
        ControllerConfig(kind=kind), MarchConfig(duration=3.0, touchdown_velocity=-0.5), log=False
    )
    for _ in range(steps * env.control_ticks_per_step):
        assert sim.control_step() is not None
    data = env.unwrapped.sim.data  # type: ignore[attr-defined]
    assert np.array_equal(data.qpos, sim.data.qpos)
    assert np.array_equal(data.qvel, sim.data.qvel)
    assert data.time == sim.data.time
    assert env.active_controller.kind == kind


def test_zero_action_is_baseline_with_reset_noise() -> None:
    """With reset noise, the zero action is MarchSimulation reset at the same noisy state."""
    from gymnasium.utils.seeding import np_random

    env = ETSCMarchEnv(reset_noise_scale=0.02, episode_duration=2.0)
    env.reset(seed=5)
    for _ in range(15):
        env.step(np.zeros(28, np.float32))
    replay = ETSCMarchEnv(reset_noise_scale=0.02, episode_duration=2.0)
    replay._np_random, _ = np_random(5)  # the generator reset(seed=5) draws from
    q, v = replay._initial_state()
    assert q is not None and v is not None and not np.array_equal(q, env.robot.q_stand)
    sim = MarchSimulation(ControllerConfig(kind="idc"), MarchConfig(duration=2.0), log=False)
    sim.reset(q, v)
    for _ in range(150):
        assert sim.control_step() is not None
    assert np.array_equal(env.sim.data.qpos, sim.data.qpos)


def test_first_observation_is_first_tick_evaluation() -> None:
    """The reset observation's e, ė, ė_N are exactly those the first control tick computes."""
    env = ETSCMarchEnv(control_ticks_per_step=1, reset_noise_scale=0.05)
    obs0, info0 = env.reset(seed=2)
    assert np.all(np.isfinite(obs0)) and env.observation_space.contains(obs0)
    S = env.observation_structure
    assert not obs0[S["null_error_integral"]].any()
    env.step(np.zeros(28, np.float32))
    out = env.sim.last_output
    assert out is not None
    e_scale = np.array([0.01] * 3 + [0.05] * 3 + ([0.01] * 3 + [0.05] * 3) * 2 + [0.01] * 6)
    assert np.array_equal(obs0[S["task_error"]], (out.e / e_scale).astype(np.float32))
    assert np.array_equal(obs0[S["null_error_rate"]], (out.e_N_dot / 0.1).astype(np.float32))
    assert info0["time"] == 0.0 and info0["qp_failures"] == 0


def test_observation_structure() -> None:
    """observation_structure's named slices tile the 112-dim float32 Box in documented order."""
    env = ETSCMarchEnv()
    S = env.observation_structure
    assert list(S) == [f[0] for f in OBSERVATION_FIELDS]
    start = 0
    for (name, size, *_), sl in zip(OBSERVATION_FIELDS, S.values(), strict=True):
        assert (sl.start, sl.stop) == (start, start + size), name
        start += size
    assert env.observation_space.shape == (start,) == (112,)
    assert env.observation_space.dtype == np.float32
    obs, _ = env.reset(seed=0)
    assert obs[S["gravity_in_base"]][2] == pytest.approx(-1.0, abs=1e-3)  # upright
    assert tuple(obs[S["planned_contact"]]) == (1.0, 1.0)
    np.testing.assert_allclose(obs[S["joint_positions"]], env.robot.q_stand[7:], atol=1e-6)
    # MuJoCo reports no supporting force yet at the reset state (soles exactly at z = 0).
    assert tuple(obs[S["measured_contact"]]) == env.sim.measure_contacts().in_contact
    obs, *_ = env.step(np.zeros(28, np.float32))
    assert tuple(obs[S["measured_contact"]]) == (1.0, 1.0)
    assert tuple(obs[S["gait_phase"]]) == (0.0, 1.0)  # standing: φ = 0


# ------------------------------------------------------------------------------ reward
@pytest.mark.parametrize("mode", ACTION_MODES)
def test_reward_is_sum_of_terms(mode: str) -> None:
    """The reward equals the sum of its info["reward_*"] terms exactly (==)."""
    env = ETSCMarchEnv(action_mode=mode, residual_scale=5.0)
    env.reset(seed=0)
    env.action_space.seed(0)
    seen_fall = False
    for _ in range(40):
        _, reward, terminated, _, info = env.step(env.action_space.sample())
        assert reward == sum(info[f"reward_{k}"] for k in REWARD_TERMS)
        assert {k for k in info if k.startswith("reward_")} == {f"reward_{k}" for k in REWARD_TERMS}
        assert math.isfinite(reward) and info["reward_com"] >= 0 and info["reward_slip"] <= 0
        if terminated:
            seen_fall = True
            assert info["reward_healthy"] == 0.0 and info["fell"]
            env.reset()
    assert seen_fall or mode != "residual"  # residual_scale 5: random residuals topple it


def test_baseline_reward_terms() -> None:
    """Baseline: reward near 6 per step (2 with the legacy kwargs), healthy 5; diagnostics set."""
    from etsc_gym.envs.march.rewards import LEGACY_REWARD_KWARGS

    legacy = ETSCMarchEnv(**LEGACY_REWARD_KWARGS)  # type: ignore[arg-type]
    legacy.reset(seed=0)
    env = ETSCMarchEnv()
    env.reset(seed=0)
    env.step(np.zeros(28, np.float32))  # the contact-settling step after the reset
    legacy.step(np.zeros(28, np.float32))
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(np.zeros(28, np.float32))
        assert not (terminated or truncated)
        assert 5.9 < reward <= 6.0
        _, old_reward, *_ = legacy.step(np.zeros(28, np.float32))
        assert 1.9 < old_reward <= 2.0
    assert info["reward_healthy"] == 5.0 and info["ticks"] == 10
    assert info["qp_status"] == "solved" and info["qp_failures"] == 0
    assert info["controller"] == "idc" and info["gains"]["kp_foot"] == 400.0
    assert info["time"] == pytest.approx(31 * 0.02)
    for key in ("delta_G_norm", "delta_C_norm", "foot_slip", "com_error_rms", "torque_rms"):
        assert math.isfinite(info[key]) and info[key] >= 0.0


def test_reward_ranks_staying_up_first() -> None:
    """Default reward: a standing step earns in [2, 6] for any action, a falling step <= 1."""
    from etsc_gym.envs.march.rewards import StepSummary, get_reward

    env = ETSCMarchEnv()
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    terminated = False
    while not terminated:  # uniform random residuals: falls within a few seconds
        _, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 28).astype(np.float32))
        assert (reward <= 1.0) if terminated else (2.0 <= reward <= 6.0)
        assert not truncated
    # The pure function at the caps: each saturated penalty stays below its weight.
    worst = StepSummary(
        ticks=10, com=0.0, slip=2000.0, null=1000.0, torque=10.0, com_sq=0.0, null_sq=0.0,
        tau_sq=0.0, foot_slip=0.0, foot_slip_speed=0.0, push_active=False,
        push_force=np.zeros(3), last_output=None, last_measured=None,
    )  # fmt: skip
    reward, terms = get_reward(worst, False, env.weights)
    assert reward == pytest.approx(5.0 - 200 / 201 - 100 / 101 - 1 / 2)  # torque q <= 1
    assert terms["reward_null"] == pytest.approx(-100 / 101)
    linear, _ = get_reward(worst, False, env.weights, "linear")
    assert linear == pytest.approx(5.0 - 200 - 100 - 1)


# ------------------------------------------------------------------------------ actions
def test_gains_action_sets_gains() -> None:
    """Gains mode: gain = nominal * gain_range ** a; zero is exactly the nominal gains."""
    env = ETSCMarchEnv(action_mode="gains", gain_range=4.0)
    env.reset(seed=0)
    a = np.zeros(10, np.float32)
    a[GAIN_NAMES.index("kp_com")] = 1.0
    a[GAIN_NAMES.index("ki_null")] = -0.5
    _, _, _, _, info = env.step(a)
    assert info["gains"]["kp_com"] == pytest.approx(400.0)
    assert info["gains"]["ki_null"] == pytest.approx(50.0)
    assert info["gains"]["kd_foot"] == 40.0
    env.step(np.zeros(10, np.float32))
    assert env.active_controller.gains == env.nominal_gains


def test_select_switches_and_resets_controller() -> None:
    """Select mode: thirds of a[0] pick KDC/IDC/OSC; a switch resets the newly active one."""
    env = ETSCMarchEnv(action_mode="select")
    env.reset(seed=0)
    resets: list[str] = []
    for kind, c in env.controllers.items():
        original = c.reset
        c.reset = lambda kind=kind, original=original: (resets.append(kind), original())  # type: ignore[method-assign, misc, assignment, func-returns-value]
    a = np.zeros(11, np.float32)
    for a0, kind in [(-1.0, "kdc"), (-0.34, "kdc"), (-0.33, "idc"), (0.3, "idc"), (0.34, "osc")]:
        a[0] = a0
        _, _, _, _, info = env.step(a)
        assert info["controller"] == kind == env.sim.controller.kind
    assert resets == ["kdc", "idc", "osc"]
    assert len({id(c) for c in env.controllers.values()}) == 3
    assert len({id(c.robot) for c in env.controllers.values()}) == 1


def test_out_of_box_action_is_clipped() -> None:
    """An action outside [-1, 1] gives exactly the result of its clipped version."""
    env = ETSCMarchEnv()
    a = np.linspace(-3, 3, 28).astype(np.float32)
    first = _rollout(env, [a] * 3, seed=0)
    assert_identical(first, _rollout(env, [np.clip(a, -1, 1)] * 3, seed=0))


# ------------------------------------------------------------------------------ bad inputs
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"action_mode": "torque"}, "action_mode"),
        ({"controller": "pid"}, "controller"),
        ({"controller": None}, "controller"),
        ({"control_ticks_per_step": 0}, "control_ticks_per_step"),
        ({"control_ticks_per_step": 2.5}, "control_ticks_per_step"),
        ({"control_ticks_per_step": True}, "control_ticks_per_step"),
        ({"episode_duration": 1.0}, "episode_duration"),
        ({"episode_duration": float("nan")}, "episode_duration"),
        ({"touchdown_velocity": 0.0}, "touchdown_velocity"),
        ({"touchdown_velocity": 0.5}, "touchdown_velocity"),
        ({"reset_noise_scale": -0.1}, "reset_noise_scale"),
        ({"render_mode": "rgb"}, "render_mode"),
        ({"width": 0}, "width"),
        ({"height": 100000}, "height"),
        ({"com_weight": -1.0}, "com_weight"),
        ({"slip_weight": float("inf")}, "slip_weight"),
        ({"null_weight": "0.1"}, "null_weight"),
        ({"torque_weight": -0.1}, "torque_weight"),
        ({"healthy_reward": -1.0}, "healthy_reward"),
        ({"penalty_form": "cubic"}, "penalty_form"),
        ({"residual_scale": -1.0}, "residual_scale"),
        ({"gain_range": 0.5}, "gain_range"),
    ],
)
def test_bad_kwarg_value(kwargs: dict[str, Any], name: str) -> None:
    """A bad kwarg value raises ValueError naming the kwarg, the value and what is valid."""
    with pytest.raises(ValueError, match=name) as exc:
        ETSCMarchEnv(**kwargs)
    msg = str(exc.value)
    assert repr(kwargs[name]) in msg
    assert "must be" in msg


def test_bad_kwarg_name() -> None:
    """An unknown kwarg is Python's TypeError (directly and through gymnasium.make)."""
    with pytest.raises(TypeError, match="action_space"):
        ETSCMarchEnv(action_space="residual")  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        gym.make("ETSCMarch-v0", episode_length=2.0)


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.full(28, np.nan, np.float32), r"non-finite.*shape \(28,\)"),
        (np.r_[np.zeros(27), np.inf].astype(np.float32), r"non-finite.*\[27\]"),
        (np.zeros(10, np.float32), r"shape \(10,\), expected \(28,\)"),
        (np.zeros((1, 28), np.float32), r"shape \(1, 28\), expected \(28,\)"),
        ("left", r"shape \(28,\)"),
        (np.ones(28, dtype=bool), r"dtype bool"),
        ([True] * 28, r"dtype bool"),
        (np.zeros(28, dtype=object), r"dtype object"),
        (np.full(28, "0.0"), r"dtype <U3"),
    ],
)
def test_bad_action(action: Any, match: str) -> None:
    """A NaN/inf, non-numeric (bool, object, str) or mis-shaped action is a ValueError."""
    env = ETSCMarchEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_step_order_errors() -> None:
    """step() before reset() and after a termination raise RuntimeError; reset() recovers."""
    env = ETSCMarchEnv(residual_scale=20.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(28, np.float32))
    env.reset(seed=0)
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(np.ones(28, np.float32))
        if terminated:
            break
    assert terminated and not truncated and info["fell"]
    assert math.isfinite(reward)
    with pytest.raises(RuntimeError, match="terminated"):
        env.step(np.zeros(28, np.float32))
    env.reset()
    env.step(np.zeros(28, np.float32))
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"q": 0})


def test_truncation_at_plan_end() -> None:
    """The env truncates exactly when the plan ends (ceil(duration / dt) steps), as TimeLimit."""
    env = ETSCMarchEnv(episode_duration=SHORT)
    assert env.n_steps == 70
    env.reset(seed=0)
    for i in range(70):
        _, _, terminated, truncated, info = env.step(np.zeros(28, np.float32))
        assert not terminated and truncated == (i == 69)
    assert info["time"] == pytest.approx(SHORT)
    made = gym.make("ETSCMarch-v0", episode_duration=SHORT, max_episode_steps=5)
    made.reset(seed=0)
    assert [made.step(np.zeros(28, np.float32))[3] for _ in range(5)] == [False] * 4 + [True]


def test_random_actions_10k_steps() -> None:
    """10k steps of random actions in all modes finish without exception, rewards finite."""
    envs = [
        ETSCMarchEnv(action_mode=mode, control_ticks_per_step=1, episode_duration=SHORT)
        for mode in ACTION_MODES
    ]
    for i, env in enumerate(envs):
        env.reset(seed=i)
        env.action_space.seed(i)
    episodes = 0
    for step in range(10_000):
        env = envs[step % 3]
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert math.isfinite(reward) and env.observation_space.contains(obs)
        if terminated or truncated:
            episodes += 1
            env.reset()
    assert episodes >= 3


# ------------------------------------------------------------------------------ vector envs
def test_gymnasium_async_vector_env() -> None:
    """gymnasium.make_vec(..., vectorization_mode="async") with 2 envs resets and steps."""
    envs = gym.make_vec(
        "ETSCMarch-v0", num_envs=2, vectorization_mode="async", episode_duration=SHORT
    )
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape == (2, 112)
        for _ in range(3):
            obs, reward, terminated, truncated, info = envs.step(
                np.zeros((2, 28), dtype=np.float32)
            )
        assert not (terminated.any() or truncated.any())
        assert reward.shape == (2,) and np.all(np.isfinite(reward))
        assert reward[0] == reward[1]  # same deterministic task
        assert "reward_com" in info
    finally:
        envs.close()


def test_sb3_subproc_vec_env() -> None:
    """stable-baselines3's SubprocVecEnv with 2 envs resets and steps."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # SB3 starts its workers with forkserver/spawn: the "module:id" form imports etsc_gym
    # (which registers the env) in each worker.
    venv = make_vec_env(
        "etsc_gym:ETSCMarch-v0",
        n_envs=2,
        seed=0,
        vec_env_cls=SubprocVecEnv,
        env_kwargs={"episode_duration": SHORT},
    )
    try:
        obs = venv.reset()
        assert obs.shape == (2, 112)  # type: ignore[union-attr]
        for _ in range(3):
            obs, reward, done, infos = venv.step(np.zeros((2, 28), dtype=np.float32))
        assert reward.shape == (2,) and np.all(np.isfinite(reward)) and not done.any()
        assert all("reward_com" in i for i in infos)
    finally:
        venv.close()


# ------------------------------------------------------------------------------ evaluate
def test_evaluate_command(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    """`evaluate` prints a per-episode table with a mean and writes the metrics as JSON."""
    parser = argparse.ArgumentParser(prog="etsc-gym")
    sub = parser.add_subparsers(dest="command", required=True)
    add_evaluate_parser(sub)
    out = tmp_path / "m.json"
    args = parser.parse_args(
        [
            *("evaluate", "--controller", "kdc", "--episodes", "2", "--seed", "4"),
            *("--episode-duration", str(SHORT), "--json", str(out)),
        ]
    )
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "KDC" in printed and "CoM RMS [mm]" in printed and "\nmean" in printed
    payload = json.loads(out.read_text())
    assert payload["controller"] == "kdc" and len(payload["episodes"]) == 2
    ep = payload["episodes"][0]
    assert ep["length"] == 70 and ep["fell"] is False and ep["controller"] == "kdc"
    assert 0 < ep["com_error_rms_m"] < 0.01 and ep["qp_failures"] == 0
    assert payload["episodes"][0] == payload["episodes"][1]  # no reset noise: deterministic
    bad = parser.parse_args(["evaluate", "--episode-duration", "0.5"])
    assert bad.func(bad) == 2
    assert "episode_duration" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["evaluate", "--episodes", "0"])


def test_evaluate_policy_argument() -> None:
    """evaluate_baseline with a zero policy equals the baseline; a policy's actions are used."""
    kwargs = {"episode_duration": SHORT}
    base = evaluate_baseline("idc", 1, 0, kwargs)
    zero = evaluate_baseline("idc", 1, 0, kwargs, policy=lambda obs: np.zeros(28, np.float32))
    assert zero == base
    pushed = evaluate_baseline("idc", 1, 0, kwargs, policy=lambda obs: np.full(28, 0.2, np.float32))
    assert pushed[0]["return"] != base[0]["return"]
    assert "mean" in format_table(base + pushed)
    with pytest.raises(ValueError, match="episodes"):
        evaluate_baseline("idc", 0, 0, kwargs)
    with pytest.raises(ValueError, match="controller"):
        evaluate_baseline("idc", 1, 0, {"controller": "kdc"})


def test_package_attributes() -> None:
    """etsc_gym.envs exposes the env class lazily and the package version stays."""
    import etsc_gym.envs

    assert etsc_gym.envs.ETSCMarchEnv is ETSCMarchEnv
    assert isinstance(etsc_gym.__version__, str)
    with pytest.raises(AttributeError):
        _ = etsc_gym.envs.NoSuchThing


@pytest.mark.parametrize("old", ["impact_velocity", "impact_velocity_range"])
def test_removed_touchdown_names_raise_naming_the_new_one(old: str) -> None:
    """The old impact_velocity argument names are a TypeError naming touchdown_velocity*."""
    with pytest.raises(TypeError, match=old.replace("impact", "touchdown")):
        ETSCMarchEnv(**{old: -0.5})  # type: ignore[arg-type]


def test_baseline_evaluation_never_imports_rl() -> None:
    """envs.evaluate (and the env) import neither etsc_gym.rl nor torch: imports go one way."""
    code = (
        "import sys; import etsc_gym.envs.evaluate, etsc_gym.envs.march, etsc_gym.cli; "
        "bad = [m for m in sys.modules if m.startswith(('etsc_gym.rl', 'torch'))]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
