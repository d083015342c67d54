"""The robot: pinocchio model of ``assets/humanoid.xml``, joint numbering and the standing pose.

Joint numbering follows the paper (Sec. 4, Fig. 1), 1-based: left leg 1-6, right leg 7-12,
spine 13-14, left arm 15-18, right arm 19-22. The MJCF lists the joints in that order, so the
k-th actuated joint of MuJoCo and of pinocchio is paper joint k+1.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from etsc_gym.model.paths import mjcf_path, params_path

if TYPE_CHECKING:
    from etsc_gym.robots.description import RobotDescription
    from etsc_gym.robots.pinocchio_model import PinocchioRobot

_LEG = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow")

#: Joint names in paper order (index 0 is paper joint 1).
JOINT_NAMES: tuple[str, ...] = (
    *(f"left_{j}" for j in _LEG),
    *(f"right_{j}" for j in _LEG),
    "spine_yaw",
    "spine_pitch",
    *(f"left_{j}" for j in _ARM),
    *(f"right_{j}" for j in _ARM),
)
N_JOINTS = len(JOINT_NAMES)
#: Paper joint number (1-based) of each joint name.
PAPER_INDEX: dict[str, int] = {name: i + 1 for i, name in enumerate(JOINT_NAMES)}
#: Joints with η_i = 1 in (26) (Sec. 4.1): both spine joints and each shoulder's roll joint.
POSTURE_JOINTS_PAPER: tuple[int, ...] = (13, 14, 16, 20)
#: 0-based joint indices (into q̇) of the posture joints: the null-space basis V̂ of (6).
PAPER_POSTURE_INDICES: tuple[int, ...] = tuple(k - 1 for k in POSTURE_JOINTS_PAPER)
#: Sole size (length x, width y) of the paper robot [m] (Fig. 2; ``params.json``'s foot).
PAPER_SOLE_SIZE: tuple[float, float] = (0.16, 0.08)
#: Contact points per sole that the contact QP (15) handles (the sole corners).
CONTACT_POINTS_PER_FOOT = 4
#: Task frames (sites of the MJCF), in the order of the 18-dim task x_T.
FOOT_FRAMES: tuple[str, str] = ("left_sole", "right_sole")
HAND_FRAMES: tuple[str, str] = ("left_hand", "right_hand")

#: Standing pose [rad]. Knees and elbows are bent: straight knees, or a hand that the shoulder
#: alone places, make the task Jacobian singular (docs/model.md, "Standing pose"). The posture
#: joints (13, 14, 16, 20) sit at their desired value q_d = 0.
STANDING_JOINT_ANGLES: dict[str, float] = {
    "left_hip_pitch": -0.35,
    "left_knee": 0.7,
    "left_ankle_pitch": -0.35,
    "right_hip_pitch": -0.35,
    "right_knee": 0.7,
    "right_ankle_pitch": -0.35,
    "left_shoulder_pitch": -0.2,
    "left_elbow": -1.2,
    "right_shoulder_pitch": -0.2,
    "right_elbow": -1.2,
}


@dataclass(frozen=True)
class Robot:
    """The pinocchio model of the humanoid and the facts the controllers need about it.

    Attributes:
        model: pinocchio model with a free-flyer root (nq = 29, nv = 28).
        mjcf: path of the MJCF it was built from.
        total_mass: m̄ [kg].
        joint_names: actuated joints in paper order.
        torque_limits: |τ_i| bound of each joint's motor [N m], from the MJCF actuators.
        foot_frames, hand_frames: pinocchio frame ids of the task frames.
        contact_points: (4, 3) corner positions of each sole in its foot frame [m].
        q_stand: standing configuration, soles on the floor (pinocchio order) [m, -, rad].
        params: the paper robot's parameter table (``params.json``; empty for a description).
        posture: 0-based joint indices (into q̇, pinocchio order) of the posture joints whose
            unit vectors span V̂ (6); the paper's 13, 14, 16, 20 by default. r = len(posture).
        sole_size: (length x, width y) of each sole's support rectangle [m].
        description: the robot description it was built from (``etsc_gym.robots``), None for
            the paper robot of ``assets/humanoid.xml`` (:func:`load_robot`).
        pinocchio: the description's pinocchio build (its index maps), None for the paper
            robot.

    Every per-joint array is in pinocchio's joint order (v[6:]): for a description built by
    :func:`etsc_gym.model.described.robot_from_description`, ``joint_names`` says which joint
    each entry is (the paper robot's: :data:`JOINT_NAMES`).
    """

    model: pin.Model
    mjcf: Path
    total_mass: float
    joint_names: tuple[str, ...]
    torque_limits: np.ndarray
    foot_frames: tuple[int, int]
    hand_frames: tuple[int, int]
    contact_points: np.ndarray
    q_stand: np.ndarray
    params: dict[str, Any] = field(repr=False)
    posture: tuple[int, ...] = PAPER_POSTURE_INDICES
    sole_size: tuple[float, float] = PAPER_SOLE_SIZE
    description: RobotDescription | None = field(default=None, repr=False, compare=False)
    pinocchio: PinocchioRobot | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = int(self.model.nv) - 6
        if len(self.joint_names) != n or np.shape(self.torque_limits) != (n,):
            raise ValueError(
                f"Robot: joint_names ({len(self.joint_names)}) and torque_limits "
                f"{np.shape(self.torque_limits)} must have one entry per joint (n = {n})"
            )
        if len(self.posture) != n - 18 or len(set(self.posture)) != len(self.posture):
            raise ValueError(
                f"Robot: posture must list r = n - 18 = {n - 18} distinct joint indices, got "
                f"{self.posture}"
            )
        if not all(isinstance(k, int) and 0 <= k < n for k in self.posture):
            raise ValueError(f"Robot: posture indices must be ints in [0, {n}), got {self.posture}")
        if np.shape(self.contact_points) != (CONTACT_POINTS_PER_FOOT, 3):
            raise ValueError(
                f"Robot: contact_points must be ({CONTACT_POINTS_PER_FOOT}, 3) (the contact QP "
                f"takes {CONTACT_POINTS_PER_FOOT} points per sole), got "
                f"{np.shape(self.contact_points)}"
            )
        if np.shape(self.q_stand) != (int(self.model.nq),):
            raise ValueError(f"Robot: q_stand must have shape ({self.model.nq},)")
        if len(self.sole_size) != 2 or not all(x > 0 for x in self.sole_size):
            raise ValueError(f"Robot: sole_size must be two lengths > 0 [m], got {self.sole_size}")

    @property
    def nq(self) -> int:
        """Size of the pinocchio configuration (7 + n)."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of the generalized velocity (6 + n)."""
        return int(self.model.nv)

    @property
    def n(self) -> int:
        """Number of actuated joints n."""
        return self.nv - 6

    @property
    def r(self) -> int:
        """Null-space rows r = nv - 24 = n - 18 (Sec. 2.2)."""
        return self.nv - 24

    @property
    def name(self) -> str:
        """The robot's name (``"humanoid"`` for the paper robot)."""
        return "humanoid" if self.description is None else self.description.name

    @property
    def is_paper(self) -> bool:
        """True for the paper robot of ``assets/humanoid.xml`` (:func:`load_robot`)."""
        return self.description is None

    def posture_joint_indices(self) -> tuple[int, ...]:
        """0-based joint indices (into q̇) of the posture joints (paper: 13, 14, 16, 20)."""
        return self.posture

    def standing_com_height(self) -> float:
        """Height of the CoM above the floor in the standing pose [m]."""
        data = self.model.createData()
        return float(pin.centerOfMass(self.model, data, self.q_stand)[2])

    def standing_height(self) -> float:
        """Height of the top of the chest above the floor in the standing pose [m]."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.q_stand)
        chest = self.model.getFrameId("chest")
        chest_len = next(link["length"] for link in self.params["links"] if link["body"] == "chest")
        return float(data.oMf[chest].translation[2] + chest_len)

    def summary(self) -> dict[str, Any]:
        """Model summary, as printed by ``etsc-gym info --json``."""
        return {
            "mjcf": str(self.mjcf),
            "nq": self.nq,
            "nv": self.nv,
            "n_joints": self.n,
            "total_mass": self.total_mass,
            "height": self.standing_height(),
            "paper_total_mass": 41.0,
            "paper_height": 1.2,
            "joints": [
                {
                    "name": name,
                    "paper_index": PAPER_INDEX[name],
                    "torque_limit": float(self.torque_limits[i]),
                }
                for i, name in enumerate(self.joint_names)
            ],
            "foot_frames": list(FOOT_FRAMES),
            "hand_frames": list(HAND_FRAMES),
        }


def _torque_limits(path: Path, names: tuple[str, ...]) -> np.ndarray:
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    limits = {}
    for motor in root.iter("motor"):
        if "joint" not in motor.attrib:
            continue  # the <default> class
        lo, hi = (float(x) for x in motor.attrib["ctrlrange"].split())
        limits[motor.attrib["joint"]] = min(-lo, hi)
    missing = [n for n in names if n not in limits]
    if missing:
        raise ValueError(f"MJCF {path} has no motor for joints {missing}")
    return np.array([limits[n] for n in names])


def _standing_configuration(model: pin.Model, foot_frames: tuple[int, int]) -> np.ndarray:
    q = pin.neutral(model)
    for name, angle in STANDING_JOINT_ANGLES.items():
        q[model.joints[model.getJointId(name)].idx_q] = angle
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    sole_z = max(data.oMf[f].translation[2] for f in foot_frames)
    q[2] -= sole_z
    return q


@lru_cache(maxsize=1)
def load_robot() -> Robot:
    """Build the robot from the shipped MJCF (cached: the model is read once per process)."""
    path = mjcf_path()
    model = pin.buildModelFromMJCF(str(path))
    names = tuple(model.names[j] for j in range(2, model.njoints))
    if names != JOINT_NAMES:
        raise ValueError(f"MJCF joint order {names} differs from the paper order {JOINT_NAMES}")
    params = json.loads(params_path().read_text())
    foot = params["foot"]
    half_l, half_w, x0 = foot["length"] / 2, foot["width"] / 2, foot["sole_offset_x"]
    corners = np.array([[x0 + sx * half_l, sy * half_w, 0.0] for sx in (1, -1) for sy in (1, -1)])
    # Corner positions are given relative to the sole frame, whose origin is at x0 already.
    corners[:, 0] -= x0
    feet = (model.getFrameId(FOOT_FRAMES[0]), model.getFrameId(FOOT_FRAMES[1]))
    hands = (model.getFrameId(HAND_FRAMES[0]), model.getFrameId(HAND_FRAMES[1]))
    return Robot(
        model=model,
        mjcf=path,
        total_mass=float(sum(inertia.mass for inertia in model.inertias)),
        joint_names=names,
        torque_limits=_torque_limits(path, names),
        foot_frames=feet,
        hand_frames=hands,
        contact_points=corners,
        q_stand=_standing_configuration(model, feet),
        params=params,
    )
