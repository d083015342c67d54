"""The paper's humanoid: its MJCF, its parameter table and its joint numbering."""

from etsc_gym.model.robot import (
    FOOT_FRAMES,
    HAND_FRAMES,
    JOINT_NAMES,
    N_JOINTS,
    PAPER_INDEX,
    POSTURE_JOINTS_PAPER,
    Robot,
    load_robot,
)

__all__ = [
    "FOOT_FRAMES",
    "HAND_FRAMES",
    "JOINT_NAMES",
    "N_JOINTS",
    "PAPER_INDEX",
    "POSTURE_JOINTS_PAPER",
    "Robot",
    "load_robot",
]
