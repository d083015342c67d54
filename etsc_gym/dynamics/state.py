"""The per-tick dynamics state: every pinocchio quantity the controllers need, computed once.

:func:`compute_state` runs pinocchio's algorithms for one (q, v) and expresses the result in the
paper's coordinates ξ = (ṗ_G, ω_B, q̇) (Sec. 2; conventions in docs/model.md, "Coordinates"):

- M_xi = X^-T M X^-1, the inertia matrix of (1);
- C_xi, the velocity-dependent generalized force "C ξ" of (1), including the coordinate drift;
- g_xi = X^-T g(q) = (0, 0, m̄g, 0, ..., 0), the gravity term m̄ḡ of (1);
- the task Jacobian J_xi (18 x (6 + n)) and its drift J̇ ξ, rows ordered
  (left foot 6, right foot 6, left hand 3, right hand 3), linear before angular, world axes;
- the time derivatives along the current motion J̇_xi = d/dt J_xi and Ṁ_xi = d/dt M_xi, from which
  the null rows of Ṫ_E ξ follow in closed form (:mod:`etsc_gym.dynamics.extended`).

Everything downstream (extended task space, controllers) is a pure function of this state.

Cost: one tick is four pinocchio passes (CRBA for M; the Coriolis matrix C, whose pass also
fills the joint Jacobians and their time variation; the centroidal map A_G and Ȧ_G, whose linear
rows are m̄ J_G and m̄ J̇_G) plus the frame placements, and about forty small matrix products.
:func:`compute_state_reference` is the same state from one pinocchio call per quantity, as
first written; tests compare the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from etsc_gym.dynamics.coordinates import base_rotation, xi_map, xi_map_inverse
from etsc_gym.dynamics.layout import X_E
from etsc_gym.frozen import fast_frozen
from etsc_gym.model.robot import Robot

#: The task x_T (m = 18 rows of x_E after the 6 of x_G), laid out by :data:`X_E`.
X_T = X_E.sub(*X_E.names[2:-1])
M_TASK: int = X_T.size
#: Row slices of each foot's 6D wrench/velocity inside x_T.
FOOT_ROWS: tuple[slice, slice] = (
    slice(X_T["left_foot_linear"].start, X_T["left_foot_angular"].stop),
    slice(X_T["right_foot_linear"].start, X_T["right_foot_angular"].stop),
)
HAND_ROWS: tuple[slice, slice] = (X_T["left_hand"].rows, X_T["right_hand"].rows)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class DynamicsState:
    """Pinocchio quantities of one tick, in pinocchio's (q, v) and in the paper's ξ.

    Units: positions [m], orientations as rotation matrices, velocities [m/s, rad/s],
    inertia [kg, kg m^2], forces [N, N m].

    The rates J_xi_dot = d/dt J_xi [1/s] and M_xi_dot = d/dt M_xi [kg/s, ...] are the exact time
    derivatives along the current velocity v (so task_drift = J_xi_dot ξ). They are None when
    not computed (then :func:`etsc_gym.dynamics.extended.extended_space` differentiates J_N
    by a central difference instead).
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
    J_xi_dot: np.ndarray | None = None
    M_xi_dot: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return self.M.shape[0] - 6

    @property
    def M22(self) -> np.ndarray:
        """Joint block of M_xi (n x n)."""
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

    @property
    def J_hat_T_dot(self) -> np.ndarray | None:
        """d/dt Ĵ_T (m x n), the joint columns of J_xi_dot [1/s] (None if not computed)."""
        return None if self.J_xi_dot is None else self.J_xi_dot[:, 6:]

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


#: Cached read-only constants: identities and lower-triangle masks by size, g_xi by (nv, m̄, g_0).
_EYE: dict[int, np.ndarray] = {}
_LOWER: dict[int, np.ndarray] = {}
_G_XI: dict[tuple[int, float, tuple[float, ...]], np.ndarray] = {}


def _read_only(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


def _eye(n: int) -> np.ndarray:
    arr = _EYE.get(n)
    if arr is None:
        arr = _EYE[n] = _read_only(np.eye(n))
    return arr


def _lower(n: int) -> np.ndarray:
    arr = _LOWER.get(n)
    if arr is None:
        arr = _LOWER[n] = _read_only(np.tril(np.ones((n, n), dtype=bool), -1))
    return arr


def _gravity_xi(nv: int, m: float, g0: np.ndarray) -> np.ndarray:
    """g_xi = (-m̄ g_0, 0, ..., 0) [N], read-only and cached (it is the same every tick)."""
    key = (nv, m, tuple(g0.tolist()))
    arr = _G_XI.get(key)
    if arr is None:
        g_xi = np.zeros(nv)
        g_xi[:3] = -m * g0
        arr = _G_XI[key] = _read_only(g_xi)
    return arr


def compute_state(
    robot: Robot,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    *,
    inertia_rate: bool = True,
) -> DynamicsState:
    """Run pinocchio once for (q, v) and build the dynamics state in ξ-coordinates (Sec. 2).

    Args:
        robot: the robot model.
        data: a pinocchio Data of ``robot.model`` (scratch; overwritten).
        q: pinocchio configuration (nq,).
        v: pinocchio velocity (nv,), base linear and angular velocity in body axes.
        inertia_rate: also compute Ṁ_xi (the IDC null-space rate needs it; KDC does not).
            J̇_xi is always computed.

    The pinocchio quantities: M from CRBA; C (with C v + g = nle and Ṁ = C + C^T) from the
    Coriolis-matrix algorithm; the centroidal map A_G and Ȧ_G, whose linear rows are m̄ J_G and
    m̄ J̇_G (their passes also leave the joint Jacobians and their time variation in ``data``).
    Frame drifts are J̇_v v and the CoM drift acceleration is J̇_G v (both with q̈ = 0). Small
    products use ``np.dot``, which has less call overhead than ``@`` at these sizes. g_xi is a
    cached read-only array.
    """
    model = robot.model
    nv = model.nv
    m = robot.total_mass
    dot = np.dot
    q = np.array(q, dtype=float)
    v = np.array(v, dtype=float)

    # ---- pinocchio: M, C, J, J̇, A_G, Ȧ_G, frame placements.
    M = pin.crba(model, data, q).copy()
    np.copyto(M, M.T, where=_lower(nv))  # crba fills the upper triangle only
    C = pin.computeCoriolisMatrix(model, data, q, v).copy()
    pin.computeCentroidalMapTimeVariation(model, data, q, v)
    pin.updateFramePlacements(model, data)
    p_G = data.com[0].copy()
    feet, hands = robot.foot_frames, robot.hand_frames
    frame_J = pin.getFrameJacobian
    frame_J_dot = pin.getFrameJacobianTimeVariation
    # The task Jacobians J_v (18 rows) and their time variation J̇_v (18 rows), stacked.
    J_stack = np.concatenate(
        (
            frame_J(model, data, feet[0], _LWA),
            frame_J(model, data, feet[1], _LWA),
            frame_J(model, data, hands[0], _LWA)[:3],
            frame_J(model, data, hands[1], _LWA)[:3],
            frame_J_dot(model, data, feet[0], _LWA),
            frame_J_dot(model, data, feet[1], _LWA),
            frame_J_dot(model, data, hands[0], _LWA)[:3],
            frame_J_dot(model, data, hands[1], _LWA)[:3],
        )
    )
    oMf = data.oMf
    foot_poses = (oMf[feet[0]].copy(), oMf[feet[1]].copy())
    hand_positions = (oMf[hands[0]].translation.copy(), oMf[hands[1]].translation.copy())

    # ---- ξ-coordinates: X (Sec. 2), X^-1 in closed form (xi_map_inverse: the base-linear block
    # of J_G is R_B), and Y = X^-1 Ẋ X^-1 (so d/dt X^-1 = -Y; Y lives in rows 0:6).
    R_B = base_rotation(q)
    Rt = R_B.T
    eye = _eye(nv)
    X = eye.copy()
    np.multiply(data.Ag[:3], 1.0 / m, out=X[0:3])  # J_G
    X[3:6, 3:6] = R_B
    J_G = X[0:3]
    X_inv = eye.copy()
    RtJ = dot(Rt, J_G)
    np.negative(RtJ[:, 6:], out=X_inv[0:3, 6:])
    np.negative(dot(RtJ[:, 3:6], Rt), out=X_inv[0:3, 3:6])
    X_inv[0:3, 0:3] = Rt
    X_inv[3:6, 3:6] = Rt
    xi = dot(X, v)
    # Ẋ has rows (J̇_G; [0, Ṙ_B, 0]; 0) with Ṙ_B = R_B [ω]×.
    w0, w1, w2 = v[3:6].tolist()
    X_dot_top = np.zeros((6, nv))
    np.multiply(data.dAg[:3], 1.0 / m, out=X_dot_top[0:3])  # J̇_G
    X_dot_top[3:6, 3:6] = dot(R_B, np.array(((0.0, -w2, w1), (w2, 0.0, -w0), (-w1, w0, 0.0))))
    Y = dot(X_inv[:6, :6], dot(X_dot_top, X_inv))
    a_G_drift = dot(X_dot_top[0:3], v)  # J̇_G v: CoM acceleration at q̈ = 0 [m/s²]

    X_inv_t = X_inv.T
    M_xi = dot(X_inv_t, dot(M, X_inv))
    # C ξ of (1): X^-T (C v - M X^-1 Ẋ v); Ẋ v = (a_G_drift, 0, 0) and the first three columns
    # of M_xi = X^-T M X^-1 are (m̄ E_3; 0), so X^-T M X^-1 Ẋ v = (m̄ a_G_drift, 0).
    C_xi = dot(X_inv_t, dot(C, v))
    C_xi[0:3] -= m * a_G_drift
    # J_xi = J_v X^-1 and J̇_xi = J̇_v X^-1 + J_v d/dt(X^-1) = J̇_v X^-1 - J_v Y.
    J_stack_xi = dot(J_stack, X_inv)
    J_xi = J_stack_xi[:M_TASK]
    J_xi_dot = J_stack_xi[M_TASK:]
    J_xi_dot -= dot(J_stack[:M_TASK, 0:6], Y)
    M_xi_dot = None
    if inertia_rate:
        # Ṁ_xi = H + H^T with H = X^-T (C X^-1 - M Y), from Ṁ = C + C^T.
        H = dot(C, X_inv)
        H -= dot(M[:, 0:6], Y)
        H = dot(X_inv_t, H)
        M_xi_dot = H + H.T

    corners = robot.contact_points
    return fast_frozen(
        DynamicsState,
        {
            "q": q,
            "v": v,
            "xi": xi,
            "R_B": R_B,
            "p_G": p_G,
            "total_mass": m,
            "M": M,
            "X": X,
            "X_inv": X_inv,
            "M_xi": M_xi,
            "C_xi": C_xi,
            # Gravity in ξ: X^-T g = (-m̄ g_0, 0, ...) since g = -m̄ J_G^T g_0, J_G X^-1 = [E_3, 0].
            "g_xi": _gravity_xi(nv, m, model.gravity.linear),
            "J_xi": J_xi,
            "task_drift": dot(J_xi_dot, xi),
            "foot_poses": foot_poses,
            "hand_positions": hand_positions,
            "contact_points_world": (
                dot(corners, foot_poses[0].rotation.T) + foot_poses[0].translation,
                dot(corners, foot_poses[1].rotation.T) + foot_poses[1].translation,
            ),
            "J_xi_dot": J_xi_dot,
            "M_xi_dot": M_xi_dot,
        },
    )


def compute_state_reference(
    robot: Robot, data: pin.Data, q: np.ndarray, v: np.ndarray
) -> DynamicsState:
    """The state of :func:`compute_state` from one pinocchio call per quantity (the reference).

    Frame drifts from pinocchio's classical accelerations at q̈ = 0, the CoM drift from
    ``centerOfMass(q, v, 0)``, M from CRBA, h from ``nonLinearEffects``, g from
    ``computeGeneralizedGravity`` and g_xi = X^-T g numerically. The rates J_xi_dot and
    M_xi_dot are not computed (None). Slower; kept as the readable reference for tests.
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
