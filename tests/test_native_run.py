"""The env step's ticks in one native call (`run_ticks`, `run_step`) against their references.

``MarchSimulation.run_ticks`` with the native backend runs its ticks in one call of
``etsc_gym._native.run_ticks``, reading the references and pushes from tables
(``MarchPlanner.reference_table``, ``Pushes.force_table``). The tables equal the scalar
functions bit for bit; the one-call run equals ``control_step`` called tick by tick on the same
native backend bit for bit; and the native env follows the Python env (the readable reference)
to round-off.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers the envs)
from etsc_gym.control.config import CONTROLLERS, ControllerConfig
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.native import native_available, native_module
from etsc_gym.control.reference import flat_reference
from etsc_gym.sim.randomization import Pushes, Randomization
from etsc_gym.sim.records import RUN_COLUMNS
from etsc_gym.sim.simulation import MarchSimulation

_OK, _WHY = native_available()
native = pytest.mark.skipif(not _OK, reason=f"etsc_gym._native is not built: {_WHY}")

#: A hard episode: strong pushes, a fast touchdown, scaled masses, other friction.
HARD = Randomization(
    push_force=100.0,
    push_interval=(1.0, 1.5),
    touchdown_velocity_range=(-1.0, -0.3),
    mass_randomization=0.1,
    friction_range=(0.5, 1.0),
)


def _tick_times(t0: float, n: int, timestep: float = 0.001, decimation: int = 2) -> list[float]:
    """The tick start times MuJoCo reaches from t0 (it adds the timestep at every step)."""
    times, t = [], t0
    for _ in range(n):
        times.append(t)
        for _ in range(decimation):
            t += timestep
    return times


def test_reference_table_equals_reference() -> None:
    """Every row of the reference table is the planner's reference at its time, bit for bit."""
    sim = MarchSimulation(march=MarchConfig(duration=6.0), log=False, backend="python")
    planner = sim.planner
    ticks = _tick_times(0.0, 3100)  # past the end: the held final reference
    bounds = [t for seg in planner.segments for t in seg[:2]]
    times = np.array(ticks + bounds + [0.0, -0.5, planner.duration, planner.duration + 1e-12])
    table = planner.reference_table(times)
    assert len(table) == times.size
    for i, t in enumerate(times):
        ref = planner.reference(float(t))
        assert np.array_equal(table.flat[i], flat_reference(ref)), t
        assert tuple(table.planned_contact[i]) == ref.planned_contact, t
        assert table.gait_phase[i] == ref.gait_phase, t
        assert np.array_equal(table.foot_positions[i], np.stack(ref.foot_positions)), t


def test_reference_table_rejects_bad_times() -> None:
    """A table of non-finite or non-1-D times is a ValueError."""
    sim = MarchSimulation(log=False, backend="python")
    for bad in (np.array([0.0, np.nan]), np.zeros((2, 2))):
        with pytest.raises(ValueError, match="times"):
            sim.planner.reference_table(bad)


def test_force_table_equals_force_at() -> None:
    """The push table is Pushes.force_at at every time, window edges included."""
    rng = np.random.default_rng(0)
    for _ in range(10):
        pushes = HARD.draw(rng, 6.0, -0.5).pushes
        assert len(pushes) > 0
        edges = np.concatenate([pushes.start_times, pushes.start_times + pushes.duration])
        times = np.concatenate([_tick_times(0.0, 3001), edges, edges - 1e-12])
        forces, active = pushes.force_table(times)
        for i, t in enumerate(times):
            f = pushes.force_at(float(t))
            assert active[i] == (f is not None), t
            assert np.array_equal(forces[i], np.zeros(3) if f is None else f), t
    forces, active = Pushes.none().force_table(np.array([0.0, 1.0]))
    assert not active.any() and not forces.any()


@native
def test_run_layout_matches_the_module() -> None:
    """The compiled run_ticks writes the row layout the simulation reads."""
    mod = native_module()
    assert tuple(tuple(c) for c in mod.RUN_COLUMNS) == RUN_COLUMNS
    assert sum(w for _, w in RUN_COLUMNS) == mod.RUN_WIDTH


def _pair(kind: str, seed: int) -> tuple[MarchSimulation, MarchSimulation]:
    """Two native simulations of one hard episode: one call per run, and tick by tick (log on)."""
    draw = HARD.draw(np.random.default_rng(seed), 6.0, -0.5)
    one_call = MarchSimulation(ControllerConfig(kind=kind), log=False, backend="native")
    by_tick = MarchSimulation(ControllerConfig(kind=kind), log=True, backend="native")
    for sim in (one_call, by_tick):
        sim.reset(draw=draw)
    return one_call, by_tick


@native
@pytest.mark.slow
@pytest.mark.parametrize("kind", CONTROLLERS)
def test_run_ticks_equals_control_steps(kind: str) -> None:
    """run_ticks in one native call equals control_step tick by tick, bit for bit, to the fall."""
    one_call, by_tick = _pair(kind, seed=5)
    rng = np.random.default_rng(1)
    ticks = 0
    for step in range(400):
        residual = 0.5 * rng.normal(size=one_call.robot.nv) if step % 3 else None
        a = one_call.run_ticks(10, residual)
        b = by_tick.run_ticks(10, residual)
        assert a.ticks == b.ticks
        assert np.array_equal(a.rows, b.rows)
        assert np.array_equal(a.planned_contact, b.planned_contact)
        assert np.array_equal(a.foot_references, b.foot_references)
        assert np.array_equal(one_call.data.qpos, by_tick.data.qpos)
        assert np.array_equal(one_call.data.qvel, by_tick.data.qvel)
        assert (a.fell, a.diverged) == (b.fell, b.diverged)
        assert a.last_output is not None and b.last_output is not None
        assert np.array_equal(a.last_output.tau, b.last_output.tau)
        assert np.array_equal(a.last_output.e, b.last_output.e)
        assert a.last_output.contact_feet == b.last_output.contact_feet
        assert a.last_output.qp_status == b.last_output.qp_status
        assert a.last_measured is not None and b.last_measured is not None
        assert a.last_measured.in_contact == b.last_measured.in_contact
        assert np.array_equal(a.last_measured.wrenches, b.last_measured.wrenches)
        assert np.array_equal(one_call.controller.e_N_int, by_tick.controller.e_N_int)
        ticks += a.ticks
        if a.fell:
            break
    touchdown = one_call.planner.touchdown_times[0][0]
    assert ticks * one_call.dt > touchdown + 0.2  # single supports, a touchdown, pushes


@native
def test_run_ticks_handles_zero_ticks_and_the_end_of_the_plan() -> None:
    """Zero ticks is an empty record; ticks past the plan's end hold its final reference."""
    sim = MarchSimulation(march=MarchConfig(duration=1.4), log=False, backend="native")
    empty = sim.run_ticks(0)
    assert empty.ticks == 0 and empty.last_output is None
    reference = MarchSimulation(march=MarchConfig(duration=1.4), log=True, backend="native")
    for _ in range(90):  # 1.8 s: 0.4 s past the end
        a, b = sim.run_ticks(10), reference.run_ticks(10)
        assert np.array_equal(a.rows, b.rows)
    assert sim.time > 1.4 + 0.3


@native
def test_run_ticks_bad_input() -> None:
    """Bad arguments are clear errors; a non-finite residual ends the run as diverged."""
    sim = MarchSimulation(log=False, backend="native")
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="n must be"):
            sim.run_ticks(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="xdd_residual"):
        sim.run_ticks(3, np.zeros(5))
    record = sim.run_ticks(3, np.full(sim.robot.nv, np.nan))
    assert record.ticks == 0 and record.diverged and sim.diverged
    assert sim.run_ticks(3).ticks == 0  # a finished simulation runs no more ticks


@native
def test_native_run_ticks_rejects_misuse() -> None:
    """The compiled run_ticks checks every argument (types, shapes, the rows it reads) first."""
    mod = native_module()
    sim = MarchSimulation(log=False, backend="native")
    plan = sim._tick_plan(10)
    core, stepper = sim.controller._core, sim._stepper  # type: ignore[union-attr]
    good = (plan.times, plan.flat, plan.planned, plan.push, plan.push_on)

    def call(*, controller=core, step=stepper, arrays=good, body=-1, row0=0, n=10, res=None,
             out=None):  # fmt: skip
        out = np.empty((n, mod.RUN_WIDTH)) if out is None else out
        return mod.run_ticks(controller, step, *arrays, body, row0, n, res, out)

    with pytest.raises(TypeError, match="Controller"):
        call(controller=stepper)
    with pytest.raises(TypeError, match="Stepper"):
        call(step=core)
    with pytest.raises(ValueError, match="rows"):
        call(row0=len(plan.times) - 5)
    with pytest.raises(ValueError, match="refs"):
        call(arrays=(plan.times, plan.flat[:, :10].copy(), *good[2:]))
    with pytest.raises(ValueError, match="push_body"):
        call(body=10_000)
    with pytest.raises(ValueError, match="out"):
        call(out=np.empty((10, 3)))
    with pytest.raises(TypeError):
        call(out=np.empty((10, mod.RUN_WIDTH), dtype=np.float32))
    bad_refs = plan.flat.copy()
    bad_refs[2, 0] = np.inf
    with pytest.raises(ValueError, match="finite"):
        call(arrays=(plan.times, bad_refs, *good[2:]))
    assert call()[0] == 10  # the good call still runs
    # Only the rows a run reads (row0 .. row0 + n) are checked: the last one is, the next not.
    bad_refs = plan.flat.copy()
    bad_refs[25, -1] = np.nan
    with pytest.raises(ValueError, match="refs must be finite"):
        call(arrays=(plan.times, bad_refs, *good[2:]), row0=10, n=15)
    bad_push = plan.push.copy()
    bad_push[25, 2] = np.inf
    with pytest.raises(ValueError, match="push must be finite"):
        call(arrays=(*good[:3], bad_push, good[4]), row0=10, n=15)
    assert call(arrays=(plan.times, bad_refs, *good[2:]), row0=10, n=14)[0] == 14


@native
@pytest.mark.slow
@pytest.mark.parametrize(
    ("action_mode", "controller"),
    [("residual", "idc"), ("residual", "osc"), ("gains", "kdc"), ("select", "idc")],
)
def test_env_native_follows_python(action_mode: str, controller: str) -> None:
    """ETSCMarchPush-v0 native follows Python: observations to float32 round-off, then 1e-5.

    Observations agree to 1e-7 for 10 steps and to 1e-5 over the episode (the closed loop
    amplifies the QP's round-off), rewards to 1e-6, and the episodes end at the same step.
    """
    envs = {
        b: gym.make("ETSCMarchPush-v0", action_mode=action_mode, controller=controller, backend=b)
        for b in ("python", "native")
    }
    first = {b: env.reset(seed=7)[0] for b, env in envs.items()}
    np.testing.assert_array_equal(first["python"], first["native"])
    rng = np.random.default_rng(1)
    space = envs["python"].action_space
    for step in range(400):
        action = rng.uniform(-0.3, 0.3, size=space.shape).astype(space.dtype)
        out = {b: env.step(action) for b, env in envs.items()}
        x = out["python"][0].astype(float)
        y = out["native"][0].astype(float)
        err = float((np.abs(x - y) / np.maximum(1.0, np.abs(x))).max())
        # measured (docs/native.md): <= 6e-8 in the first 10 steps, <= 1.1e-6 after 300
        assert err <= (1e-7 if step < 10 else 1e-5), (step, err)
        r_py, r_nat = float(out["python"][1]), float(out["native"][1])
        assert abs(r_py - r_nat) <= 1e-6 * max(1.0, abs(r_py)), step
        assert out["python"][2:4] == out["native"][2:4], step
        assert out["python"][4]["ticks"] == out["native"][4]["ticks"]
        if out["python"][2] or out["python"][3]:
            break
    for env in envs.values():
        env.close()


def test_step_summary_equals_per_record_sums() -> None:
    """The vectorized step summary equals the reward quantities summed record by record."""
    from etsc_gym.envs.march.rewards import (
        COM_ERROR_SCALE,
        NULL_ERROR_SCALE,
        PENALTY_CAP,
        SLIP_SPEED_SCALE,
        summarize_ticks,
    )

    sim = MarchSimulation(log=False, backend="python")
    sim.reset(draw=HARD.draw(np.random.default_rng(2), 6.0, -0.5))
    tau_max = sim.robot.torque_limits
    while sim.time < 1.3:  # into the single supports and the first push
        sim.control_step()
    records = []
    for _ in range(40):
        record = sim.control_step(0.01 * np.ones(sim.robot.nv))
        assert record is not None
        records.append(record)
    summary = summarize_ticks(sim._ticks_record(records), tau_max)
    com = null = torque = slip = drift = speed = 0.0
    for r in records:
        assert r.measured is not None and r.sole_velocities is not None
        com += np.exp(-((np.linalg.norm(r.output.e[:3]) / COM_ERROR_SCALE) ** 2))
        null += min((np.linalg.norm(r.output.e_N_dot) / NULL_ERROR_SCALE) ** 2, PENALTY_CAP)
        torque += np.mean((r.output.tau / tau_max) ** 2)
        for k in (0, 1):
            if r.measured.in_contact[k]:
                v = float(np.linalg.norm(r.sole_velocities[k][:2]))
                slip += min((v / SLIP_SPEED_SCALE) ** 2, PENALTY_CAP)
                speed = max(speed, v)
                if r.reference.planned_contact[k]:
                    assert r.sole_positions is not None
                    gap = r.sole_positions[k][:2] - r.reference.foot_positions[k][:2]
                    drift = max(drift, float(np.linalg.norm(gap)))
    assert summary.ticks == 40
    np.testing.assert_allclose(
        [summary.com, summary.null, summary.torque, summary.slip],
        [com, null, torque, slip],
        rtol=1e-12,
    )
    assert summary.foot_slip == pytest.approx(drift, rel=1e-12)
    assert summary.foot_slip_speed == pytest.approx(speed, rel=1e-12)
    pushed = [r.push_force for r in records if r.push_force is not None]
    assert summary.push_active == bool(pushed)
    if pushed:
        assert np.array_equal(summary.push_force, pushed[-1])
