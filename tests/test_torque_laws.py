"""The torque laws in forward dynamics, on both backends, against an oracle of pinocchio alone.

Each controller (Python and compiled) computes τ and the QP's λ̃ at random states; pinocchio's
ABA turns them into an acceleration, and :mod:`tests.pin_oracle` (plain numpy on pinocchio's
M, C, g, Jacobians and ABA, with Ṫ_E by a central difference along the motion; none of the
project's dynamics or control code) maps it to ẍ_E = T_E ξ̇ + Ṫ_E ξ and predicts what each law's
closed loop gives (docs/controllers.md), with λ̃_C = λ̃^opt (δ_C = 0: the QP's forces are
applied), r = 6 + m task rows and δ_G the QP's residual:

- KDC, IDC (12): Λ_E (ẍ_E^ref - ẍ_E) = (δ_G, 0, 0); for IDC, Λ̃_N = 0 makes the null rows exact.
- OSC (20), (24), and ``osc_full``: Λ_E is block diagonal (IDC weights), and
  Λ̃ (ẍ^ref - ẍ) = (δ_G + Q_N V̂^T (τ_q - h_J), 0) + c (Γ_GN; Γ_TN) ẋ_N with c = 1 for ``osc``,
  0 for ``osc_full``; Λ_NN ẍ_N = V̂^T τ_q - [Γ_E ẋ_E]_N (25). h_J = [M T^# (ẍ^ref - Ṫ ξ) + C ξ]_J
  is the joint force of the full-ξ task forces, so Q_N V̂^T (τ_q - h_J) is the base rows' reaction
  to the mismatch between the null torque P_N^T τ_q and the null part of that force. τ_q (22),
  T^# (3) and Ĵ_T^# are written out here from the oracle's M_ξ and Ĵ_T.
"""

from __future__ import annotations

import numpy as np
import pytest

from etsc_gym.control.config import CONTROLLERS, OSC_KINDS, ControllerConfig
from etsc_gym.control.controller import ControlOutput
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.native import BACKENDS, make_controller, native_available
from etsc_gym.control.planner import MarchPlanner
from etsc_gym.model import Robot
from tests.conftest import N_RANDOM, random_state
from tests.pin_oracle import N_TASK, Oracle

FEET_CHOICES: tuple[tuple[int, ...], ...] = ((0, 1), (0,), (1,))


@pytest.fixture(scope="module")
def planner(robot: Robot) -> MarchPlanner:
    from etsc_gym.sim.simulation import MarchSimulation

    return MarchSimulation(ControllerConfig(), MarchConfig(duration=3.0), log=False).planner


@pytest.fixture(params=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    if request.param == "native" and not native_available()[0]:
        pytest.skip(native_available()[1])
    return str(request.param)


def _tick(
    robot: Robot, kind: str, backend: str, planner: MarchPlanner, seed: int
) -> tuple[ControllerConfig, ControlOutput]:
    """One controller tick at a random state, reference time, contact mode and residual."""
    rng = np.random.default_rng(1000 + seed)
    q, v = random_state(robot, seed, joint_spread=0.2)
    ref = planner.reference(float(rng.uniform(0.0, planner.duration)))
    feet = FEET_CHOICES[seed % 3]
    residual = rng.normal(scale=2.0, size=robot.nv)
    config = ControllerConfig(kind=kind)
    controller = make_controller(robot, config, backend)
    return config, controller.compute(q, v, ref, feet, residual)


def _close(a: np.ndarray, b: np.ndarray, rtol: float, scale: float | None = None) -> None:
    """|a - b| <= rtol * scale elementwise (scale: max(1, max|b|))."""
    scale = max(1.0, float(np.abs(b).max())) if scale is None else scale
    err = float(np.abs(a - b).max()) / scale
    assert err <= rtol, (err, rtol)


def _null_torque(o: Oracle, config: ControllerConfig) -> np.ndarray:
    """τ_q = κ η ∘ (q_d - q) - κ M_22 q̇ (22) [N m]."""
    kappa, eta = config.kappa_value, np.asarray(config.eta)
    return np.asarray(kappa * eta * (np.asarray(config.q_d) - o.q[7:]) - kappa * o.M22 @ o.v[6:])


def _T_sharp(o: Oracle) -> np.ndarray:
    """T^# = [[E_6, 0], [-Ĵ_T^# Q_T^T, Ĵ_T^#]] (3), Ĵ_T^# = M_22^-1 Ĵ_T^T (Ĵ_T M_22^-1 Ĵ_T^T)^-1."""
    J = o.J_hat_T
    Winv_Jt = np.linalg.solve(o.M22, J.T)
    J_sharp = Winv_Jt @ np.linalg.inv(J @ Winv_Jt)
    n, m = J_sharp.shape
    Ts = np.zeros((6 + n, 6 + m))
    Ts[:6, :6] = np.eye(6)
    Ts[6:, :6] = -J_sharp @ o.Q_T_t
    Ts[6:, 6:] = J_sharp
    return Ts


def _predicted_osc(
    kind: str, out: ControlOutput, o: Oracle, config: ControllerConfig
) -> np.ndarray:
    """ẍ_E of the OSC closed loop (24), (25) with the base rows' null-torque reaction."""
    k = N_TASK
    L = o.Lambda_E
    xdd_ref = out.xdd_E_ref[:k]
    tau_q = _null_torque(o, config)
    h_J = (o.M_xi @ (_T_sharp(o) @ (xdd_ref - o.T_E_dot_xi[:k])) + o.C_xi)[6:]
    Q_N = o.J_N[:, :6].T
    rhs = np.zeros(k)
    rhs[:6] = out.delta_G + Q_N @ (o.V_hat.T @ (tau_q - h_J))
    if kind == "osc":
        rhs += o.Gamma_E[:k, k:] @ o.xdot_E[k:]
    task = xdd_ref - np.linalg.solve(L[:k, :k], rhs)
    null_force = o.V_hat.T @ tau_q - (o.Gamma_E @ o.xdot_E)[k:]
    null = np.linalg.solve(L[k:, k:], null_force)
    return np.concatenate((task, null))


@pytest.mark.parametrize("seed", range(N_RANDOM))
def test_osc_minus_osc_full_is_the_null_coupling(
    robot: Robot, planner: MarchPlanner, backend: str, seed: int
) -> None:
    """osc_full's task forces minus osc's equal (Γ_GN; Γ_TN) ẋ_N of the oracle's Γ_E, to 1e-8."""
    _, out = _tick(robot, "osc", backend, planner, seed)
    _, full = _tick(robot, "osc_full", backend, planner, seed)
    o = Oracle(robot, out.state.q, out.state.v, "idc")
    coupling = o.Gamma_E[:N_TASK, N_TASK:] @ o.xdot_E[N_TASK:]
    assert np.abs(coupling).max() > 1e-2  # a real test: the coupling is not negligible here
    # Task rows from the torques: τ_full - τ_osc = Ĵ_T^T (Γ_TN ẋ_N - λ̃_full + λ̃_osc) (20).
    rows_T = np.linalg.lstsq(o.J_hat_T.T, full.tau_unclipped - out.tau_unclipped, rcond=None)[0]
    rows_T += full.lambda_tilde - out.lambda_tilde
    # Base rows from the QP demands b = δ_G + Q_T λ̃ = y_G + Q_T y_T + m̄ḡ.
    Q_T = o.Q_T_t.T
    b_full = full.delta_G + Q_T @ full.lambda_tilde
    b_osc = out.delta_G + Q_T @ out.lambda_tilde
    rows_G = b_full - b_osc - Q_T @ rows_T
    got = np.concatenate((rows_G, rows_T))
    _close(got, coupling, 1e-8, scale=float(np.abs(coupling).max()))
    # (24): with Λ̇_E = Γ_E + Γ_E^T and Λ̃_N ≡ 0, the block is -Γ̃_N^T ẋ_N.
    minus_Gamma_N_T = -o.Gamma_E[N_TASK:, :N_TASK].T @ o.xdot_E[N_TASK:]
    _close(minus_Gamma_N_T, coupling, 1e-8, scale=float(np.abs(coupling).max()))


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_forward_dynamics_achieves_the_closed_loop(
    robot: Robot, planner: MarchPlanner, backend: str, kind: str
) -> None:
    """τ and λ̃ of each law, both backends, give in ABA the ẍ_E its closed loop predicts (1e-10)."""
    for seed in range(N_RANDOM):
        config, out = _tick(robot, kind, backend, planner, seed)
        o = Oracle(robot, out.state.q, out.state.v, config.weighting)
        achieved = o.achieved(out.tau_unclipped, out.lambda_tilde)
        if kind in OSC_KINDS:
            assert np.abs(o.Lambda_E[:N_TASK, N_TASK:]).max() < 1e-9
            predicted = _predicted_osc(kind, out, o, config)
        else:  # (12) with δ_C = 0: Λ_E (ẍ_E^ref - ẍ_E) = (δ_G, 0, 0)
            wrench = np.zeros(robot.nv)
            wrench[:6] = out.delta_G
            predicted = out.xdd_E_ref - np.linalg.solve(o.Lambda_E, wrench)
        _close(achieved, predicted, 1e-10)  # seen: 2e-12
        if kind == "idc":  # (19): the null rows follow ẍ_N^ref exactly, whatever δ_G
            _close(achieved[N_TASK:], out.xdd_E_ref[N_TASK:], 1e-10)
        if kind in ("kdc", "idc"):  # the δ_G term is what separates the two sides
            assert np.abs(out.delta_G).max() > 1e-6 or out.contact_feet == ()


def test_forward_dynamics_detects_a_wrong_law(robot: Robot, planner: MarchPlanner) -> None:
    """Swapping the OSC variants' predictions fails: the oracle resolves the coupling term."""
    config, out = _tick(robot, "osc", "python", planner, 0)
    o = Oracle(robot, out.state.q, out.state.v, "idc")
    achieved = o.achieved(out.tau_unclipped, out.lambda_tilde)
    wrong = _predicted_osc("osc_full", out, o, config)
    err = np.abs(achieved - wrong).max() / max(1.0, float(np.abs(wrong).max()))
    assert err > 1e-4
