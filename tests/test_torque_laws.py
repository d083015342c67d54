"""The torque laws in forward dynamics, against an oracle built from pinocchio alone.

Every prediction here is checked against quantities the controllers never compute: pinocchio's
joint-space M, C (``computeCoriolisMatrix``), g, its ABA and its frame and CoM accelerations. The
extended-space maps enter only through T_v = T_E X (x_E = T_v v), whose rate Ṫ_v is a
fourth-order central difference of T_v(q) along v, so that Λ_E = T_v^-T M T_v^-1 and
Γ_E = T_v^-T (C - M T_v^-1 Ṫ_v) T_v^-1 (9) are independent of the controllers' ξ-space code.

The closed loops derived in docs/controllers.md, with λ̃_C = λ̃^opt (δ_C = 0: the QP's forces
are applied), r = 6 + m task rows, δ_G the QP's residual:

- KDC, IDC (12): Λ_E (ẍ_E^ref - ẍ_E) = (δ_G, 0, 0); for IDC, Λ̃_N = 0 makes the null rows exact.
- OSC (20), (24), and ``osc_full``: Λ_E is block diagonal (IDC weights), and
  Λ̃ (ẍ^ref - ẍ) = (δ_G + Q_N V̂^T (τ_q - h_J), 0) + c (Γ_GN; Γ_TN) ẋ_N with c = 1 for ``osc``,
  0 for ``osc_full``; Λ_NN ẍ_N = V̂^T τ_q - [Γ_E ẋ_E]_N (25). h_J = [M T^# (ẍ^ref - Ṫ ξ) + C ξ]_J
  is the joint force of the full-ξ task forces, so Q_N V̂^T (τ_q - h_J) is the base rows' reaction
  to the mismatch between the null torque P_N^T τ_q and the null part of that force.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from etsc_gym.control import laws
from etsc_gym.control.config import CONTROLLERS, OSC_KINDS, ControllerConfig
from etsc_gym.control.controller import ControlOutput, WholeBodyController
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.planner import MarchPlanner
from etsc_gym.control.tasks import N_TASK_ROWS
from etsc_gym.dynamics import extended as ext
from etsc_gym.dynamics.coordinates import base_rotation
from etsc_gym.dynamics.state import DynamicsState, compute_state
from etsc_gym.model import Robot
from tests.conftest import N_RANDOM, random_state

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
FEET_CHOICES: tuple[tuple[int, ...], ...] = ((0, 1), (0,), (1,))


def _mass_matrix(robot: Robot, data: pin.Data, q: np.ndarray) -> np.ndarray:
    M = pin.crba(robot.model, data, q).copy()
    return np.triu(M) + np.triu(M, 1).T


def _T_v(robot: Robot, data: pin.Data, q: np.ndarray, v: np.ndarray, kind: str) -> np.ndarray:
    """T_v = T_E X at q (x_E = T_v v); v only enters the state, not T_E(q)."""
    s = compute_state(robot, data, q, v)
    return ext.extended_space(robot, s, kind, data).T_E @ s.X


class Oracle:
    """Λ_E, Γ_E (9) and the task accelerations of one state, from pinocchio in v-coordinates."""

    def __init__(self, robot: Robot, s: DynamicsState, kind: str) -> None:
        model = robot.model
        data = model.createData()
        q, v = s.q, s.v
        self.robot, self.q, self.v = robot, q, v
        self.M = _mass_matrix(robot, data, q)
        self.C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        self.T_v = _T_v(robot, data, q, v, kind)
        h = 1e-4
        T = {
            k: _T_v(robot, data, pin.integrate(model, q, k * h * v), v, kind)
            for k in (-2, -1, 1, 2)
        }
        self.T_v_dot = (-T[2] + 8 * T[1] - 8 * T[-1] + T[-2]) / (12 * h)
        Ti = np.linalg.inv(self.T_v)
        self.Lambda_E = Ti.T @ self.M @ Ti
        self.Gamma_E = Ti.T @ (self.C - self.M @ Ti @ self.T_v_dot) @ Ti
        self.xdot_E = self.T_v @ v
        # The task Jacobian in v-coordinates and the CoM and frames, from pinocchio alone.
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        self.J_task = np.vstack(
            [pin.getFrameJacobian(model, data, f, _LWA) for f in robot.foot_frames]
            + [pin.getFrameJacobian(model, data, f, _LWA)[:3] for f in robot.hand_frames]
        )

    def achieved(self, tau: np.ndarray, lambda_tilde: np.ndarray) -> np.ndarray:
        """ẍ_E under τ and the contact wrenches λ̃ (world axes, at the sole origins), by ABA."""
        robot, model = self.robot, self.robot.model
        data = model.createData()
        force = np.concatenate((np.zeros(6), tau)) + self.J_task.T @ lambda_tilde
        a = pin.aba(model, data, self.q, self.v, force).copy()
        pin.forwardKinematics(model, data, self.q, self.v, a)
        pin.updateFramePlacements(model, data)
        pin.centerOfMass(model, data, self.q, self.v, a, False)
        rows = [data.acom[0].copy()]
        rows.append(base_rotation(self.q) @ a[3:6])  # d/dt (R_B ω_local) = R_B ω̇_local
        for f in robot.foot_frames:
            acc = pin.getFrameClassicalAcceleration(model, data, f, _LWA)
            rows += [acc.linear.copy(), acc.angular.copy()]
        for f in robot.hand_frames:
            rows.append(pin.getFrameClassicalAcceleration(model, data, f, _LWA).linear.copy())
        task = np.concatenate(rows)
        # Null rows: d/dt (T_v v) = T_v a + Ṫ_v v.
        null = (self.T_v @ a + self.T_v_dot @ self.v)[N_TASK_ROWS:]
        return np.concatenate((task, null))


@pytest.fixture(scope="module")
def planner(robot: Robot) -> MarchPlanner:
    from etsc_gym.sim.simulation import MarchSimulation

    return MarchSimulation(ControllerConfig(), MarchConfig(duration=3.0), log=False).planner


def _tick(
    robot: Robot, kind: str, planner: MarchPlanner, seed: int
) -> tuple[WholeBodyController, ControlOutput]:
    """One controller tick at a random state, reference time, contact mode and residual."""
    rng = np.random.default_rng(1000 + seed)
    q, v = random_state(robot, seed, joint_spread=0.2)
    ref = planner.reference(float(rng.uniform(0.0, planner.duration)))
    feet = FEET_CHOICES[seed % 3]
    residual = rng.normal(scale=2.0, size=robot.nv)
    controller = WholeBodyController(robot, ControllerConfig(kind=kind))
    return controller, controller.compute(q, v, ref, feet, residual)


def _close(a: np.ndarray, b: np.ndarray, rtol: float, scale: float | None = None) -> float:
    """|a - b| <= rtol * scale elementwise (scale: max(1, max|b|)); returns the relative error."""
    scale = max(1.0, float(np.abs(b).max())) if scale is None else scale
    err = float(np.abs(a - b).max()) / scale
    assert err <= rtol, (err, rtol)
    return err


@pytest.mark.parametrize("seed", range(N_RANDOM))
def test_osc_minus_osc_full_is_the_null_coupling(
    robot: Robot, planner: MarchPlanner, seed: int
) -> None:
    """osc_full's task forces minus osc's equal (Γ_GN; Γ_TN) ẋ_N of pinocchio's Γ_E, to 1e-8."""
    _, out = _tick(robot, "osc", planner, seed)
    _, full = _tick(robot, "osc_full", planner, seed)
    s = out.state
    oracle = Oracle(robot, s, "idc")
    coupling = oracle.Gamma_E[:N_TASK_ROWS, N_TASK_ROWS:] @ oracle.xdot_E[N_TASK_ROWS:]
    assert np.abs(coupling).max() > 1e-2  # a real test: the coupling is not negligible here
    # Task rows from the torques: τ_full - τ_osc = Ĵ_T^T (Γ_TN ẋ_N - λ̃_full + λ̃_osc) (20).
    J_hat_T = s.J_hat_T
    rows_T = np.linalg.lstsq(J_hat_T.T, full.tau_unclipped - out.tau_unclipped, rcond=None)[0]
    rows_T += full.lambda_tilde - out.lambda_tilde
    # Base rows from the QP demands b = δ_G + Q_T λ̃ = y_G + Q_T y_T + m̄ḡ.
    Q_T = s.Q_T_t.T
    b_full = full.delta_G + Q_T @ full.lambda_tilde
    b_osc = out.delta_G + Q_T @ out.lambda_tilde
    rows_G = b_full - b_osc - Q_T @ rows_T
    got = np.concatenate((rows_G, rows_T))
    _close(got, coupling, 1e-8, scale=float(np.abs(coupling).max()))  # seen: 3e-10
    # (24): with Λ̇_E = Γ_E + Γ_E^T and Λ̃_N ≡ 0, the block is -Γ̃_N^T ẋ_N.
    minus_Gamma_N_T = -oracle.Gamma_E[N_TASK_ROWS:, :N_TASK_ROWS].T @ oracle.xdot_E[N_TASK_ROWS:]
    _close(minus_Gamma_N_T, coupling, 1e-8, scale=float(np.abs(coupling).max()))


def _predicted_osc(
    kind: str, out: ControlOutput, oracle: Oracle, config: ControllerConfig
) -> np.ndarray:
    """ẍ_E of the OSC closed loop (24), (25) with the base rows' null-torque reaction."""
    s, space = out.state, out.space
    r_rows = N_TASK_ROWS
    L = oracle.Lambda_E
    xdd_ref = out.xdd_E_ref[:r_rows]
    tau_q = laws.osc_null_torque(
        s.q[7:],
        s.v[6:],
        np.asarray(config.q_d),
        np.asarray(config.eta),
        config.kappa_value,
        s.M22,
    )
    T_sharp = ext.T_sharp(s.Q_T_t, space.J_hat_T_sharp)
    h_J = (s.M_xi @ (T_sharp @ (xdd_ref - space.T_E_dot_xi[:r_rows])) + s.C_xi)[6:]
    Q_N = space.J_N[:, :6].T
    rhs = np.zeros(r_rows)
    rhs[:6] = out.delta_G + Q_N @ (space.V_hat.T @ (tau_q - h_J))
    if kind == "osc":
        rhs += oracle.Gamma_E[:r_rows, r_rows:] @ oracle.xdot_E[r_rows:]
    task = xdd_ref - np.linalg.solve(L[:r_rows, :r_rows], rhs)
    null_force = space.V_hat.T @ tau_q - (oracle.Gamma_E @ oracle.xdot_E)[r_rows:]
    null = np.linalg.solve(L[r_rows:, r_rows:], null_force)
    return np.concatenate((task, null))


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_forward_dynamics_achieves_the_closed_loop(
    robot: Robot, planner: MarchPlanner, kind: str
) -> None:
    """τ and the QP's λ̃ in pinocchio's ABA give the ẍ_E each law's closed loop predicts (1e-10)."""
    worst = 0.0
    for seed in range(N_RANDOM):
        controller, out = _tick(robot, kind, planner, seed)
        oracle = Oracle(robot, out.state, controller.config.weighting)
        achieved = oracle.achieved(out.tau_unclipped, out.lambda_tilde)
        if kind in OSC_KINDS:
            assert np.abs(oracle.Lambda_E[:N_TASK_ROWS, N_TASK_ROWS:]).max() < 1e-9
            predicted = _predicted_osc(kind, out, oracle, controller.config)
        else:  # (12) with δ_C = 0: Λ_E (ẍ_E^ref - ẍ_E) = (δ_G, 0, 0)
            wrench = np.zeros(robot.nv)
            wrench[:6] = out.delta_G
            predicted = out.xdd_E_ref - np.linalg.solve(oracle.Lambda_E, wrench)
        worst = max(worst, _close(achieved, predicted, 1e-10))  # seen: 4e-13
        if kind == "idc":  # (19): the null rows follow ẍ_N^ref exactly, whatever δ_G
            _close(achieved[N_TASK_ROWS:], out.xdd_E_ref[N_TASK_ROWS:], 1e-10)
        if kind in ("kdc", "idc"):  # the δ_G term is what separates the two sides
            assert np.abs(out.delta_G).max() > 1e-6 or out.contact_feet == ()


def test_forward_dynamics_detects_a_wrong_law(robot: Robot, planner: MarchPlanner) -> None:
    """Swapping the OSC variants' predictions fails: the oracle resolves the coupling term."""
    controller, out = _tick(robot, "osc", planner, 0)
    oracle = Oracle(robot, out.state, "idc")
    achieved = oracle.achieved(out.tau_unclipped, out.lambda_tilde)
    wrong = _predicted_osc("osc_full", out, oracle, controller.config)
    err = np.abs(achieved - wrong).max() / max(1.0, float(np.abs(wrong).max()))
    assert err > 1e-4
