"""An oracle of the extended task space (Sec. 2.2) from pinocchio and plain numpy alone.

Nothing here calls the project's dynamics or control code: the maps are written out from the
paper's definitions (docs/controllers.md, "Extended task space") on pinocchio's model, in
pinocchio's velocity coordinates v, so that a defect in ``etsc_gym.dynamics`` or
``etsc_gym.control`` cannot cancel against the same defect in its check.

- ξ = X v with X = [[J_G], [0, R_B, 0], [0, 0, E]] (J_G pinocchio's CoM Jacobian), inverted
  numerically.
- The task Jacobian J_v stacks the feet's 6 and the hands' 3 LOCAL_WORLD_ALIGNED rows; in ξ
  J_ξ = J_v X^-1 = [Q_T^T, Ĵ_T].
- V̂: the posture joints' unit vectors projected by E - Ĵ_T^+ Ĵ_T (numpy's pinv), orthonormalized
  by QR with a positive diagonal; J_N = (V̂^T W_22 V̂)^-1 V̂^T W_N[6:] (5), W_N = E (KDC) or M_ξ.
- T_E = [[E_6, 0], J_ξ, J_N] (7), so x_E = T_v v with T_v = T_E X; Ṫ_v by a fourth-order
  central difference of T_v(q) along v on the configuration manifold, ẍ_E = T_v a + Ṫ_v v.
- Λ_E = T_v^-T M T_v^-1, Γ_E = T_v^-T (C - M T_v^-1 Ṫ_v) T_v^-1 (9) with pinocchio's Coriolis
  matrix C (``computeCoriolisMatrix``); a, the joint acceleration, from pinocchio's ABA.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from etsc_gym.model import Robot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Rows of x_E before the null coordinates: 6 CoM/base + 18 task rows.
N_TASK = 24
#: Step of the central differences along v [s].
H_FD = 1e-4


def mass_matrix(robot: Robot, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """pinocchio's joint-space inertia M(q), symmetrized from CRBA's upper triangle."""
    M = pin.crba(robot.model, data, q).copy()
    return np.triu(M) + np.triu(M, 1).T


def task_jacobian_v(robot: Robot, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """J_v (18 x nv): feet (linear, angular) and hands (linear), world axes at the frames."""
    model = robot.model
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return np.vstack(
        [pin.getFrameJacobian(model, data, f, LWA) for f in robot.foot_frames]
        + [pin.getFrameJacobian(model, data, f, LWA)[:3] for f in robot.hand_frames]
    )


def xi_map(robot: Robot, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """X with ξ = X v: rows J_G (CoM velocity), (0, R_B, 0) (base ω in world axes), (0, 0, E)."""
    model = robot.model
    J_G = pin.jacobianCenterOfMass(model, data, q, False).copy()
    pin.forwardKinematics(model, data, q)
    X = np.eye(model.nv)
    X[0:3] = J_G
    X[3:6, 3:6] = data.oMi[1].rotation
    return X


class Maps:
    """T_E and its parts at one configuration for one weighting ("kdc" or "idc")."""

    def __init__(self, robot: Robot, data: pin.Data, q: np.ndarray, kind: str) -> None:
        nv = robot.model.nv
        self.M = mass_matrix(robot, data, q)
        self.X = xi_map(robot, data, q)
        self.X_inv = np.linalg.inv(self.X)
        self.M_xi = self.X_inv.T @ self.M @ self.X_inv
        self.J_v = task_jacobian_v(robot, data, q)
        self.J_xi = self.J_v @ self.X_inv
        self.Q_T_t = self.J_xi[:, :6]
        self.J_hat_T = self.J_xi[:, 6:]
        n = nv - 6
        P = np.eye(n) - np.linalg.pinv(self.J_hat_T) @ self.J_hat_T
        Q, R = np.linalg.qr(P[:, list(robot.posture_joint_indices())])
        self.V_hat = Q * np.sign(np.diag(R))
        W_N = np.eye(nv) if kind == "kdc" else self.M_xi
        VtW = self.V_hat.T @ W_N[6:]
        self.J_N = np.linalg.solve(VtW[:, 6:] @ self.V_hat, VtW)
        self.T_E = np.vstack((np.eye(6, nv), self.J_xi, self.J_N))
        self.T_v = self.T_E @ self.X


class Oracle:
    """Λ_E, Γ_E (9), ẋ_E, Ṫ_E ξ and ẍ_E under given forces at one state (q, v), independently.

    Attributes (besides those of :class:`Maps` at q): C, g, nle (pinocchio's Coriolis matrix,
    gravity and bias forces), T_v_dot, X_dot_v, Lambda_E, Gamma_E, xdot_E = T_v v,
    C_xi (the vector C ξ of (1): X^-T (nle - g - M X^-1 Ẋ v)), C_xi_matrix (the Coriolis matrix
    in ξ, X^-T (C - M X^-1 Ẋ) X^-1, Ẋ by the central difference), T_E_dot_xi (Ṫ_E ξ).
    """

    def __init__(self, robot: Robot, q: np.ndarray, v: np.ndarray, kind: str) -> None:
        model = robot.model
        data = model.createData()
        self.robot, self.q, self.v, self.kind = robot, np.array(q), np.array(v), kind
        at = {
            k: Maps(robot, data, pin.integrate(model, q, k * H_FD * v), kind)
            for k in (-2, -1, 1, 2)
        }
        self.maps = m = Maps(robot, data, q, kind)
        self.M, self.X, self.X_inv, self.M_xi = m.M, m.X, m.X_inv, m.M_xi
        self.J_v, self.J_xi, self.Q_T_t, self.J_hat_T = m.J_v, m.J_xi, m.Q_T_t, m.J_hat_T
        self.V_hat, self.J_N, self.T_E, self.T_v = m.V_hat, m.J_N, m.T_E, m.T_v

        def rate(get: str) -> np.ndarray:
            f = {k: getattr(at[k], get) for k in at}
            return np.asarray((-f[2] + 8 * f[1] - 8 * f[-1] + f[-2]) / (12 * H_FD))

        self.T_v_dot = rate("T_v")
        self.X_dot = rate("X")
        self.X_dot_v = self.X_dot @ v
        self.C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        self.g = pin.computeGeneralizedGravity(model, data, q).copy()
        self.nle = pin.nonLinearEffects(model, data, q, v).copy()
        Ti = np.linalg.inv(self.T_v)
        self.T_v_inv = Ti
        self.Lambda_E = Ti.T @ self.M @ Ti
        self.Gamma_E = Ti.T @ (self.C - self.M @ Ti @ self.T_v_dot) @ Ti
        self.xdot_E = self.T_v @ v
        self.xi = self.X @ v
        self.C_xi = self.X_inv.T @ (self.nle - self.g - self.M @ (self.X_inv @ self.X_dot_v))
        Xi = self.X_inv
        self.C_xi_matrix = Xi.T @ (self.C - self.M @ Xi @ self.X_dot) @ Xi
        # T_v = T_E X, so Ṫ_v v = Ṫ_E ξ + T_E Ẋ v.
        self.T_E_dot_xi = self.T_v_dot @ v - self.T_E @ self.X_dot_v

    @property
    def M22(self) -> np.ndarray:
        """The joint block of M_ξ (n x n)."""
        return np.asarray(self.M_xi[6:, 6:])

    def joint_acceleration(self, tau: np.ndarray, lambda_tilde: np.ndarray) -> np.ndarray:
        """a = pinocchio's ABA under the joint torques τ and the task wrenches λ̃ (18, world)."""
        model = self.robot.model
        force = np.concatenate((np.zeros(6), tau)) + self.J_v.T @ lambda_tilde
        return np.asarray(pin.aba(model, model.createData(), self.q, self.v, force))

    def achieved(self, tau: np.ndarray, lambda_tilde: np.ndarray) -> np.ndarray:
        """ẍ_E = T_v a + Ṫ_v v under τ and λ̃; its task rows checked against pinocchio's frames."""
        a = self.joint_acceleration(tau, lambda_tilde)
        xdd = self.T_v @ a + self.T_v_dot @ self.v
        # The oracle's own consistency: the feet's and hands' rows are the frames' classical
        # accelerations and the CoM rows pinocchio's CoM acceleration.
        model, data = self.robot.model, self.robot.model.createData()
        pin.forwardKinematics(model, data, self.q, self.v, a)
        pin.updateFramePlacements(model, data)
        pin.centerOfMass(model, data, self.q, self.v, a, False)
        rows = [data.acom[0].copy(), xdd[3:6]]
        for f in self.robot.foot_frames:
            acc = pin.getFrameClassicalAcceleration(model, data, f, LWA)
            rows += [acc.linear, acc.angular]
        rows += [
            pin.getFrameClassicalAcceleration(model, data, f, LWA).linear
            for f in self.robot.hand_frames
        ]
        direct = np.concatenate([np.asarray(r) for r in rows])
        scale = max(1.0, float(np.abs(direct).max()))
        assert np.abs(xdd[:N_TASK] - direct).max() <= 1e-7 * scale
        return np.asarray(xdd)
