"""The compiled control tick (etsc_gym._native) computes what the Python controller computes.

The Python :class:`WholeBodyController` is the reference. A :class:`NativeController` runs in
lockstep with it inside recorded marches (double and single stance, touchdowns, a push, a
residual): at every tick both get the same (q, v, reference, contact feet, residual) and keep
their own integrator and QP working sets. Skipped (with the reason) only if the module is not
built.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from etsc_gym.control.config import ControllerConfig
from etsc_gym.control.controller import ControlOutput, WholeBodyController
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.native import (
    BACKEND_ENV,
    NativeController,
    make_controller,
    native_available,
    resolve_backend,
)
from etsc_gym.control.reference import flat_reference
from etsc_gym.model import Robot
from etsc_gym.sim.simulation import MarchSimulation
from tests.conftest import com_residual, random_state

_OK, _WHY = native_available()
native = pytest.mark.skipif(not _OK, reason=f"etsc_gym._native is not built: {_WHY}")

#: Controllers the native tick implements.
KINDS = ("kdc", "idc", "osc", "osc_full")
#: Fields of the output compared at every tick.
OUTPUT_FIELDS = (
    "tau", "tau_unclipped", "lambda_tilde", "delta_G", "e", "e_dot", "xdd_E_ref", "xdot_N",
    "xdot_N_d", "e_N_dot", "e_N_int", "null_velocity_error_joint", "e_N_dot_idc",
)  # fmt: skip
STATE_FIELDS = ("q", "v", "xi", "p_G", "M", "X_inv", "M_xi", "C_xi", "J_xi", "J_xi_dot")
SPACE_FIELDS = ("J_hat_T_sharp", "V_hat", "J_N", "T_E", "T_E_inv", "T_E_dot_xi", "Lambda_NN")
#: The march: 3 s (settle, double supports, two single supports and touchdowns), a lateral push
#: on the chest and a residual on the CoM rows.
MARCH = MarchConfig(duration=3.0)
PUSH = (1.7, 1.8, np.array([0.0, 40.0, 0.0]))
RESIDUAL = (2.2, 2.5)


def _lockstep(kind: str) -> tuple[dict[str, list[float]], int, int]:
    """Run the march with the Python controller and a native one in lockstep.

    Returns the per-tick errors of each field (max |native - python| over the array divided by
    the field's largest |python| over the march), the number of ticks and the number of QP
    status mismatches.
    """
    sim = MarchSimulation(ControllerConfig(kind=kind), march=MARCH, log=False, backend="python")
    pairs = lockstep_pairs(sim)
    chest = sim.model.body("chest").id
    n_ticks = round(MARCH.duration / sim.dt)
    for _ in range(n_ticks):
        t = sim.time
        sim.data.xfrc_applied[chest, 0:3] = PUSH[2] if PUSH[0] <= t < PUSH[1] else 0.0
        residual = com_residual(t, sim.robot.nv, RESIDUAL)
        assert sim.control_step(residual) is not None, "the march fell"

    return lockstep_errors(pairs)


def lockstep_pairs(sim: MarchSimulation) -> list[tuple[ControlOutput, ControlOutput]]:
    """From now on every tick of `sim`'s Python controller also runs a native one: their outputs."""
    py = sim.controller
    assert isinstance(py, WholeBodyController)
    nat = NativeController(sim.robot, py.config)
    pairs: list[tuple[ControlOutput, ControlOutput]] = []
    py_compute = py.compute

    def compute(q, v, ref, feet, xdd_residual=None):
        a = py_compute(q, v, ref, feet, xdd_residual)
        b = nat.compute(q, v, ref, feet, xdd_residual)
        pairs.append((a, b))
        return a

    py.compute = compute  # type: ignore[method-assign]
    return pairs


def lockstep_errors(
    pairs: list[tuple[ControlOutput, ControlOutput]],
) -> tuple[dict[str, list[float]], int, int]:
    """Per field, each tick's max |native - python| over the field's largest |python|."""

    def field(out: ControlOutput, name: str) -> np.ndarray:
        for obj in (out, out.state, out.space):
            if hasattr(obj, name):
                return np.asarray(getattr(obj, name))
        raise AttributeError(name)

    errors: dict[str, list[float]] = {}
    for name in OUTPUT_FIELDS + STATE_FIELDS + SPACE_FIELDS:
        scale = max(float(np.abs(field(a, name)).max()) for a, _ in pairs) or 1.0
        errors[name] = [
            float(np.abs(field(b, name) - field(a, name)).max()) / scale for a, b in pairs
        ]
    mismatches = sum(a.qp_status != b.qp_status for a, b in pairs)
    return errors, len(pairs), mismatches


@native
def test_models_equal(robot: Robot) -> None:
    """The C++ model (rebuilt from the MJCF) has the Python model's mass matrix at random q."""
    nat = NativeController(robot)
    import pinocchio as pin

    data = robot.model.createData()
    for seed in range(10):
        q, _ = random_state(robot, seed)
        M = pin.crba(robot.model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        M_native = np.asarray(nat._core.mass_matrix(q))
        np.testing.assert_allclose(M_native, M, rtol=0.0, atol=1e-13 * np.abs(M).max())


@native
@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_lockstep_march(kind: str) -> None:
    """At every tick of a march the native tick equals the Python one (to round-off, see below)."""
    errors, n_ticks, mismatches = _lockstep(kind)
    assert n_ticks == round(MARCH.duration / 0.002)
    assert mismatches == 0
    # The state, the extended maps and the task quantities: round-off at every tick.
    for name in STATE_FIELDS + SPACE_FIELDS:
        assert max(errors[name]) <= 1e-11, (name, max(errors[name]))
    for name in ("e", "e_dot", "xdot_N", "xdot_N_d"):
        assert max(errors[name]) <= 1e-11, (name, max(errors[name]))
    # The contact wrenches and the torque: λ̃, δ_G to 1e-9 and τ to 1e-8 of their largest value
    # at 99 % of the ticks (measured: λ̃ ≤ 3e-10, τ ≤ 2.3e-9: the QP's own conditioning, W_G :
    # W_C : ε = 1 : 1e-4 : 1e-8, leaves λ̃ to ~1e-7 N, which Ĵ_T^T carries into τ). The rest are
    # ticks where a friction limit makes (15) degenerate in double precision (the optimum moves
    # between corners at no resolvable change of the objective); both solvers are then optimal
    # to round-off but differ by up to ~1e-5 N (docs/native.md).
    for name, tol in (("lambda_tilde", 1e-9), ("delta_G", 1e-9), ("tau", 1e-8)):
        err = np.asarray(errors[name])
        assert np.mean(err <= tol) >= 0.99, (name, np.mean(err <= tol))
        assert err.max() <= 1e-6, (name, err.max())
    assert max(errors["xdd_E_ref"]) <= 1e-11


@native
@pytest.mark.slow
def test_closed_loop_trajectory() -> None:
    """A 10 s closed-loop march with the native IDC follows the Python one's to 1e-7."""
    runs = []
    march = MarchConfig(duration=10.0)
    for native_backend in (False, True):
        backend = "native" if native_backend else "python"
        sim = MarchSimulation(ControllerConfig(kind="idc"), march=march, log=False, backend=backend)
        qpos = []
        for _ in range(round(march.duration / sim.dt)):
            assert sim.control_step() is not None
            qpos.append(sim.data.qpos.copy())
        runs.append(np.asarray(qpos))
    dev = np.abs(runs[0] - runs[1]).max(axis=1)
    assert dev.max() <= 1e-7, dev.max()  # 5e-9 measured (docs/native.md)


# ---------------------------------------------------------------- safety: bad input raises
@native
def test_bad_input_raises(robot: Robot) -> None:
    """Every native entry point rejects bad input with a Python exception, never a crash."""
    import etsc_gym._native as mod

    nat = NativeController(robot)
    core = nat._core
    sim = MarchSimulation(ControllerConfig(kind="idc"), log=False)
    q, v = sim.pin_state()
    ref = sim.planner.reference(0.0)
    r = flat_reference(ref)
    small, big = np.empty(core.small_size), np.empty(core.big_size)
    ok = core.compute(q, v, r, 3, None, small, big)
    assert ok[0] == "solved"
    bad_calls: list[tuple[type[BaseException], Callable[[], object]]] = [
        (ValueError, lambda: core.compute(q[:-1], v, r, 3, None, small, big)),
        (ValueError, lambda: core.compute(q, v[:-1], r, 3, None, small, big)),
        (ValueError, lambda: core.compute(q, v, r[:-1], 3, None, small, big)),
        (ValueError, lambda: core.compute(q, v, r, 4, None, small, big)),
        (ValueError, lambda: core.compute(q, v, r, 3, np.zeros(3), small, big)),
        (ValueError, lambda: core.compute(q, v, r, 3, None, small[:-1], big)),
        (ValueError, lambda: core.compute(q, v, r, 3, None, small, big[:-1])),
        (TypeError, lambda: core.compute(q.reshape(1, -1), v, r, 3, None, small, big)),
        (ValueError, lambda: core.compute(q[::2], v, r, 3, None, small, big)),
        (TypeError, lambda: core.compute("q", v, r, 3, None, small, big)),
        (TypeError, lambda: core.compute(q, v, r, 3, None, small.astype(np.float32), big)),
        (TypeError, lambda: core.compute(q, v, r, 3, None, small[::2].copy()[::2], big)),
        (FloatingPointError, lambda: core.compute(q * np.nan, v, r, 3, None, small, big)),
        (
            FloatingPointError,
            lambda: core.compute(q, np.full_like(v, np.inf), r, 3, None, small, big),
        ),
        (FloatingPointError, lambda: core.compute(q, v, r * np.nan, 3, None, small, big)),
        (
            FloatingPointError,
            lambda: core.compute(q, v, r, 3, np.full(robot.nv, np.nan), small, big),
        ),
        (ValueError, lambda: core.set_gains(np.ones(3), np.ones(24), 1.0, 1.0)),
        (ValueError, lambda: core.set_gains(np.ones(24), np.ones(24), -1.0, 1.0)),
        (ValueError, lambda: core.set_integrator(np.zeros(3), None)),
        (ValueError, lambda: core.set_integrator(np.full(4, np.nan), None)),
        (ValueError, lambda: core.mass_matrix(q[:-1])),
        (ValueError, lambda: nat.compute(q, v, ref, (1, 0))),
        (ValueError, lambda: NativeController(robot, qp_solver="osqp")),
    ]
    for exc, call in bad_calls:
        with pytest.raises(exc):
            call()
    # A constructor with bad arguments, and a method of an uninitialised object.
    kwargs = _constructor_kwargs(robot)
    for key, value in (
        ("mjcf", "/nonexistent.xml"),
        ("foot_frames", ("left_sole", "nope")),
        ("kind", "pd"),
        ("eta", np.ones(3)),
        ("corners", np.zeros((3, 3))),
        ("posture", [0, 1, 2, 99]),
        ("control_dt", 0.0),
        ("qp_solver", "osqp"),
        ("qp_f_max", -1.0),
    ):
        with pytest.raises((ValueError, RuntimeError)):
            mod.Controller(**{**kwargs, key: value})
    blank = mod.Controller.__new__(mod.Controller)
    with pytest.raises(TypeError), pytest.warns(RuntimeWarning, match="uninitialized"):
        blank.compute(q, v, r, 3, None, small, big)
    # A singular task Jacobian is a LinAlgError (the simulation's "diverged" path).
    q_bad = q.copy()
    q_bad[7:] = 0.0  # straight knees and elbows: Ĵ_T loses rank
    with pytest.raises(np.linalg.LinAlgError):
        nat.compute(q_bad, v, ref, (0, 1))
    # The object still works after every error.
    assert np.isfinite(nat.compute(q, v, ref, (0, 1)).tau).all()


def _constructor_kwargs(robot: Robot) -> dict[str, object]:
    from etsc_gym.model.robot import FOOT_FRAMES, HAND_FRAMES

    cfg = ControllerConfig()
    return {
        "mjcf": str(robot.mjcf),
        "foot_frames": FOOT_FRAMES,
        "hand_frames": HAND_FRAMES,
        "corners": np.ascontiguousarray(robot.contact_points),
        "posture": list(robot.posture_joint_indices()),
        "kind": "idc",
        "eta": np.asarray(cfg.eta, dtype=float),
        "q_d": np.asarray(cfg.q_d, dtype=float),
        "kappa": 20.0,
        "control_dt": 0.002,
        "null_integral_limit": 0.5,
        "clip_torque": True,
        "tau_limits": np.ascontiguousarray(robot.torque_limits, dtype=float),
        "K_P": cfg.gains.K_P(),
        "K_D": cfg.gains.K_D(),
        "kd_null": 20.0,
        "ki_null": 100.0,
        "qp_mu": 0.7,
        "qp_W_G": np.ones(6),
        "qp_W_C": np.full(6, 1e-4),
        "qp_regularization": 1e-8,
        "qp_f_max": None,
        "qp_force_scale": 100.0,
        "qp_eps_abs": 1e-7,
        "qp_max_iter": 4000,
        "qp_solver": "active_set",
    }


@native
def test_nonfinite_state_ends_the_run() -> None:
    """A non-finite state under the native controller ends the run as diverged, no crash."""
    sim = MarchSimulation(ControllerConfig(kind="idc"), log=False, backend="native")
    assert isinstance(sim.controller, NativeController)
    assert sim.control_step() is not None
    sim.data.qvel[10] = np.nan
    assert sim.control_step() is None
    assert sim.diverged


def test_backend_selection(robot: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    """backend names and ETSC_GYM_BACKEND select the controller; bad names raise ValueError."""
    monkeypatch.delenv(BACKEND_ENV, raising=False)
    assert isinstance(make_controller(robot, backend="python"), WholeBodyController)
    monkeypatch.setenv(BACKEND_ENV, "python")
    assert resolve_backend() == "python"
    monkeypatch.setenv(BACKEND_ENV, "fortran")
    with pytest.raises(ValueError, match=BACKEND_ENV):
        resolve_backend()
    with pytest.raises(ValueError, match="backend"):
        resolve_backend("cuda")
    if _OK:
        assert isinstance(make_controller(robot, backend="native"), NativeController)
    else:
        with pytest.raises(ImportError, match="pip install"):
            make_controller(robot, backend="native")


def test_default_backend_falls_back_with_a_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    """The default is native when the module works, else Python with one RuntimeWarning."""
    import etsc_gym.control.native as native_mod

    monkeypatch.delenv(BACKEND_ENV, raising=False)
    monkeypatch.setattr(native_mod, "_default_resolved", None)
    assert resolve_backend() == ("native" if _OK else "python")
    monkeypatch.setattr(native_mod, "_default_resolved", None)
    monkeypatch.setattr(native_mod, "native_available", lambda: (False, "not built here"))
    with pytest.warns(RuntimeWarning, match="not built here"):
        assert resolve_backend() == "python"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # decided once per process: no second warning
        assert resolve_backend() == "python"
    assert resolve_backend("python") == "python"
    monkeypatch.setattr(native_mod, "_default_resolved", None)


@native
def test_bench_reports_both_backends() -> None:
    """`bench`'s native rows name both backends and have every controller's figures."""
    from etsc_gym.bench.control import bench_native
    from etsc_gym.control.config import CONTROLLERS

    results = bench_native(0.1)
    assert results["backends"] == "python,native" and results["backend_native"] is True
    keys = {"idc_interleaved_python_tick_median_us", "idc_interleaved_native_tick_median_us"}
    for kind in CONTROLLERS:
        keys |= {
            f"native_{kind}_tick_median_us",
            f"sim_rtf_native_{kind}",
            f"sim_rtf_native_run_{kind}",
        }
    assert keys <= set(results), sorted(keys - set(results))


@native
def test_native_step_matches_python() -> None:
    """At every tick of a march the C++ sensing, contacts and MuJoCo step equal the Python ones."""
    import copy

    from etsc_gym.control.native import native_module

    sim = MarchSimulation(ControllerConfig(kind="idc"), march=MARCH, log=False, backend="python")
    cfg = sim.sim_config

    def stepper(data: object) -> Any:
        return native_module().Stepper(
            sim.model,
            data,
            sim._geom_foot,
            sim._sole_site_ids,
            sim._pelvis,
            cfg.control_decimation,
            cfg.fall_com_height,
            cfg.fall_tilt,
        )

    on_sim = stepper(sim.data)
    chest = sim.model.body("chest").id
    touchdowns = 0
    for _ in range(round(MARCH.duration / sim.dt)):
        t = sim.time
        sim.data.xfrc_applied[chest, 0:3] = PUSH[2] if PUSH[0] <= t < PUSH[1] else 0.0
        q, v = sim.pin_state()
        q_n, v_n = on_sim.pin_state()
        np.testing.assert_array_equal(q_n, q)
        np.testing.assert_allclose(v_n, v, rtol=0.0, atol=1e-15 * max(1.0, np.abs(v).max()))
        measured = sim.measure_contacts()
        left, right, wrenches = on_sim.measure()
        assert (left, right) == measured.in_contact
        np.testing.assert_array_equal(wrenches, measured.wrenches)
        touchdowns += int(left != right)
        twin = copy.copy(sim.data)
        record = sim.control_step()
        assert record is not None
        fell, diverged = stepper(twin).step(record.output.tau)
        assert (fell, diverged) == (sim.fell, sim.diverged)
        np.testing.assert_array_equal(twin.qpos, sim.data.qpos)
        np.testing.assert_array_equal(twin.qvel, sim.data.qvel)
    assert touchdowns > 0  # single stance was covered


@native
def test_stepper_rejects_bad_input() -> None:
    """The native Stepper rejects wrong objects, sizes and non-finite torques."""
    import mujoco

    from etsc_gym.control.native import native_module

    sim = MarchSimulation(ControllerConfig(kind="idc"), log=False, backend="native")
    Stepper = native_module().Stepper
    args = (sim._geom_foot, sim._sole_site_ids, sim._pelvis, 2, 0.55, 0.7)
    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    for bad in (
        lambda: Stepper(sim.data, sim.model, *args),
        lambda: Stepper("model", sim.data, *args),
        lambda: Stepper(sim.model, mujoco.MjData(other), *args),
        lambda: Stepper(sim.model, sim.data, sim._geom_foot[:-1], *args[1:]),
        lambda: Stepper(sim.model, sim.data, sim._geom_foot, (0, 10**6), *args[2:]),
        lambda: Stepper(sim.model, sim.data, *args[:2], -1, *args[3:]),
        lambda: Stepper(sim.model, sim.data, *args[:3], 0, *args[4:]),
        lambda: sim._stepper.step(np.zeros(3)),
        lambda: sim._stepper.step(np.full(sim.robot.n, np.nan)),
    ):
        with pytest.raises((TypeError, ValueError)):
            bad()
