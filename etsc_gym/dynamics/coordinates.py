"""State conventions: MuJoCo (qpos, qvel), pinocchio (q, v) and the paper's ξ.

- MuJoCo free joint: qpos = (p_B, quaternion w x y z, q), qvel = (ṗ_B in world axes, ω_B in
  body axes, q̇).
- pinocchio free flyer: q = (p_B, quaternion x y z w, q), v = (ṗ_B in body axes, ω_B in body
  axes, q̇).
- The paper (Sec. 2): ξ = (ṗ_G, ω_B, q̇), CoM velocity and body angular velocity, both in world
  axes here, and joint velocities. ξ = X(q) v with X = [[J_G], [0, R_B, 0], [0, 0, E_n]].

This is the only module that knows these conventions; everything else works in pinocchio (q, v)
or in ξ.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def mj_to_pin(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo (qpos, qvel) -> pinocchio (q, v). Quaternion reordered, base velocity rotated."""
    q = np.array(qpos, dtype=float, copy=True)
    w, x, y, z = q[3:7].tolist()
    q[3:7] = (x, y, z, w)
    R = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
    v = np.array(qvel, dtype=float, copy=True)
    v[0:3] = np.dot(v[0:3], R)  # R^T ṗ_B
    return q, v


def pin_to_mj(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio (q, v) -> MuJoCo (qpos, qvel); inverse of :func:`mj_to_pin`."""
    qpos = np.array(q, dtype=float, copy=True)
    qpos[3:7] = (q[6], q[3], q[4], q[5])
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix()
    qvel = np.array(v, dtype=float, copy=True)
    qvel[0:3] = R @ v[0:3]
    return qpos, qvel


def base_rotation(q: np.ndarray) -> np.ndarray:
    """R_B, the base orientation in world axes, from a pinocchio configuration."""
    return np.asarray(pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix())


def mj_velocity_map(R_B: np.ndarray, nv: int) -> np.ndarray:
    """Y with qvel = Y v: rotates the base linear velocity from body to world axes."""
    Y = np.eye(nv)
    Y[0:3, 0:3] = R_B
    return Y


def xi_map(J_G: np.ndarray, R_B: np.ndarray) -> np.ndarray:
    """X with ξ = X v (Sec. 2): rows (J_G; [0, R_B, 0]; [0, 0, E_n]).

    Args:
        J_G: pinocchio's CoM Jacobian (3, 6 + n), world axes, with respect to v.
        R_B: base orientation (3, 3).
    """
    nv = J_G.shape[1]
    X = np.eye(nv)
    X[0:3, :] = J_G
    X[3:6, 3:6] = R_B
    return X


def xi_map_inverse(J_G: np.ndarray, R_B: np.ndarray) -> np.ndarray:
    """X^-1 in closed form, using that the CoM Jacobian's base-linear block equals R_B.

    v_lin = R_B^T (ṗ_G - J_G,ω R_B^T ω_B - J_G,q q̇), ω_local = R_B^T ω_B, q̇ = q̇.
    """
    nv = J_G.shape[1]
    X_inv = np.eye(nv)
    Rt = R_B.T
    X_inv[0:3, 0:3] = Rt
    X_inv[0:3, 3:6] = -Rt @ J_G[:, 3:6] @ Rt
    X_inv[0:3, 6:] = -Rt @ J_G[:, 6:]
    X_inv[3:6, 3:6] = Rt
    return X_inv
