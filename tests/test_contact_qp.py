"""Tests of the contact-force QP (15) in etsc_gym.control.qp."""

from __future__ import annotations

import copy
import importlib
import math
import pickle
from typing import Any

import numpy as np
import pytest
from scipy.optimize import minimize, nnls

from etsc_gym.control.qp import ContactQP, ContactQPConfig, ContactQPResult, daqp_backend
from etsc_gym.control.qp.daqp_backend import DaqpBackend
from etsc_gym.control.qp.formulation import (
    foot_wrench_map,
    friction_constraints,
    kkt_residual,
    project_onto_pyramid,
)
from etsc_gym.control.qp.osqp_backend import OsqpBackend

MASS = 46.0
GRAVITY = 9.81
WEIGHT = MASS * GRAVITY
#: Sole corners relative to the foot frame [m].
CORNERS = np.array([[0.08, 0.04, 0.0], [0.08, -0.04, 0.0], [-0.08, -0.04, 0.0], [-0.08, 0.04, 0.0]])
P_LEFT = np.array([0.0, 0.05, 0.0])
P_RIGHT = np.array([0.0, -0.05, 0.0])
FEET_POS = {0: P_LEFT, 1: P_RIGHT}
MODES = [(0,), (1,), (0, 1)]
TOL_FEASIBLE = 1e-6  # [N]

BACKENDS = ["daqp", "osqp"]
#: Absolute tolerances of the known solutions: daqp is exact to round-off; OSQP stops on its
#: residuals (1e-7), before the weakly weighted directions (the split between the feet [N, N m],
#: the split over the corners [N]) have converged.
ATOL_WRENCH = {"daqp": 1e-6, "osqp": 1e-2}
ATOL_CORNER = {"daqp": 1e-4, "osqp": 0.1}
ATOL_SMALL = {"daqp": 1e-6, "osqp": 1e-3}


# ---- helpers -------------------------------------------------------------------------------


def skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def base_rows(p_foot: np.ndarray, p_com: np.ndarray) -> np.ndarray:
    """Base rows of the transposed task Jacobian for one foot wrench: moment about the CoM."""
    return np.block([[np.eye(3), np.zeros((3, 3))], [skew(p_foot - p_com), np.eye(3)]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrenches_of(forces: np.ndarray, offsets: list[np.ndarray]) -> np.ndarray:
    """Foot wrenches from point forces (k, 4, 3) by explicit cross products (not G)."""
    return np.array(
        [
            np.r_[f.sum(axis=0), np.cross(p, f).sum(axis=0)]
            for f, p in zip(forces, offsets, strict=True)
        ]
    ).reshape(-1)


def objective(cfg: ContactQPConfig, b, Q_c, offsets, forces: np.ndarray) -> float:
    """J = δ_Gᵀ W_G δ_G + λ̃ᵀ W_C λ̃ + ε ‖f‖², recomputed from the point forces."""
    lam = wrenches_of(forces, offsets)
    delta = b - Q_c @ lam
    w_c = np.tile(np.broadcast_to(np.asarray(cfg.W_C, dtype=float), (6,)), len(offsets))
    return float(
        delta @ (np.asarray(cfg.W_G) * delta)
        + lam @ (w_c * lam)
        + cfg.regularization * np.sum(forces**2)
    )


def assert_feasible(res: ContactQPResult, mu: float, f_max: float | None = None) -> None:
    f = res.point_forces
    assert np.isfinite(f).all()
    assert (f[..., 2] >= -TOL_FEASIBLE).all()
    assert (np.abs(f[..., 0]) <= mu * f[..., 2] + TOL_FEASIBLE).all()
    assert (np.abs(f[..., 1]) <= mu * f[..., 2] + TOL_FEASIBLE).all()
    if f_max is not None:
        assert (f[..., 2] <= f_max + TOL_FEASIBLE).all()


def assert_consistent(res: ContactQPResult, b, Q_c, offsets) -> None:
    """λ̃, the per-foot wrenches and δ_G agree with the point forces."""
    lam = wrenches_of(res.point_forces, offsets)
    np.testing.assert_allclose(res.lambda_tilde, lam, atol=1e-9)
    np.testing.assert_allclose(res.wrenches.reshape(-1), lam, atol=1e-9)
    np.testing.assert_allclose(res.delta_G, b - Q_c @ lam, atol=1e-9)


def random_problem(rng: np.random.Generator, feet: tuple[int, ...], hard: bool = False):
    """b, Q_c, offsets near standing; ``hard`` adds demands that activate constraints."""
    p_com = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.08, 0.08), 0.8])
    pos = {
        0: np.array([rng.uniform(-0.05, 0.05), 0.05 + rng.uniform(0.0, 0.05), 0.0]),
        1: np.array([rng.uniform(-0.05, 0.05), -0.05 - rng.uniform(0.0, 0.05), 0.0]),
    }
    Q_c = np.hstack([base_rows(pos[f], p_com) for f in feet])
    offsets = [CORNERS @ rot_z(rng.uniform(-0.3, 0.3)).T for _ in feet]
    spread = 3.0 if hard else 1.0
    b = np.r_[
        rng.normal(0.0, 30.0 * spread, 2),
        WEIGHT * rng.uniform(0.8, 1.2),
        rng.normal(0.0, 10.0 * spread, 3),
    ]
    return b, Q_c, offsets


def slsqp_objective(cfg: ContactQPConfig, b, Q_c, offsets, start=None) -> float:
    """Optimal J of (15) from scipy's SLSQP, built independently of the module.

    SLSQP starts from an even split of the vertical force, or from `start` (point forces [N]).
    """
    k = len(offsets)
    n = 12 * k
    s = 100.0  # solve in hectonewtons
    G = np.zeros((6 * k, n))  # explicit [I; [p_i]x] blocks
    for j, p in enumerate(offsets):
        for i in range(4):
            cols = slice(12 * j + 3 * i, 12 * j + 3 * i + 3)
            G[6 * j : 6 * j + 3, cols] = np.eye(3)
            G[6 * j + 3 : 6 * j + 6, cols] = skew(p[i])
    M = Q_c @ G
    w_g = np.asarray(cfg.W_G)
    w_c = np.tile(np.broadcast_to(np.asarray(cfg.W_C, dtype=float), (6,)), k)

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        f = s * x
        delta, lam = b - M @ f, G @ f
        J = delta @ (w_g * delta) + lam @ (w_c * lam) + cfg.regularization * f @ f
        grad = -2 * M.T @ (w_g * delta) + 2 * G.T @ (w_c * lam) + 2 * cfg.regularization * f
        return J / s**2, grad / s

    rows = []
    for i in range(4 * k):  # A x + c0 >= 0
        for a in ([0, 0, 1], [-1, 0, cfg.mu], [1, 0, cfg.mu], [0, -1, cfg.mu], [0, 1, cfg.mu]):
            row = np.zeros(n)
            row[3 * i : 3 * i + 3] = a
            rows.append(row)
    A = np.array(rows)
    c0 = np.zeros(len(rows))
    if cfg.f_max is not None:  # f_max / s - x_z >= 0
        A = np.vstack([A, -np.eye(n)[2::3]])
        c0 = np.r_[c0, np.full(4 * k, cfg.f_max / s)]
    x0 = np.zeros(n)
    x0[2::3] = min(max(b[2], 1.0) / (4 * k), cfg.f_max or np.inf) / s
    if start is not None:
        x0 = np.asarray(start, dtype=float).reshape(-1) / s
    res = minimize(
        fun,
        x0,
        jac=True,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda x: A @ x + c0, "jac": lambda x: A}],
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    assert res.success, res.message
    return float(res.fun) * s**2


def symmetric_double_stance():
    p_com = np.array([0.0, 0.0, 0.8])
    Q_c = np.hstack([base_rows(P_LEFT, p_com), base_rows(P_RIGHT, p_com)])
    b = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    return b, Q_c, [CORNERS.copy(), CORNERS.copy()]


# ---- building blocks -----------------------------------------------------------------------


def test_foot_wrench_map_matches_cross_products():
    """G_foot f gives Σ f_i and Σ p_i × f_i for random offsets and forces."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        p = rng.normal(size=(4, 3))
        f = rng.normal(size=(4, 3))
        w = foot_wrench_map(p) @ f.reshape(-1)
        np.testing.assert_allclose(w[:3], f.sum(axis=0), atol=1e-12)
        np.testing.assert_allclose(w[3:], np.cross(p, f).sum(axis=0), atol=1e-12)
    assert foot_wrench_map(CORNERS).shape == (6, 12)
    with pytest.raises(ValueError, match="point_offsets"):
        foot_wrench_map(np.zeros((4, 2)))


def test_friction_constraints_describe_the_pyramid():
    """l <= A f <= u holds exactly for forces inside the pyramid (f_x and f_y) and fails outside."""
    A, lower, upper = friction_constraints(2, 0.5, f_max=100.0)
    assert A.shape == (10, 6) and lower.shape == upper.shape == (10,)

    def inside(f: np.ndarray) -> bool:
        v = A @ f
        return bool(np.all(v >= lower) and np.all(v <= upper))

    assert inside(np.array([0.0, 0.0, 10.0, 5.0, -5.0, 10.0]))  # on the edge
    assert inside(np.array([-5.0, 5.0, 10.0, 0.0, 0.0, 10.0]))  # on the other edges
    for axis in (0, 1):  # friction along x, then y, in both directions, at each point
        for sign in (1.0, -1.0):
            for point in (0, 1):
                f = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 10.0])
                f[3 * point + axis] = sign * 5.1
                assert not inside(f), (axis, sign, point)
    assert not inside(np.array([0.0, 0.0, -1.0, 0.0, 0.0, 1.0]))  # pulling
    assert not inside(np.array([0.0, 0.0, 101.0, 0.0, 0.0, 1.0]))  # f_max
    _, _, u_free = friction_constraints(1, 0.5)
    assert u_free[0] == np.inf
    # Random forces: inside exactly when 0 <= f_z <= f_max and |f_x|, |f_y| <= μ f_z.
    rng = np.random.default_rng(3)
    for _ in range(500):
        f = rng.uniform([-60, -60, -10] * 2, [60, 60, 110] * 2)
        p = f.reshape(2, 3)
        expected = all(
            0.0 <= z <= 100.0 and abs(x) <= 0.5 * z and abs(y) <= 0.5 * z for x, y, z in p
        )
        assert inside(f) == expected, f


# ---- 1-3: known solutions ------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_symmetric_double_stance_known_solution(backend):
    """Symmetric stance: equal feet, 8 equal corners, no tangential force, tiny δ_G."""
    cfg = ContactQPConfig(backend=backend)
    b, Q_c, offsets = symmetric_double_stance()
    res = ContactQP(cfg).solve(b, Q_c, offsets, (0, 1))
    assert res.solved and res.status == "solved"
    assert res.point_forces.shape == (2, 4, 3) and res.wrenches.shape == (2, 6)
    # Per foot F minimises (mg - 2F)² + 2 W_C F² + ε·8 (F/4)²: F = mg / (2 + W_C + ε/4).
    w_c = float(np.asarray(cfg.W_C))
    f_expected = WEIGHT / (2.0 + w_c + cfg.regularization / 4.0)
    tol, tol_corner, tol_small = ATOL_WRENCH[backend], ATOL_CORNER[backend], ATOL_SMALL[backend]
    np.testing.assert_allclose(res.wrenches[:, 2], f_expected, atol=tol)
    assert abs(res.wrenches[0, 2] - res.wrenches[1, 2]) < 2 * tol
    assert abs(res.wrenches[:, 2].sum() - WEIGHT) < 1e-4 * WEIGHT
    np.testing.assert_allclose(res.point_forces[..., 2], f_expected / 4.0, atol=tol_corner)
    assert np.abs(res.point_forces[..., :2]).max() < tol_small
    assert np.abs(res.wrenches[:, 3:]).max() < tol
    expected_delta = [0, 0, WEIGHT - 2 * f_expected, 0, 0, 0]
    np.testing.assert_allclose(res.delta_G, expected_delta, atol=tol_small)
    assert np.abs(res.delta_G).max() < 1e-4 * WEIGHT
    assert_consistent(res, b, Q_c, offsets)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("foot", [0, 1])
def test_single_stance_takes_all_weight(backend, foot):
    """Single stance with the CoM above the stance foot: the foot carries the whole weight."""
    cfg = ContactQPConfig(backend=backend)
    p_com = FEET_POS[foot] + np.array([0.0, 0.0, 0.8])
    Q_c = base_rows(FEET_POS[foot], p_com)
    b = np.array([0.0, 0.0, WEIGHT, 0.0, 0.0, 0.0])
    res = ContactQP(cfg).solve(b, Q_c, [CORNERS], (foot,))
    assert res.solved
    w_c = float(np.asarray(cfg.W_C))
    f_expected = WEIGHT / (1.0 + w_c + cfg.regularization / 4.0)
    np.testing.assert_allclose(
        res.wrenches[0], [0, 0, f_expected, 0, 0, 0], atol=ATOL_WRENCH[backend]
    )
    np.testing.assert_allclose(
        res.point_forces[0, :, 2], f_expected / 4.0, atol=ATOL_CORNER[backend]
    )
    assert abs(res.wrenches[0, 2] - WEIGHT) < 1e-3 * WEIGHT
    assert np.abs(res.delta_G).max() < 1e-3 * WEIGHT
    assert_consistent(res, b, Q_c, [CORNERS])


@pytest.mark.parametrize("backend", BACKENDS)
def test_lateral_demand_beyond_friction_saturates_the_cone(backend):
    """|F_x| > μ F_z demanded: Σ f_x = μ Σ f_z, δ_G > 0 in x, constraints hold."""
    cfg = ContactQPConfig(backend=backend)
    p_com = np.array([0.0, 0.0, 0.8])
    Q_c = np.hstack([base_rows(P_LEFT, p_com), base_rows(P_RIGHT, p_com)])
    # The base wrench of feet pushing with F_x = 0.9 m g (consistent moment about the CoM).
    wanted = np.array([0.45 * WEIGHT, 0.0, 0.5 * WEIGHT, 0.0, 0.0, 0.0] * 2)
    b = Q_c @ wanted
    assert abs(b[0]) > cfg.mu * b[2]
    offsets = [CORNERS, CORNERS]
    res = ContactQP(cfg).solve(b, Q_c, offsets, (0, 1))
    assert res.solved
    assert_feasible(res, cfg.mu)
    f = res.point_forces.reshape(-1, 3)
    assert abs(f[:, 0].sum() - cfg.mu * f[:, 2].sum()) < 1e-6 * f[:, 2].sum()
    np.testing.assert_allclose(f[:, 0], cfg.mu * f[:, 2], atol=ATOL_SMALL[backend])  # saturated
    assert res.delta_G[0] > 0.1 * WEIGHT
    assert_consistent(res, b, Q_c, offsets)


# ---- 4: random problems vs an independent solver -------------------------------------------


@pytest.mark.parametrize("f_max", [None, 150.0])
def test_random_problems_are_feasible_and_optimal(f_max):
    """24 random problems: feasible, KKT certified by NNLS, J equals SLSQP's to 1e-6."""
    cfg = ContactQPConfig(f_max=f_max)
    qp = ContactQP(cfg)
    rng = np.random.default_rng(42)
    for trial in range(24):
        feet = MODES[trial % 3]
        b, Q_c, offsets = random_problem(rng, feet, hard=trial % 2 == 1)
        qp.reset()
        res = qp.solve(b, Q_c, offsets, feet)
        assert res.solved, res.status
        assert_feasible(res, cfg.mu, f_max)
        assert_consistent(res, b, Q_c, offsets)
        J = objective(cfg, b, Q_c, offsets, res.point_forces)
        try:
            J_ref = slsqp_objective(cfg, b, Q_c, offsets)
        except AssertionError:
            # SLSQP stalls on some of these problems with some scipy builds (scipy 1.17.1:
            # trials 20 and 21 of f_max=None stall): restart it from the module's answer. A descent
            # method started there still finds any lower J of this convex problem.
            J_ref = slsqp_objective(cfg, b, Q_c, offsets, start=res.point_forces)
        assert J_ref * (1 + 1e-6) >= J, (trial, J, J_ref)
        assert abs(J - J_ref) <= 1e-6 * J_ref, (trial, J, J_ref)
        # KKT: ∇J = A_actᵀ ν with ν >= 0 for the active rows of A f >= 0 (upper bounds as -f).
        f = res.point_forces.reshape(-1)
        n = f.size
        A, lower, upper = friction_constraints(n // 3, cfg.mu, f_max)
        G = np.zeros((6 * len(feet), n))
        for j, p in enumerate(offsets):
            G[6 * j : 6 * j + 6, 12 * j : 12 * j + 12] = foot_wrench_map(p)
        w_c = np.tile(cfg.W_C_diag, len(feet))
        lam = G @ f
        grad = (
            -2 * (Q_c @ G).T @ (cfg.W_G_diag * (b - Q_c @ lam))
            + 2 * G.T @ (w_c * lam)
            + 2 * cfg.regularization * f
        )
        v = A @ f
        rows = [A[(v - lower) < 1e-6], -A[(upper - v) < 1e-6]]
        A_act = np.vstack(rows)
        residual = float(nnls(A_act.T, grad)[1]) if A_act.size else float(np.linalg.norm(grad))
        assert residual <= 1e-6 * max(1.0, float(np.linalg.norm(grad))), (trial, residual)
    assert qp.failures == 0


# ---- 5: warm starts ------------------------------------------------------------------------


def test_warm_started_sequence_matches_cold_solves():
    """50 ticks of a drifting b: warm-started solutions equal fresh cold solves."""
    rng = np.random.default_rng(7)
    b0, Q_c, offsets = random_problem(rng, (0, 1))
    warm = ContactQP()
    for tick in range(50):
        t = tick * 0.02
        b = b0 + np.array(
            [40 * math.sin(t), 30 * math.cos(t), 50 * math.sin(2 * t), 5 * math.sin(t), 8, 2]
        )
        res_w = warm.solve(b, Q_c, offsets, (0, 1))
        res_c = ContactQP().solve(b, Q_c, offsets, (0, 1))
        assert res_w.solved and res_c.solved
        np.testing.assert_allclose(res_w.lambda_tilde, res_c.lambda_tilde, atol=1e-6)
        np.testing.assert_allclose(res_w.delta_G, res_c.delta_G, atol=1e-6)
        np.testing.assert_allclose(res_w.point_forces, res_c.point_forces, atol=1e-4)
        cfg = warm.config
        J_w = objective(cfg, b, Q_c, offsets, res_w.point_forces)
        J_c = objective(cfg, b, Q_c, offsets, res_c.point_forces)
        assert abs(J_w - J_c) <= 1e-9 * J_c
    assert warm.solves == 50 and warm.failures == 0


def test_osqp_warm_starts_stay_near_optimal():
    """The warm-started OSQP updates (P values, q) track daqp's optimum (J within 1e-3)."""
    rng = np.random.default_rng(7)
    b0, Q_c, offsets = random_problem(rng, (0, 1))
    plain, exact = ContactQP(ContactQPConfig(backend="osqp")), ContactQP()
    for tick in range(50):
        t = tick * 0.02
        b = b0 + np.array([40 * math.sin(t), 30 * math.cos(t), 50 * math.sin(2 * t), 0, 8, 2])
        res = plain.solve(b, Q_c, offsets, (0, 1))
        assert res.solved and res.status == "solved"
        assert_feasible(res, plain.config.mu)
        J = objective(plain.config, b, Q_c, offsets, res.point_forces)
        J_opt = objective(
            plain.config, b, Q_c, offsets, exact.solve(b, Q_c, offsets, (0, 1)).point_forces
        )
        assert J_opt <= J * (1 + 1e-12)
        assert J - J_opt <= 1e-3 * J_opt


def test_upper_triangle_values_are_in_csc_order():
    """The Px index puts P's upper triangle in the CSC slots of the fixed OSQP pattern."""
    import scipy.sparse as sp

    qp = ContactQP(ContactQPConfig(backend="osqp"))
    b, Q_c, offsets = random_problem(np.random.default_rng(1), (0, 1))
    qp.solve(b, Q_c, offsets, (0, 1))
    mode = qp._modes[(0, 1)]
    P, backend = mode.problem.P, mode.backend
    assert isinstance(backend, OsqpBackend)
    Px = backend.upper_triangle_values(mode.problem)
    P_csc = sp.csc_matrix((Px, backend.triu_csc_rows, backend.triu_csc_indptr), shape=P.shape)
    assert P_csc.nnz == P.shape[0] * (P.shape[0] + 1) // 2
    np.testing.assert_array_equal(P_csc.toarray(), np.triu(P))
    np.testing.assert_allclose(P, P.T, atol=1e-12)


def test_contact_modes_keep_separate_solvers():
    """Switching contact modes back and forth gives the same answers as fresh solvers."""
    rng = np.random.default_rng(3)
    problems = {feet: random_problem(rng, feet) for feet in MODES}
    qp = ContactQP()
    for feet in [(0, 1), (0,), (0, 1), (1,), (0,), (0, 1)]:
        b, Q_c, offsets = problems[feet]
        res = qp.solve(b, Q_c, offsets, feet)
        ref = ContactQP().solve(b, Q_c, offsets, feet)
        np.testing.assert_allclose(res.lambda_tilde, ref.lambda_tilde, atol=1e-6)
    assert qp.solves == 6


def test_no_contact_returns_empty_result():
    """feet=(): empty arrays, δ_G = b, solved, status "no_contact"."""
    b = np.arange(6.0)
    res = ContactQP().solve(b, np.zeros((6, 0)), [], ())
    assert res.solved and res.status == "no_contact" and res.iterations == 0
    assert res.point_forces.shape == (0, 4, 3) and res.wrenches.shape == (0, 6)
    assert res.lambda_tilde.shape == (0,)
    np.testing.assert_array_equal(res.delta_G, b)


def test_f_max_bounds_the_normal_forces():
    """With f_max the corner normal forces stay below it and the residual takes the rest."""
    cfg = ContactQPConfig(f_max=40.0)
    b, Q_c, offsets = symmetric_double_stance()
    res = ContactQP(cfg).solve(b, Q_c, offsets, (0, 1))
    assert res.solved
    assert_feasible(res, cfg.mu, cfg.f_max)
    np.testing.assert_allclose(res.point_forces[..., 2], 40.0, atol=1e-6)
    np.testing.assert_allclose(res.delta_G[2], WEIGHT - 8 * 40.0, atol=1e-6)


# ---- 6: silence ----------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_solver_prints_nothing(backend, capfd):
    """Setup and solves (with and without active constraints) write nothing to stdout/stderr."""
    qp = ContactQP(ContactQPConfig(backend=backend))
    b, Q_c, offsets = symmetric_double_stance()
    qp.solve(b, Q_c, offsets, (0, 1))  # nothing active
    rng = np.random.default_rng(5)
    for trial in range(6):
        feet = MODES[trial % 3]
        b, Q_c_r, offsets_r = random_problem(rng, feet, hard=True)
        qp.solve(b, Q_c_r, offsets_r, feet)
    qp.solve(np.full(6, np.nan), Q_c, offsets, (0, 1))  # fallback
    out, err = capfd.readouterr()
    assert out == "" and err == ""


# ---- 7: fallback ---------------------------------------------------------------------------


def test_fallback_on_nan_without_history_is_static_and_feasible():
    """NaN in b before any good solve: finite, feasible static forces, counted, no raise."""
    qp = ContactQP()
    b, Q_c, offsets = symmetric_double_stance()
    b[3] = np.nan
    res = qp.solve(b, Q_c, offsets, (0, 1))
    assert not res.solved and res.status.startswith("fallback")
    assert res.status == "fallback:non-finite input"
    assert qp.failures == 1 and qp.failure_reasons["non-finite input"] == 1
    assert_feasible(res, qp.config.mu)
    for arr in (res.wrenches, res.lambda_tilde, res.delta_G):
        assert np.isfinite(arr).all()
    assert res.wrenches[:, 2].sum() > 0.5 * WEIGHT  # the static split still carries weight


def test_fallback_reuses_the_last_solution_of_the_mode():
    """After a good solve, NaN in Q_c or in the offsets returns the last point forces."""
    qp = ContactQP()
    b, Q_c, offsets = symmetric_double_stance()
    good = qp.solve(b, Q_c, offsets, (0, 1))
    Q_bad = Q_c.copy()
    Q_bad[0, 0] = np.inf
    res = qp.solve(b, Q_bad, offsets, (0, 1))
    assert not res.solved and res.status.startswith("fallback")
    np.testing.assert_array_equal(res.point_forces, good.point_forces)
    bad_offsets = [offsets[0], np.full((4, 3), np.nan)]
    res = qp.solve(b, Q_c, bad_offsets, (0, 1))
    np.testing.assert_array_equal(res.point_forces, good.point_forces)
    assert np.isfinite(res.lambda_tilde).all() and np.isfinite(res.delta_G).all()
    # A mode without history falls back to the static distribution.
    single = qp.solve(np.full(6, np.nan), Q_c[:, :6], offsets[:1], (0,))
    assert not single.solved and np.isfinite(single.point_forces).all()
    assert qp.failures == 3 and qp.solves == 4
    # The next good tick solves normally again.
    assert qp.solve(b, Q_c, offsets, (0, 1)).solved


@pytest.mark.parametrize("backend", BACKENDS)
def test_fallback_on_max_iter_is_counted(backend):
    """max_iter=1: no raise, feasible forces, status names the reason, counters reset."""
    cfg = ContactQPConfig(max_iter=1, eps_abs=1e-12, eps_rel=1e-12, backend=backend)
    qp = ContactQP(cfg)
    rng = np.random.default_rng(11)
    b, Q_c, offsets = random_problem(rng, (0, 1), hard=True)
    res = qp.solve(b, Q_c, offsets, (0, 1))
    assert not res.solved
    assert res.status == "fallback:maximum iterations reached"
    assert qp.failures == 1 and qp.failure_reasons["maximum iterations reached"] == 1
    assert_feasible(res, cfg.mu)
    assert np.isfinite(res.lambda_tilde).all() and np.isfinite(res.delta_G).all()
    qp.reset_counters()
    assert qp.failures == 0 and qp.solves == 0 and not qp.failure_reasons


@pytest.mark.parametrize("accept", [True, False])
def test_solved_inaccurate_is_accepted_or_refused(accept, monkeypatch):
    """OSQP "solved inaccurate": a counted success if accepted, else the fallback."""
    import osqp

    real_solve = osqp.OSQP.solve

    def inaccurate_solve(self, *args, **kwargs):
        res = real_solve(self, *args, **kwargs)
        res.info.status = "solved inaccurate"
        res.info.status_val = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        return res

    monkeypatch.setattr(osqp.OSQP, "solve", inaccurate_solve)
    qp = ContactQP(ContactQPConfig(accept_inaccurate=accept, backend="osqp"))
    b, Q_c, offsets = symmetric_double_stance()
    res = qp.solve(b, Q_c, offsets, (0, 1))
    if accept:
        assert res.solved and res.status == "solved inaccurate"
        assert qp.inaccurate == 1 and qp.failures == 0
        np.testing.assert_allclose(res.wrenches[:, 2].sum(), WEIGHT, rtol=1e-4)
    else:
        assert not res.solved and res.status == "fallback:solved inaccurate"
        assert qp.inaccurate == 0 and qp.failures == 1
        assert_feasible(res, qp.config.mu)


@pytest.mark.parametrize("backend", BACKENDS)
def test_solver_exception_uses_fallback(backend, monkeypatch):
    """An exception inside the solver is caught, counted, and the solver set up again."""
    qp = ContactQP(ContactQPConfig(backend=backend))
    b, Q_c, offsets = symmetric_double_stance()
    good = qp.solve(b, Q_c, offsets, (0, 1))

    def boom(self, problem):
        raise RuntimeError("boom")

    monkeypatch.setattr(DaqpBackend if backend == "daqp" else OsqpBackend, "solve", boom)
    res = qp.solve(b, Q_c, offsets, (0, 1))
    assert res.status == "fallback:solver error: RuntimeError" and not res.solved
    np.testing.assert_array_equal(res.point_forces, good.point_forces)
    monkeypatch.undo()
    assert qp.solve(b, Q_c, offsets, (0, 1)).solved


def test_reset_forgets_solutions_but_keeps_counters():
    """reset() drops warm starts and last solutions; solves/failures survive it."""
    qp = ContactQP()
    b, Q_c, offsets = symmetric_double_stance()
    qp.solve(b, Q_c, offsets, (0, 1))
    qp.solve(b * np.nan, Q_c, offsets, (0, 1))
    qp.reset()
    assert qp.solves == 2 and qp.failures == 1
    res = qp.solve(b * np.nan, Q_c, offsets, (0, 1))  # no history: static distribution
    assert res.status == "fallback:non-finite input"
    assert qp.failures == 2


# ---- 8: daqp agrees with osqp --------------------------------------------------------------


@pytest.mark.parametrize("f_max", [None, 150.0])
def test_osqp_confirms_the_daqp_optimum(f_max):
    """On warm-started random problems OSQP's objective is within 1e-3 above daqp's optimum."""
    cfg_o = ContactQPConfig(f_max=f_max, backend="osqp")
    cfg_d = ContactQPConfig(f_max=f_max, backend="daqp")
    osqp_qp, daqp_qp = ContactQP(cfg_o), ContactQP(cfg_d)
    rng = np.random.default_rng(99)
    for trial in range(30):
        feet = MODES[trial % 3]
        b, Q_c, offsets = random_problem(rng, feet, hard=trial % 2 == 0)
        r_o = osqp_qp.solve(b, Q_c, offsets, feet)
        r_d = daqp_qp.solve(b, Q_c, offsets, feet)
        assert r_o.solved and r_d.solved and r_d.status == "solved"
        assert_feasible(r_d, cfg_d.mu, f_max)
        assert_feasible(r_o, cfg_o.mu, f_max)
        J_o = objective(cfg_o, b, Q_c, offsets, r_o.point_forces)
        J_d = objective(cfg_o, b, Q_c, offsets, r_d.point_forces)
        assert J_d <= J_o * (1 + 1e-12)
        assert J_o - J_d <= 1e-3 * J_d


def test_missing_daqp_raises_at_construction(monkeypatch):
    """backend="daqp" without daqp installed raises a clear ImportError in ContactQP()."""
    real_import = importlib.import_module

    def fake_import(name: str, *args, **kwargs):
        if name == "daqp":
            raise ImportError("No module named 'daqp'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(daqp_backend.importlib, "import_module", fake_import)
    with pytest.raises(ImportError, match="daqp"):
        ContactQP(ContactQPConfig(backend="daqp"))


# ---- 9: bad input --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"b": np.zeros(5)}, "b must have shape"),
        ({"b": "heavy"}, "b must be a real array"),
        ({"Q_c": np.zeros((6, 6))}, "Q_c must have shape"),
        ({"point_offsets": [CORNERS]}, "point_offsets must hold one"),
        ({"point_offsets": [CORNERS, np.zeros((3, 3))]}, r"point_offsets\[1\]"),
        ({"point_offsets": np.zeros((8, 3))}, "point_offsets must be a sequence"),
        ({"feet": [0, 1]}, "feet must be"),
        ({"feet": (1, 0)}, "feet must be"),
        ({"feet": (0, 0)}, "feet must be"),
        ({"feet": (0, 2)}, "feet must be"),
        ({"feet": (True,)}, "feet must be"),
    ],
)
def test_bad_input_raises_value_error(kwargs, match):
    """Wrong shapes or feet raise ValueError naming the argument and what is valid."""
    b, Q_c, offsets = symmetric_double_stance()
    args = {"b": b, "Q_c": Q_c, "point_offsets": offsets, "feet": (0, 1)} | kwargs
    with pytest.raises(ValueError, match=match):
        ContactQP().solve(**args)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mu", 0.0),
        ("mu", float("nan")),
        ("mu", "0.7"),
        ("W_G", (1.0,) * 5),
        ("W_G", (1.0, 1.0, 1.0, 1.0, 1.0, -1.0)),
        ("W_G", 1.0),
        ("W_C", -1e-4),
        ("W_C", (1e-4,) * 3),
        ("regularization", 0.0),
        ("f_max", -1.0),
        ("f_max", float("inf")),
        ("force_scale", 0.0),
        ("eps_abs", 0.0),
        ("eps_rel", -1.0),
        ("max_iter", 0),
        ("max_iter", 10.5),
        ("accept_inaccurate", 1),
        ("backend", "cvxpy"),
    ],
)
def test_bad_config_raises_value_error(field, value):
    """Invalid ContactQPConfig values raise ValueError naming the field and the bad value."""
    with pytest.raises(ValueError, match=f"ContactQPConfig.{field}") as info:
        ContactQPConfig(**{field: value})
    assert repr(value) in str(info.value) or str(value) in str(info.value)


def test_config_normalises_weights():
    """Lists and arrays are accepted for the weights and stored as tuples of floats."""
    W_G: Any = [1, 2, 3, 4, 5, 6]  # normalised by the config
    W_C: Any = np.full(6, 1e-3)
    cfg = ContactQPConfig(W_G=W_G, W_C=W_C)
    assert cfg.W_G == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert cfg.W_C == (1e-3,) * 6
    np.testing.assert_array_equal(ContactQPConfig().W_C_diag, np.full(6, 1e-4))
    hash(cfg)  # frozen and hashable


# ---- 10: pickling --------------------------------------------------------------------------


def drifting_sequence(n_ticks: int, seed: int) -> list[tuple[Any, Any, Any, tuple[int, ...]]]:
    """Ticks of drifting, constraint-activating problems that switch contact modes."""
    rng = np.random.default_rng(seed)
    bases = {feet: random_problem(rng, feet, hard=True) for feet in MODES}
    ticks = []
    for tick in range(n_ticks):
        feet = (0, 1) if tick % 10 < 6 else MODES[(tick // 10) % 2]
        b0, Q_c, offsets = bases[feet]
        t = 0.05 * tick
        b = b0 + np.array(
            [60 * math.sin(t), 40 * math.cos(t), 80 * math.sin(2 * t), 6 * math.sin(t), 9, 3]
        )
        ticks.append((b, Q_c, offsets, feet))
    return ticks


def clone_qp(qp: ContactQP, how: str) -> ContactQP:
    clone = pickle.loads(pickle.dumps(qp)) if how == "pickle" else copy.deepcopy(qp)
    assert isinstance(clone, ContactQP)
    return clone


def assert_same_result(a: ContactQPResult, b: ContactQPResult) -> None:
    for name in ("point_forces", "wrenches", "lambda_tilde", "delta_G"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.status, a.solved, a.iterations) == (b.status, b.solved, b.iterations)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_restored_daqp_qp_continues_bitwise_like_the_original(how):
    """A daqp ContactQP copied mid-sequence, fed the same data, returns bitwise the same results."""
    ticks = drifting_sequence(80, seed=21)
    qp = ContactQP()
    for b, Q_c, offsets, feet in ticks[:37]:
        qp.solve(b, Q_c, offsets, feet)
    qp.solve(np.full(6, np.nan), *ticks[36][1:])  # a fallback in the history
    backend = qp._modes[(0, 1)].backend
    assert isinstance(backend, DaqpBackend) and backend._lam is not None
    assert np.count_nonzero(backend._lam) > 0  # the warm start has active constraints
    clone = clone_qp(qp, how)
    clone_backend = clone._modes[(0, 1)].backend
    assert isinstance(clone_backend, DaqpBackend)
    assert clone_backend._model is None  # set up again at the next solve
    iterations = []
    for b, Q_c, offsets, feet in ticks[37:]:
        ref = qp.solve(b, Q_c, offsets, feet)
        assert_same_result(clone.solve(b, Q_c, offsets, feet), ref)
        iterations.append(ref.iterations)
    assert max(iterations) > 1  # the active set changes along the way
    assert (clone.solves, clone.failures, clone.failure_reasons) == (
        qp.solves,
        qp.failures,
        qp.failure_reasons,
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_fresh_and_reset_qps_can_be_pickled(backend):
    """A QP before any solve and after reset() pickles and then solves like a new one."""
    b, Q_c, offsets = symmetric_double_stance()
    cfg = ContactQPConfig(backend=backend)
    ref = ContactQP(cfg).solve(b, Q_c, offsets, (0, 1))
    qp = ContactQP(cfg)
    assert_same_result(clone_qp(qp, "pickle").solve(b, Q_c, offsets, (0, 1)), ref)
    qp.solve(b, Q_c, offsets, (0, 1))
    qp.reset()
    assert_same_result(clone_qp(qp, "deepcopy").solve(b, Q_c, offsets, (0, 1)), ref)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_restored_osqp_qp_continues_to_its_tolerance(how):
    """An OSQP ContactQP copied mid-sequence stays within 1e-3 of the original's objective."""
    ticks = drifting_sequence(60, seed=22)
    cfg = ContactQPConfig(backend="osqp")
    qp = ContactQP(cfg)
    for b, Q_c, offsets, feet in ticks[:30]:
        qp.solve(b, Q_c, offsets, feet)
    clone = clone_qp(qp, how)
    for b, Q_c, offsets, feet in ticks[30:]:
        r_o, r_c = qp.solve(b, Q_c, offsets, feet), clone.solve(b, Q_c, offsets, feet)
        assert r_o.solved and r_c.solved
        J_o = objective(cfg, b, Q_c, offsets, r_o.point_forces)
        J_c = objective(cfg, b, Q_c, offsets, r_c.point_forces)
        assert abs(J_c - J_o) <= 1e-3 * J_o


# ---- 9: the KKT residual -------------------------------------------------------------------

#: KKT residual of an exact solution (scaled units: force / force_scale): round-off only.
KKT_TOL = 1e-7


def random_feasible_points(rng: np.random.Generator, n: int, mu: float, f_max: float | None):
    """(n, 3) points of one point's constraint set, a quarter of them on its faces or edges."""
    top = 2.0 if f_max is None else f_max
    fz = rng.uniform(0.0, top, n)
    z = np.stack([mu * fz * rng.uniform(-1, 1, n), mu * fz * rng.uniform(-1, 1, n), fz], axis=1)
    edge = rng.random(n) < 0.25
    z[edge, 0] = mu * z[edge, 2] * np.sign(z[edge, 0])
    if f_max is not None:
        cap = rng.random(n) < 0.25
        z[cap] *= f_max / z[cap, 2:3]
    return z


@pytest.mark.parametrize("f_max", [None, 1.5])
def test_pyramid_projection_is_the_nearest_feasible_point(f_max):
    """Π_C(y) is feasible, fixes feasible points and satisfies (y - p)·(z - p) <= 0 for z in C."""
    mu = 0.7
    rng = np.random.default_rng(3)
    y = rng.normal(0.0, 2.0, (400, 3))
    p = project_onto_pyramid(y, mu, f_max)
    tol = 1e-9
    assert (np.abs(p[:, :2]) <= mu * p[:, 2:3] + tol).all()
    if f_max is not None:
        assert (p[:, 2] <= f_max + tol).all()
    z = random_feasible_points(rng, 300, mu, f_max)
    inner = np.einsum("ik,jk->ij", y - p, z) - np.sum((y - p) * p, axis=1)[:, None]
    assert inner.max() <= tol * (1 + np.abs(y).max()), inner.max()
    feasible = random_feasible_points(rng, 200, mu, f_max)
    np.testing.assert_allclose(project_onto_pyramid(feasible, mu, f_max), feasible, atol=1e-12)


@pytest.mark.parametrize("f_max", [None, 300.0])
def test_kkt_residual_vanishes_at_the_optimum_and_not_at_other_points(f_max):
    """At the solution of random QPs the residual is ~0; at feasible points off it, it is not."""
    cfg = ContactQPConfig(f_max=f_max)
    qp = ContactQP(cfg)
    rng = np.random.default_rng(11)
    f_scaled = None if f_max is None else f_max / cfg.force_scale
    for trial in range(18):
        feet = MODES[trial % 3]
        b, Q_c, offsets = random_problem(rng, feet, hard=trial % 2 == 1)
        res = qp.solve(b, Q_c, offsets, feet)
        assert res.solved
        r_opt = qp.kkt_residual()
        assert 0.0 <= r_opt <= KKT_TOL, (trial, r_opt)
        # The formula on the same data agrees with the solver's own residual.
        problem = qp._modes[feet].problem
        x = res.point_forces.reshape(-1) / cfg.force_scale
        assert kkt_residual(problem.P, problem.q, x, cfg.mu, f_scaled) == r_opt
        # A feasible point a fifth of the way to a random feasible point is not optimal.
        z = random_feasible_points(rng, x.size // 3, cfg.mu, f_scaled).reshape(-1)
        r_off = kkt_residual(problem.P, problem.q, 0.8 * x + 0.2 * z, cfg.mu, f_scaled)
        assert r_off > 1e3 * KKT_TOL, (trial, r_off)


def test_kkt_residual_of_fallbacks_and_without_contact():
    """Zero-force fallback forces under a weight demand have a large residual; none is 0."""
    qp = ContactQP(ContactQPConfig(on_failure="zero_force"))
    assert qp.kkt_residual() == 0.0
    b, Q_c, offsets = symmetric_double_stance()
    assert qp.solve(b, Q_c, offsets, (0, 1)).solved
    assert qp.kkt_residual() <= KKT_TOL
    qp.inject_failures = 1
    assert not qp.solve(b, Q_c, offsets, (0, 1)).solved
    assert qp.kkt_residual() > 1e3 * KKT_TOL
    qp.reset()
    assert qp.kkt_residual() == 0.0


@pytest.mark.parametrize("f_max", [None, 0.8])
def test_native_kkt_residual_is_the_python_formula(f_max):
    """etsc_gym._native.qp_kkt_residual equals formulation.kkt_residual at random data and x."""
    native = pytest.importorskip("etsc_gym._native")
    rng = np.random.default_rng(4)
    for trial in range(40):
        n = 3 * (4 if trial % 2 else 8)
        K = rng.normal(size=(n + 2, n))
        P = K.T @ K + 1e-6 * np.eye(n)
        q, x = rng.normal(size=n), rng.normal(scale=0.5 + trial % 3, size=n)
        want = kkt_residual(P, q, x, 0.7, f_max)
        got = native.qp_kkt_residual(P, q, x, 0.7, f_max)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-14), trial
    x[0] = np.nan
    assert native.qp_kkt_residual(P, q, x, 0.7, f_max) == kkt_residual(P, q, x, 0.7, f_max)
    assert math.isinf(kkt_residual(P, q, x, 0.7, f_max))
    with pytest.raises(ValueError, match="multiple of 3"):
        native.qp_kkt_residual(P[:5, :5], q[:5], x[:5], 0.7, f_max)
    with pytest.raises(ValueError, match="mu"):
        native.qp_kkt_residual(P, q, x, -1.0, f_max)
