"""The optimized per-tick code computes what the readable reference computes (to round-off).

The reference is the straightforward path: :func:`compute_state_reference` (one pinocchio call
per quantity), :func:`extended_space_reference` (the documented pure functions of
``dynamics/extended.py`` composed literally, J̇_N ξ by a central difference), the task errors
and control laws of ``control/laws.py`` as written, and an independent QP instance. No test
here measures time; ``bench --quick --json`` is only checked for its keys.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from etsc_gym.control import laws
from etsc_gym.control.config import CONTROLLERS, OSC_KINDS, ControllerConfig
from etsc_gym.control.controller import ControlOutput, TickTimer, WholeBodyController
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.qp import ContactQP
from etsc_gym.control.reference import Reference
from etsc_gym.control.tasks import N_TASK_ROWS, TaskErrors, orientation_error
from etsc_gym.dynamics import extended as ext
from etsc_gym.dynamics.state import (
    FOOT_ROWS,
    M_TASK,
    DynamicsState,
    compute_state,
    compute_state_reference,
)
from etsc_gym.model import Robot
from etsc_gym.sim.simulation import MarchSimulation
from tests.conftest import N_RANDOM, random_state
from tests.pin_oracle import Maps, Oracle

STATE_FIELDS = (
    "q", "v", "xi", "R_B", "p_G", "M", "X", "X_inv", "M_xi", "C_xi", "g_xi", "J_xi", "task_drift",
)  # fmt: skip
SPACE_FIELDS = (
    "W_T", "W_N", "J_hat_T_sharp", "V_hat", "J_N", "T_E", "T_E_inv", "xdot_E", "Lambda_NN",
)  # fmt: skip


def _close(a: np.ndarray, b: np.ndarray, rtol: float) -> None:
    """|a - b| <= rtol * max(1, max|b|), elementwise: round-off relative to the array's scale."""
    np.testing.assert_allclose(a, b, rtol=0.0, atol=rtol * max(1.0, float(np.abs(b).max())))


def _given(x: np.ndarray | None) -> np.ndarray:
    """A rate that compute_state computes by default (a TypeError names it if it did not)."""
    if x is None:
        raise TypeError("compute_state returned no rate (J_xi_dot or M_xi_dot is None)")
    return x


# ---------------------------------------------------------------- the reference tick, literally
def _reference_task_errors(s: DynamicsState, ref: Reference, xdot_task: np.ndarray) -> TaskErrors:
    """The task errors of (14), row by row."""
    e = np.empty(N_TASK_ROWS)
    xd_d = np.zeros(N_TASK_ROWS)
    xdd_d = np.zeros(N_TASK_ROWS)
    e[0:3] = ref.com - s.p_G
    e[3:6] = orientation_error(ref.base_rotation, s.R_B)
    xd_d[0:3], xdd_d[0:3] = ref.com_vel, ref.com_acc
    xd_d[3:6], xdd_d[3:6] = ref.base_ang_vel, ref.base_ang_acc
    for k, row in enumerate((6, 12)):
        pose = s.foot_poses[k]
        e[row : row + 3] = ref.foot_positions[k] - pose.translation
        e[row + 3 : row + 6] = orientation_error(ref.foot_rotations[k], pose.rotation)
        xd_d[row : row + 3] = ref.foot_velocities[k]
        xdd_d[row : row + 3] = ref.foot_accelerations[k]
    for k, row in enumerate((18, 21)):
        e[row : row + 3] = ref.hand_positions[k] - s.hand_positions[k]
        xd_d[row : row + 3] = ref.hand_velocities[k]
        xdd_d[row : row + 3] = ref.hand_accelerations[k]
    return TaskErrors(e=e, e_dot=xd_d - xdot_task, xdd_d=xdd_d)


class ReferenceController:
    """One tick of any controller kind from the pure functions (Sec. 3), with its own integrator.

    For ``osc`` the coupling (Γ_GN; Γ_TN) ẋ_N is taken from the matrix Γ_E (9) of
    :mod:`tests.pin_oracle` (pinocchio's Coriolis matrix, Ṫ_E by a central difference, plain
    numpy), not from the controller's formula (``laws.osc_null_coupling_forces``,
    ``coupling.coriolis_matrix_xi``) nor from ``laws.osc_task_forces``.
    """

    def __init__(self, robot: Robot, config: ControllerConfig) -> None:
        self.robot, self.config = robot, config
        self.data = robot.model.createData()
        self.fd_data = robot.model.createData()
        self.qp = ContactQP(config.qp)
        self.eta = np.asarray(config.eta)
        self.q_d = np.asarray(config.q_d)
        self.e_N_int = np.zeros(robot.n - M_TASK)
        self.prev_xdot_N_d: np.ndarray | None = None

    def tick(
        self, q: np.ndarray, v: np.ndarray, ref: Reference, feet: tuple[int, ...]
    ) -> dict[str, np.ndarray]:
        robot, cfg, gains = self.robot, self.config, self.config.gains
        s = compute_state_reference(robot, self.data, q, v)
        space = ext.extended_space_reference(robot, s, cfg.weighting, self.fd_data)
        err = _reference_task_errors(s, ref, space.xdot_E[:N_TASK_ROWS])
        grad_U = laws.potential_gradient(s.q[7:], self.q_d, self.eta)
        xdot_N_d = laws.desired_null_velocity(space.J_N, s.M_xi, grad_U)
        e_N_dot = xdot_N_d - space.xdot_E[N_TASK_ROWS:]
        lim = cfg.null_integral_limit
        self.e_N_int = np.clip(self.e_N_int + e_N_dot * cfg.control_dt, -lim, lim)
        if self.prev_xdot_N_d is None:
            xdd_N_d = np.zeros_like(xdot_N_d)
        else:
            xdd_N_d = (xdot_N_d - self.prev_xdot_N_d) / cfg.control_dt
        self.prev_xdot_N_d = xdot_N_d
        xdd_E_ref = np.concatenate(
            [
                laws.reference_acceleration(err.xdd_d, err.e, err.e_dot, gains.K_P(), gains.K_D()),
                laws.null_reference_acceleration(
                    xdd_N_d, e_N_dot, self.e_N_int, gains.kd_null, gains.ki_null
                ),
            ]
        )
        if cfg.kind in OSC_KINDS:
            T_sharp = ext.T_sharp(s.Q_T_t, space.J_hat_T_sharp)
            y = laws.osc_task_forces_full(
                T_sharp, space.T_E_dot_xi[:N_TASK_ROWS], s.M_xi, s.C_xi, xdd_E_ref[:N_TASK_ROWS]
            )
            if cfg.kind == "osc":  # (20): minus the oracle's Γ_E task rows x null columns
                oracle = Oracle(robot, q, v, cfg.weighting)
                G_TN = oracle.Gamma_E[:N_TASK_ROWS, N_TASK_ROWS:]
                y = y - G_TN @ oracle.xdot_E[N_TASK_ROWS:]
            b = laws.osc_base_wrench_demand(y, s.Q_T_t, s.g_xi)
        else:
            xi_dot_ref = laws.xi_dot_reference(space, xdd_E_ref)
            b = laws.base_wrench_demand(s.M_xi, s.C_xi, s.g_xi, xi_dot_ref)
        lam = np.zeros(M_TASK)
        Q_T = s.Q_T_t.T
        Q_c = np.hstack([Q_T[:, FOOT_ROWS[k]] for k in feet])
        offsets = [s.contact_points_world[k] - s.foot_poses[k].translation for k in feet]
        result = self.qp.solve(b, Q_c, offsets, feet)
        for i, k in enumerate(feet):
            lam[FOOT_ROWS[k]] = result.wrenches[i]
        if cfg.kind in OSC_KINDS:
            P_N = ext.null_projector(space.J_hat_T_sharp, s.J_hat_T)
            tau_q = laws.osc_null_torque(
                s.q[7:], s.v[6:], self.q_d, self.eta, cfg.kappa_value, s.M22
            )
            tau = laws.torque_osc(s.J_hat_T, y[6:], lam, P_N, tau_q)
        else:
            tau = laws.torque_computed(s.M_xi, s.C_xi, s.J_hat_T, xi_dot_ref, lam)
        J_N_idc = ext.null_jacobian(space.V_hat, s.M_xi)
        e_N_dot_idc = laws.desired_null_velocity(J_N_idc, s.M_xi, grad_U) - J_N_idc @ s.xi
        return {
            "tau_unclipped": tau,
            "xdd_E_ref": xdd_E_ref,
            "lambda_tilde": lam,
            "delta_G": result.delta_G,
            "e": err.e,
            "e_dot": err.e_dot,
            "e_N_dot": e_N_dot,
            "e_N_dot_idc": e_N_dot_idc,
        }


def _march(kind: str, n_ticks: int) -> tuple[Robot, ControllerConfig, list[tuple], list]:
    """Run the optimized controller in MuJoCo; record its inputs and outputs at every tick."""
    sim = MarchSimulation(
        ControllerConfig(kind=kind),
        MarchConfig(duration=2.0, t_settle=0.1),
        log=False,
        backend="python",  # the optimized Python controller against its own reference
    )
    controller = sim.controller
    inputs: list[tuple] = []
    outputs: list[ControlOutput] = []
    compute = controller.compute

    def recording(q, v, ref, feet, xdd_residual=None):
        out = compute(q, v, ref, feet, xdd_residual)
        inputs.append((q.copy(), v.copy(), ref, feet))
        outputs.append(out)
        return out

    controller.compute = recording  # type: ignore[method-assign]
    for _ in range(n_ticks):
        assert sim.control_step() is not None
    return sim.robot, controller.config, inputs, outputs


# ------------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("kind", CONTROLLERS)
def test_optimized_controller_matches_reference_on_a_march(kind: str) -> None:
    """On a 350-tick march the optimized τ, ẍ_E^ref, λ̃, δ_G equal the reference's to 1e-7."""
    robot, config, inputs, outputs = _march(kind, 350)
    assert {out.contact_feet for out in outputs} == {(0, 1), (1,)}
    reference = ReferenceController(robot, config)
    worst = dict.fromkeys(("tau_unclipped", "xdd_E_ref", "lambda_tilde"), 0.0)
    for (q, v, ref, feet), out in zip(inputs, outputs, strict=True):
        expected = reference.tick(q, v, ref, feet)
        for name, value in expected.items():
            _close(getattr(out, name), value, 1e-7)
        for name in worst:
            got, want = getattr(out, name), expected[name]
            worst[name] = max(worst[name], np.abs(got - want).max() / np.abs(want).max())
        limits = robot.torque_limits
        np.testing.assert_array_equal(out.tau, np.clip(out.tau_unclipped, -limits, limits))
    # Round-off, mostly the reference's own central difference of J_N (≈ 1e-10 relative).
    assert max(worst.values()) < 1e-7, worst


@pytest.mark.parametrize("seed", range(N_RANDOM))
def test_state_matches_reference(robot: Robot, seed: int) -> None:
    """compute_state equals compute_state_reference field by field to 1e-12 (random states)."""
    data = robot.model.createData()
    q, v = random_state(robot, seed)
    fast = compute_state(robot, data, q, v)
    slow = compute_state_reference(robot, data, q, v)
    for name in STATE_FIELDS:
        _close(getattr(fast, name), getattr(slow, name), 1e-12)
    for k in (0, 1):
        assert fast.foot_poses[k].isApprox(slow.foot_poses[k], 1e-14)
        _close(fast.hand_positions[k], slow.hand_positions[k], 1e-14)
        _close(fast.contact_points_world[k], slow.contact_points_world[k], 1e-14)


@pytest.mark.parametrize("kind", ["kdc", "idc"])
def test_extended_space_matches_reference(robot: Robot, kind: str) -> None:
    """extended_space equals extended_space_reference to 1e-11 (Ṫ_E ξ: to the FD's 1e-7)."""
    data = robot.model.createData()
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        s = compute_state(robot, data, q, v)
        fast = ext.extended_space(robot, s, kind, data)
        slow = ext.extended_space_reference(robot, s, kind, data)
        assert fast.kind == slow.kind == kind
        for name in SPACE_FIELDS:
            _close(getattr(fast, name), getattr(slow, name), 1e-11)
        _close(fast.T_E_dot_xi, slow.T_E_dot_xi, 1e-7)
        _close(fast.Lambda_NN, fast.V_hat.T @ s.M22 @ fast.V_hat, 1e-12)
        assert np.linalg.eigvalsh(fast.Lambda_NN).min() > 0.0  # a null-space inertia


@pytest.mark.parametrize("kind", ["kdc", "idc"])
def test_closed_form_null_rate_is_exact(robot: Robot, kind: str) -> None:
    """Closed-form J̇_N ξ = 4th-order FD (1e-8) = the pure rates (1e-11); d/dt V̂ = FD of V̂."""
    data = robot.model.createData()
    posture = robot.posture_joint_indices()
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        s = compute_state(robot, data, q, v)
        space = ext.extended_space(robot, s, kind, data)
        fast = space.T_E_dot_xi[N_TASK_ROWS:]
        h = 1e-4
        J = {
            k: ext.null_jacobian_at(robot, data, pin.integrate(robot.model, q, k * h * v), kind)
            for k in (-2, -1, 1, 2)
        }
        fd4 = (-J[2] + 8 * J[1] - 8 * J[-1] + J[-2]) @ s.xi / (12 * h)
        _close(fast, fd4, 1e-8)
        V_dot = ext.null_basis_rate(s.J_hat_T, _given(s.J_hat_T_dot), space.V_hat, posture)
        V = {k: Maps(robot, data, pin.integrate(robot.model, q, k * h * v), kind).V_hat for k in J}
        _close(V_dot, (-V[2] + 8 * V[1] - 8 * V[-1] + V[-2]) / (12 * h), 1e-8)  # the oracle's V̂
        if kind == "kdc":
            W, W_dot = np.eye(robot.nv), np.zeros((robot.nv, robot.nv))
        else:
            W, W_dot = s.M_xi, _given(s.M_xi_dot)
        pure = ext.null_jacobian_rate_exact(space.V_hat, V_dot, W, W_dot, s.xi)
        _close(fast, pure, 1e-11)


def test_state_rates_match_finite_difference(robot: Robot) -> None:
    """J̇_xi and Ṁ_xi of compute_state equal central differences of J_xi and M_xi along v."""
    data = robot.model.createData()
    h = 1e-6
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        s = compute_state(robot, data, q, v)
        plus, minus = (
            compute_state(robot, data, pin.integrate(robot.model, q, sign * h * v), v)
            for sign in (1.0, -1.0)
        )
        J_xi_dot, M_xi_dot = _given(s.J_xi_dot), _given(s.M_xi_dot)
        _close(J_xi_dot, (plus.J_xi - minus.J_xi) / (2 * h), 1e-7)
        _close(M_xi_dot, (plus.M_xi - minus.M_xi) / (2 * h), 1e-7)
        _close(s.task_drift, J_xi_dot @ s.xi, 1e-12)
        assert compute_state(robot, data, q, v, inertia_rate=False).M_xi_dot is None


def test_fast_outputs_have_every_field(robot: Robot) -> None:
    """The per-tick outputs built without __init__ carry exactly their dataclass fields."""
    controller = WholeBodyController(robot, ControllerConfig(kind="kdc"))
    sim = MarchSimulation(ControllerConfig(kind="kdc"), log=False, backend="python")
    q, v = sim.pin_state()
    out = controller.compute(q, v, sim.planner.reference(0.0), (0, 1))
    for obj in (out, out.state, out.space):
        names = {f.name for f in dataclasses.fields(obj)}
        assert set(vars(obj)) == names, type(obj).__name__
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.tau = out.tau  # type: ignore[misc]


def test_timer_splits_each_tick(robot: Robot) -> None:
    """With a TickTimer the controller records one entry per stage per tick, summing to total."""
    sim = MarchSimulation(ControllerConfig(kind="idc"), log=False, backend="python")
    timer = TickTimer()
    sim.controller.timer = timer
    for _ in range(5):
        sim.control_step()
    assert len(timer) == 5
    parts = sum(np.asarray(timer.samples[k]) for k in ("pinocchio", "extended", "qp", "torque"))
    assert np.all(parts <= np.asarray(timer.samples["total"]))
    assert all(len(values) == 5 for values in timer.samples.values())


def test_bench_quick_json_has_every_key(capsys: pytest.CaptureFixture[str]) -> None:
    """`bench --quick --json`, through its own argparse parser, prints every documented key."""
    from etsc_gym.bench import add_bench_parser
    from etsc_gym.bench.control import TICK_PARTS
    from etsc_gym.bench.vector import format_vector, vector_counts
    from etsc_gym.control.config import CONTROLLERS

    parser = argparse.ArgumentParser(prog="etsc-gym")
    add_bench_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["bench", "--quick", "--json"])
    assert args.func(args) == 0
    results = json.loads(capsys.readouterr().out)
    keys = {"sim_rtf_" + kind for kind in CONTROLLERS}
    for kind in CONTROLLERS:
        for part in ("tick", *TICK_PARTS):
            keys |= {f"{kind}_{part}_median_us", f"{kind}_{part}_p90_us"}
    keys |= {
        "env_sps_1",
        "env_sps_subproc_2",
        "env_sps_ratio",
        "env_rss_mb",
        "mujoco_raw_sps",
        "humanoid_v5_sps",
        "import_time_s",
        "import_time_min_s",
        "import_pulls_torch",
        "qp_daqp_vs_osqp_max_dlambda_N",
        "qp_daqp_vs_osqp_max_ddelta_G",
        "machine_platform",
        "machine_cpu",
        "machine_cores",
    }
    if results["backend_native"]:
        keys |= {"env_sps_1_native", "env_sps_subproc_2_native", "env_vs_humanoid_native"}
        keys |= {"floor_env_step_us", "floor_us", "floor_tick_us", "floor_mujoco_us"}
        keys |= {"floor_ratio"}
        keys |= {f"vector_{kind}_{n}" for kind in ("sps", "ratio") for n in vector_counts()}
        keys |= {"vector_sps_plain", "vector_serial_fraction", "vector_glue_us"}
        keys |= {f"robot_{r}_{k}" for r in ("g1", "talos") for k in ("env_step_us", "floor_ratio")}
        from etsc_gym.robots import has_example_robot_data

        if has_example_robot_data():
            keys |= {f"robot_{r}_{k}" for r in ("g1", "talos") for k in ("vs_paper", "rss_mb")}
    assert keys <= set(results), sorted(keys - set(results))
    assert results["quick"] is True
    assert format_vector(results)[1].startswith("threaded vector env")
    if results["backend_native"]:  # the compiled call and the glue are both part of a step
        assert 0.0 < results["vector_serial_fraction"] < 1.0


def test_bench_floor_parts_add_up() -> None:
    """The floor is its ticks plus its mj_steps, and the ratio is the env step over it."""
    from etsc_gym.bench.floor import bench_floor
    from etsc_gym.control.native import native_available

    with pytest.raises(ValueError, match="n_steps and repeats must be >= 1"):
        bench_floor(0, 1)
    if not native_available()[0]:
        pytest.skip("etsc_gym._native is not built")
    res = bench_floor(5, 1)
    assert res["floor_tick_us"] > 0 and res["floor_mujoco_us"] > 0
    assert res["floor_us"] == pytest.approx(res["floor_tick_us"] + res["floor_mujoco_us"])
    assert res["floor_ratio"] == pytest.approx(res["floor_env_step_us"] / res["floor_us"])


def test_bench_ppo_keys_and_ratio() -> None:
    """bench_ppo (tiny run) gives each env's wall and CPU steps/s and their wall ratio."""
    pytest.importorskip("stable_baselines3")
    from etsc_gym.bench.ppo import bench_ppo
    from etsc_gym.bench.report import target_verdicts
    from etsc_gym.control.native import native_available

    with pytest.raises(ValueError, match="rollout must be an int >= 1"):
        bench_ppo(64, rollout=0)
    if not native_available()[0]:
        pytest.skip("etsc_gym._native is not built")
    res = bench_ppo(40, rollout=20, batch=10, epochs=1)
    assert res["ppo_steps"] == 40
    for tag in ("march_native", "humanoid_v5"):
        for key in ("ppo_sps_wall", "ppo_sps_cpu"):
            assert isinstance(res[f"{key}_{tag}"], float) and res[f"{key}_{tag}"] > 0.0
    assert res["ppo_vs_humanoid"] == pytest.approx(
        res["ppo_sps_wall_march_native"] / res["ppo_sps_wall_humanoid_v5"]
    )
    labels = {row[0]: row for row in target_verdicts(res)}
    assert labels["SB3 PPO training steps/s, march / Humanoid (--ppo)"][3] in ("PASS", "MISS")


def test_bench_ppo_without_sb3_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without stable-baselines3 every PPO figure says to install the rl extra."""
    import sys

    from etsc_gym.bench.ppo import PPO_ENVS, PPO_KEYS, bench_ppo

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    res = bench_ppo(64)
    figures = {k: v for k, v in res.items() if k != "ppo_steps"}
    # Each PPO run's figures and the two ratios (to Humanoid-v5, 2 threaded envs to 1 env).
    assert len(figures) == len(PPO_ENVS) * len(PPO_KEYS) + 2
    assert all("needs the rl extra" in v and "[rl]" in v for v in figures.values())


def test_bench_ppo_options_parse(capsys: pytest.CaptureFixture[str]) -> None:
    """`bench --ppo --ppo-steps N` takes N >= 1 and rejects 0 naming the valid range."""
    from etsc_gym.bench import add_bench_parser

    parser = argparse.ArgumentParser(prog="etsc-gym")
    add_bench_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["bench", "--ppo", "--ppo-steps", "4096"])
    assert args.ppo and args.ppo_steps == 4096
    assert not parser.parse_args(["bench"]).ppo
    with pytest.raises(SystemExit):
        parser.parse_args(["bench", "--ppo", "--ppo-steps", "0"])
    assert "expected an int >= 1" in capsys.readouterr().err
