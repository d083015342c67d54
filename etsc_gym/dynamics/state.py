"""The per-tick dynamics state: every pinocchio quantity the controllers need, computed once.

:func:`compute_state` runs pinocchio's algorithms for one (q, v) and expresses the result in the
paper's coordinates ξ = (ṗ_G, ω_B, q̇) (Sec. 2, DESIGN.md Sec. 3):

- M_xi = X^-T M X^-1, the inertia matrix of (1);
- C_xi, the velocity-dependent generalized force "C ξ" of (1), including the coordinate drift;
- g_xi = X^-T g(q) = (0, 0, m̄g, 0, ..., 0), the gravity term m̄ḡ of (1);
- the task Jacobian J_xi (18 x (6 + n)) and its drift J̇ ξ, rows ordered
  (left foot 6, right foot 6, left hand 3, right hand 3), linear before angular, world axes.

Everything downstream (extended task space, controllers) is a pure function of this state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from etsc_gym.dynamics.coordinates import base_rotation, xi_map, xi_map_inverse
from etsc_gym.model.robot import Robot

#: Sizes of the task blocks in x_T (Sec. 4: m = 18).
TASK_BLOCKS: tuple[tuple[str, int], ...] = (
    ("left_foot", 6),
    ("right_foot", 6),
    ("left_hand", 3),
    ("right_hand", 3),
)
M_TASK = sum(size for _, size in TASK_BLOCKS)
#: Row slices of each foot's 6D wrench/velocity inside x_T.
FOOT_ROWS: tuple[slice, slice] = (slice(0, 6), slice(6, 12))
HAND_ROWS: tuple[slice, slice] = (slice(12, 15), slice(15, 18))

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class DynamicsState:
    """Pinocchio quantities of one tick, in pinocchio's (q, v) and in the paper's ξ.

    Units: positions [m], orientations as rotation matrices, velocities [m/s, rad/s],
    inertia [kg, kg m^2], forces [N, N m].
    """

    q: np.ndarray
    v: np.ndarray
    xi: np.ndarray
    R_B: np.ndarray
    p_G: np.ndarray
    total_mass: float
    M: np.ndarray
    X: np.ndarray
    X_inv: np.ndarray
    M_xi: np.ndarray
    C_xi: np.ndarray
    g_xi: np.ndarray
    J_xi: np.ndarray
    task_drift: np.ndarray
    foot_poses: tuple[pin.SE3, pin.SE3]
    hand_positions: tuple[np.ndarray, np.ndarray]
    contact_points_world: tuple[np.ndarray, np.ndarray]

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return self.M.shape[0] - 6

    @property
    def M22(self) -> np.ndarray:
        """Joint block of M_xi (n x n); equals the joint block of M."""
        return self.M_xi[6:, 6:]

    @property
    def M21(self) -> np.ndarray:
        """Joint-base block of M_xi (n x 6)."""
        return self.M_xi[6:, :6]

    @property
    def Q_T_t(self) -> np.ndarray:
        """Q_T^T (m x 6), the base columns of the task Jacobian in ξ (2)."""
        return self.J_xi[:, :6]

    @property
    def J_hat_T(self) -> np.ndarray:
        """Ĵ_T (m x n), the joint columns of the task Jacobian in ξ (2)."""
        return self.J_xi[:, 6:]

    def task_positions(self) -> tuple[np.ndarray, ...]:
        """Measured task-frame positions: left foot, right foot, left hand, right hand [m]."""
        return (
            self.foot_poses[0].translation.copy(),
            self.foot_poses[1].translation.copy(),
            self.hand_positions[0].copy(),
            self.hand_positions[1].copy(),
        )


def _task_and_com_jacobians(
    robot: Robot, data: pin.Data, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Task-frame Jacobians J_v (18 x nv, world axes) and CoM Jacobian J_G (3 x nv), w.r.t. v."""
    model = robot.model
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J_v = np.vstack(
        [pin.getFrameJacobian(model, data, fid, _LWA) for fid in robot.foot_frames]
        + [pin.getFrameJacobian(model, data, fid, _LWA)[:3] for fid in robot.hand_frames]
    )
    J_G = pin.jacobianCenterOfMass(model, data, q, False).copy()
    return J_v, J_G


def _mass_matrix(robot: Robot, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """M(q) in pinocchio's v-coordinates, symmetric (crba fills only the upper triangle)."""
    M = pin.crba(robot.model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def task_jacobian_xi(
    robot: Robot, data: pin.Data, q: np.ndarray, with_inertia: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Task Jacobian in ξ-coordinates J_v X^-1 at q and, if asked, M_xi = X^-T M X^-1."""
    J_v, J_G = _task_and_com_jacobians(robot, data, q)
    X_inv = xi_map_inverse(J_G, base_rotation(q))
    if not with_inertia:
        return J_v @ X_inv, None
    M = _mass_matrix(robot, data, q)
    return J_v @ X_inv, X_inv.T @ M @ X_inv


def compute_state(robot: Robot, data: pin.Data, q: np.ndarray, v: np.ndarray) -> DynamicsState:
    """Run pinocchio once for (q, v) and build the dynamics state in ξ-coordinates (Sec. 2).

    Args:
        robot: the robot model.
        data: a pinocchio Data of ``robot.model`` (scratch; overwritten).
        q: pinocchio configuration (nq,).
        v: pinocchio velocity (nv,), base linear and angular velocity in body axes.
    """
    model = robot.model
    nv = model.nv
    zero = np.zeros(nv)
    # Kinematics with zero acceleration: frame accelerations are then the drifts J̇ v.
    pin.forwardKinematics(model, data, q, v, zero)
    pin.updateFramePlacements(model, data)
    drifts = []
    for fid in robot.foot_frames:
        a = pin.getFrameClassicalAcceleration(model, data, fid, _LWA)
        drifts.append(np.concatenate([a.linear, a.angular]))
    for fid in robot.hand_frames:
        drifts.append(pin.getFrameClassicalAcceleration(model, data, fid, _LWA).linear.copy())
    frame_drift = np.concatenate(drifts)
    foot_poses = (data.oMf[robot.foot_frames[0]].copy(), data.oMf[robot.foot_frames[1]].copy())
    hand_positions = (
        data.oMf[robot.hand_frames[0]].translation.copy(),
        data.oMf[robot.hand_frames[1]].translation.copy(),
    )
    pin.centerOfMass(model, data, q, v, zero)
    p_G = data.com[0].copy()
    a_G_drift = data.acom[0].copy()

    J_v, J_G = _task_and_com_jacobians(robot, data, q)
    M = _mass_matrix(robot, data, q)
    h = pin.nonLinearEffects(model, data, q, v).copy()
    g = pin.computeGeneralizedGravity(model, data, q).copy()

    R_B = base_rotation(q)
    X = xi_map(J_G, R_B)
    X_inv = xi_map_inverse(J_G, R_B)
    xi = X @ v
    M_xi = X_inv.T @ M @ X_inv
    # Ẋ v = (a_G_drift, 0, 0): only the CoM rows of X vary with the joints (DESIGN Sec. 3).
    Xdot_v = np.zeros(nv)
    Xdot_v[0:3] = a_G_drift
    C_xi = X_inv.T @ (h - g - M @ (X_inv @ Xdot_v))
    g_xi = X_inv.T @ g
    J_xi = J_v @ X_inv
    task_drift = frame_drift - J_xi[:, 0:3] @ a_G_drift

    corners = robot.contact_points
    contact_world = tuple(
        pose.translation[None, :] + corners @ pose.rotation.T for pose in foot_poses
    )
    return DynamicsState(
        q=np.array(q, dtype=float),
        v=np.array(v, dtype=float),
        xi=xi,
        R_B=R_B,
        p_G=p_G,
        total_mass=robot.total_mass,
        M=M,
        X=X,
        X_inv=X_inv,
        M_xi=M_xi,
        C_xi=C_xi,
        g_xi=g_xi,
        J_xi=J_xi,
        task_drift=task_drift,
        foot_poses=foot_poses,
        hand_positions=hand_positions,
        contact_points_world=(contact_world[0], contact_world[1]),
    )
