"""The env's reward options: CoM kernels of several widths, a CoM penalty, a fall penalty.

``com_kernel_widths``, ``com_penalty_weight`` / ``com_penalty_form`` / ``com_huber_delta`` and
``fall_penalty`` (etsc_gym.envs.march.rewards.RewardOptions and get_reward): the defaults are
today's reward bitwise; each option against a direct computation from the step's tick rows.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers the envs)
import etsc_gym.envs.march.env as env_module
from etsc_gym.envs.march import ETSCMarchEnv
from etsc_gym.envs.march.rewards import (
    COM_ERROR_SCALE,
    OPTIONAL_REWARD_TERMS,
    PENALTY_CAP,
    REWARD_TERMS,
    RewardOptions,
    StepSummary,
    com_penalty_quantity,
    com_sums,
    saturate,
    step_summary,
    summarize_ticks,
)
from etsc_gym.envs.vector import ENV_ARGUMENTS
from etsc_gym.sim.records import TicksRecord

PUSH_ID = "ETSCMarchPush-v0"
EXPLICIT_DEFAULTS: dict[str, Any] = {
    "com_kernel_widths": (0.01,),
    "com_penalty_weight": 0.0,
    "com_penalty_form": "huber",
    "com_huber_delta": 0.02,
    "fall_penalty": 0.0,
}
#: Pushes early and often, so that the compared steps hold pushed ticks.
PUSHY: dict[str, Any] = {"push_force": 150.0, "push_interval": (0.6, 0.9)}


@pytest.fixture
def captured(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[tuple[TicksRecord, StepSummary]]]:
    """The (tick record, step summary) of every env step taken while the fixture is active."""
    seen: list[tuple[TicksRecord, StepSummary]] = []

    def spy(run: TicksRecord, tau_max: np.ndarray) -> StepSummary:
        summary = step_summary(run, tau_max)
        seen.append((run, summary))
        return summary

    monkeypatch.setattr(env_module, "step_summary", spy)
    yield seen


def _legacy_reward(
    s: StepSummary, terminated: bool, w: Mapping[str, float], penalty_form: str
) -> float:
    """get_reward as it was before the reward options (a frozen copy)."""
    n = max(s.ticks, 1)
    form = saturate if penalty_form == "saturated" else float
    terms = {
        "com": w["com"] * (s.com / n),
        "slip": -w["slip"] * form(s.slip / n),
        "null": -w["null"] * form(s.null / n),
        "torque": -w["torque"] * form(s.torque / n),
        "healthy": 0.0 if terminated else w["healthy"],
    }
    reward = 0.0
    for k in REWARD_TERMS:
        reward += terms[k] if math.isfinite(terms[k]) else 0.0
    return reward


def _same(a: Any, b: Any) -> bool:
    """Bitwise the same info value (arrays, dicts, tuples, scalars)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b)) and np.asarray(a).dtype == np.asarray(b).dtype
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    return type(a) is type(b) and a == b


def _actions(env: gym.Env[Any, Any], seed: int, scale: float) -> Iterator[np.ndarray]:
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape
    assert shape is not None
    while True:
        yield rng.uniform(-scale, scale, shape).astype(np.float32)


def _norms(run: TicksRecord) -> np.ndarray:
    """(k,) ‖e_G‖ of each tick [m], by numpy."""
    return np.asarray(np.linalg.norm(run.com_error, axis=1))


# --------------------------------------------------------------------------------- defaults
def test_defaults_reproduce_the_reward_and_info_bitwise(
    captured: list[tuple[TicksRecord, StepSummary]],
) -> None:
    """At the defaults (implicit or explicit) reward and info are today's, bitwise."""
    envs = [gym.make(PUSH_ID, **PUSHY), gym.make(PUSH_ID, **PUSHY, **EXPLICIT_DEFAULTS)]
    for env in envs:
        env.reset(seed=3)
    inner = envs[0].unwrapped
    assert isinstance(inner, ETSCMarchEnv)
    pushed = 0
    for step, action in zip(range(60), _actions(envs[0], 1, 0.3), strict=False):
        results = [env.step(action) for env in envs]
        _, summary = captured[-2]  # the first env's step
        terminated = results[0][2]
        legacy = _legacy_reward(summary, terminated, inner.weights, inner.penalty_form)
        assert results[0][1] == legacy == results[1][1], step
        assert {k for k in results[0][4] if k.startswith("reward_")} == {
            f"reward_{k}" for k in REWARD_TERMS
        }
        assert _same(results[0][4], results[1][4]), step
        np.testing.assert_array_equal(results[0][0], results[1][0])
        pushed += bool(results[0][4]["push_active"])
        if terminated or results[0][3]:
            break
    assert pushed > 0
    for env in envs:
        env.close()


def test_one_width_equals_the_legacy_kernel(
    captured: list[tuple[TicksRecord, StepSummary]],
) -> None:
    """One 1 cm width: com_sums is summarize_ticks' CoM sum bitwise (the native one to 1e-12)."""
    env = gym.make(PUSH_ID, **PUSHY)
    env.reset(seed=5)
    for _, action in zip(range(40), _actions(env, 2, 0.3), strict=False):
        env.step(action)
    tau_max = env.unwrapped._tau_max  # type: ignore[attr-defined]
    for run, native in captured:
        python = summarize_ticks(run, tau_max)
        assert com_sums(run, RewardOptions()).kernel == python.com
        assert com_sums(run, RewardOptions((COM_ERROR_SCALE,) * 2)).kernel == python.com
        assert python.com == pytest.approx(native.com, rel=1e-12, abs=1e-12)
        given = com_sums(run, RewardOptions(), default_com=native.com)
        assert given.kernel == native.com  # the env's default path: the summary's own sum
    env.close()


def test_two_equal_widths_give_the_default_com_term(
    captured: list[tuple[TicksRecord, StepSummary]],
) -> None:
    """Widths (0.01, 0.01) give the default reward_com (to round-off) and the same dynamics."""
    envs = [gym.make(PUSH_ID, **PUSHY), gym.make(PUSH_ID, **PUSHY, com_kernel_widths=[0.01] * 2)]
    for env in envs:
        env.reset(seed=7)
    for _, action in zip(range(30), _actions(envs[0], 3, 0.3), strict=False):
        a, b = (env.step(action) for env in envs)
        np.testing.assert_array_equal(a[0], b[0])
        com_a, com_b = a[4]["reward_com"], b[4]["reward_com"]
        assert com_b == pytest.approx(com_a, rel=1e-12, abs=1e-12)
        assert b[1] == pytest.approx(a[1], rel=1e-12, abs=1e-12)
    for env in envs:
        env.close()


# ------------------------------------------------------------------------ CoM kernels, penalty
def _direct_penalty(e: np.ndarray, form: str, delta: float) -> np.ndarray:
    """The per-tick CoM penalty of the norms `e` [m], written out with numpy."""
    x = e / 0.01
    d = delta / 0.01
    q = {"l2": x**2, "l1": x, "huber": np.where(x <= d, x**2 / (2 * d), x - d / 2)}[form]
    return np.minimum(q, PENALTY_CAP)


@pytest.mark.parametrize(
    ("form", "delta"), [("huber", 0.02), ("huber", 0.002), ("l2", 0.02), ("l1", 0.02)]
)
def test_multi_width_kernel_and_penalty_match_a_direct_computation(
    form: str, delta: float, captured: list[tuple[TicksRecord, StepSummary]]
) -> None:
    """reward_com and reward_com_penalty equal numpy's formulas of the step's ‖e_G‖ (1e-12)."""
    widths = (0.005, 0.02, 0.08)
    kwargs: dict[str, Any] = {
        "com_weight": 2.0,
        "com_penalty_weight": 0.5,
        "com_penalty_form": form,
    }
    env = gym.make(PUSH_ID, **PUSHY, **kwargs, com_kernel_widths=widths, com_huber_delta=delta)
    env.reset(seed=9)
    beyond = 0
    for step, action in zip(range(60), _actions(env, 4, 0.5), strict=False):
        _, _, terminated, truncated, info = env.step(action)
        run, _ = captured[-1]
        e = _norms(run)
        n = max(run.ticks, 1)
        kernel = np.mean([np.exp(-((e / w) ** 2)) for w in widths], axis=0)
        com = 2.0 * float(np.sum(kernel)) / n
        penalty = -0.5 * float(np.sum(_direct_penalty(e, form, delta))) / n
        assert info["reward_com"] == pytest.approx(com, rel=1e-12, abs=1e-14), step
        assert info["reward_com_penalty"] == pytest.approx(penalty, rel=1e-12, abs=1e-14), step
        assert info["reward_com_penalty"] <= 0.0
        assert "reward_fall" not in info  # fall_penalty 0: not reported
        beyond += int(np.sum(e > delta))
        if terminated or truncated:
            break
    assert beyond > 0  # the linear branch (and l1 / l2 beyond delta) was exercised
    env.close()


def test_options_on_the_python_backend_match_a_direct_computation(
    captured: list[tuple[TicksRecord, StepSummary]],
) -> None:
    """On the Python backend too, the options' terms are numpy's formulas of the tick rows."""
    widths = (0.005, 0.02)
    env = ETSCMarchEnv(backend="python", com_kernel_widths=widths, com_penalty_weight=1.0)
    env.reset(seed=0)
    for _ in range(4):
        _, _, _, _, info = env.step(env.baseline_action())
        run, _ = captured[-1]
        assert run.summary is None and run.ticks == 10  # the Python path: no native summary
        e = _norms(run)
        kernel = np.mean([np.exp(-((e / w) ** 2)) for w in widths], axis=0)
        pen = _direct_penalty(e, "huber", 0.02)
        assert info["reward_com"] == pytest.approx(np.sum(kernel) / 10, rel=1e-12)
        assert info["reward_com_penalty"] == pytest.approx(-np.sum(pen) / 10, rel=1e-12, abs=1e-15)
    env.close()


def test_penalty_quantity_shapes() -> None:
    """Huber: x² / (2d) then x - d / 2, continuous with slope 1 at d; l1, l2; capped at 100."""
    d = 0.02
    at = com_penalty_quantity(d, "huber", d)
    assert at == pytest.approx(1.0)  # x = d = 2: d / 2 = 1 on both branches
    assert com_penalty_quantity(d + 0.01, "huber", d) == pytest.approx(at + 1.0)
    assert com_penalty_quantity(0.01, "huber", d) == pytest.approx(0.25)
    assert com_penalty_quantity(0.03, "l2", d) == pytest.approx(9.0)
    assert com_penalty_quantity(0.03, "l1", d) == pytest.approx(3.0)
    for form in ("huber", "l2", "l1"):
        assert com_penalty_quantity(0.0, form, d) == 0.0
        assert com_penalty_quantity(100.0, form, d) == PENALTY_CAP


# ----------------------------------------------------------------------------- fall penalty
def test_fall_penalty_is_paid_exactly_on_the_terminating_step() -> None:
    """reward_fall is -fall_penalty on a fall's terminating step and 0 on every other step."""
    kwargs: dict[str, Any] = {"residual_scale": 5.0}
    envs = [gym.make(PUSH_ID, **kwargs), gym.make(PUSH_ID, **kwargs, fall_penalty=3.0)]
    for env in envs:
        env.reset(seed=0)
    terminated = False
    for steps, action in enumerate(_actions(envs[0], 0, 1.0), 1):  # scale 5: it falls
        (o0, r0, t0, tr0, i0), (o1, r1, t1, tr1, i1) = (env.step(action) for env in envs)
        np.testing.assert_array_equal(o0, o1)
        assert (t0, tr0) == (t1, tr1)
        assert "reward_fall" not in i0
        terminated = t1
        assert i1["reward_fall"] == (-3.0 if terminated else 0.0)
        assert r1 == r0 + i1["reward_fall"]  # summed last, on top of the default reward
        assert i1["reward_healthy"] == (0.0 if terminated else i0["reward_healthy"])
        if terminated or tr1 or steps >= 300:
            break
    assert terminated and i1["fell"] and not tr1
    for env in envs:
        env.close()


def test_no_fall_penalty_on_truncation() -> None:
    """An episode that ends by its time limit pays no fall penalty on its last step."""
    env = ETSCMarchEnv(episode_duration=1.4, fall_penalty=3.0)
    env.reset(seed=0)
    truncated = terminated = False
    while not (truncated or terminated):
        _, _, terminated, truncated, info = env.step(env.baseline_action())
        assert info["reward_fall"] == 0.0
    assert truncated and not terminated
    env.close()


# ------------------------------------------------------------------------------ the sum
def test_reward_is_the_sum_of_its_terms_with_every_option() -> None:
    """With every option on, reward == the sum of its reward_* terms, in their order (==)."""
    env = ETSCMarchEnv(
        com_kernel_widths=(0.005, 0.02, 0.08),
        com_penalty_weight=0.3,
        com_penalty_form="l2",
        fall_penalty=2.0,
        residual_scale=5.0,
    )
    env.reset(seed=1)
    order = REWARD_TERMS + OPTIONAL_REWARD_TERMS
    falls = 0
    for action in zip(range(80), _actions(env, 6, 1.0), strict=False):
        _, reward, terminated, truncated, info = env.step(action[1])
        names = [k for k in info if k.startswith("reward_")]
        assert names == [f"reward_{k}" for k in order]
        assert reward == sum(info[k] for k in names)
        assert math.isfinite(reward)
        if terminated or truncated:
            falls += int(terminated)
            env.reset()
    assert falls > 0
    env.close()


# ------------------------------------------------------------------------------ arguments
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"com_kernel_widths": ()}, "com_kernel_widths"),
        ({"com_kernel_widths": (0.0,)}, "com_kernel_widths"),
        ({"com_kernel_widths": (0.01, -0.02)}, "com_kernel_widths"),
        ({"com_kernel_widths": (float("nan"),)}, "com_kernel_widths"),
        ({"com_kernel_widths": (0.01, 2.0)}, "com_kernel_widths"),
        ({"com_kernel_widths": (0.01, True)}, "com_kernel_widths"),
        ({"com_kernel_widths": 0.01}, "com_kernel_widths"),
        ({"com_kernel_widths": "0.01"}, "com_kernel_widths"),
        ({"com_kernel_widths": (0.01,) * 17}, "com_kernel_widths"),
        ({"com_penalty_weight": -1.0}, "com_penalty_weight"),
        ({"com_penalty_weight": float("inf")}, "com_penalty_weight"),
        ({"com_penalty_form": "cubic"}, "com_penalty_form"),
        ({"com_huber_delta": 0.0}, "com_huber_delta"),
        ({"com_huber_delta": 5.0}, "com_huber_delta"),
        ({"fall_penalty": -1.0}, "fall_penalty"),
        ({"fall_penalty": float("nan")}, "fall_penalty"),
        ({"fall_penalty": "1"}, "fall_penalty"),
    ],
)
def test_bad_reward_option_raises_naming_it(kwargs: dict[str, Any], name: str) -> None:
    """A bad reward option raises ValueError naming it, the value and the valid range."""
    with pytest.raises(ValueError, match=name) as exc:
        ETSCMarchEnv(**kwargs)
    msg = str(exc.value)
    assert repr(kwargs[name]) in msg and "must be" in msg


def test_options_are_env_arguments_and_accept_json_lists() -> None:
    """The vector env passes the options on; a JSON list of widths is a tuple of floats."""
    assert set(EXPLICIT_DEFAULTS) <= set(ENV_ARGUMENTS)
    env = ETSCMarchEnv(com_kernel_widths=[0.005, 0.02])
    assert env.reward_options.com_kernel_widths == (0.005, 0.02)
    assert ETSCMarchEnv().reward_options == RewardOptions()
    env.close()
