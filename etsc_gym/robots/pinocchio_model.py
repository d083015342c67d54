"""The controllers' model of a described robot: pinocchio with a free-flyer root.

:func:`build_pinocchio` reads the description's URDF or MJCF, puts a free-flyer on the root
link, adds the task frames that the description places on links, sets the rotor armature,
resolves the torque limits and computes the standing configuration (feet on the floor). Every
per-joint array of :class:`PinocchioRobot` is in the description's joint order; ``idx_q`` and
``idx_v`` say where each description joint sits in pinocchio's q and v (pinocchio orders the
joints depth-first through the kinematic tree, which need not be the description's order).

Conventions (as :mod:`etsc_gym.dynamics.coordinates`): q = (p_B [m], quaternion x y z w,
joint angles [rad]); v = (ṗ_B in body axes [m/s], ω_B in body axes [rad/s], q̇ [rad/s]).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from etsc_gym.robots.description import SIDES, DescriptionError, RobotDescription, TaskFrame
from etsc_gym.robots.model_files import torque_limits

__all__ = ["PinocchioRobot", "build_pinocchio", "contact_points_world", "standing_configuration"]


@dataclass(frozen=True, eq=False)
class PinocchioRobot:
    """A described robot's pinocchio model and its facts, per joint in description order.

    Attributes:
        description: the description it was built from.
        model: pinocchio model, free-flyer root (nq = n + 7, nv = n + 6).
        source: the model file it was read from.
        idx_q: (n,) pinocchio q index of each description joint.
        idx_v: (n,) pinocchio v index of each description joint.
        foot_frames: pinocchio frame ids of the (left, right) soles.
        hand_frames: pinocchio frame ids of the (left, right) hands.
        contact_points: per foot, the (k, 3) contact points in its sole frame [m].
        torque_limits: (n,) |τ| bound of each joint [N m].
        lower, upper: (n,) joint position limits [rad].
        total_mass: m̄ [kg].
        q_stand: the standing configuration (pinocchio q), soles on the floor.
    """

    description: RobotDescription
    model: pin.Model
    source: Path
    idx_q: np.ndarray
    idx_v: np.ndarray
    foot_frames: tuple[int, int]
    hand_frames: tuple[int, int]
    contact_points: tuple[np.ndarray, np.ndarray]
    torque_limits: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    total_mass: float
    q_stand: np.ndarray

    @property
    def nq(self) -> int:
        """Size of q (n + 7)."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of v (n + 6)."""
        return int(self.model.nv)

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return self.nv - 6

    @property
    def posture_v(self) -> tuple[int, ...]:
        """pinocchio v indices of the posture joints."""
        return tuple(int(self.idx_v[k]) for k in self.description.posture_indices)

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """The joint angles of q in description order [rad]."""
        return np.asarray(q)[self.idx_q]

    def joint_velocities(self, v: np.ndarray) -> np.ndarray:
        """The joint velocities of v in description order [rad/s]."""
        return np.asarray(v)[self.idx_v]


def _close(name: str, options: list[str]) -> str:
    close = difflib.get_close_matches(name, options, n=5, cutoff=0.5)
    return f"closest: {close}" if close else f"{len(options)} names, e.g. {options[:8]}"


def _read_model(desc: RobotDescription, path: Path) -> pin.Model:
    ff = pin.JointModelFreeFlyer()
    if desc.model.format == "urdf":
        return pin.buildModelFromUrdf(str(path), ff)
    model = pin.buildModelFromMJCF(str(path))
    if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
        model = pin.buildModelFromMJCF(str(path), ff)
    return model


def _joint_indices(desc: RobotDescription, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    model_joints = [str(model.names[j]) for j in range(2, model.njoints)]
    missing = [j for j in desc.joints if j not in model_joints]
    if missing:
        raise DescriptionError(
            f"joints: {missing} are not joints of the model "
            f"({_close(missing[0], model_joints)}); the model's joints: {model_joints}"
        )
    unlisted = [j for j in model_joints if j not in desc.joints]
    if unlisted:
        raise DescriptionError(
            f"joints: the model's joints {unlisted} are not listed; list every actuated joint "
            f"of the model (or remove it from the model)"
        )
    idx_q, idx_v = [], []
    for name in desc.joints:
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1 or joint.nv != 1:
            raise DescriptionError(
                f"joints: {name!r} is a {joint.shortname()} (nq {joint.nq}, nv {joint.nv}); "
                f"only 1-DoF joints with nq = nv = 1 (revolute or prismatic with limits) are "
                f"supported"
            )
        idx_q.append(joint.idx_q)
        idx_v.append(joint.idx_v)
    return np.array(idx_q, dtype=np.intp), np.array(idx_v, dtype=np.intp)


def _frame_names(model: pin.Model) -> list[str]:
    return [str(f.name) for f in model.frames]


def _add_frame(model: pin.Model, frame: TaskFrame, where: str) -> int:
    names = _frame_names(model)
    if frame.parent is None:
        if not model.existFrame(frame.name):
            raise DescriptionError(
                f"{where}.frame: {frame.name!r} is not a frame (link) of the model "
                f"({_close(frame.name, names)}); name an existing link, or give a parent link "
                f"and an offset to create it"
            )
        return int(model.getFrameId(frame.name))
    if frame.name in names:
        raise DescriptionError(
            f"{where}.frame: {frame.name!r} already exists in the model; a frame with a parent "
            f"is created, so give it a new name (or drop parent/offset to use the existing one)"
        )
    links = [str(f.name) for f in model.frames if f.type == pin.FrameType.BODY]
    if frame.parent not in links:
        raise DescriptionError(
            f"{where}.parent: {frame.parent!r} is not a link of the model "
            f"({_close(frame.parent, links)})"
        )
    parent_id = model.getFrameId(frame.parent, pin.FrameType.BODY)
    parent = model.frames[parent_id]
    local = pin.SE3(pin.rpy.rpyToMatrix(*frame.rpy), np.array(frame.offset))
    new = pin.Frame(
        frame.name, parent.parentJoint, parent_id, parent.placement * local, pin.FrameType.OP_FRAME
    )
    return int(model.addFrame(new, False))


def contact_points_world(
    model: pin.Model,
    data: pin.Data,
    foot_frames: tuple[int, int],
    contact_points: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """World positions (k, 3) of each foot's contact points [m] (after frame placements)."""
    out = []
    for fid, pts in zip(foot_frames, contact_points, strict=True):
        M = data.oMf[fid]
        out.append(pts @ M.rotation.T + M.translation)
    return out[0], out[1]


def standing_configuration(
    desc: RobotDescription,
    model: pin.Model,
    idx_q: np.ndarray,
    foot_frames: tuple[int, int],
    contact_points: tuple[np.ndarray, np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
) -> np.ndarray:
    """The standing q: joint angles of the description, base upright, soles on the floor.

    Raises:
        DescriptionError: an angle outside its joint's limits, or contact points off the floor
            by more than ``standing.floor_tolerance``.
    """
    angles = np.array(desc.standing_angles())
    out = (angles < lower - 1e-9) | (angles > upper + 1e-9)
    if np.any(out):
        k = int(np.flatnonzero(out)[0])
        raise DescriptionError(
            f"standing.joints: {desc.joints[k]} = {angles[k]:.6g} rad is outside the joint's "
            f"limits [{lower[k]:.6g}, {upper[k]:.6g}] rad"
        )
    q = pin.neutral(model)
    q[idx_q] = angles
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    left, right = contact_points_world(model, data, foot_frames, contact_points)
    z = np.concatenate([left[:, 2], right[:, 2]])
    tol = desc.standing.floor_tolerance
    height = desc.standing.base_height
    feet_height = float(-z.min())
    if height is None:
        q[2] = feet_height
        spread = float(z.max() - z.min())
        if spread > tol:
            raise DescriptionError(
                f"standing: with the feet placed on the floor the contact points' heights span "
                f"{spread * 1e3:.3g} mm > standing.floor_tolerance {tol * 1e3:.3g} mm (left foot "
                f"{np.round((left[:, 2] - z.min()) * 1e3, 2).tolist()} mm, right foot "
                f"{np.round((right[:, 2] - z.min()) * 1e3, 2).tolist()} mm): change "
                f"standing.joints so that both soles are level"
            )
    else:
        q[2] = height
        heights = z + height
        if float(np.abs(heights).max()) > tol:
            raise DescriptionError(
                f"standing.base_height: {height:.6g} m puts the contact points at heights "
                f"{np.round(heights * 1e3, 2).tolist()} mm, not on the floor (|z| <= "
                f"{tol * 1e3:.3g} mm); the soles touch the floor at base height "
                f'{feet_height:.6g} m (or use base_height = "feet")'
            )
    return q


def build_pinocchio(desc: RobotDescription) -> PinocchioRobot:
    """The pinocchio model of a description (module docs); a fresh model on every call.

    Raises:
        DescriptionError: a joint or frame that the model lacks (naming the field and the
            closest valid names), a missing torque limit, or a standing pose off the floor.
        etsc_gym.robots.sources.RobotDataMissingError: the model is in example-robot-data and the
            ``robots`` extra is not installed.
    """
    path = desc.model.resolve()
    model = _read_model(desc, path)
    idx_q, idx_v = _joint_indices(desc, model)
    model.armature[idx_v] = np.array(desc.per_joint("armature"))
    foot_ids = tuple(
        _add_frame(model, f.frame, f"feet.{s}") for f, s in zip(desc.feet, SIDES, strict=True)
    )
    hand_ids = tuple(
        _add_frame(model, h, f"hands.{s}") for h, s in zip(desc.hands, SIDES, strict=True)
    )
    contact_points = (
        np.array(desc.feet[0].contact_points, dtype=float),
        np.array(desc.feet[1].contact_points, dtype=float),
    )
    for pts in contact_points:
        pts.flags.writeable = False
    lower = np.asarray(model.lowerPositionLimit)[idx_q].copy()
    upper = np.asarray(model.upperPositionLimit)[idx_q].copy()
    feet = (foot_ids[0], foot_ids[1])
    q_stand = standing_configuration(desc, model, idx_q, feet, contact_points, lower, upper)
    arrays = [idx_q, idx_v, lower, upper, q_stand]
    tau_max = torque_limits(desc, path)
    for a in (*arrays, tau_max):
        a.flags.writeable = False
    return PinocchioRobot(
        description=desc,
        model=model,
        source=path,
        idx_q=idx_q,
        idx_v=idx_v,
        foot_frames=feet,
        hand_frames=(hand_ids[0], hand_ids[1]),
        contact_points=contact_points,
        torque_limits=tau_max,
        lower=lower,
        upper=upper,
        total_mass=float(sum(inertia.mass for inertia in model.inertias)),
        q_stand=q_stand,
    )
