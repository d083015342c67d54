"""Copies of the native backend (pickle, copy.deepcopy) continue like the original.

A :class:`NativeController` pickles its configuration, its gains and the C++ core's exported
state (∫ė_N dt, the previous ẋ_N,d, the counters, the QP warm starts); a native
:class:`MarchSimulation` rebuilds its ``Stepper`` on the copy's own MjModel/MjData. So a copy
made mid-march (after touchdowns, during a push, with a residual) steps on bitwise like the
original, and so does an environment made with the native backend. Skipped (with the reason)
only if the module is not built.
"""

from __future__ import annotations

import copy
import os
import pickle
import subprocess
import sys
import textwrap
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers the environments)
from etsc_gym.control import native as native_mod
from etsc_gym.control.config import ControllerConfig, Gains
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.native import BACKEND_ENV, NativeController, native_available
from etsc_gym.control.reference import Reference
from etsc_gym.envs.march import ACTION_MODES
from etsc_gym.model import Robot
from etsc_gym.sim.randomization import EpisodeDraw, Pushes
from etsc_gym.sim.simulation import MarchSimulation
from tests.conftest import assert_identical, com_residual, step_actions

_OK, _WHY = native_available()
pytestmark = pytest.mark.skipif(not _OK, reason=f"etsc_gym._native is not built: {_WHY}")

KINDS = ("kdc", "idc", "osc", "osc_full")
MARCH = MarchConfig(duration=3.0)
#: A 40 N lateral push on the chest during [1.7, 1.9) s; the copy is made at COPY_AT, inside it.
PUSH = Pushes(np.array([1.7]), np.array([[0.0, 40.0, 0.0]]), 0.2)
COPY_AT = 1.75  # [s], after the first single supports and touchdowns
RESIDUAL = (1.6, 2.1)  # [s] a residual on the CoM rows acts in this window
TICKS_AFTER = 250
SHORT = 1.4  # [s] the shortest env plan
#: The env's kwargs of the copy tests: pushes early enough for the short plan.
ENV_KWARGS: dict[str, Any] = {"episode_duration": SHORT, "push_interval": (0.3, 0.5)}

Clone = Callable[[Any], Any]
CLONES: dict[str, Clone] = {
    "pickle": lambda obj: pickle.loads(pickle.dumps(obj)),
    "deepcopy": copy.deepcopy,
}


def _native_sim(kind: str) -> MarchSimulation:
    sim = MarchSimulation(ControllerConfig(kind=kind), march=MARCH, log=False, backend="native")
    sim.reset(draw=EpisodeDraw(touchdown_velocity=MARCH.touchdown_velocity, pushes=PUSH))
    return sim


def _march_to_copy_point(sim: MarchSimulation) -> int:
    """Step `sim` to COPY_AT; returns the number of single-stance ticks on the way."""
    single = 0
    while sim.time < COPY_AT - 1e-9:
        record = sim.control_step(com_residual(sim.time, sim.robot.nv, RESIDUAL))
        assert record is not None, "the march fell"
        single += len(record.output.contact_feet) == 1
    return single


def _run(sim: MarchSimulation, ticks: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    taus, qpos = [], []
    for _ in range(ticks):
        record = sim.control_step(com_residual(sim.time, sim.robot.nv, RESIDUAL))
        assert record is not None, "the march fell"
        taus.append(np.array(record.output.tau))
        qpos.append(sim.data.qpos.copy())
    return taus, qpos


# ---------------------------------------------------------------- the simulation
@pytest.mark.parametrize("how", sorted(CLONES))
@pytest.mark.parametrize("kind", KINDS)
def test_simulation_copy_mid_march_is_bitwise(kind: str, how: str) -> None:
    """A native simulation copied mid-march (push, residual) gives bitwise the same τ and qpos."""
    sim = _native_sim(kind)
    assert _march_to_copy_point(sim) > 0  # single supports and touchdowns came before
    assert sim.pushes.force_at(sim.time) is not None  # a push is acting at the copy
    twin = CLONES[how](sim)
    assert twin._stepper is not None and twin._stepper is not sim._stepper
    ctl, ctl_twin = sim.controller, twin.controller
    assert isinstance(ctl, NativeController) and isinstance(ctl_twin, NativeController)
    # The whole core state (integrator, counters, per-mode QP warm starts) was carried over.
    assert ctl_twin._core.export_state() == ctl._core.export_state()
    tau_a, qpos_a = _run(sim, TICKS_AFTER)
    tau_b, qpos_b = _run(twin, TICKS_AFTER)
    for a, b in zip(tau_a + qpos_a, tau_b + qpos_b, strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(sim.data.qvel, twin.data.qvel)
    assert ctl_twin._core.export_state() == ctl._core.export_state()
    assert ctl.torque_saturations == ctl_twin.torque_saturations
    assert ctl.qp.failure_reasons == ctl_twin.qp.failure_reasons


@pytest.mark.parametrize("how", sorted(CLONES))
def test_run_ticks_after_a_copy_is_bitwise(how: str) -> None:
    """A native simulation copied between run_ticks calls (push acting) runs on bitwise alike."""
    sim = _native_sim("idc")
    while sim.time < COPY_AT - 1e-9:
        assert sim.run_ticks(25).ticks == 25
    assert sim.pushes.force_at(sim.time) is not None
    twin = CLONES[how](sim)
    residual = np.zeros(sim.robot.nv)
    residual[0:3] = (0.2, -0.1, 0.05)
    for n, res in ((10, None), (40, residual), (75, None)):
        a, b = sim.run_ticks(n, res), twin.run_ticks(n, res)
        assert a.ticks == b.ticks == n
        assert np.array_equal(a.rows, b.rows)
        assert a.last_output is not None and b.last_output is not None
        assert np.array_equal(a.last_output.tau, b.last_output.tau)
    assert np.array_equal(sim.data.qpos, twin.data.qpos)
    ctl, ctl_twin = sim.controller, twin.controller
    assert isinstance(ctl, NativeController) and isinstance(ctl_twin, NativeController)
    assert ctl._core.export_state() == ctl_twin._core.export_state()


def test_copy_keeps_its_own_mujoco_data() -> None:
    """Stepping a copy of a native simulation leaves the original's MjData untouched."""
    sim = _native_sim("idc")
    for _ in range(20):
        sim.control_step()
    qpos = sim.data.qpos.copy()
    twin = copy.deepcopy(sim)
    for _ in range(20):
        assert twin.control_step() is not None
    assert np.array_equal(sim.data.qpos, qpos)
    assert not np.array_equal(twin.data.qpos, qpos)


# ---------------------------------------------------------------- the controller
Inputs = tuple[np.ndarray, np.ndarray, Reference, tuple[int, ...], np.ndarray | None]


def _march_inputs(kind: str) -> Iterator[Inputs]:
    """(q, v, reference, contact feet, residual) of each tick of the native march."""
    sim = _native_sim(kind)
    active = sim.controller
    seen: list[Inputs] = []
    compute = active.compute

    def spy(
        q: np.ndarray,
        v: np.ndarray,
        ref: Reference,
        feet: tuple[int, ...],
        xdd_residual: np.ndarray | None = None,
    ) -> Any:
        seen.append((q.copy(), v.copy(), ref, feet, xdd_residual))
        return compute(q, v, ref, feet, xdd_residual)

    active.compute = spy  # type: ignore[method-assign,assignment]
    while True:
        assert sim.control_step(com_residual(sim.time, sim.robot.nv, RESIDUAL)) is not None
        yield seen.pop()


def _tick(ctl: NativeController, inputs: Inputs) -> Any:
    q, v, ref, feet, res = inputs
    return ctl.compute(q, v, ref, feet, res)


@pytest.mark.parametrize("how", sorted(CLONES))
def test_controller_copy_keeps_the_gains_and_is_bitwise(robot: Robot, how: str) -> None:
    """A NativeController with set_gains' gains, copied mid-march, computes bitwise the same."""
    base = ControllerConfig(kind="idc")
    stream = _march_inputs("idc")
    ctl = NativeController(robot, base)
    gains = Gains(kd_null=25.0, ki_null=80.0)
    ctl.set_gains(gains)
    n_copy = round(COPY_AT / base.control_dt)
    for _ in range(n_copy):
        _tick(ctl, next(stream))
    twin = CLONES[how](ctl)
    assert twin.gains == gains and twin.config == ctl.config
    assert twin.qp_solver == ctl.qp_solver
    for _ in range(TICKS_AFTER):
        inputs = next(stream)
        a, b = _tick(ctl, inputs), _tick(twin, inputs)
        assert a.qp_status == b.qp_status
        for name in ("tau", "lambda_tilde", "delta_G", "e_N_int", "xdd_E_ref"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    prev, prev_twin = ctl.integrator_state()[1], twin.integrator_state()[1]
    assert prev is not None and prev_twin is not None and np.array_equal(prev, prev_twin)
    assert ctl.qp.solves == twin.qp.solves == n_copy + TICKS_AFTER


def test_proxqp_copy_starts_proxqp_cold_and_agrees(robot: Robot) -> None:
    """With qp_solver="proxqp" a copy continues on the same optimum (not bitwise: ProxQP cold)."""
    stream = _march_inputs("idc")
    ctl = NativeController(robot, qp_solver="proxqp")
    for _ in range(round(COPY_AT / ctl.config.control_dt)):
        _tick(ctl, next(stream))
    twin = copy.deepcopy(ctl)
    assert twin.qp_solver == "proxqp"
    scale = 0.0
    worst = 0.0
    for _ in range(100):
        inputs = next(stream)
        a, b = _tick(ctl, inputs), _tick(twin, inputs)
        assert a.qp_status == b.qp_status == "solved"
        # What does not depend on the QP is bitwise; the QP's optimum to round-off.
        assert np.array_equal(a.e_N_int, b.e_N_int)
        scale = max(scale, float(np.abs(a.tau).max()))
        worst = max(worst, float(np.abs(a.tau - b.tau).max()))
    assert worst <= 1e-8 * scale, (worst, scale)
    assert ctl.qp.solves == twin.qp.solves and ctl.qp.failures == twin.qp.failures


def test_fresh_and_reset_controllers_copy(robot: Robot) -> None:
    """A NativeController before any tick and after reset() copies and then ticks like it."""
    stream = _march_inputs("osc")
    ctl = NativeController(robot, ControllerConfig(kind="osc"))
    inputs = next(stream)
    twin = pickle.loads(pickle.dumps(ctl))
    assert np.array_equal(_tick(ctl, inputs).tau, _tick(twin, inputs).tau)
    ctl.reset()
    twin = copy.deepcopy(ctl)
    inputs = next(stream)
    assert np.array_equal(_tick(ctl, inputs).tau, _tick(twin, inputs).tau)


def test_import_state_rejects_bad_state(robot: Robot) -> None:
    """import_state raises ValueError/TypeError on a bad state (keeping its own), never crashes."""
    ctl = NativeController(robot)
    stream = _march_inputs("idc")
    for _ in range(50):
        _tick(ctl, next(stream))
    core = ctl._core
    good = core.export_state()
    bad_mode: tuple[Any, ...] = (True, [2] * 8, [0] * 8, [0] * 8, [0] * 8, False, [])
    bad: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"e_N_int": good["e_N_int"][:-1]}, ValueError, "e_N_int"),
        ({"e_N_int": [float("nan")] * len(good["e_N_int"])}, ValueError, "finite"),
        ({"qp_failures": good["qp_solves"] + 1}, ValueError, "qp_failures"),
        ({"torque_saturations": -1}, ValueError, "torque_saturations"),
        ({"qp_modes": good["qp_modes"][:2]}, ValueError, "qp_modes"),
        ({"qp_modes": [None, None, bad_mode]}, ValueError, "mode 3"),
        ({"qp_modes": [None, None, (True, [1] * 4, [0] * 4, [0] * 4, [0] * 4, False, [])]},
         ValueError, "8 entries"),
        ({"qp_modes": [None, None, (True, [1] * 8, [0] * 8, [0] * 8, [0] * 8, True, [1.0])]},
         ValueError, "last_forces"),
        ({"qp_modes": [None, None, "nope"]}, TypeError, "import_state"),
    ]  # fmt: skip
    for change, error, match in bad:
        with pytest.raises(error, match=match):
            core.import_state(**(good | change))
        assert core.export_state() == good
    # An uninitialised core, and the raw nanobind objects, which never pickle themselves.
    mod = native_mod.native_module()
    blank = mod.Controller.__new__(mod.Controller)
    with pytest.raises(TypeError), pytest.warns(RuntimeWarning, match="uninitialized"):
        blank.export_state()
    with pytest.raises(TypeError), pytest.warns(RuntimeWarning, match="uninitialized"):
        blank.import_state(**good)
    stepper = MarchSimulation(log=False, backend="native")._stepper
    for raw in (core, stepper):
        with pytest.raises(TypeError, match="pickle"):
            pickle.dumps(raw)
        with pytest.raises(TypeError, match="pickle"):
            copy.deepcopy(raw)


# ---------------------------------------------------------------- the environments


def _actions(env: Any, rng: np.random.Generator, n: int) -> list[np.ndarray]:
    space = env.action_space
    mid = (space.high + space.low) / 2.0
    half = (space.high - space.low) / 2.0
    return [(mid + 0.05 * half * rng.uniform(-1.0, 1.0, space.shape)).astype(space.dtype)
            for _ in range(n)]  # fmt: skip


def _native_env(monkeypatch: pytest.MonkeyPatch, **kwargs: Any) -> Any:
    monkeypatch.delenv(BACKEND_ENV, raising=False)  # native by the kwarg alone
    env = gym.make("ETSCMarchPush-v0", backend="native", **ENV_KWARGS, **kwargs)
    assert env.unwrapped.sim.backend == "native"  # type: ignore[attr-defined]
    return env


@pytest.mark.parametrize("how", sorted(CLONES))
@pytest.mark.parametrize("action_mode", ACTION_MODES)
def test_env_copy_mid_episode_is_bitwise(
    monkeypatch: pytest.MonkeyPatch, action_mode: str, how: str
) -> None:
    """A native env copied mid-episode gives bitwise the original's observations and rewards."""
    env = _native_env(monkeypatch, action_mode=action_mode)
    rng = np.random.default_rng(11)
    env.reset(seed=3)
    assert len(step_actions(env, _actions(env, rng, 25))) == 25
    twin = CLONES[how](env)
    actions = _actions(env, rng, 30)
    a, b = step_actions(env, actions), step_actions(twin, actions)
    assert len(a) == len(b) >= 10
    for x, y in zip(a, b, strict=True):
        assert_identical(x, y)
    assert twin.unwrapped.sim.backend == "native"
    assert np.array_equal(env.unwrapped.sim.data.qpos, twin.unwrapped.sim.data.qpos)


_CHILD = textwrap.dedent(
    """
    import pickle, sys
    {prelude}
    with open(sys.argv[1], "rb") as fh:
        env, actions = pickle.load(fh)
    out = [env.step(a) for a in actions]
    with open(sys.argv[2], "wb") as fh:
        pickle.dump((env.unwrapped.sim.backend, out), fh)
    """
)


def _child(tmp_path: Path, payload: Any, prelude: str = "") -> subprocess.CompletedProcess[str]:
    src, dst = tmp_path / "env.pkl", tmp_path / "out.pkl"
    src.write_bytes(pickle.dumps(payload))
    code = _CHILD.format(prelude=prelude)
    return subprocess.run(
        [sys.executable, "-c", code, str(src), str(dst)],
        capture_output=True,
        text=True,
        timeout=600,
        env={k: v for k, v in os.environ.items() if k != BACKEND_ENV},
    )


def test_env_unpickles_in_a_fresh_process(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A native env pickled mid-episode steps on in another process bitwise like the original."""
    env = _native_env(monkeypatch)
    rng = np.random.default_rng(5)
    env.reset(seed=4)
    step_actions(env, _actions(env, rng, 20))
    actions = _actions(env, rng, 5)
    proc = _child(tmp_path, (env, actions))
    assert proc.returncode == 0, proc.stderr
    backend, out = pickle.loads((tmp_path / "out.pkl").read_bytes())
    assert backend == "native"
    assert_identical([env.step(a) for a in actions], out)


def test_copy_without_the_native_module_raises_import_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Copying a native env where the module is absent is native_module's ImportError, no crash."""
    env = _native_env(monkeypatch)
    env.reset(seed=0)
    env.step(env.unwrapped.baseline_action())
    # In this process: the module made unimportable.
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "etsc_gym._native", None)
        m.setattr(native_mod, "_module", None)
        with pytest.raises(ImportError, match=r"etsc_gym\._native is not available.*rebuild"):
            copy.deepcopy(env)
    # In a fresh process that cannot import it.
    prelude = 'sys.modules["etsc_gym._native"] = None'
    proc = _child(tmp_path, (env, []), prelude=prelude)
    assert proc.returncode == 1, (proc.returncode, proc.stderr)  # an exception, not a signal
    assert "ImportError" in proc.stderr and "is not available" in proc.stderr, proc.stderr


# ---------------------------------------------------------------- the checkers
@pytest.mark.parametrize("mode", ACTION_MODES)
def test_checkers_pass_on_the_native_env(monkeypatch: pytest.MonkeyPatch, mode: str) -> None:
    """Gymnasium's and SB3's check_env pass on the native env (one no-spec warning only).

    The backend comes from ETSC_GYM_BACKEND here (the other env tests pass backend="native").
    """
    from gymnasium.utils.env_checker import check_env

    from etsc_gym.envs.march import ETSCMarchEnv

    monkeypatch.setenv(BACKEND_ENV, "native")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = ETSCMarchEnv(action_mode=mode, episode_duration=SHORT)
        assert env.sim.backend == "native"
        check_env(env)
        made = gym.make("ETSCMarchPush-v0", action_mode=mode, episode_duration=SHORT)
        check_env(made.unwrapped, skip_render_check=True)
    msgs = [str(w.message) for w in caught]
    assert len(msgs) == 1 and "Not able to test alternative render modes" in msgs[0], msgs
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3.check_env(ETSCMarchEnv(action_mode=mode, episode_duration=SHORT))
        sb3.check_env(gym.make("ETSCMarchPush-v0", action_mode=mode, episode_duration=SHORT))
    assert [str(w.message) for w in caught] == []
