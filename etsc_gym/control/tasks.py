"""Task errors e, ė and desired accelerations ẍ_d for the 6 + m = 24 task rows of x_E.

Rows: CoM position (3), base orientation (3), left foot pose (6), right foot pose (6), left hand
position (3), right hand position (3). Positions in world axes [m]; orientation errors are
log3(R_d R^T) in world axes [rad]; velocities are those of ẋ_E = T_E ξ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from etsc_gym.control.planner import Reference
from etsc_gym.dynamics.state import DynamicsState

N_TASK_ROWS = 24


@dataclass(frozen=True)
class TaskErrors:
    """e = x_d - x, ė = ẋ_d - ẋ and ẍ_d for the 24 task rows (14)."""

    e: np.ndarray
    e_dot: np.ndarray
    xdd_d: np.ndarray


def orientation_error(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """log3(R_d R^T): the rotation vector taking R to R_d, world axes [rad]."""
    return np.asarray(pin.log3(R_d @ R.T))


def task_errors(state: DynamicsState, ref: Reference, xdot_task: np.ndarray) -> TaskErrors:
    """Errors of the 24 task rows against the planner's reference.

    Args:
        state: the tick's dynamics state (measured poses).
        ref: the reference at this tick.
        xdot_task: the measured task velocities, rows 0:24 of ẋ_E = T_E ξ.
    """
    e = np.empty(N_TASK_ROWS)
    xd_d = np.zeros(N_TASK_ROWS)
    xdd_d = np.zeros(N_TASK_ROWS)
    e[0:3] = ref.com - state.p_G
    e[3:6] = orientation_error(ref.base_rotation, state.R_B)
    xd_d[0:3], xdd_d[0:3] = ref.com_vel, ref.com_acc
    xd_d[3:6], xdd_d[3:6] = ref.base_ang_vel, ref.base_ang_acc
    for k, row in enumerate((6, 12)):
        pose = state.foot_poses[k]
        e[row : row + 3] = ref.foot_positions[k] - pose.translation
        e[row + 3 : row + 6] = orientation_error(ref.foot_rotations[k], pose.rotation)
        xd_d[row : row + 3] = ref.foot_velocities[k]
        xdd_d[row : row + 3] = ref.foot_accelerations[k]
    for k, row in enumerate((18, 21)):
        e[row : row + 3] = ref.hand_positions[k] - state.hand_positions[k]
        xd_d[row : row + 3] = ref.hand_velocities[k]
        xdd_d[row : row + 3] = ref.hand_accelerations[k]
    return TaskErrors(e=e, e_dot=xd_d - xdot_task, xdd_d=xdd_d)
