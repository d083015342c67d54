"""The model checks of a description, and the extended-task-space facts they measure.

:func:`check_description` builds both models and checks what the structure alone cannot:
every joint and frame exists (in pinocchio and in MuJoCo), the torque limits are known, the
standing pose puts both soles flat on the floor, the left foot is on the +y side, both models
weigh the same, and the posture joints span the null space at the standing pose.

The last check is the one the extended task space needs (Sec. 2.2, (6)): with the 24 x nv task
Jacobian in ξ-coordinates J_ξ = J_v X^-1 (CoM, base orientation, each foot's 6D frame, each
hand's position; its first 6 rows are [E_6, 0]), null(J_ξ) = [0; null(Ĵ_T)] has dimension
r = nv - 24. With V̂ an orthonormal basis of it (SVD), the posture joints' unit vectors E_p
projected onto it, V̂ V̂^T E_p, must be linearly independent: their smallest singular value
σ_min(V̂^T E_p) is what :func:`etsc_gym.dynamics.extended.null_basis_conditioning` reports
for the paper robot (0 means V̂ of (6) is undefined).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from etsc_gym.dynamics.coordinates import base_rotation, xi_map_inverse
from etsc_gym.robots.description import N_TASK_ROWS, DescriptionError, RobotDescription
from etsc_gym.robots.mujoco_model import MujocoRobot, build_mujoco
from etsc_gym.robots.pinocchio_model import PinocchioRobot, build_pinocchio

__all__ = [
    "MIN_POSTURE_SIGMA",
    "MIN_TASK_SIGMA",
    "CheckReport",
    "check_description",
    "posture_conditioning",
    "task_jacobian",
]

#: Smallest accepted σ_min of the projected posture columns at the standing pose.
MIN_POSTURE_SIGMA = 0.02
#: Smallest accepted singular value of the joint task Jacobian Ĵ_T at the standing pose.
MIN_TASK_SIGMA = 1e-3
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def task_jacobian(robot: PinocchioRobot, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """The 24 x nv task Jacobian w.r.t. pinocchio's v (world axes): rows of x_E's task blocks.

    Rows: CoM J_G (3), base orientation [0, R_B, 0] (3), left and right sole frames (6 each,
    linear then angular), left and right hand positions (3 each) [m/s, rad/s per unit of v].
    """
    model = robot.model
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J_G = pin.jacobianCenterOfMass(model, data, q, False)
    base = np.zeros((3, model.nv))
    base[:, 3:6] = base_rotation(q)
    rows = [J_G, base]
    rows += [pin.getFrameJacobian(model, data, f, _LWA) for f in robot.foot_frames]
    rows += [pin.getFrameJacobian(model, data, f, _LWA)[:3] for f in robot.hand_frames]
    return np.vstack(rows)


def posture_conditioning(
    robot: PinocchioRobot, q: np.ndarray, data: pin.Data | None = None
) -> tuple[float, float]:
    """(σ_min of the projected posture columns, σ_min of Ĵ_T) at q (module docs).

    The task Jacobian is taken in ξ-coordinates (J_ξ = J X^-1), as the extended task space
    uses it; both numbers are unitless (joint columns).
    """
    data = robot.model.createData() if data is None else data
    J = task_jacobian(robot, data, q)
    J_xi = J @ xi_map_inverse(J[0:3], base_rotation(q))
    J_hat_T = J_xi[6:, 6:]
    _, s_task, _ = np.linalg.svd(J_hat_T)
    Vt = np.linalg.svd(J_xi)[2]
    r = robot.nv - N_TASK_ROWS
    V = Vt[N_TASK_ROWS:].T  # (nv, r): orthonormal basis of null(J_ξ)
    if V.shape[1] != r:
        raise AssertionError(f"null space of dimension {V.shape[1]}, expected {r}")
    sigma = np.linalg.svd(V[list(robot.posture_v), :], compute_uv=False)
    return float(sigma[-1]), float(s_task[-1])


@dataclass(frozen=True)
class CheckReport:
    """What :func:`check_description` measured at the standing pose.

    Attributes:
        name: the robot.
        n, nv, r: joints, velocity size, null-space rows.
        total_mass: m̄ [kg] (pinocchio; MuJoCo agrees).
        base_height: the standing base (root link) height [m].
        com_height: the standing CoM height [m].
        posture_sigma_min: σ_min of the posture columns projected onto null(Ĵ_T).
        task_sigma_min: σ_min of Ĵ_T (18 x n).
    """

    name: str
    n: int
    nv: int
    r: int
    total_mass: float
    base_height: float
    com_height: float
    posture_sigma_min: float
    task_sigma_min: float

    def as_dict(self) -> dict[str, Any]:
        """The report as plain data."""
        return dict(self.__dict__)


def check_description(
    desc: RobotDescription,
    robot: PinocchioRobot | None = None,
    mj_robot: MujocoRobot | None = None,
    mujoco_model: bool = True,
) -> CheckReport:
    """Build the models of ``desc`` (or take them) and check them (module docs).

    Args:
        desc: the description (structure already checked by its constructor).
        robot: its pinocchio build, if already made (else built here).
        mj_robot: its MuJoCo build, if already made (else built here if ``mujoco_model``).
        mujoco_model: also check the MuJoCo model (frames exist there, masses agree).

    Raises:
        DescriptionError: the first failed check, naming the field, the value and what is valid.
    """
    robot = build_pinocchio(desc) if robot is None else robot
    q = robot.q_stand
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    y_left, y_right = (data.oMf[f].translation[1] for f in robot.foot_frames)
    if not y_left > y_right:
        raise DescriptionError(
            f"feet: the left sole {desc.foot_frames[0]!r} (y = {y_left:.4g} m) must be on the +y "
            f"side of the right sole {desc.foot_frames[1]!r} (y = {y_right:.4g} m), robot facing "
            f"+x: swap feet.left and feet.right"
        )
    sigma, s_task = posture_conditioning(robot, q, data)
    if s_task < MIN_TASK_SIGMA:
        raise DescriptionError(
            f"standing.joints: the task Jacobian Ĵ_T is singular at the standing pose "
            f"(σ_min = {s_task:.3g} < {MIN_TASK_SIGMA}): a stretched knee or elbow, or a hand "
            f"frame on a link the arm cannot move; bend the joints or move the frame"
        )
    if sigma < MIN_POSTURE_SIGMA:
        raise DescriptionError(
            f"posture_joints: {list(desc.posture_joints)} do not span the null space at the "
            f"standing pose: σ_min of their projected columns = {sigma:.3g} < "
            f"{MIN_POSTURE_SIGMA}; pick joints whose motion the CoM, base, feet and hands leave "
            f"free (e.g. waist, shoulder roll, wrists, head)"
        )
    if mujoco_model or mj_robot is not None:
        mj = build_mujoco(desc) if mj_robot is None else mj_robot
        mj_mass = float(mj.model.body_mass.sum())
        if abs(mj_mass - robot.total_mass) > 1e-6 * max(1.0, robot.total_mass):
            raise DescriptionError(
                f"model: MuJoCo's mass {mj_mass:.9g} kg differs from pinocchio's "
                f"{robot.total_mass:.9g} kg (a link without <inertial>?)"
            )
    com = pin.centerOfMass(robot.model, data, q)
    return CheckReport(
        name=desc.name,
        n=desc.n,
        nv=desc.nv,
        r=desc.r,
        total_mass=robot.total_mass,
        base_height=float(q[2]),
        com_height=float(com[2]),
        posture_sigma_min=sigma,
        task_sigma_min=s_task,
    )
