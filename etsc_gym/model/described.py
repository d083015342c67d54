"""The controllers' robot (:class:`~etsc_gym.model.robot.Robot`) of any robot description.

:func:`robot_from_description` turns an ``etsc_gym.robots`` description (G1, Talos, a user's
file) into the :class:`Robot` the dynamics, controllers and simulation read: the pinocchio
model of :func:`etsc_gym.robots.build_pinocchio`, its task frames, posture joints, torque
limits, contact points, sole size and standing pose, every per-joint array in pinocchio's
joint order (v[6:]). :func:`load_robot_for` resolves a name or a path; the paper robot
(``"humanoid"``) is :func:`etsc_gym.model.robot.load_robot` itself, the MJCF-built model of
every existing result, so nothing about it changes.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from etsc_gym.model.robot import CONTACT_POINTS_PER_FOOT, Robot, load_robot
from etsc_gym.robots.description import RobotDescription
from etsc_gym.robots.pinocchio_model import PinocchioRobot, build_pinocchio

__all__ = ["PAPER_ROBOT", "load_robot_for", "robot_from_description", "robot_spec"]

#: The name of the paper's robot (:func:`load_robot`, ``assets/humanoid.xml``).
PAPER_ROBOT = "humanoid"


def robot_from_description(
    desc: RobotDescription, pin_robot: PinocchioRobot | None = None
) -> Robot:
    """The :class:`Robot` of a description (a fresh pinocchio build unless one is given).

    Raises:
        ValueError: the two soles' contact points differ, or a sole has other than
            :data:`CONTACT_POINTS_PER_FOOT` of them (what the contact QP handles).
    """
    pr = build_pinocchio(desc) if pin_robot is None else pin_robot
    if pr.description != desc:
        raise ValueError("robot_from_description: the pinocchio build is of another description")
    left, right = pr.contact_points
    if left.shape != (CONTACT_POINTS_PER_FOOT, 3) or not np.array_equal(left, right):
        raise ValueError(
            f"{desc.name}: the controllers need {CONTACT_POINTS_PER_FOOT} contact points per "
            f"sole, the same for both soles (feet.left/right.contact_points); got "
            f"{left.tolist()} and {right.tolist()}"
        )
    sizes = {desc.feet[0].size, desc.feet[1].size}
    if len(sizes) != 1:
        raise ValueError(f"{desc.name}: both soles must have the same size, got {sorted(sizes)}")
    # Description order -> pinocchio joint order (v[6:]).
    perm = np.asarray(pr.idx_v, dtype=np.intp) - 6
    names: list[str] = [""] * desc.n
    tau = np.empty(desc.n)
    for k, j in enumerate(perm.tolist()):
        names[j] = desc.joints[k]
        tau[j] = pr.torque_limits[k]
    tau.flags.writeable = False
    corners = left.copy()
    corners.flags.writeable = False
    return Robot(
        model=pr.model,
        mjcf=pr.source,
        total_mass=pr.total_mass,
        joint_names=tuple(names),
        torque_limits=tau,
        foot_frames=pr.foot_frames,
        hand_frames=pr.hand_frames,
        contact_points=corners,
        q_stand=np.array(pr.q_stand),
        params={},
        posture=tuple(int(perm[k]) for k in desc.posture_indices),
        sole_size=desc.feet[0].size,
        description=desc,
        pinocchio=pr,
    )


def robot_spec(robot: str | Path | RobotDescription) -> str | Path | RobotDescription:
    """`robot` checked: a description, a shipped name or an existing .toml/.json path.

    Raises:
        ValueError: anything else, naming :func:`etsc_gym.robots.robot_names`.
    """
    from etsc_gym.robots.files import robot_names

    if isinstance(robot, RobotDescription):
        return robot
    names = robot_names()
    if isinstance(robot, str) and robot in names:
        return robot
    if isinstance(robot, (str, Path)):
        path = Path(robot)
        if path.suffix in (".toml", ".json") and path.is_file():
            return path
    raise ValueError(
        f"robot must be one of the shipped robots {list(names)} or the path of a description "
        f"file (.toml or .json, docs/robots.md), got {robot!r}"
    )


@lru_cache(maxsize=8)
def _shipped(name: str) -> Robot:
    from etsc_gym.robots.files import load_description

    return robot_from_description(load_description(name, check=False))


def load_robot_for(robot: str | Path | RobotDescription = PAPER_ROBOT) -> Robot:
    """The :class:`Robot` of a shipped name, a description file or a description.

    ``"humanoid"`` is :func:`load_robot` (the paper's MJCF model, bitwise every existing
    result); the other shipped robots are built once per process (cached), files and
    descriptions on every call.

    Raises:
        ValueError: not a shipped name nor a description file (naming the shipped robots).
        etsc_gym.robots.DescriptionError: an invalid description.
    """
    spec = robot_spec(robot)
    if isinstance(spec, RobotDescription):
        return robot_from_description(spec)
    if isinstance(spec, str):
        return load_robot() if spec == PAPER_ROBOT else _shipped(spec)
    from etsc_gym.robots.files import load_description

    return robot_from_description(load_description(spec, check=True))
