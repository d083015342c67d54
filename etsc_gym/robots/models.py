"""Both models of a described robot, built once, with the maps between them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from etsc_gym.robots.checks import CheckReport, check_description
from etsc_gym.robots.description import RobotDescription
from etsc_gym.robots.files import load_description
from etsc_gym.robots.maps import StateMap
from etsc_gym.robots.mujoco_model import MujocoRobot, build_mujoco
from etsc_gym.robots.pinocchio_model import PinocchioRobot, build_pinocchio

__all__ = ["RobotModels", "build_robot"]


@dataclass(frozen=True, eq=False)
class RobotModels:
    """A description with its pinocchio and MuJoCo models and the map between their states.

    Attributes:
        description: the robot.
        pin: the controllers' model (:class:`PinocchioRobot`).
        mj: the simulated model (:class:`MujocoRobot`).
        state_map: MuJoCo (qpos, qvel) <-> pinocchio (q, v) (:class:`StateMap`).
    """

    description: RobotDescription
    pin: PinocchioRobot
    mj: MujocoRobot
    state_map: StateMap

    def check(self) -> CheckReport:
        """The model checks (:func:`etsc_gym.robots.checks.check_description`) on these builds."""
        return check_description(self.description, self.pin, self.mj)


def build_robot(
    robot: RobotDescription | str | Path, meshes: bool = False, check: bool = True
) -> RobotModels:
    """Both models of a description, or of a shipped name / description file.

    Args:
        robot: a description, a shipped robot name or a .toml/.json path.
        meshes: keep the model's mesh geoms in MuJoCo (for drawing; see ``build_mujoco``).
        check: run the model checks on the builds (DescriptionError if one fails).
    """
    desc = robot if isinstance(robot, RobotDescription) else load_description(robot, check=False)
    pin_robot = build_pinocchio(desc)
    mj_robot = build_mujoco(desc, meshes=meshes)
    models = RobotModels(desc, pin_robot, mj_robot, StateMap.between(pin_robot, mj_robot))
    if check:
        models.check()
    return models
