"""The control laws of Sec. 3 as pure functions: references (14), (17), (26) and torques.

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


def osc_task_forces(
    T_sharp_: np.ndarray,
    T_dot_xi: np.ndarray,
    M_xi: np.ndarray,
    C_xi: np.ndarray,
    xdd_ref: np.ndarray,
) -> np.ndarray:
    """Y = Λ ẍ^ref + Γ ẋ = T^#T (M T^# (ẍ^ref - Ṫ ξ) + C ξ), the operational-space forces of (4).

    Rows 0:6 are Λ̃_G ẍ^ref + Γ̃_G ẋ, rows 6: are Λ̃_T ẍ^ref + Γ̃_T ẋ (20).
    """
    return np.asarray(T_sharp_.T @ (M_xi @ (T_sharp_ @ (xdd_ref - T_dot_xi)) + C_xi))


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
