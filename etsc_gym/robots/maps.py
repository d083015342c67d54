"""Index maps between MuJoCo's (qpos, qvel), pinocchio's (q, v) and the description's joints.

MuJoCo keeps the model file's joint order; pinocchio orders joints depth-first through the
tree; the description has its own order. :class:`StateMap` holds, per description joint k,
its MuJoCo qpos/qvel index and its pinocchio q/v index, and converts whole states. The
free-flyer conventions (quaternion order, base velocity axes) are converted by
:func:`etsc_gym.dynamics.coordinates.mj_to_pin` / :func:`~etsc_gym.dynamics.coordinates.pin_to_mj`
once the joints are permuted into pinocchio's layout: this module only permutes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from etsc_gym.dynamics.coordinates import mj_to_pin, pin_to_mj
from etsc_gym.robots.mujoco_model import MujocoRobot
from etsc_gym.robots.pinocchio_model import PinocchioRobot

__all__ = ["StateMap"]


@dataclass(frozen=True, eq=False)
class StateMap:
    """Where each description joint k sits in MuJoCo's and pinocchio's states.

    ``mj_qpos[k]``, ``mj_dof[k]`` (MuJoCo), ``pin_q[k]``, ``pin_v[k]`` (pinocchio). Both models
    put the floating base first (7 / 6 entries).

    Attributes:
        mj_qpos, mj_dof, pin_q, pin_v: (n,) index arrays.
        mj_of_pin_q: (nq,) qpos index of each pinocchio q entry, base entries 0..6 (the
            quaternion is reordered by the conversion, not by this permutation).
        mj_of_pin_v: (nv,) qvel index of each pinocchio v entry (base 0..5).
    """

    mj_qpos: np.ndarray
    mj_dof: np.ndarray
    pin_q: np.ndarray
    pin_v: np.ndarray
    mj_of_pin_q: np.ndarray
    mj_of_pin_v: np.ndarray

    @classmethod
    def between(cls, pin_robot: PinocchioRobot, mj_robot: MujocoRobot) -> StateMap:
        """The map between two builds of the same description."""
        if pin_robot.description != mj_robot.description:
            raise ValueError("StateMap.between: the two models come from different descriptions")
        nq, nv = pin_robot.nq, pin_robot.nv
        if (mj_robot.model.nq, mj_robot.model.nv) != (nq, nv):
            raise ValueError(
                f"StateMap.between: MuJoCo nq/nv {mj_robot.model.nq}/{mj_robot.model.nv} differ "
                f"from pinocchio's {nq}/{nv}"
            )
        of_q = np.arange(nq, dtype=np.intp)
        of_q[pin_robot.idx_q] = mj_robot.qpos_adr
        of_v = np.arange(nv, dtype=np.intp)
        of_v[pin_robot.idx_v] = mj_robot.dof_adr
        arrays = (mj_robot.qpos_adr, mj_robot.dof_adr, pin_robot.idx_q, pin_robot.idx_v, of_q, of_v)
        for a in arrays:
            a.flags.writeable = False
        return cls(*arrays)

    def mj_to_pin(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo (qpos, qvel) -> pinocchio (q, v): joints permuted, base converted."""
        return mj_to_pin(np.asarray(qpos)[self.mj_of_pin_q], np.asarray(qvel)[self.mj_of_pin_v])

    def pin_to_mj(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio (q, v) -> MuJoCo (qpos, qvel); inverse of :meth:`mj_to_pin`."""
        qp, vp = pin_to_mj(q, v)
        qpos = np.empty_like(qp)
        qvel = np.empty_like(vp)
        qpos[self.mj_of_pin_q] = qp
        qvel[self.mj_of_pin_v] = vp
        return qpos, qvel

    def mj_vector_to_pin(self, x: np.ndarray) -> np.ndarray:
        """A qvel-indexed vector (e.g. qfrc_*) in pinocchio's v order (no frame change)."""
        return np.asarray(x)[..., self.mj_of_pin_v]

    def pin_vector_to_mj(self, x: np.ndarray) -> np.ndarray:
        """A v-indexed vector in MuJoCo's qvel order (no frame change)."""
        out = np.empty_like(np.asarray(x, dtype=float))
        out[..., self.mj_of_pin_v] = x
        return out
