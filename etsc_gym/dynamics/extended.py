"""The extended task space of Sec. 2.2: T, T^#, V̂, J_N, T_E, T_E^-1, Ṫ_E ξ, Λ_E, Γ_E ẋ_E, P_N.

Every map is a pure function of its inputs and cites its equation. :func:`extended_space`
assembles all of them for one dynamics state and one weighting (KDC or IDC, Sec. 3.1).

Notation (n = 22 joints, m = 18 task rows, r = n - m = 4 null coordinates):

- x_E = (v_G, x_T, x_N): the 6 CoM/base coordinates, the 18 task coordinates, the 4 null ones.
- Q_T^T (m x 6), Ĵ_T (m x n): base and joint columns of the task Jacobian in ξ (2).
- V̂ (n x r): a basis of null(Ĵ_T), smooth in q; V = [0; V̂] (6).
- J_N = (V^T W_N V)^-1 V^T W_N = [Q_N^T, Ĵ_N] (5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from etsc_gym.dynamics.state import DynamicsState, task_jacobian_xi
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


def extended_space(robot: Robot, state: DynamicsState, kind: str, data: pin.Data) -> ExtendedSpace:
    """Assemble the extended task space of `state` for the KDC or IDC weighting (Sec. 2.2, 3.1).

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
    )
