"""The extended task space of Sec. 2.2: T, T^#, V̂, J_N, T_E, T_E^-1, Ṫ_E ξ, Λ_E, Γ_E ẋ_E, P_N.

Every map is a pure function of its inputs and cites its equation. :func:`extended_space`
assembles all of them for one dynamics state and one weighting (KDC or IDC, Sec. 3.1).

Notation (n = 22 joints, m = 18 task rows, r = n - m = 4 null coordinates):

- x_E = (v_G, x_T, x_N): the 6 CoM/base coordinates, the 18 task coordinates, the 4 null ones.
- Q_T^T (m x 6), Ĵ_T (m x n): base and joint columns of the task Jacobian in ξ (2).
- V̂ (n x r): a basis of null(Ĵ_T), smooth in q; V = [0; V̂] (6).
- J_N = (V^T W_N V)^-1 V^T W_N = [Q_N^T, Ĵ_N] (5).

Two assemblies of the same maps: :func:`extended_space_reference` composes the pure functions
below literally (with the central difference :func:`null_jacobian_rate`); it is the readable
reference. :func:`extended_space`, which the controllers call every tick, computes the same
quantities with fewer, cheaper operations (Cholesky factors from LAPACK instead of general
solves and inverses, the block structure of T_E^-1, shared intermediate products) and the null
rows of Ṫ_E ξ in closed form (:func:`null_basis_rate`, :func:`null_jacobian_rate_exact`) from the
state's exact rates J̇_xi and Ṁ_xi. ``tests/test_speed_regression.py`` checks that the two agree
to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf, dpotrs, dtrtri

from etsc_gym.dynamics.state import DynamicsState, task_jacobian_xi
from etsc_gym.frozen import fast_frozen
from etsc_gym.model.robot import Robot

Weighting = Literal["kdc", "idc"]
WEIGHTINGS: tuple[str, ...] = ("kdc", "idc")


def weight_matrices(kind: str, M_xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(W_T, W_N) of Sec. 3.1: KDC uses (E_n, E_{n+6}); IDC uses (M_22, M_xi)."""
    nv = M_xi.shape[0]
    if kind == "kdc":
        return np.eye(nv - 6), np.eye(nv)
    if kind == "idc":
        return M_xi[6:, 6:], M_xi
    raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {kind!r}")


def weighted_pinv(J_hat_T: np.ndarray, W_T: np.ndarray) -> np.ndarray:
    """Ĵ_T^# = W_T^-1 Ĵ_T^T (Ĵ_T W_T^-1 Ĵ_T^T)^-1, the weighted generalized inverse of (3)."""
    Winv_Jt = np.linalg.solve(W_T, J_hat_T.T)
    return Winv_Jt @ np.linalg.inv(J_hat_T @ Winv_Jt)


def _projected_posture_columns(J_hat_T: np.ndarray, posture_joints: tuple[int, ...]) -> np.ndarray:
    """(E - Ĵ_T^+ Ĵ_T) E_p: the posture joints' unit vectors projected onto null(Ĵ_T)."""
    cols = np.asarray(posture_joints)
    E_cols = np.zeros((J_hat_T.shape[1], cols.size))
    E_cols[cols, np.arange(cols.size)] = 1.0
    return E_cols - J_hat_T.T @ np.linalg.solve(J_hat_T @ J_hat_T.T, J_hat_T[:, cols])


def null_basis(J_hat_T: np.ndarray, posture_joints: tuple[int, ...]) -> np.ndarray:
    """V̂ (n x r): an orthonormal basis of null(Ĵ_T) that is a smooth function of q (6).

    The unit vectors of the posture joints are projected by the orthogonal null projector
    E - Ĵ_T^+ Ĵ_T and orthonormalized by a QR factorization with a positive diagonal. Unlike an
    SVD basis, this one cannot flip sign or rotate between ticks, so x_N, its integral and its
    time derivative are well defined. It requires the projected posture columns to stay linearly
    independent; :func:`null_basis_conditioning` reports how far they are from losing rank.
    """
    Q, R = np.linalg.qr(_projected_posture_columns(J_hat_T, posture_joints))
    return np.asarray(Q * np.sign(np.diag(R)))


def null_basis_conditioning(J_hat_T: np.ndarray, posture_joints: tuple[int, ...]) -> float:
    """Smallest singular value of the projected posture columns (0 means V̂ is undefined)."""
    projected = _projected_posture_columns(J_hat_T, posture_joints)
    return float(np.linalg.svd(projected, compute_uv=False)[-1])


def null_jacobian(V_hat: np.ndarray, W_N: np.ndarray) -> np.ndarray:
    """J_N = (V^T W_N V)^-1 V^T W_N with V = [0; V̂], the minimal null-space Jacobian (5)."""
    VtW = V_hat.T @ W_N[6:, :]
    return np.asarray(np.linalg.solve(VtW[:, 6:] @ V_hat, VtW))


def null_basis_rate(
    J_hat_T: np.ndarray,
    J_hat_T_dot: np.ndarray,
    V_hat: np.ndarray,
    posture_joints: tuple[int, ...],
) -> np.ndarray:
    """d/dt V̂ (n x r), the exact time derivative of the null basis of :func:`null_basis` (6).

    With Y = (E - Ĵ_T^+ Ĵ_T) E_p the projected posture columns, Y = V̂ R (QR, positive diagonal):

    - the projector P = E - Ĵ_T^+ Ĵ_T has Ṗ = -Ĵ_T^+ d(Ĵ_T) P - P d(Ĵ_T)^T Ĵ_T^+T, so
      Ẏ = Ṗ E_p;
    - from Y^T Y = R^T R, Ṙ R^-1 = Φ(R^-T (Ẏ^T Y + Y^T Ẏ) R^-1), where Φ keeps the upper
      triangle and halves the diagonal;
    - V̂̇ = (Ẏ - V̂ Ṙ) R^-1.

    Args:
        J_hat_T: Ĵ_T (m x n).
        J_hat_T_dot: its time derivative along the motion [1/s].
        V_hat: V̂ of the same Ĵ_T.
        posture_joints: the joints whose unit vectors span V̂ (as for :func:`null_basis`).
    """
    J, J_dot = J_hat_T, J_hat_T_dot
    K = J.T @ np.linalg.inv(J @ J.T)  # Ĵ_T^+
    P = np.eye(J.shape[1]) - K @ J
    P_dot = -K @ J_dot @ P - P @ J_dot.T @ K.T
    cols = np.asarray(posture_joints)
    Y = P[:, cols]
    Y_dot = P_dot[:, cols]
    R = V_hat.T @ Y
    R_inv = np.linalg.inv(R)
    G = R_inv.T @ (Y_dot.T @ Y + Y.T @ Y_dot) @ R_inv
    R_dot_R_inv = np.triu(G, 1) + 0.5 * np.diag(np.diag(G))
    return np.asarray(Y_dot @ R_inv - V_hat @ R_dot_R_inv)


def null_jacobian_rate_exact(
    V_hat: np.ndarray,
    V_hat_dot: np.ndarray,
    W_N: np.ndarray,
    W_N_dot: np.ndarray,
    xi: np.ndarray,
) -> np.ndarray:
    """J̇_N ξ, the null rows of Ṫ_E ξ, in closed form: the time derivative of (5) times ξ.

    J_N = A^-1 V^T W_N with A = V^T W_N V and V = [0; V̂], so
    J̇_N ξ = A^-1 (V̇^T W_N ξ + V^T Ẇ_N ξ - Ȧ J_N ξ), Ȧ = V̇^T W_N V + V^T Ẇ_N V + V^T W_N V̇.
    KDC: W_N = E, Ẇ_N = 0 (then Ȧ = 0 and J̇_N ξ = V̂̇^T q̇); IDC: W_N = M_xi, Ẇ_N = Ṁ_xi.

    Args:
        V_hat: V̂ (n x r).
        V_hat_dot: d/dt V̂ [1/s] (:func:`null_basis_rate`).
        W_N: the null weight (n + 6 square).
        W_N_dot: its time derivative along the motion.
        xi: ξ (n + 6) [m/s, rad/s].
    """
    n, r = V_hat.shape
    V = np.vstack([np.zeros((W_N.shape[0] - n, r)), V_hat])
    V_dot = np.vstack([np.zeros((W_N.shape[0] - n, r)), V_hat_dot])
    A = V.T @ W_N @ V
    A_dot = V_dot.T @ W_N @ V + V.T @ W_N_dot @ V + V.T @ W_N @ V_dot
    xdot_N = np.linalg.solve(A, V.T @ W_N @ xi)
    rhs = V_dot.T @ W_N @ xi + V.T @ W_N_dot @ xi - A_dot @ xdot_N
    return np.asarray(np.linalg.solve(A, rhs))


def T_map(Q_T_t: np.ndarray, J_hat_T: np.ndarray) -> np.ndarray:
    """T = [[E_6, 0], [Q_T^T, Ĵ_T]], the task-space map ẋ = T ξ (2)."""
    m, n = J_hat_T.shape
    T = np.zeros((6 + m, 6 + n))
    T[:6, :6] = np.eye(6)
    T[6:, :6] = Q_T_t
    T[6:, 6:] = J_hat_T
    return T


def T_sharp(Q_T_t: np.ndarray, J_hat_T_sharp: np.ndarray) -> np.ndarray:
    """T^# = [[E_6, 0], [-Ĵ_T^# Q_T^T, Ĵ_T^#]], the generalized inverse of T (3)."""
    n, m = J_hat_T_sharp.shape
    Ts = np.zeros((6 + n, 6 + m))
    Ts[:6, :6] = np.eye(6)
    Ts[6:, :6] = -J_hat_T_sharp @ Q_T_t
    Ts[6:, 6:] = J_hat_T_sharp
    return Ts


def T_E_map(Q_T_t: np.ndarray, J_hat_T: np.ndarray, J_N: np.ndarray) -> np.ndarray:
    """T_E = [[E_6, 0], [Q_T^T, Ĵ_T], [Q_N^T, Ĵ_N]], the extended map ẋ_E = T_E ξ (7)."""
    T = T_map(Q_T_t, J_hat_T)
    return np.vstack([T, J_N])


def T_E_inverse(
    Q_T_t: np.ndarray, J_hat_T_sharp: np.ndarray, J_N: np.ndarray, V_hat: np.ndarray
) -> np.ndarray:
    """T_E^-1 in the closed form (8), with Ĵ_N^# = V̂.

    [[E_6, 0, 0], [-Ĵ_T^# Q_T^T - V̂ Q_N^T, Ĵ_T^#, V̂]]. Exact when the joint block of W_N equals
    W_T, which holds for both KDC and IDC.
    """
    n, m = J_hat_T_sharp.shape
    r = V_hat.shape[1]
    Ti = np.zeros((6 + n, 6 + m + r))
    Ti[:6, :6] = np.eye(6)
    Ti[6:, :6] = -J_hat_T_sharp @ Q_T_t - V_hat @ J_N[:, :6]
    Ti[6:, 6 : 6 + m] = J_hat_T_sharp
    Ti[6:, 6 + m :] = V_hat
    return Ti


def Lambda_E(T_E_inv: np.ndarray, M_xi: np.ndarray) -> np.ndarray:
    """Λ_E = T_E^-T M T_E^-1, the extended-space inertia (9)."""
    return T_E_inv.T @ M_xi @ T_E_inv


def Gamma_E_xdot(
    T_E_inv: np.ndarray, M_xi: np.ndarray, C_xi: np.ndarray, T_E_dot_xi: np.ndarray
) -> np.ndarray:
    """Γ_E ẋ_E = T_E^-T (C ξ - M T_E^-1 Ṫ_E ξ), the extended-space velocity force (9)."""
    return T_E_inv.T @ (C_xi - M_xi @ (T_E_inv @ T_E_dot_xi))


def coupling_inertia(Lambda_E_: np.ndarray, r: int) -> np.ndarray:
    """Λ̃_N, the null rows times task columns of Λ_E (10); zero for IDC weights."""
    return Lambda_E_[-r:, :-r]


def null_task_inertia(T_E_inv: np.ndarray, M_xi: np.ndarray, r: int) -> np.ndarray:
    """Λ̃_N of (10), the null rows times task columns of Λ_E (9), without forming Λ_E.

    Equal to ``coupling_inertia(Lambda_E(T_E_inv, M_xi), r)``: (T_E^-1)_N^T M (T_E^-1)_T with
    (T_E^-1)_N the last r columns of T_E^-1 and (T_E^-1)_T the others.
    """
    return (T_E_inv[:, -r:].T @ M_xi) @ T_E_inv[:, :-r]


def null_projector(J_hat_T_sharp: np.ndarray, J_hat_T: np.ndarray) -> np.ndarray:
    """P_N = E_n - Ĵ_T^# Ĵ_T, the null projector of Sec. 3.2 (equal to V̂ Ĵ_N by (23))."""
    return np.eye(J_hat_T.shape[1]) - J_hat_T_sharp @ J_hat_T


@dataclass(frozen=True)
class ExtendedSpace:
    """All extended-task-space maps of one tick for one weighting (Sec. 2.2).

    Attributes:
        kind: "kdc" or "idc".
        W_T, W_N: the weights of (3) and (5).
        J_hat_T_sharp: Ĵ_T^# (n x m).
        V_hat: V̂ (n x r).
        J_N: (r x (6 + n)).
        T_E, T_E_inv: (7) and (8), both (n + 6) square.
        T_E_dot_xi: Ṫ_E ξ (n + 6): zero for the 6 base rows, the task drift J̇_T ξ for the task
            rows and J̇_N ξ for the null rows [m/s^2, rad/s^2, -].
        xdot_E: ẋ_E = T_E ξ.
        Lambda_NN: Λ_NN = V̂^T M_22 V̂ (r x r), the joint-space null inertia of Sec. 3.2 (for
            the IDC weights the V^T W_N V of (5)).
    """

    kind: str
    W_T: np.ndarray
    W_N: np.ndarray
    J_hat_T_sharp: np.ndarray
    V_hat: np.ndarray
    J_N: np.ndarray
    T_E: np.ndarray
    T_E_inv: np.ndarray
    T_E_dot_xi: np.ndarray
    xdot_E: np.ndarray
    Lambda_NN: np.ndarray

    @property
    def r(self) -> int:
        """Null-space dimension r = n - m."""
        return int(self.V_hat.shape[1])

    @property
    def Q_N_t(self) -> np.ndarray:
        """Q_N^T (r x 6), the base columns of J_N."""
        return self.J_N[:, :6]

    @property
    def J_hat_N(self) -> np.ndarray:
        """Ĵ_N (r x n), the joint columns of J_N."""
        return self.J_N[:, 6:]


def null_jacobian_at(robot: Robot, data: pin.Data, q: np.ndarray, kind: str) -> np.ndarray:
    """J_N at configuration q for a weighting, from pinocchio alone (used to differentiate J_N)."""
    J_xi, M_xi = task_jacobian_xi(robot, data, q, with_inertia=kind == "idc")
    J_hat_T = J_xi[:, 6:]
    V_hat = null_basis(J_hat_T, robot.posture_joint_indices())
    if kind == "idc":
        assert M_xi is not None
        return null_jacobian(V_hat, M_xi)
    return null_jacobian(V_hat, np.eye(robot.nv))


def null_jacobian_rate(
    robot: Robot,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    xi: np.ndarray,
    kind: str,
    h: float = 1e-6,
) -> np.ndarray:
    """J̇_N ξ, the null rows of Ṫ_E ξ, by a central difference of J_N along the velocity.

    J_N has no closed-form derivative (it involves V̂ and, for IDC, M_xi), so this evaluates J_N
    at q ⊕ (±h v) on the configuration manifold: J̇_N ξ = (J_N(q ⊕ hv) - J_N(q ⊕ -hv)) ξ / 2h,
    with error O(h² |v|³). h is a time step [s].
    """
    J_plus = null_jacobian_at(robot, data, pin.integrate(robot.model, q, h * v), kind)
    J_minus = null_jacobian_at(robot, data, pin.integrate(robot.model, q, -h * v), kind)
    return np.asarray((J_plus - J_minus) @ xi / (2.0 * h))


def extended_space_reference(
    robot: Robot, state: DynamicsState, kind: str, data: pin.Data
) -> ExtendedSpace:
    """The extended task space of `state` from the pure functions above, literally (reference).

    Same result as :func:`extended_space` to round-off; slower (general solves and inverses,
    two extra evaluations of J_N for the central difference of :func:`null_jacobian_rate`).

    Args:
        robot: the robot model.
        state: the tick's dynamics state.
        kind: "kdc" or "idc".
        data: a scratch pinocchio Data (used to differentiate J_N; `state` is not touched).
    """
    W_T, W_N = weight_matrices(kind, state.M_xi)
    J_hat_T = state.J_hat_T
    J_sharp = weighted_pinv(J_hat_T, W_T)
    V_hat = null_basis(J_hat_T, robot.posture_joint_indices())
    J_N = null_jacobian(V_hat, W_N)
    T_E = T_E_map(state.Q_T_t, J_hat_T, J_N)
    T_E_inv = T_E_inverse(state.Q_T_t, J_sharp, J_N, V_hat)
    T_E_dot_xi = np.concatenate(
        [
            np.zeros(6),
            state.task_drift,
            null_jacobian_rate(robot, data, state.q, state.v, state.xi, kind),
        ]
    )
    return ExtendedSpace(
        kind=kind,
        W_T=W_T,
        W_N=W_N,
        J_hat_T_sharp=J_sharp,
        V_hat=V_hat,
        J_N=J_N,
        T_E=T_E,
        T_E_inv=T_E_inv,
        T_E_dot_xi=T_E_dot_xi,
        xdot_E=T_E @ state.xi,
        Lambda_NN=V_hat.T @ state.M22 @ V_hat,
    )


# ---- the per-tick assembly ---------------------------------------------------------------------


@dataclass(frozen=True)
class _Constants:
    """Read-only arrays the per-tick assembly reuses, for n joints and the posture joints."""

    p: np.ndarray  # posture joint indices
    E_p: np.ndarray  # (n, r): their unit vectors
    eye_n: np.ndarray  # KDC's W_T
    eye_nv: np.ndarray  # KDC's W_N
    top: np.ndarray  # (6, n + 6): [E_6, 0], the base rows of T_E and T_E^-1
    upper: np.ndarray  # (r, r): 1 above the diagonal
    zeros6: np.ndarray


_CONSTANTS: dict[tuple[int, tuple[int, ...]], _Constants] = {}


def _constants(n: int, posture: tuple[int, ...]) -> _Constants:
    c = _CONSTANTS.get((n, posture))
    if c is None:
        p = np.asarray(posture, dtype=np.intp)
        r = p.size
        arrays = {
            "p": p,
            "E_p": np.eye(n)[:, p],
            "eye_n": np.eye(n),
            "eye_nv": np.eye(n + 6),
            "top": np.eye(6, n + 6),
            "upper": np.triu(np.ones((r, r)), 1),
            "zeros6": np.zeros(6),
        }
        for arr in arrays.values():
            arr.flags.writeable = False
        c = _CONSTANTS[(n, posture)] = _Constants(**arrays)
    return c


def extended_space(robot: Robot, state: DynamicsState, kind: str, data: pin.Data) -> ExtendedSpace:
    """Assemble the extended task space of `state` for the KDC or IDC weighting (Sec. 2.2, 3.1).

    The same maps as :func:`extended_space_reference` (to round-off), computed as:

    - Ĵ_T^+ = Ĵ_T^T (Ĵ_T Ĵ_T^T)^-1 = Q R^-T from the Cholesky factor Ĵ_T Ĵ_T^T = R^T R, where
      Q = Ĵ_T^T R^-1 has orthonormal columns, so E - Ĵ_T^+ Ĵ_T = E - Q Q^T;
    - V̂ (:func:`null_basis`, (6)): Y = (E - Q Q^T) E_p = V̂ R_Y with R_Y the Cholesky factor of
      Y^T Y = Y_p (the posture rows of Y): the QR factorization with a positive diagonal;
    - J_N (:func:`null_jacobian`, (5)): KDC [0, V̂^T]; IDC Λ_NN^-1 V̂^T M_xi[6:, :];
    - Ĵ_T^# (:func:`weighted_pinv`, (3)): KDC Ĵ_T^+; IDC (E - V̂ Ĵ_N) Ĵ_T^+, the W_T-orthogonal
      projection of Ĵ_T^+ off the null space (equal to (3) because W_T Ĵ_T^# ⊥ null(Ĵ_T));
    - T_E (7) and T_E^-1 (8) by blocks (:func:`T_E_map`, :func:`T_E_inverse`);
    - Ṫ_E ξ: task rows = the state's J̇_xi ξ; null rows in closed form
      (:func:`null_basis_rate`, :func:`null_jacobian_rate_exact`) from the state's J̇_xi and,
      for IDC, Ṁ_xi. Here d/dt V̂ = -Ĵ_T^+ d(Ĵ_T) V̂ + V̂ Ω, the row-space part from
      Ĵ_T V̂ = 0 and Ω = U - U^T skew (V̂^T V̂ = E) with U the strict upper triangle of
      R_Y^-T [Ĵ_T^+ d(Ĵ_T) V̂]_p: it keeps V̂_p = R_Y^T lower triangular, as the QR does.
      Without the state's rates the central difference :func:`null_jacobian_rate` is used
      (pinocchio evaluations with `data`).

    Args:
        robot: the robot model.
        state: the tick's dynamics state.
        kind: "kdc" or "idc".
        data: a scratch pinocchio Data (only used without the state's rates).

    Raises:
        np.linalg.LinAlgError: if Ĵ_T loses rank or the posture columns become dependent.
    """
    if kind not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {kind!r}")
    dot = np.dot
    J_xi = state.J_xi
    M_xi = state.M_xi
    xi = state.xi
    m, nv = J_xi.shape
    consts = _constants(nv - 6, robot.posture_joint_indices())
    p = consts.p
    J = J_xi[:, 6:]

    # Ĵ_T^+ through the Cholesky factor of Ĵ_T Ĵ_T^T (LAPACK on the F-ordered transpose of a
    # temporary: no copies).
    R, info = dpotrf(dot(J, J.T).T, overwrite_a=1)
    if info == 0:
        R_inv, info = dtrtri(R)
    if info != 0:
        raise np.linalg.LinAlgError(f"Ĵ_T Ĵ_T^T is singular (LAPACK info {info})")
    Q = dot(J.T, R_inv)
    K = dot(Q, R_inv.T)
    # V̂ = Y R_Y^-1, Y = E_p - Q Q_p^T.
    Y = consts.E_p - dot(Q, Q[p].T)
    R_Y, info = dpotrf(Y[p].T, overwrite_a=1)
    if info == 0:
        R_Y_inv, info = dtrtri(R_Y)
    if info != 0:
        raise np.linalg.LinAlgError(f"the projected posture columns are dependent (info {info})")
    V_hat = dot(Y, R_Y_inv)
    M22 = M_xi[6:, 6:]
    VtN = dot(M_xi[:, 6:], V_hat).T  # V̂^T [M_21, M_22] (M_xi is symmetric), F-ordered
    Lambda_NN = dot(VtN[:, 6:], V_hat)  # V̂^T M_22 V̂

    if kind == "kdc":
        W_T, W_N = consts.eye_n, consts.eye_nv
        J_N = np.zeros((p.size, nv))
        J_N[:, 6:] = V_hat.T
        J_sharp = K
        A_chol = None
    else:
        W_T, W_N = M22, M_xi
        A_chol, info = dpotrf(Lambda_NN)
        if info != 0:
            raise np.linalg.LinAlgError(f"V̂^T M_22 V̂ is not positive definite (info {info})")
        J_N = dpotrs(A_chol, VtN)[0]
        J_sharp = K - dot(V_hat, dot(J_N[:, 6:], K))

    # (7) and (8) by blocks; T_E^-1 [6:, :6] = -Ĵ_T^# Q_T^T - V̂ Q_N^T.
    T_E = np.concatenate((consts.top, J_xi, J_N))
    base = dot(J_sharp, J_xi[:, :6])
    base += dot(V_hat, J_N[:, :6])
    np.negative(base, out=base)
    T_E_inv = np.concatenate((consts.top, np.concatenate((base, J_sharp, V_hat), axis=1)))
    xdot_E = dot(T_E, xi)

    J_xi_dot = state.J_xi_dot
    if J_xi_dot is None or (kind == "idc" and state.M_xi_dot is None):
        J_N_dot_xi = null_jacobian_rate(robot, data, state.q, state.v, xi, kind)
    else:
        # d/dt V̂ = -Ĵ_T^+ d(Ĵ_T) V̂ + V̂ (U - U^T), U = strict_upper(R_Y^-T [Ĵ_T^+ d(Ĵ_T) V̂]_p).
        KJV = dot(K, dot(J_xi_dot[:, 6:], V_hat))
        U = dot(R_Y_inv.T, KJV[p])
        U *= consts.upper
        V_hat_dot = dot(V_hat, U - U.T)
        V_hat_dot -= KJV
        if A_chol is None:  # KDC: J_N ξ = V̂^T q̇
            J_N_dot_xi = dot(V_hat_dot.T, xi[6:])
        else:  # IDC: null_jacobian_rate_exact with W_N = M_xi, in matrix-vector products:
            # Ȧ J_N ξ = V̂̇^T M_22 u + V̂^T M_22 V̂̇ ẋ_N + V̂^T Ṁ_22 u with u = V̂ ẋ_N, so with
            # ξ' = ξ - (0, u): A J̇_N ξ = V̂̇^T M_xi[6:] ξ' + V̂^T (Ṁ_xi[6:] ξ' - M_22 V̂̇ ẋ_N).
            M_dot = state.M_xi_dot
            assert M_dot is not None
            xdot_N = xdot_E[6 + m :]
            xi_t = xi.copy()
            xi_t[6:] -= dot(V_hat, xdot_N)
            rhs = dot(V_hat_dot.T, dot(M_xi[6:], xi_t))
            rhs += dot(V_hat.T, dot(M_dot[6:], xi_t))
            rhs -= dot(VtN[:, 6:], dot(V_hat_dot, xdot_N))
            J_N_dot_xi = dpotrs(A_chol, rhs)[0]
    return fast_frozen(
        ExtendedSpace,
        {
            "kind": kind,
            "W_T": W_T,
            "W_N": W_N,
            "J_hat_T_sharp": J_sharp,
            "V_hat": V_hat,
            "J_N": J_N,
            "T_E": T_E,
            "T_E_inv": T_E_inv,
            "T_E_dot_xi": np.concatenate((consts.zeros6, state.task_drift, J_N_dot_xi)),
            "xdot_E": xdot_E,
            "Lambda_NN": Lambda_NN,
        },
    )
