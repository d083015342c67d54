"""Task errors e, ė and desired accelerations ẍ_d for the 6 + m = 24 task rows of x_E.

Rows: CoM position (3), base orientation (3), left foot pose (6), right foot pose (6), left hand
position (3), right hand position (3). Positions in world axes [m]; orientation errors are
log3(R_d R^T) in world axes [rad]; velocities are those of ẋ_E = T_E ξ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from etsc_gym.control.reference import Reference
from etsc_gym.dynamics.layout import N_TASK_ROWS
from etsc_gym.dynamics.state import DynamicsState
from etsc_gym.frozen import fast_frozen

__all__ = ["N_TASK_ROWS", "TaskErrors", "orientation_error", "task_errors"]


@dataclass(frozen=True)
class TaskErrors:
    """e = x_d - x, ė = ẋ_d - ẋ and ẍ_d for the 24 task rows (14)."""

    e: np.ndarray
    e_dot: np.ndarray
    xdd_d: np.ndarray


def orientation_error(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """log3(R_d R^T): the rotation vector taking R to R_d, world axes [rad]."""
    return np.asarray(pin.log3(np.dot(R_d, R.T)))


_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


def task_errors(state: DynamicsState, ref: Reference, xdot_task: np.ndarray) -> TaskErrors:
    """Errors of the 24 task rows against the planner's reference.

    Args:
        state: the tick's dynamics state (measured poses).
        ref: the reference at this tick.
        xdot_task: the measured task velocities, rows 0:24 of ẋ_E = T_E ξ.
    """
    feet, hands = state.foot_poses, state.hand_positions
    e = np.concatenate(
        (
            ref.com - state.p_G,
            orientation_error(ref.base_rotation, state.R_B),
            ref.foot_positions[0] - feet[0].translation,
            orientation_error(ref.foot_rotations[0], feet[0].rotation),
            ref.foot_positions[1] - feet[1].translation,
            orientation_error(ref.foot_rotations[1], feet[1].rotation),
            ref.hand_positions[0] - hands[0],
            ref.hand_positions[1] - hands[1],
        )
    )
    # Desired velocities and accelerations; the feet's angular ones are zero (flat feet).
    z = _ZERO3
    xd_d = np.concatenate(
        (
            ref.com_vel,
            ref.base_ang_vel,
            ref.foot_velocities[0],
            z,
            ref.foot_velocities[1],
            z,
            ref.hand_velocities[0],
            ref.hand_velocities[1],
        )
    )
    xdd_d = np.concatenate(
        (
            ref.com_acc,
            ref.base_ang_acc,
            ref.foot_accelerations[0],
            z,
            ref.foot_accelerations[1],
            z,
            ref.hand_accelerations[0],
            ref.hand_accelerations[1],
        )
    )
    return fast_frozen(TaskErrors, {"e": e, "e_dot": xd_d - xdot_task, "xdd_d": xdd_d})
