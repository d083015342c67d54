"""The paper's humanoid: its MJCF, its parameter table and its joint numbering.

The names below are imported on first use: ``import etsc_gym.model`` (and the registration of
the environments, which needs only :mod:`etsc_gym.model.paths`) does not import pinocchio.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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


def __getattr__(name: str) -> Any:
    if name in __all__:
        from etsc_gym.model import robot

        return getattr(robot, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
