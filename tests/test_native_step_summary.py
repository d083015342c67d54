"""The env step's summary computed in C++ (``_native.run_step``) against the Python glue.

On the native backend the env takes the step summary (the reward sums, foot slip, pushes) and
the last tick's norms (‖δ_G‖, ‖δ_C‖, ‖Λ̃_N‖_F) from the compiled run; the Python
:func:`summarize_ticks` and ``etsc_gym.envs.march.diagnostics`` stay the reference. The compiled
summary equals the Python one of the same rows at every step, and an env on the compiled glue
returns what an env on the Python glue returns for the same native ticks.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers the envs)
import etsc_gym.envs.march.env as env_module
import etsc_gym.envs.march.spaces as spaces_module
from etsc_gym.control.config import CONTROLLERS
from etsc_gym.control.native import NativeController, native_available, native_module
from etsc_gym.dynamics import extended as ext
from etsc_gym.envs.march.rewards import StepSummary, step_summary, summarize_ticks
from etsc_gym.envs.march.spaces import ACTION_MODES, SELECT_CONTROLLERS
from etsc_gym.sim.randomization import Randomization
from etsc_gym.sim.records import SUMMARY_COLUMNS, SUMMARY_WIDTH, Measured
from etsc_gym.sim.simulation import MarchSimulation, SimObservation

_OK, _WHY = native_available()
pytestmark = pytest.mark.skipif(not _OK, reason=f"etsc_gym._native is not built: {_WHY}")

#: Pushes early and often, so that the compared steps hold pushed ticks.
PUSHY = Randomization(
    push_force=100.0,
    push_interval=(0.6, 0.9),
    touchdown_velocity_range=(-1.0, -0.3),
    mass_randomization=0.1,
    friction_range=(0.5, 1.0),
)
_SUMS = (
    "com",
    "slip",
    "null",
    "torque",
    "com_sq",
    "null_sq",
    "tau_sq",
    "foot_slip",
    "foot_slip_speed",
)


def test_summary_layout_matches_the_module() -> None:
    """The module's SUMMARY_COLUMNS are the layout etsc_gym.sim reads."""
    mod = native_module()
    assert tuple(tuple(c) for c in mod.SUMMARY_COLUMNS) == SUMMARY_COLUMNS
    assert mod.SUMMARY_WIDTH == SUMMARY_WIDTH


def _assert_summary_close(native: StepSummary, python: StepSummary) -> None:
    assert native.ticks == python.ticks
    for name in _SUMS:
        a, b = getattr(native, name), getattr(python, name)
        assert a == pytest.approx(b, rel=1e-12, abs=1e-12), name
    assert native.push_active == python.push_active
    assert np.array_equal(native.push_force, python.push_force)  # moved, not computed
    assert native.last_output is python.last_output
    assert native.last_measured is python.last_measured


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_compiled_summary_equals_summarize_ticks(kind: str) -> None:
    """At every step of a pushed march the compiled summary is summarize_ticks of its rows."""
    from etsc_gym.control.config import ControllerConfig

    sim = MarchSimulation(controller=ControllerConfig(kind=kind), log=False, backend="native")
    sim.reset(draw=PUSHY.draw(np.random.default_rng(3), 6.0, -0.5))
    tau_max = np.asarray(sim.robot.torque_limits, dtype=float)
    rng = np.random.default_rng(0)
    pushed = 0
    for _ in range(150):
        residual = rng.uniform(-0.5, 0.5, size=sim.robot.nv)
        run = sim.run_ticks(10, residual, tau_max)
        assert run.summary is not None
        native, python = step_summary(run, tau_max), summarize_ticks(run, tau_max)
        assert native == StepSummary(**vars(native))  # every field set (made without __init__)
        _assert_summary_close(native, python)
        pushed += python.push_active
        out = run.last_output
        assert native.norms is not None and out is not None
        d_G, d_C, L_N = native.norms
        assert d_G == pytest.approx(float(np.linalg.norm(out.delta_G)), rel=1e-9, abs=1e-9)
        L = float(np.linalg.norm(ext.null_task_inertia(out.space.T_E_inv, out.state.M_xi, 4)))
        assert abs(L_N - L) <= 1e-9 * max(1.0, L)
        assert run.last_measured is not None
        planned = out.lambda_tilde[:12].reshape(2, 6)[:, :3]
        gap = float(np.linalg.norm(planned - run.last_measured.wrenches[:, :3]))
        assert d_C == pytest.approx(gap, rel=1e-9, abs=1e-9)
        assert native.sigma_min == sim.controller.task_jacobian_sigma_min()  # moved: bitwise
        if sim.fell:
            break
    assert pushed > 0  # the comparison covered pushed steps


def test_run_step_without_tau_max_has_no_summary() -> None:
    """A run not given the motor limits carries no summary (the Python summary is used)."""
    sim = MarchSimulation(log=False, backend="native")
    run = sim.run_ticks(10)
    assert run.summary is None
    tau_max = np.asarray(sim.robot.torque_limits, dtype=float)
    assert step_summary(run, tau_max).norms is None


def test_run_step_rejects_misuse() -> None:
    """run_step checks the shapes of feet, tau_max and summary (ValueError, never a crash)."""
    sim = MarchSimulation(log=False, backend="native")
    plan = sim._tick_plan(10)
    mod = native_module()
    controller = sim.controller
    assert isinstance(controller, NativeController)
    ctl, stepper = controller._core, sim._stepper
    tau_max = np.asarray(sim.robot.torque_limits, dtype=float)

    def call(feet: Any = None, tau: Any = None, summary: Any = None) -> Any:
        return mod.run_step(
            ctl,
            stepper,
            plan.times,
            plan.flat,
            plan.planned,
            plan.foot_positions if feet is None else feet,
            plan.push,
            plan.push_on,
            -1,
            0,
            2,
            None,
            tau_max if tau is None else tau,
            np.empty((2, mod.RUN_WIDTH)),
            np.empty(SUMMARY_WIDTH) if summary is None else summary,
        )

    with pytest.raises(ValueError, match="feet must have shape"):
        call(feet=np.zeros((3, 2, 3)))
    with pytest.raises(ValueError, match="tau_max must have shape"):
        call(tau=np.ones(5))
    with pytest.raises(ValueError, match="tau_max must be finite and > 0"):
        call(tau=np.zeros(22))
    with pytest.raises(ValueError, match="summary must have shape"):
        call(summary=np.empty(3))
    with pytest.raises(TypeError):
        call(summary=np.empty(SUMMARY_WIDTH, dtype=np.float32))
    assert call()[0] == 2  # the good call still runs


def _reference_observation(self: env_module.ETSCMarchEnv) -> np.ndarray:
    """The env's observation by the reference path (copies, the planner's reference)."""
    return spaces_module.build_observation(
        self._obs_out, self.sim.observe(), self._measured, self.observation_noise, self.np_random
    )


@pytest.mark.parametrize("backend", ["native", "python"])
def test_plan_now_and_views_equal_observe(backend: str) -> None:
    """plan_now() is the planner's gait phase and planned contact now, observe_views() observe's.

    Checked after every env step of a pushed march (the native run's plan table answers then).
    """
    env = gym.make("ETSCMarchPush-v0", backend=backend, push_interval=(0.6, 0.9))
    env.reset(seed=3)
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    rng = np.random.default_rng(2)
    for _ in range(40):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-0.2, 0.2, size=28))
        ref = sim.reference_at(sim.time)
        assert sim.plan_now() == (ref.gait_phase, ref.planned_contact)
        now = sim.observe()
        views = sim.observe_views()
        fields = (
            now.joint_positions,
            now.joint_velocities,
            now.base_rotation,
            now.base_angular_velocity,
            now.null_error_integral,
        )
        for view, copy in zip(views, fields, strict=True):
            np.testing.assert_array_equal(view, copy)
        if terminated or truncated:
            break
    env.close()


def test_observation_vector_equals_build_observation() -> None:
    """observation_vector is build_observation bit for bit at random states, NaN and inf too.

    Random errors, joint states (some past the clip bounds), NaN / inf integrators, the plan
    at random times or None, measured contacts or None, with and without noise (the same
    draws from generators of one seed).
    """
    env = gym.make("ETSCMarch-v0", backend="python")
    env.reset(seed=1)
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    rng = np.random.default_rng(8)
    for trial in range(200):
        ref = sim.reference_at(float(rng.uniform(0.0, 12.0))) if trial % 4 else None
        now = SimObservation(
            time=1.0,
            joint_positions=rng.normal(0.0, 50.0, size=22),
            joint_velocities=rng.normal(0.0, 300.0, size=22),
            base_rotation=rng.normal(size=(3, 3)),
            base_angular_velocity=rng.normal(size=3),
            null_error_integral=rng.choice([np.nan, np.inf, -np.inf, 0.3, -2.0], size=4),
            reference=ref,
        )
        out: Any = None
        if trial % 3:
            out = SimpleNamespace(
                e=rng.normal(0.0, 0.5, size=24),
                e_dot=rng.normal(0.0, 5.0, size=24),
                e_N_dot=rng.choice([np.nan, 1.0, -40.0], size=4),
            )
        measured = None
        if trial % 5:
            measured = Measured(
                in_contact=(bool(trial % 2), bool(trial % 7)), wrenches=np.zeros((2, 6))
            )
        noise = 0.0 if trial % 2 else 0.05
        state = (
            now.joint_positions,
            now.joint_velocities,
            now.base_rotation,
            now.base_angular_velocity,
            now.null_error_integral,
        )
        plan = None if ref is None else (ref.gait_phase, ref.planned_contact)
        expected = spaces_module.build_observation(
            out, now, measured, noise, np.random.default_rng(trial)
        )
        got = spaces_module.observation_vector(
            out, state, plan, measured, noise, np.random.default_rng(trial)
        )
        assert got.dtype == expected.dtype == np.float32
        assert got.tobytes() == expected.tobytes(), trial
    env.close()


def test_check_action_fast_path_equals_general_path() -> None:
    """check_action's float-array path returns the general path's array, and keeps its errors.

    Random float32 / float64 actions inside and outside [-1, 1]; NaN, inf and bad shapes give
    the general path's ValueError; the caller's array is not changed.
    """
    rng = np.random.default_rng(4)
    shape = (28,)
    for dtype in (np.float32, np.float64):
        for _ in range(50):
            a = rng.uniform(-2.0, 2.0, size=shape).astype(dtype)
            before = a.copy()
            fast = spaces_module.check_action(a, shape, "residual")
            general = spaces_module._checked_action(a, shape, "residual")
            assert fast.dtype == general.dtype == np.float64
            np.testing.assert_array_equal(fast, general)
            np.testing.assert_array_equal(a, before)
            assert fast is not a
        bad = rng.uniform(-1.0, 1.0, size=shape).astype(dtype)
        bad[3] = np.nan
        with pytest.raises(ValueError, match=r"non-finite values .* indices \[3\]"):
            spaces_module.check_action(bad, shape, "residual")
        with pytest.raises(ValueError, match="shape"):
            spaces_module.check_action(np.zeros(27, dtype=dtype), shape, "residual")


def _cases() -> list[tuple[str, str]]:
    cases = []
    for mode in ACTION_MODES:
        for kind in CONTROLLERS:
            if mode == "select" and kind not in SELECT_CONTROLLERS:
                continue
            cases.append((mode, kind))
    return cases


def _assert_info_close(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        assert type(x) is type(y), key
        if isinstance(x, float):
            assert x == pytest.approx(y, rel=1e-9, abs=1e-9), key
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), key
        else:
            assert x == y, key


@pytest.mark.slow
@pytest.mark.parametrize(("action_mode", "controller"), _cases())
def test_env_compiled_glue_equals_python_glue(
    action_mode: str, controller: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On the same native ticks the env on the compiled glue returns the Python glue's step.

    The Python glue: the step summary from the tick rows, the observation from
    ``sim.observe()`` (the planner's reference) by ``build_observation``, the action checked
    by the general path. Observations bitwise (the noise draws from np_random as before), the
    reward and its terms and every info value to 1e-9 (sums in another order), the same keys
    and value types.
    """
    envs = {
        glue: gym.make(
            "ETSCMarchPush-v0",
            action_mode=action_mode,
            controller=controller,
            backend="native",
            push_interval=(0.6, 0.9),
        )
        for glue in ("compiled", "python")
    }
    first = {glue: env.reset(seed=11) for glue, env in envs.items()}
    np.testing.assert_array_equal(first["compiled"][0], first["python"][0])
    rng = np.random.default_rng(5)
    space = envs["python"].action_space
    pushed = 0
    for step in range(120):
        action = rng.uniform(-0.3, 0.3, size=space.shape).astype(space.dtype)
        compiled = envs["compiled"].step(action)
        with monkeypatch.context() as m:
            m.setattr(env_module, "step_summary", summarize_ticks)
            m.setattr(env_module, "check_action", spaces_module._checked_action)
            m.setattr(env_module.ETSCMarchEnv, "_observation", _reference_observation)
            python = envs["python"].step(action)
        assert compiled[0].dtype == python[0].dtype
        np.testing.assert_array_equal(compiled[0], python[0], err_msg=f"step {step}")
        assert compiled[1] == pytest.approx(python[1], rel=1e-9, abs=1e-9), step
        assert compiled[2:4] == python[2:4], step
        _assert_info_close(compiled[4], python[4])
        pushed += bool(python[4]["push_active"])
        if python[2] or python[3]:
            break
    assert pushed > 0
    for env in envs.values():
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize(("action_mode", "controller"), _cases())
def test_env_info_same_on_both_backends(action_mode: str, controller: str) -> None:
    """Both backends give the same info keys, value types and values to round-off, every step.

    The backends' ticks differ in arithmetic (QP round-off, amplified by the closed loop), so
    the floats are compared to 1e-5 relative to max(1, |x|) (at most 6e-7 measured, OSC);
    ``qp_iterations`` is left out (the backends' QPs are different active-set solvers).
    """
    envs = {
        b: gym.make(
            "ETSCMarchPush-v0",
            action_mode=action_mode,
            controller=controller,
            backend=b,
            push_interval=(0.6, 0.9),
        )
        for b in ("python", "native")
    }
    first = {b: env.reset(seed=11) for b, env in envs.items()}
    np.testing.assert_array_equal(first["python"][0], first["native"][0])
    rng = np.random.default_rng(5)
    space = envs["python"].action_space
    pushed = 0
    for step in range(50):
        action = rng.uniform(-0.3, 0.3, size=space.shape).astype(space.dtype)
        out = {b: env.step(action) for b, env in envs.items()}
        info_py, info_nat = out["python"][4], out["native"][4]
        assert info_py.keys() == info_nat.keys()
        for key, x in info_py.items():
            y = info_nat[key]
            assert type(x) is type(y), key
            if isinstance(x, float):
                err = abs(x - y) / max(1.0, abs(x))
                assert err <= 1e-5, (step, key, x, y)
            elif isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.shape == y.shape, key
                np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5, err_msg=key)
            elif key != "qp_iterations":  # the backends' QPs are different solvers
                assert x == y, (step, key)
        pushed += bool(info_py["push_active"])
        assert out["python"][2:4] == out["native"][2:4], step
        if out["python"][2] or out["python"][3]:
            break
    assert pushed > 0
    for env in envs.values():
        env.close()
