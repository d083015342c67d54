"""Full Γ_E and the coupling blocks Λ̃_N, Γ̃_N of (10)-(11), for analysis and logging.

The controllers only need the vector Γ_E ẋ_E; the matrix Γ_E = T_E^-T (C - M T_E^-1 Ṫ_E) T_E^-1
needs the Coriolis matrix in ξ-coordinates (:func:`coriolis_matrix_xi`, exact, from pinocchio's
Coriolis matrix and centroidal map rate) and the matrix Ṫ_E (:func:`T_E_rate`, a central
difference along the velocity). This costs two extra evaluations of the extended space per call,
so the simulation computes it only when asked (the study does). OSC's literal (20) uses
:func:`coriolis_matrix_xi` every tick for the coupling (Γ_GN; Γ_TN) ẋ_N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from etsc_gym.dynamics import extended as ext
from etsc_gym.dynamics.state import DynamicsState, compute_state
from etsc_gym.model.robot import Robot


def coriolis_matrix_xi(robot: Robot, data: pin.Data, state: DynamicsState) -> np.ndarray:
    """C_ξ = X^-T (C_v X^-1 - M X^-1 Ẋ X^-1), the Coriolis matrix of (1) in ξ-coordinates.

    C_v is pinocchio's Coriolis matrix (C_v v + g = nle, Ṁ = C_v + C_v^T, hence
    Ṁ_ξ = C_ξ + C_ξ^T); Ẋ = d/dt X along v has the rows (J̇_G; [0, R_B [ω]×, 0]; 0) with J̇_G from
    pinocchio's centroidal map rate (Ȧ_G = m̄ J̇_G in its linear rows). Exact (no differences);
    two pinocchio passes on `data` (scratch, overwritten). C_ξ ξ equals ``state.C_xi``.
    """
    model = robot.model
    C_v = pin.computeCoriolisMatrix(model, data, state.q, state.v).copy()
    pin.computeCentroidalMapTimeVariation(model, data, state.q, state.v)
    w = state.v[3:6]
    X_dot_top = np.zeros((6, robot.nv))
    X_dot_top[0:3] = data.dAg[:3] / state.total_mass  # J̇_G
    skew = np.array(((0.0, -w[2], w[1]), (w[2], 0.0, -w[0]), (-w[1], w[0], 0.0)))
    X_dot_top[3:6, 3:6] = state.R_B @ skew
    X_inv = state.X_inv
    Y = X_inv[:6, :6] @ X_dot_top @ X_inv  # rows 0:6 of X^-1 Ẋ X^-1 (the rest is zero)
    return np.asarray(X_inv.T @ (C_v @ X_inv - state.M[:, :6] @ Y))


def T_E_rate(
    robot: Robot, data: pin.Data, state: DynamicsState, kind: str, h: float = 1e-6
) -> np.ndarray:
    """Ṫ_E as a matrix, by a central difference of T_E(q) along the velocity."""
    T = []
    for sign in (1.0, -1.0):
        q_s = pin.integrate(robot.model, state.q, sign * h * state.v)
        s_s = compute_state(robot, data, q_s, state.v)
        T.append(ext.extended_space(robot, s_s, kind, data).T_E)
    return np.asarray((T[0] - T[1]) / (2.0 * h))


def Gamma_E(
    T_E_inv: np.ndarray, M_xi: np.ndarray, C_xi_matrix: np.ndarray, T_E_dot: np.ndarray
) -> np.ndarray:
    """Γ_E = T_E^-T (C - M T_E^-1 Ṫ_E) T_E^-1 (9), as a matrix."""
    return np.asarray(T_E_inv.T @ (C_xi_matrix - M_xi @ T_E_inv @ T_E_dot) @ T_E_inv)


@dataclass(frozen=True)
class Coupling:
    """Coupling between the task and null spaces at one tick (10)-(11).

    Attributes:
        Lambda_N_tilde: Λ̃_N (r x (6 + m)), null rows x task columns of Λ_E.
        Gamma_N_tilde: Γ̃_N (r x (6 + m)), null rows x task columns of Γ_E.
    """

    Lambda_N_tilde: np.ndarray
    Gamma_N_tilde: np.ndarray

    @property
    def Lambda_norm(self) -> float:
        """Frobenius norm of Λ̃_N."""
        return float(np.linalg.norm(self.Lambda_N_tilde))

    @property
    def Gamma_norm(self) -> float:
        """Frobenius norm of Γ̃_N."""
        return float(np.linalg.norm(self.Gamma_N_tilde))


def coupling(
    robot: Robot, data: pin.Data, state: DynamicsState, space: ext.ExtendedSpace
) -> Coupling:
    """Λ̃_N and Γ̃_N of the state's extended space (zero Λ̃_N is IDC's decoupling, Sec. 3.1)."""
    r = space.r
    L = ext.Lambda_E(space.T_E_inv, state.M_xi)
    G = Gamma_E(
        space.T_E_inv,
        state.M_xi,
        coriolis_matrix_xi(robot, data, state),
        T_E_rate(robot, data, state, space.kind),
    )
    return Coupling(Lambda_N_tilde=ext.coupling_inertia(L, r), Gamma_N_tilde=G[-r:, :-r])
