"""Robot descriptions: the paper's humanoid, Unitree G1 and PAL Talos as data, and builders.

A :class:`RobotDescription` (``etsc_gym.robots.description``) holds everything the layers
need about one humanoid: its source model, joints, sole and hand frames, contact points,
standing pose, posture (null-space) joints, torque limits, plan timing and contact/solver
settings. Shipped descriptions are TOML files in ``etsc_gym/robots/data/`` (:data:`ROBOTS`);
:func:`load_description` reads one by name or any user file and validates it against its model.
:func:`build_pinocchio` / :func:`build_mujoco` / :func:`build_robot` make the models.

Nothing is imported on ``import etsc_gym.robots`` beyond this module: the names below load on
first use, and G1/Talos need the ``robots`` extra (example-robot-data) only when built.
docs/robots.md describes the fields and how to add a robot.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from etsc_gym.robots.checks import CheckReport, check_description, posture_conditioning
    from etsc_gym.robots.description import DescriptionError, RobotDescription
    from etsc_gym.robots.files import ROBOTS, load_description, read_description, robot_names
    from etsc_gym.robots.maps import StateMap
    from etsc_gym.robots.models import RobotModels, build_robot
    from etsc_gym.robots.mujoco_model import MujocoRobot, build_mujoco
    from etsc_gym.robots.pinocchio_model import PinocchioRobot, build_pinocchio
    from etsc_gym.robots.sources import RobotDataMissingError, has_example_robot_data

_WHERE: dict[str, str] = {
    "CheckReport": "checks",
    "check_description": "checks",
    "posture_conditioning": "checks",
    "DescriptionError": "description",
    "RobotDescription": "description",
    "ROBOTS": "files",
    "load_description": "files",
    "read_description": "files",
    "robot_names": "files",
    "StateMap": "maps",
    "RobotModels": "models",
    "build_robot": "models",
    "MujocoRobot": "mujoco_model",
    "build_mujoco": "mujoco_model",
    "PinocchioRobot": "pinocchio_model",
    "build_pinocchio": "pinocchio_model",
    "RobotDataMissingError": "sources",
    "has_example_robot_data": "sources",
}

__all__ = [
    "ROBOTS",
    "CheckReport",
    "DescriptionError",
    "MujocoRobot",
    "PinocchioRobot",
    "RobotDataMissingError",
    "RobotDescription",
    "RobotModels",
    "StateMap",
    "build_mujoco",
    "build_pinocchio",
    "build_robot",
    "check_description",
    "has_example_robot_data",
    "load_description",
    "posture_conditioning",
    "read_description",
    "robot_names",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"etsc_gym.robots.{module}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
