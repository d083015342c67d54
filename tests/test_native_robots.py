"""The compiled tick, simulation step and env step on described robots (G1, Talos).

The Python path is the reference, as for the paper robot (tests/test_native.py,
tests/test_native_run.py): the native core is given the Python side's pinocchio model (its
text archive), the native Stepper the MuJoCo build's joint order, and ``run_ticks`` writes the
robot's row layout. At every tick of a marching episode the compiled tick equals the Python
one to round-off; the native Stepper equals the Python one bit for bit; one native
``run_ticks`` call equals ``control_step`` tick by tick bit for bit; the env on the native
backend follows the Python env step by step; misuse of the binding is a clear error.
"""

from __future__ import annotations

import copy
import dataclasses
import warnings
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pinocchio as pin
import pytest

import etsc_gym  # noqa: F401  (registers the ids)
from etsc_gym.control.config import robot_controller_config
from etsc_gym.control.controller import WholeBodyController
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.native import (
    BACKEND_ENV,
    NativeController,
    native_available,
    native_module,
    resolve_robot_backend,
)
from etsc_gym.control.planner import MarchPlanner
from etsc_gym.model.described import load_robot_for
from etsc_gym.model.robot import Robot, load_robot
from etsc_gym.robots import has_example_robot_data
from etsc_gym.sim.records import run_layout
from etsc_gym.sim.simulation import MarchSimulation, SimConfig
from etsc_gym.sim.stepping import NativeStepper
from tests.conftest import com_residual, random_state
from tests.test_native import (
    KINDS,
    SPACE_FIELDS,
    STATE_FIELDS,
    lockstep_errors,
    lockstep_pairs,
)
from tests.test_robot_envs import _initial

_OK, _WHY = native_available()
pytestmark = [
    pytest.mark.skipif(not _OK, reason=f"etsc_gym._native is not built: {_WHY}"),
    pytest.mark.skipif(not has_example_robot_data(), reason="G1 and Talos need the robots extra"),
]

ROBOTS = ("g1", "talos")
ENV_IDS = {"g1": "ETSCMarchG1Push-v0", "talos": "ETSCMarchTalosPush-v0"}
#: The march: settle, double supports, both single supports and their touchdowns (the
#: descriptions' plan timing), a lateral push on the root body and a residual on the CoM rows.
DURATION = 2.4
PUSH = (1.2, 1.3, 0.8)  # start, end [s], force per kg of robot [N/kg], lateral
RESIDUAL = (1.6, 1.9)


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot_for(str(request.param))


def _march(robot: Robot, duration: float = DURATION) -> MarchConfig:
    """The env's plan of `robot` (its description's timing)."""
    assert robot.description is not None
    plan = robot.description.plan
    return MarchConfig(
        duration=duration,
        T_D=plan.T_D,
        T_S=plan.T_S,
        lift_height=plan.lift_height,
        touchdown_velocity=plan.touchdown_velocity,
    )


def _sim(robot: Robot, kind: str, backend: str, log: bool = False) -> MarchSimulation:
    """A march of `robot` as its env sets it up (controller config, plan, fall height)."""
    return MarchSimulation(
        robot_controller_config(robot, kind=kind),
        _march(robot),
        SimConfig.for_robot(robot),
        robot=robot,
        log=log,
        backend=backend,
    )


def _root_body(sim: MarchSimulation) -> int:
    return int(sim.model.jnt_bodyid[0])


def _lockstep(robot: Robot, kind: str) -> tuple[dict[str, list[float]], int, int]:
    """The march with the Python controller and a native one in lockstep (test_native's).

    Returns the per-tick errors of each field (max |native - python| over the array divided by
    the field's largest |python| over the march), the number of ticks and of QP status
    mismatches.
    """
    sim = _sim(robot, kind, "python")
    pairs = lockstep_pairs(sim)
    root = _root_body(sim)
    push = np.array([0.0, PUSH[2] * robot.total_mass, 0.0])
    for _ in range(round(DURATION / sim.dt)):
        t = sim.time
        sim.data.xfrc_applied[root, 0:3] = push if PUSH[0] <= t < PUSH[1] else 0.0
        assert sim.control_step(com_residual(t, robot.nv, RESIDUAL)) is not None, "it fell"

    return lockstep_errors(pairs)


# ------------------------------------------------------------------------------ the model
def test_the_core_has_the_python_model(robot: Robot) -> None:
    """The core's model is the Python model bit for bit: its archive round-trips, M agrees."""
    text = robot.model.saveToString()
    back = pin.Model()
    back.loadFromString(text)
    assert back == robot.model  # pinocchio's own comparison: every field, exactly
    nat = NativeController(robot, robot_controller_config(robot, kind="idc"))
    core = nat._core
    assert (core.nq, core.nv) == (robot.nq, robot.nv)
    assert tuple(core.foot_frames) == robot.foot_frames
    assert tuple(core.hand_frames) == robot.hand_frames
    assert core.total_mass == robot.total_mass
    data = robot.model.createData()
    for seed in range(5):
        q, _ = random_state(robot, seed)
        M = pin.crba(robot.model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_array_equal(np.asarray(core.mass_matrix(q)), M)


@pytest.mark.parametrize("kind", KINDS)
def test_random_states_with_rotor_inertia(robot: Robot, kind: str) -> None:
    """With rotor inertias in the model the compiled tick equals Python's at random states."""
    model = pin.Model(robot.model)
    model.armature[6:] = np.linspace(0.01, 0.05, robot.n)  # kg m², as a description may set
    armed = dataclasses.replace(robot, model=model)
    config = robot_controller_config(armed, kind=kind)
    py, nat = WholeBodyController(armed, config), NativeController(armed, config)
    planner = MarchPlanner(_march(armed, 3.0), _initial(armed))
    for seed in range(6):
        rng = np.random.default_rng(seed)
        q, v = random_state(armed, seed, joint_spread=0.2)
        ref = planner.reference(float(rng.uniform(0.0, planner.duration)))
        feet = ((0, 1), (0,), (1,))[seed % 3]
        res = rng.normal(scale=2.0, size=robot.nv)
        a, b = py.compute(q, v, ref, feet, res), nat.compute(q, v, ref, feet, res)
        M = a.state.M
        assert np.abs(M.diagonal() - b.state.M.diagonal()).max() <= 1e-11 * np.abs(M).max()
        for name in ("M", "M_xi", "C_xi", "J_xi"):
            x, y = getattr(a.state, name), getattr(b.state, name)
            assert np.abs(x - y).max() <= 1e-11 * max(1.0, np.abs(x).max()), name
        for name in ("T_E", "T_E_inv", "Lambda_NN"):
            x, y = getattr(a.space, name), getattr(b.space, name)
            assert np.abs(x - y).max() <= 1e-11 * max(1.0, np.abs(x).max()), name
        assert np.abs(a.tau - b.tau).max() <= 1e-8 * max(1.0, np.abs(a.tau).max())
        py.reset()
        nat.reset()


def test_described_robots_default_to_the_native_backend(
    robot: Robot, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A described robot runs natively by default, unwarned; ETSC_GYM_BACKEND=python still works."""
    monkeypatch.delenv(BACKEND_ENV, raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert resolve_robot_backend(robot) == "native"
        assert resolve_robot_backend(robot, "native") == "native"
    monkeypatch.setenv(BACKEND_ENV, "python")
    assert resolve_robot_backend(robot) == "python"
    assert resolve_robot_backend(robot, "native") == "native"


# ------------------------------------------------------------------------------ the tick
@pytest.mark.parametrize("kind", KINDS)
def test_lockstep_march(robot: Robot, kind: str) -> None:
    """At every tick of a march the compiled tick equals the Python one (test_native's limits)."""
    errors, n_ticks, mismatches = _lockstep(robot, kind)
    assert n_ticks == round(DURATION / 0.002)
    assert mismatches == 0
    for name in STATE_FIELDS + SPACE_FIELDS:
        assert max(errors[name]) <= 1e-11, (name, max(errors[name]))
    for name in ("e", "e_dot", "xdot_N", "xdot_N_d", "xdd_E_ref"):
        assert max(errors[name]) <= 1e-11, (name, max(errors[name]))
    for name, tol in (("lambda_tilde", 1e-9), ("delta_G", 1e-9), ("tau", 1e-8)):
        err = np.asarray(errors[name])
        assert np.mean(err <= tol) >= 0.99, (name, np.mean(err <= tol))
        assert err.max() <= 1e-6, (name, err.max())


# ------------------------------------------------------------------------------ the sim step
def test_native_step_matches_python(robot: Robot) -> None:
    """At every tick of a march the native Stepper equals the Python one (v to 1e-15, else bits)."""
    sim = _sim(robot, "idc", "python")
    cfg = sim.sim_config

    def stepper(data: mujoco.MjData) -> NativeStepper:
        return NativeStepper(
            sim.model, data, sim._sensor, sim._pelvis, cfg.control_decimation,
            cfg.fall_com_height, cfg.fall_tilt, state_map=sim._state_map,
        )  # fmt: skip

    on_sim = stepper(sim.data)
    root = _root_body(sim)
    push = np.array([0.0, PUSH[2] * robot.total_mass, 0.0])
    single = 0
    for _ in range(round(DURATION / sim.dt)):
        t = sim.time
        sim.data.xfrc_applied[root, 0:3] = push if PUSH[0] <= t < PUSH[1] else 0.0
        q, v = sim.pin_state()
        q_n, v_n = on_sim.pin_state()
        np.testing.assert_array_equal(q_n, q)
        np.testing.assert_allclose(v_n, v, rtol=0.0, atol=1e-15 * max(1.0, np.abs(v).max()))
        measured, measured_n = sim.measure_contacts(), on_sim.measure()
        assert measured_n.in_contact == measured.in_contact
        np.testing.assert_array_equal(measured_n.wrenches, measured.wrenches)
        single += int(measured.in_contact[0] != measured.in_contact[1])
        twin = copy.copy(sim.data)
        record = sim.control_step()
        assert record is not None
        assert stepper(twin).step(record.output.tau) == (sim.fell, sim.diverged)
        np.testing.assert_array_equal(twin.ctrl, sim.data.ctrl)  # τ in the actuators' order
        np.testing.assert_array_equal(twin.qpos, sim.data.qpos)
        np.testing.assert_array_equal(twin.qvel, sim.data.qvel)
    assert single > 0  # single stance was covered


def test_run_ticks_equals_control_steps(robot: Robot) -> None:
    """One native run_ticks call equals native control_step tick by tick, bit for bit."""
    one_call, by_tick = _sim(robot, "osc", "native"), _sim(robot, "osc", "native", log=True)
    layout = run_layout(robot.n, robot.r)
    rng = np.random.default_rng(3)
    for step in range(60):  # 1.2 s: into the first single support and touchdown
        residual = 0.3 * rng.normal(size=robot.nv) if step % 3 else None
        a, b = one_call.run_ticks(10, residual), by_tick.run_ticks(10, residual)
        assert a.rows.shape == (10, layout.width) and a.layout.width == layout.width
        assert np.array_equal(a.rows, b.rows), step
        assert np.array_equal(a.tau, b.tau) and a.tau.shape == (10, robot.n)
        assert a.null_rate.shape == (10, robot.r)
        assert np.array_equal(one_call.data.qpos, by_tick.data.qpos)
        assert np.array_equal(one_call.data.qvel, by_tick.data.qvel)
        assert a.last_output is not None and b.last_output is not None
        assert np.array_equal(a.last_output.tau, b.last_output.tau)
        assert not a.fell
    # tau in the rows is the controller's (pinocchio order), ctrl the actuators' order
    assert a.last_output is not None and np.array_equal(a.tau[-1], a.last_output.tau)


# ------------------------------------------------------------------------------ the env
def test_env_native_follows_python(robot: Robot) -> None:
    """The pushed env on the native backend follows the Python one step by step."""
    env_id = ENV_IDS[robot.name]
    envs = {b: gym.make(env_id, episode_duration=2.0, backend=b) for b in ("python", "native")}
    assert envs["native"].unwrapped.backend == "native"  # type: ignore[attr-defined]
    first = {b: env.reset(seed=7)[0] for b, env in envs.items()}
    np.testing.assert_array_equal(first["python"], first["native"])
    rng = np.random.default_rng(1)
    space = envs["python"].action_space
    steps = 0
    for step in range(200):
        action = rng.uniform(-0.3, 0.3, size=space.shape).astype(space.dtype)
        out = {b: env.step(action) for b, env in envs.items()}
        x, y = out["python"][0].astype(float), out["native"][0].astype(float)
        err = float((np.abs(x - y) / np.maximum(1.0, np.abs(x))).max())
        # measured (docs/native.md): first 10 steps G1 1.8e-7 (3 float32 steps of a 0.5 task
        # rate), Talos 3e-8; over the episode 4.3e-7 and 6e-8 (the paper robot's limits are 1e-7
        # then 1e-5: the G1's light links carry the QP's round-off into the rates sooner)
        assert err <= (1e-6 if step < 10 else 1e-5), (step, err)
        r_py, r_nat = float(out["python"][1]), float(out["native"][1])
        assert abs(r_py - r_nat) <= 1e-6 * max(1.0, abs(r_py)), step
        assert out["python"][2:4] == out["native"][2:4], step
        info_p, info_n = out["python"][4], out["native"][4]
        assert info_p.keys() == info_n.keys() and info_p["ticks"] == info_n["ticks"]
        steps += 1
        if out["python"][2] or out["python"][3]:
            break
    assert steps == 100 and not out["python"][2]  # truncated at 2 s, no fall
    for env in envs.values():
        env.close()


# ------------------------------------------------------------------------------ misuse
def _core_args(robot: Robot) -> dict[str, Any]:
    """The keyword arguments NativeController gives the core, for `robot` (kind idc)."""
    config = robot_controller_config(robot, kind="idc")
    nat = NativeController(robot, config)
    frames = robot.model.frames
    qp = config.qp
    return {
        "mjcf": None,
        "model": robot.model.saveToString(),
        "foot_frames": tuple(str(frames[i].name) for i in robot.foot_frames),
        "hand_frames": tuple(str(frames[i].name) for i in robot.hand_frames),
        "corners": np.ascontiguousarray(robot.contact_points, dtype=float),
        "posture": list(robot.posture),
        "kind": "idc",
        "eta": np.asarray(config.eta, dtype=float),
        "q_d": np.asarray(config.q_d, dtype=float),
        "kappa": float(config.kappa_value),
        "control_dt": float(config.control_dt),
        "null_integral_limit": float(config.null_integral_limit),
        "clip_torque": True,
        "tau_limits": np.ascontiguousarray(robot.torque_limits, dtype=float),
        "K_P": nat.gains.K_P(),
        "K_D": nat.gains.K_D(),
        "kd_null": float(nat.gains.kd_null),
        "ki_null": float(nat.gains.ki_null),
        "qp_mu": float(qp.mu),
        "qp_W_G": qp.W_G_diag,
        "qp_W_C": qp.W_C_diag,
        "qp_regularization": float(qp.regularization),
        "qp_f_max": qp.f_max,
        "qp_force_scale": float(qp.force_scale),
        "qp_eps_abs": float(qp.eps_abs),
        "qp_max_iter": int(qp.max_iter),
        "qp_solver": "active_set",
    }


def test_bad_model_input_is_a_clear_error(robot: Robot) -> None:
    """A wrong model, frame or size given to the core is a ValueError naming it, never a crash."""
    mod = native_module()
    good = _core_args(robot)
    assert mod.Controller(**good).nv == robot.nv
    text = good["model"]
    manipulator = pin.buildSampleModelManipulator().saveToString()  # no free-flyer
    cases: list[tuple[str, dict[str, Any]]] = [
        ("exactly one of mjcf", {"mjcf": str(load_robot().mjcf)}),
        ("exactly one of mjcf", {"model": None}),
        ("text archive", {"model": "not a model"}),
        ("readable", {"model": text[: len(text) // 2]}),
        ("readable", {"model": text[:500] + " garbage " + text[500:]}),
        ("free-flyer", {"model": manipulator}),
        ("no frame named 'nowhere'", {"foot_frames": ("nowhere", good["foot_frames"][1])}),
        ("no frame named 'nohand'", {"hand_frames": (good["hand_frames"][0], "nohand")}),
        ("posture", {"posture": good["posture"][:-1]}),
        ("posture", {"posture": [*good["posture"][:-1], robot.n]}),
        ("eta", {"eta": good["eta"][:-1]}),
        ("q_d", {"q_d": np.zeros(22)}),
        ("tau_limits", {"tau_limits": good["tau_limits"][:-1]}),
        ("corners", {"corners": np.zeros((3, 3))}),
    ]
    for match, change in cases:
        with pytest.raises(ValueError, match=match):
            mod.Controller(**{**good, **change})
    assert mod.Controller(**good).nv == robot.nv  # still fine afterwards


def test_bad_stepper_and_run_input_is_a_clear_error(robot: Robot) -> None:
    """Bad joint orders, row layouts or a robot mismatch are ValueErrors, never a crash."""
    mod = native_module()
    sim = _sim(robot, "idc", "native")
    smap = sim._state_map
    assert smap is not None
    base = (
        sim.model, sim.data, sim._sensor.geom_foot, sim._sensor.sole_site_ids, sim._pelvis, 2,
        0.4, 0.7,
    )  # fmt: skip
    q_of = np.ascontiguousarray(smap.mj_of_pin_q, dtype=np.int64)
    v_of = np.ascontiguousarray(smap.mj_of_pin_v, dtype=np.int64)
    swapped = q_of.copy()
    swapped[[0, 8]] = swapped[[8, 0]]
    for name, bad, match in (
        ("qpos_of_q", q_of[:-1], "shape"),
        ("qpos_of_q", np.zeros_like(q_of), "permutation"),
        ("qpos_of_q", swapped, "in place"),
        ("qvel_of_v", np.r_[v_of[:-1], v_of[-2]], "permutation"),
        ("tau_of_ctrl", np.arange(robot.n + 1), "shape"),
    ):
        with pytest.raises(ValueError, match=match):
            mod.Stepper(*base, **{name: bad})
    with pytest.raises(ValueError, match="run_columns"):
        mod.run_columns(22, 5)
    columns = tuple(map(tuple, mod.run_columns(robot.n, robot.r)))
    assert columns == run_layout(robot.n, robot.r).columns
    plan = sim._tick_plan(10)
    core, stepper = sim.controller._core, sim._stepper  # type: ignore[union-attr]
    arrays = (plan.times, plan.flat, plan.planned, plan.push, plan.push_on)

    def call(controller: Any = core, out: np.ndarray | None = None) -> Any:
        width = run_layout(robot.n, robot.r).width
        buf = np.empty((10, width)) if out is None else out
        return mod.run_ticks(controller, stepper, *arrays, -1, 0, 10, None, buf)

    with pytest.raises(ValueError, match="out must have shape"):
        call(out=np.empty((10, mod.RUN_WIDTH)))  # the paper robot's row
    paper = NativeController(load_robot())  # the paper robot's default config
    with pytest.raises(ValueError, match="not the stepper's MjModel"):
        call(controller=paper._core)
    assert call()[0] == 10  # the good call still runs
