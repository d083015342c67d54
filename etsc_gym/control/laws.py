"""The control laws of Sec. 3 as pure functions: references (14), (17), (26) and torques.

OSC (20) and its full-ξ variant differ only in the task forces: :func:`osc_task_forces` (the
paper's, Γ̃ ẋ with ẋ = (ẋ_G, ẋ_T)) is :func:`osc_task_forces_full` minus
:func:`osc_null_coupling_forces`, (Γ_GN; Γ_TN) ẋ_N.

Each function maps matrices of one tick to a vector; the stateful parts (the null-space
integrator, the QP workspace) live in :mod:`etsc_gym.control.controller`.

Row layout of x_E (n + 6 = 28): 0:3 CoM position, 3:6 base orientation, 6:24 the task
x_T (left foot 6, right foot 6, left hand 3, right hand 3), 24:28 the null coordinates x_N.
"""

from __future__ import annotations

import numpy as np

from etsc_gym.dynamics.extended import ExtendedSpace


def reference_acceleration(
    xdd_d: np.ndarray, e: np.ndarray, e_dot: np.ndarray, K_P: np.ndarray, K_D: np.ndarray
) -> np.ndarray:
    """ẍ^ref = ẍ_d + K_D ė + K_P e for the 6 + m task rows (14), (21); gains are diagonals."""
    return np.asarray(xdd_d + K_D * e_dot + K_P * e)


def null_reference_acceleration(
    xdd_N_d: np.ndarray, e_N_dot: np.ndarray, e_N_int: np.ndarray, K_D_N: float, K_I_N: float
) -> np.ndarray:
    """ẍ_N^ref = ẍ_N,d + K_D,N ė_N + K_I,N ∫ė_N dt, the null rows of (14) with (17)."""
    return np.asarray(xdd_N_d + K_D_N * e_N_dot + K_I_N * e_N_int)


def potential_gradient(q_j: np.ndarray, q_d: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """-∂U/∂q for U = Σ ½ η_i (q_i,d - q_i)^2, i.e. η ∘ (q_d - q), the descent direction [N m]."""
    return np.asarray(eta * (q_d - q_j))


def desired_null_velocity(J_N: np.ndarray, M_xi: np.ndarray, grad_U: np.ndarray) -> np.ndarray:
    """ẋ_N,d = J_N M^-1 ∇U (26), with ∇U = (0_6, η ∘ (q_d - q)) so that the motion descends U."""
    force = np.concatenate([np.zeros(6), grad_U])
    return np.asarray(J_N @ np.linalg.solve(M_xi, force))


def xi_dot_reference(space: ExtendedSpace, xdd_E_ref: np.ndarray) -> np.ndarray:
    """ξ̇^ref = T_E^-1 (ẍ_E^ref - Ṫ_E ξ) (29)."""
    return np.asarray(space.T_E_inv @ (xdd_E_ref - space.T_E_dot_xi))


def base_wrench_demand(
    M_xi: np.ndarray, C_xi: np.ndarray, g_xi: np.ndarray, xi_dot_ref: np.ndarray
) -> np.ndarray:
    """b = [M ξ̇^ref + C ξ]_{0:6} + m̄ḡ: the base wrench the contact forces must supply (15).

    The QP's residual is δ_G = b - Q_T λ̃ = Λ̄_E ẍ_E^ref + Γ̄_E ẋ_E + m̄ḡ - Q_T λ̃.
    """
    return np.asarray(M_xi[:6] @ xi_dot_ref + C_xi[:6] + g_xi[:6])


def torque_computed(
    M_xi: np.ndarray,
    C_xi: np.ndarray,
    J_hat_T: np.ndarray,
    xi_dot_ref: np.ndarray,
    lambda_tilde: np.ndarray,
) -> np.ndarray:
    """τ = S_τ (M ξ̇^ref + C ξ - T_E^T (0, λ̃_C^opt, 0)) (28) [N m].

    The joint rows of T_E^T (0, λ̃, 0) are Ĵ_T^T λ̃, and gravity has no joint rows in ξ.
    """
    return np.asarray(M_xi[6:] @ xi_dot_ref + C_xi[6:] - J_hat_T.T @ lambda_tilde)


def torque_extended(
    Lambda_E: np.ndarray,
    Gamma_E_xdot: np.ndarray,
    J_hat_T: np.ndarray,
    J_hat_N: np.ndarray,
    xdd_E_ref: np.ndarray,
    lambda_tilde: np.ndarray,
) -> np.ndarray:
    """τ = [Ĵ_T; Ĵ_N]^T ([Λ_T; Λ_N] ẍ_E^ref + [Γ_T; Γ_N] ẋ_E - (λ̃_C^opt, 0)) (13) [N m].

    Equal to :func:`torque_computed` (28); (13) needs Λ_E and Γ_E and is kept as the reference
    form for tests and analysis.
    """
    rows = Lambda_E[6:] @ xdd_E_ref + Gamma_E_xdot[6:]
    m = J_hat_T.shape[0]
    rows[:m] -= lambda_tilde
    return np.asarray(np.vstack([J_hat_T, J_hat_N]).T @ rows)


def osc_task_forces_full(
    T_sharp_: np.ndarray,
    T_dot_xi: np.ndarray,
    M_xi: np.ndarray,
    C_xi: np.ndarray,
    xdd_ref: np.ndarray,
) -> np.ndarray:
    """Y = T^#T (M T^# (ẍ^ref - Ṫ ξ) + C ξ): the operational-space forces of (4) on the full ξ.

    The law of ``osc_full``. Its task rows are Λ̃_T ẍ^ref + Γ_T ẋ_E (the whole row block of Γ_E
    (11), so they include the coupling Γ_TN ẋ_N of the null velocity); its base rows feed the QP
    demand :func:`osc_base_wrench_demand` [N, N m]. ``T_dot_xi`` is (0, J̇ ξ), the first 6 + m
    rows of Ṫ_E ξ.
    """
    return np.asarray(T_sharp_.T @ (M_xi @ (T_sharp_ @ (xdd_ref - T_dot_xi)) + C_xi))


def osc_null_coupling_forces(
    T_E_inv: np.ndarray,
    M_xi: np.ndarray,
    C_xi_matrix: np.ndarray,
    J_xi_dot: np.ndarray,
    V_hat: np.ndarray,
    xdot_N: np.ndarray,
) -> np.ndarray:
    """(Γ_GN; Γ_TN) ẋ_N: the task rows of Γ_E (11) times the null velocity alone [N, N m].

    With u = T_E^-1 (0, 0, ẋ_N) = (0, V̂ ẋ_N), Γ_E (0, 0, ẋ_N) = T_E^-T (C u - M T_E^-1 Ṫ_E u)
    (9). Its first 6 + m rows use the first 6 + m columns of T_E^-1 as T_E^-T, and since
    Λ_E[:6+m, 6+m:] = 0 for the IDC weights (Λ̃_N = 0, Sec. 3.1) only the task rows J̇_ξ u of
    Ṫ_E u matter: (Γ_GN; Γ_TN) ẋ_N = R (C u - M R^T (0, J̇_ξ u)), R = T_E^-1[:, :6+m]^T.
    ``C_xi_matrix`` is the Coriolis matrix of (1) in ξ (pinocchio's, with Ṁ = C + C^T, so this
    block equals -Γ̃_N^T ẋ_N, the coupling of (24)). Only valid for the IDC weighting.
    """
    k = T_E_inv.shape[1] - V_hat.shape[1]
    R_t = T_E_inv[:, :k]
    u = np.zeros(T_E_inv.shape[0])
    u[6:] = V_hat @ xdot_N
    task_rate = np.zeros(k)
    task_rate[6:] = J_xi_dot @ u
    return np.asarray(R_t.T @ (C_xi_matrix @ u - M_xi @ (R_t @ task_rate)))


def osc_task_forces(y_full: np.ndarray, coupling: np.ndarray) -> np.ndarray:
    """Y = Λ̃ ẍ^ref + Γ̃ ẋ, the forces of (20) with ẋ = (ẋ_G, ẋ_T) only [N, N m].

    (20) compensates Γ̃_T ẋ, the task columns of Γ_E (11) times the task-space velocity, and not
    Γ_TN ẋ_N, which (24) keeps in the closed loop as -Γ̃_N^T ẋ_N. So Y is the full-ξ form
    :func:`osc_task_forces_full` minus :func:`osc_null_coupling_forces`; its task rows
    Λ̃_T ẍ^ref + Γ̃_T ẋ enter the torque :func:`torque_osc`, its base rows (the base rows of
    the full form minus Γ_GN ẋ_N) the QP demand Λ̄ ẍ^ref + Γ̄ ẋ + m̄ḡ of Sec. 3.2.
    """
    return np.asarray(y_full - coupling)


def osc_base_wrench_demand(y: np.ndarray, Q_T_t: np.ndarray, g_xi: np.ndarray) -> np.ndarray:
    """b = Λ̄ ẍ^ref + Γ̄ ẋ + m̄ḡ, Λ̄ = Λ̃_G + Q_T Λ̃_T: the OSC form of the QP demand (Sec. 3.2)."""
    return np.asarray(y[:6] + Q_T_t.T @ y[6:] + g_xi[:6])


def osc_null_torque(
    q_j: np.ndarray,
    q_dot: np.ndarray,
    q_d: np.ndarray,
    eta: np.ndarray,
    kappa: float,
    M22: np.ndarray,
) -> np.ndarray:
    """τ_q = K_N (q_d - q) - D_N q̇ with K_N = κ diag(η), D_N = κ M_22 (22), Sec. 3.2 [N m]."""
    return np.asarray(kappa * eta * (q_d - q_j) - kappa * (M22 @ q_dot))


def torque_osc(
    J_hat_T: np.ndarray,
    y_T: np.ndarray,
    lambda_tilde: np.ndarray,
    P_N: np.ndarray,
    tau_q: np.ndarray,
) -> np.ndarray:
    """τ = Ĵ_T^T (Λ̃_T ẍ^ref + Γ̃_T ẋ - λ̃_C^opt) + P_N^T τ_q (20) [N m]."""
    return np.asarray(J_hat_T.T @ (y_T - lambda_tilde) + P_N.T @ tau_q)
