"""Invariants of the dynamics core (Sec. 2) at seeded random configurations and velocities."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from etsc_gym.control import laws
from etsc_gym.dynamics import extended as ext
from etsc_gym.dynamics.coordinates import (
    base_rotation,
    mj_to_pin,
    pin_to_mj,
    xi_map,
    xi_map_inverse,
)
from etsc_gym.dynamics.state import FOOT_ROWS, HAND_ROWS, compute_state, task_jacobian_xi
from etsc_gym.model import Robot
from tests.conftest import N_RANDOM, random_state
from tests.pin_oracle import N_TASK, Oracle

KINDS = ("kdc", "idc")


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def _given(x: np.ndarray | None) -> np.ndarray:
    """A rate that compute_state computes by default (a TypeError names it if it did not)."""
    if x is None:
        raise TypeError("compute_state returned no rate (J_xi_dot or M_xi_dot is None)")
    return x


def _close(a: np.ndarray, b: np.ndarray, rtol: float, scale: float | None = None) -> None:
    """|a - b| <= rtol * scale elementwise (scale: max(1, max|b|))."""
    scale = max(1.0, float(np.abs(b).max())) if scale is None else float(scale)
    err = float(np.abs(a - b).max()) / scale
    assert err <= rtol, (err, rtol)


def _states(robot: Robot):
    data = robot.model.createData()
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        yield compute_state(robot, data, q, v)


def test_conversion_round_trip(robot: Robot) -> None:
    """pin_to_mj(mj_to_pin(qpos, qvel)) is the identity, and X X^-1 = E."""
    for s in _states(robot):
        q, v = s.q, s.v
        qpos, qvel = pin_to_mj(q, v)
        q2, v2 = mj_to_pin(qpos, qvel)
        np.testing.assert_allclose(q2, q, atol=1e-14)
        np.testing.assert_allclose(v2, v, atol=1e-13)
        J_G = s.X[0:3]
        np.testing.assert_allclose(
            xi_map(J_G, s.R_B) @ xi_map_inverse(J_G, s.R_B), np.eye(robot.nv), atol=1e-12
        )


def test_xi_is_derivative_of_com_and_orientation(robot: Robot) -> None:
    """ξ = (ṗ_G, ω_B, q̇) equals central finite differences of CoM position and base orientation."""
    data = robot.model.createData()
    h = 1e-6
    for s in _states(robot):
        q, v = s.q, s.v
        q_p = pin.integrate(robot.model, q, h * v)
        q_m = pin.integrate(robot.model, q, -h * v)
        com_p = pin.centerOfMass(robot.model, data, q_p).copy()
        com_m = pin.centerOfMass(robot.model, data, q_m).copy()
        np.testing.assert_allclose((com_p - com_m) / (2 * h), s.xi[0:3], atol=1e-6)
        R_p = pin.Quaternion(q_p[6], *q_p[3:6]).toRotationMatrix()
        R_m = pin.Quaternion(q_m[6], *q_m[3:6]).toRotationMatrix()
        np.testing.assert_allclose(pin.log3(R_p @ R_m.T) / (2 * h), s.xi[3:6], atol=1e-6)
        np.testing.assert_array_equal(s.xi[6:], v[6:])


def test_linear_momentum_block(robot: Robot) -> None:
    """M_xi[0:3, 0:3] = m̄ E_3 and M_xi[0:3, 3:] = 0: linear momentum is m̄ ṗ_G."""
    for s in _states(robot):
        np.testing.assert_allclose(s.M_xi[0:3, 0:3], robot.total_mass * np.eye(3), atol=1e-10)
        np.testing.assert_allclose(s.M_xi[0:3, 3:], 0.0, atol=1e-10)
        np.testing.assert_allclose(s.M_xi, s.M_xi.T, atol=1e-10)


def test_gravity_from_pinocchio(robot: Robot) -> None:
    """X^-T g from pinocchio's generalized gravity is (0, 0, m̄g, 0, ..., 0) = g_xi, as in (1)."""
    model = robot.model
    data = model.createData()
    mass = sum(inertia.mass for inertia in model.inertias)
    expected = np.zeros(robot.nv)
    expected[2] = mass * float(np.linalg.norm(model.gravity.linear))
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        J_G = pin.jacobianCenterOfMass(model, data, q, False).copy()
        g_xi = xi_map_inverse(J_G, base_rotation(q)).T @ g
        np.testing.assert_allclose(g_xi, expected, rtol=0.0, atol=1e-12 * expected[2])
        s = compute_state(robot, data, q, v)
        np.testing.assert_allclose(s.g_xi, g_xi, rtol=0.0, atol=1e-12 * expected[2])


def test_equation_of_motion_in_xi(robot: Robot) -> None:
    """M_xi ξ̇ + C ξ + g_xi = S^T τ, with ξ̇ from pinocchio's ABA and a finite difference of ξ."""
    data = robot.model.createData()
    h = 1e-6
    rng = np.random.default_rng(123)
    for s in _states(robot):
        tau = np.concatenate([np.zeros(6), rng.normal(scale=20.0, size=robot.n)])
        a = pin.aba(robot.model, data, s.q, s.v, tau).copy()
        xi_p, xi_m = (
            compute_state(
                robot, data, pin.integrate(robot.model, s.q, sign * h * s.v), s.v + sign * h * a
            ).xi
            for sign in (1.0, -1.0)
        )
        xi_dot = (xi_p - xi_m) / (2 * h)
        lhs = s.M_xi @ xi_dot + s.C_xi + s.g_xi
        np.testing.assert_allclose(lhs, tau, atol=2e-4 * max(1.0, np.abs(tau).max()))


def test_task_jacobian_base_columns(robot: Robot) -> None:
    """Q_T^T of a frame is [[E_3, -[r]x], [0, E_3]], r = p_frame - p_G (rigid motion about G)."""
    for s in _states(robot):
        for k, rows in enumerate(FOOT_ROWS):
            r = s.foot_poses[k].translation - s.p_G
            expected = np.block([[np.eye(3), -_skew(r)], [np.zeros((3, 3)), np.eye(3)]])
            np.testing.assert_allclose(s.Q_T_t[rows], expected, atol=1e-10)
        for k, rows in enumerate(HAND_ROWS):
            r = s.hand_positions[k] - s.p_G
            np.testing.assert_allclose(s.Q_T_t[rows], np.hstack([np.eye(3), -_skew(r)]), atol=1e-10)


@pytest.mark.parametrize("kind", KINDS)
def test_T_E_inverse(robot: Robot, kind: str) -> None:
    """T_E T_E^-1 = E and T_E^-1 T_E = E with T_E^-1 in the closed form (8)."""
    data = robot.model.createData()
    for s in _states(robot):
        space = ext.extended_space(robot, s, kind, data)
        np.testing.assert_allclose(space.T_E @ space.T_E_inv, np.eye(robot.nv), atol=1e-9)
        np.testing.assert_allclose(space.T_E_inv @ space.T_E, np.eye(robot.nv), atol=1e-9)


def test_null_basis(robot: Robot) -> None:
    """Ĵ_T V̂ = 0, V̂ is orthonormal of rank r = 4, and the posture columns stay well conditioned."""
    posture = robot.posture_joint_indices()
    for s in _states(robot):
        V_hat = ext.null_basis(s.J_hat_T, posture)
        r = robot.nv - 24  # 4 for the paper robot
        assert V_hat.shape == (robot.n, r)
        np.testing.assert_allclose(s.J_hat_T @ V_hat, 0.0, atol=1e-10)
        np.testing.assert_allclose(V_hat.T @ V_hat, np.eye(r), atol=1e-12)
        assert np.linalg.matrix_rank(V_hat) == r
        assert ext.null_basis_conditioning(s.J_hat_T, posture) > 0.05


def test_null_basis_is_continuous_along_a_trajectory(robot: Robot) -> None:
    """V̂ changes in proportion to the step along a simulated trajectory: no sign flips or jumps.

    The robot stands under a joint PD whose targets sweep the spine and arms through ±0.3 rad,
    the working range of the balance task.
    """
    import mujoco

    from etsc_gym.model.paths import mjcf_path

    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = pin_to_mj(robot.q_stand, np.zeros(robot.nv))
    data = robot.model.createData()
    posture = robot.posture_joint_indices()
    q_ref = robot.q_stand[7:].copy()
    phases = np.random.default_rng(5).uniform(0, 2 * np.pi, size=robot.n)
    prev_V, prev_q, ratios = None, None, []
    for k in range(600):
        t = k * model.opt.timestep
        target = q_ref.copy()
        target[12:] += 0.3 * np.sin(2 * np.pi * 2.0 * t + phases[12:])
        d.ctrl[:] = 300.0 * (target - d.qpos[7:]) - 10.0 * d.qvel[6:]
        mujoco.mj_step(model, d)
        q, _ = mj_to_pin(d.qpos, d.qvel)
        J_xi, _ = task_jacobian_xi(robot, data, q, with_inertia=False)
        V_hat = ext.null_basis(J_xi[:, 6:], posture)
        assert ext.null_basis_conditioning(J_xi[:, 6:], posture) > 0.05
        if prev_V is not None:
            assert np.all(np.sum(V_hat * prev_V, axis=0) > 0.99), f"basis jumped at step {k}"
            dq = np.linalg.norm(pin.difference(robot.model, prev_q, q))
            if dq > 1e-9:
                ratios.append(np.linalg.norm(V_hat - prev_V) / dq)
        prev_V, prev_q = V_hat, q
    assert max(ratios) < 20.0


def test_coupling_inertia(robot: Robot) -> None:
    """Λ̃_N of Λ_E (10) vanishes to round-off for IDC, not for KDC; null_task_inertia is it."""
    data = robot.model.createData()
    for s in _states(robot):
        for kind in KINDS:
            space = ext.extended_space(robot, s, kind, data)
            L = ext.Lambda_E(space.T_E_inv, s.M_xi)
            coupling = np.abs(ext.coupling_inertia(L, space.r)).max() / np.abs(L).max()
            if kind == "idc":
                assert coupling < 1e-10
            else:
                assert coupling > 1e-3
            np.testing.assert_allclose(
                ext.null_task_inertia(space.T_E_inv, s.M_xi, space.r),
                ext.coupling_inertia(L, space.r),
                rtol=0.0,
                atol=1e-12 * np.abs(L).max(),
            )


@pytest.mark.parametrize("kind", KINDS)
def test_null_projector_factorizes(robot: Robot, kind: str) -> None:
    """P_N = E - Ĵ_T^# Ĵ_T equals V̂ Ĵ_N (23) for the weighting's W_T."""
    data = robot.model.createData()
    for s in _states(robot):
        space = ext.extended_space(robot, s, kind, data)
        P_N = ext.null_projector(space.J_hat_T_sharp, s.J_hat_T)
        np.testing.assert_allclose(P_N, space.V_hat @ space.J_hat_N, atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_torque_forms_agree(robot: Robot, kind: str) -> None:
    """The torque of (13) equals the torque of (28)-(29) for any ẍ_E^ref and λ̃."""
    data = robot.model.createData()
    rng = np.random.default_rng(7)
    for s in _states(robot):
        space = ext.extended_space(robot, s, kind, data)
        xdd_ref = rng.normal(scale=5.0, size=robot.nv)
        lam = rng.normal(scale=100.0, size=s.J_hat_T.shape[0])
        tau_28 = laws.torque_computed(
            s.M_xi, s.C_xi, s.J_hat_T, laws.xi_dot_reference(space, xdd_ref), lam
        )
        L = ext.Lambda_E(space.T_E_inv, s.M_xi)
        G = ext.Gamma_E_xdot(space.T_E_inv, s.M_xi, s.C_xi, space.T_E_dot_xi)
        tau_13 = laws.torque_extended(L, G, s.J_hat_T, space.J_hat_N, xdd_ref, lam)
        np.testing.assert_allclose(tau_13, tau_28, atol=1e-7 * np.abs(tau_28).max())


@pytest.mark.parametrize("kind", KINDS)
def test_T_E_dot_xi_matches_finite_difference(robot: Robot, kind: str) -> None:
    """Ṫ_E ξ equals a central finite difference of T_E(q) ξ along the velocity."""
    data = robot.model.createData()
    h = 1e-5
    for s in _states(robot):
        space = ext.extended_space(robot, s, kind, data)

        T_p, T_m = (
            ext.extended_space(
                robot,
                compute_state(robot, data, pin.integrate(robot.model, s.q, sign * h * s.v), s.v),
                kind,
                data,
            ).T_E
            for sign in (1.0, -1.0)
        )
        fd = (T_p - T_m) @ s.xi / (2 * h)
        scale = max(1.0, np.abs(fd).max())
        np.testing.assert_allclose(space.T_E_dot_xi, fd, atol=1e-5 * scale)


def test_idc_null_jacobian_identity(robot: Robot) -> None:
    """For IDC weights J_N M^-1 = Λ_NN^-1 V^T with Λ_NN = V̂^T M_22 V̂ (used by (26) and (27))."""
    data = robot.model.createData()
    for s in _states(robot):
        space = ext.extended_space(robot, s, "idc", data)
        Lambda_NN = space.V_hat.T @ s.M22 @ space.V_hat
        V = np.vstack([np.zeros((6, space.r)), space.V_hat])
        lhs = space.J_N @ np.linalg.inv(s.M_xi)
        np.testing.assert_allclose(lhs, np.linalg.solve(Lambda_NN, V.T), atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_gamma_matrix_matches_vector_form(robot: Robot, kind: str) -> None:
    """C_ξ ξ = the state's C ξ, C_ξ + C_ξ^T = Ṁ_ξ, and Γ_E (matrix) ẋ_E = Γ_E ẋ_E (vector) (9)."""
    from etsc_gym.dynamics import coupling as cp

    data = robot.model.createData()
    for s in _states(robot):
        C = cp.coriolis_matrix_xi(robot, data, s)
        np.testing.assert_allclose(C @ s.xi, s.C_xi, atol=1e-12 * max(1.0, np.abs(s.C_xi).max()))
        M_xi_dot = _given(s.M_xi_dot)
        np.testing.assert_allclose(C + C.T, M_xi_dot, atol=1e-12 * np.abs(M_xi_dot).max())
        space = ext.extended_space(robot, s, kind, data)
        G = cp.Gamma_E(space.T_E_inv, s.M_xi, C, cp.T_E_rate(robot, data, s, kind))
        vec = ext.Gamma_E_xdot(space.T_E_inv, s.M_xi, s.C_xi, space.T_E_dot_xi)
        np.testing.assert_allclose(G @ space.xdot_E, vec, atol=1e-4 * max(1.0, np.abs(vec).max()))


@pytest.mark.parametrize("kind", KINDS)
def test_coupling_maps_match_the_oracle(robot: Robot, kind: str) -> None:
    """C_ξ, Λ̃_N and Γ̃_N (10)-(11) equal the pinocchio-only oracle's (C_ξ: 1e-9, Γ̃_N: 1e-6)."""
    from etsc_gym.dynamics import coupling as cp

    data = robot.model.createData()
    for s in _states(robot):
        o = Oracle(robot, s.q, s.v, kind)
        C = cp.coriolis_matrix_xi(robot, data, s)
        _close(C, o.C_xi_matrix, 1e-9)  # seen: 1e-11 (the oracle's Ẋ by a central difference)
        c = cp.coupling(robot, data, s, ext.extended_space(robot, s, kind, data))
        _close(c.Lambda_N_tilde, o.Lambda_E[N_TASK:, :N_TASK], 1e-10, np.abs(o.Lambda_E).max())
        G_N = o.Gamma_E[N_TASK:, :N_TASK]
        _close(c.Gamma_N_tilde, G_N, 1e-6, np.abs(o.Gamma_E).max())  # T_E_rate: h = 1e-6 s
        assert c.Gamma_norm == pytest.approx(np.linalg.norm(G_N), rel=1e-6)
