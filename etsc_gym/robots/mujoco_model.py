"""The simulated robot of a description: an ``MjSpec``-built MuJoCo model.

:func:`build_mujoco` reads the description's URDF or MJCF into an ``MjSpec`` and makes the
robot the paper's simulation expects:

- a free joint on the root body (MuJoCo's first joint: qpos[0:7], qvel[0:6]);
- a floor plane and, per foot, one sphere per contact point resting on the sole plane (centre
  at the point + radius along the sole normal), with the description's contact settings
  (friction, solref, solimp, condim; the paper's defaults are ``assets/humanoid.xml``'s);
- one motor per description joint, in description order (``ctrl[k]`` is joint k's torque
  [N m], clamped to ± its torque limit);
- a site per task frame, named as the frame (``model.site(name)``);
- armature, damping, friction loss as the description says (default zero: pinocchio models
  none of damping or friction loss), MuJoCo's timestep, integrator, cone and gravity.

Unless ``simulation.self_collision`` is set, only the sole spheres touch anything: the model's
own geoms are kept for drawing with ``contype = conaffinity = 0`` (mesh geoms, 0.5 s of the
G1's compile time, are dropped unless ``meshes=True``). URDFs are read without their
``<visual>`` geoms (MuJoCo's URDF default), with ``fusestatic`` off (fixed links stay bodies,
so the sole and hand links remain frames) and ``inertiafromgeom`` off (inertia from
``<inertial>`` only, as pinocchio reads it).

MuJoCo keeps the file's joint order, which need not be pinocchio's nor the description's:
``qpos_adr`` and ``dof_adr`` say where each description joint is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from etsc_gym.robots.description import SIDES, DescriptionError, RobotDescription, TaskFrame
from etsc_gym.robots.model_files import torque_limits

__all__ = ["CONTACT_GROUP", "FLOOR", "MujocoRobot", "build_mujoco"]

#: Name of the floor geom.
FLOOR = "floor"
#: Geom group of the contact spheres (hidden by default in the viewer, as in humanoid.xml).
CONTACT_GROUP = 3
_ERD_PACKAGE = "package://example-robot-data/robots/"


@dataclass(frozen=True, eq=False)
class MujocoRobot:
    """A described robot's MuJoCo model and its index maps, per joint in description order.

    Attributes:
        description: the description it was built from.
        model: the compiled MjModel.
        qpos_adr: (n,) qpos index of each description joint.
        dof_adr: (n,) qvel / qfrc index of each description joint.
        actuators: (n,) actuator id of each joint's motor (``arange(n)``: motors follow the
            description's order).
        foot_sites, hand_sites: site ids of the (left, right) sole and hand frames.
        contact_geoms: per foot, the geom ids of its contact spheres (contact point order).
        floor: geom id of the floor.
        qpos_stand: the standing qpos (computed in MuJoCo: spheres resting on the floor).
    """

    description: RobotDescription
    model: mujoco.MjModel
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuators: np.ndarray
    foot_sites: tuple[int, int]
    hand_sites: tuple[int, int]
    contact_geoms: tuple[np.ndarray, np.ndarray]
    floor: int
    qpos_stand: np.ndarray

    def data(self, standing: bool = True) -> mujoco.MjData:
        """A new MjData, at the standing pose (forward-computed) if ``standing``."""
        d = mujoco.MjData(self.model)
        if standing:
            d.qpos[:] = self.qpos_stand
            mujoco.mj_forward(self.model, d)
        return d


def _rpy_quat(rpy: tuple[float, float, float]) -> np.ndarray:
    """MuJoCo quaternion (w x y z) of roll-pitch-yaw R = Rz(y) Ry(p) Rx(r) (URDF's rpy)."""
    r, p, y = (0.5 * a for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def _spec(desc: RobotDescription, path: Path) -> mujoco.MjSpec:
    if desc.model.format == "mjcf":
        return mujoco.MjSpec.from_file(str(path))
    text = path.read_text()
    if desc.model.source == "example-robot-data":
        text = text.replace(_ERD_PACKAGE, str(desc.model.folder()) + "/")
    # MuJoCo's URDF reader drops the <visual> geoms (its discardvisual default for URDF); off at
    # compile time, or it would also drop the collision geoms made non-colliding below.
    spec = mujoco.MjSpec.from_string(text)
    spec.compiler.discardvisual = False
    spec.compiler.fusestatic = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.strippath = False
    spec.meshdir = str(path.parent)
    return spec


def _root_body(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    roots = list(spec.worldbody.bodies)
    if len(roots) != 1:
        raise DescriptionError(
            f"model: the robot must have one root body, found {[b.name for b in roots]}"
        )
    root = roots[0]
    joints = list(root.joints)
    if not joints:
        root.add_freejoint(name="root")
    elif joints[0].type != mujoco.mjtJoint.mjJNT_FREE:
        raise DescriptionError(
            f"model: the root body {root.name!r} has a {joints[0].type} joint; it must be free "
            f"(or have none: a free joint is then added)"
        )
    return root


def _site(spec: mujoco.MjSpec, frame: TaskFrame, where: str) -> mujoco.MjsSite:
    """The site of a task frame: the MJCF's own, or a new one in its (parent) body."""
    existing = spec.site(frame.name)
    if existing is not None:
        if frame.parent is not None:
            raise DescriptionError(
                f"{where}.frame: a site {frame.name!r} already exists; drop parent/offset to "
                f"use it, or give the frame a new name"
            )
        return existing
    body_name = frame.name if frame.parent is None else frame.parent
    body = spec.body(body_name)
    if body is None:
        bodies = [b.name for b in spec.bodies]
        field = "frame" if frame.parent is None else "parent"
        raise DescriptionError(
            f"{where}.{field}: {body_name!r} is not a body (link) of the MuJoCo model; bodies: "
            f"{bodies}"
        )
    return body.add_site(
        name=frame.name, pos=list(frame.offset), quat=list(_rpy_quat(frame.rpy)), size=[0.01] * 3
    )


def _quat_rotate(quat: np.ndarray, vec: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, vec, quat / np.linalg.norm(quat))
    return out


def build_mujoco(
    desc: RobotDescription, meshes: bool = False, actuator_time_constant: float = 0.0
) -> MujocoRobot:
    """The MuJoCo model of a description (module docs); a fresh model on every call.

    Args:
        desc: the robot.
        meshes: keep the model's mesh geoms (non-colliding unless self-collision) for drawing.
        actuator_time_constant: T > 0 makes each motor a first-order lag (MuJoCo's
            ``filterexact``, ``dynprm[0] = T`` [s]), as ``etsc_gym.sim.actuators.load_model``
            does for the paper robot's MJCF; 0: plain motors.

    Raises:
        DescriptionError: a joint or frame the model lacks.
        etsc_gym.robots.sources.RobotDataMissingError: the model is in example-robot-data and the
            ``robots`` extra is not installed.
    """
    path = desc.model.resolve()
    spec = _spec(desc, path)
    root = _root_body(spec)
    contact, sim = desc.contact, desc.simulation

    # Collisions: only the sole spheres below (unless self-collision). The world's own geoms
    # (an MJCF's floor) are replaced by ours; actuators by one motor per description joint.
    for geom in list(spec.worldbody.geoms):
        spec.delete(geom)
    for act in list(spec.actuators):
        spec.delete(act)
    for geom in list(spec.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH and not (meshes or sim.self_collision):
            spec.delete(geom)
        elif not sim.self_collision:
            geom.contype = 0
            geom.conaffinity = 0
    if not (meshes or sim.self_collision):
        for mesh in list(spec.meshes):
            spec.delete(mesh)

    # Joints.
    joint_names = [j.name for j in spec.joints if j.type != mujoco.mjtJoint.mjJNT_FREE]
    missing = [j for j in desc.joints if j not in joint_names]
    unlisted = [j for j in joint_names if j not in desc.joints]
    if missing or unlisted:
        raise DescriptionError(
            f"joints: not in the MuJoCo model: {missing}; in the model but not listed: {unlisted}"
        )
    armature, damping, friction = (
        desc.per_joint(k) for k in ("armature", "damping", "frictionloss")
    )
    for k, name in enumerate(desc.joints):
        joint = spec.joint(name)
        joint.armature = armature[k]
        joint.damping = [damping[k], 0.0, 0.0]  # linear term; no polynomial damping
        joint.frictionloss = friction[k]
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE  # the motor's ctrlrange bounds τ

    # Task frames and contact spheres.
    foot_sites = [_site(spec, f.frame, f"feet.{s}") for f, s in zip(desc.feet, SIDES, strict=True)]
    for h, s in zip(desc.hands, SIDES, strict=True):
        _site(spec, h, f"hands.{s}")
    rho = contact.sphere_radius
    sphere_names: list[list[str]] = []
    for side, foot, site in zip(SIDES, desc.feet, foot_sites, strict=True):
        body = site.parent
        quat = np.array(site.quat, dtype=float)
        names = []
        for k, point in enumerate(foot.contact_points):
            centre = np.array(site.pos) + _quat_rotate(
                quat, np.array([point[0], point[1], point[2] + rho])
            )
            name = f"{side}_contact_{k}"
            body.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[rho, 0.0, 0.0],
                pos=centre.tolist(),
                contype=1,
                conaffinity=0,
                condim=contact.condim,
                friction=list(contact.friction),
                solref=list(contact.solref),
                solimp=list(contact.solimp),
                density=0.0,
                group=CONTACT_GROUP,
                rgba=[0.9, 0.2, 0.2, 1.0],
            )
            names.append(name)
        sphere_names.append(names)
    spec.worldbody.add_geom(
        name=FLOOR,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[10.0, 10.0, 0.1],
        contype=1,
        conaffinity=1,
        condim=contact.condim,
        friction=list(contact.friction),
        solref=list(contact.solref),
        solimp=list(contact.solimp),
        rgba=[0.3, 0.35, 0.4, 1.0],
    )
    if spec.light("top") is None:
        spec.worldbody.add_light(name="top", pos=[0, 0, 3], dir=[0, 0, -1])
    if spec.camera("track") is None:
        root.add_camera(
            name="track",
            mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
            pos=[1.8, -1.8, 0.4],
            xyaxes=[0.7071, 0.7071, 0, -0.2, 0.2, 0.96],
        )

    # Motors, in description order.
    limits = torque_limits(desc, path)
    for name, tau in zip(desc.joints, limits, strict=True):
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-tau, tau]
        if actuator_time_constant > 0.0:
            act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
            act.dynprm[0] = float(actuator_time_constant)

    # Options.
    spec.option.timestep = sim.timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{sim.integrator.upper()}")
    spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{sim.cone.upper()}")
    spec.option.gravity = list(sim.gravity)

    model = spec.compile()
    qpos_adr = np.array([model.joint(j).qposadr[0] for j in desc.joints], dtype=np.intp)
    dof_adr = np.array([model.joint(j).dofadr[0] for j in desc.joints], dtype=np.intp)
    if model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or model.njnt != desc.n + 1:
        raise DescriptionError(f"model: expected a free joint and {desc.n} joints")
    left, right = (
        np.array([model.geom(g).id for g in names], dtype=np.intp) for names in sphere_names
    )
    geoms = (left, right)
    robot = MujocoRobot(
        description=desc,
        model=model,
        qpos_adr=qpos_adr,
        dof_adr=dof_adr,
        actuators=np.arange(desc.n, dtype=np.intp),
        foot_sites=(model.site(desc.foot_frames[0]).id, model.site(desc.foot_frames[1]).id),
        hand_sites=(model.site(desc.hand_frames[0]).id, model.site(desc.hand_frames[1]).id),
        contact_geoms=(geoms[0], geoms[1]),
        floor=model.geom(FLOOR).id,
        qpos_stand=_standing_qpos(desc, model, qpos_adr, geoms),
    )
    for a in (
        robot.qpos_adr,
        robot.dof_adr,
        robot.actuators,
        *robot.contact_geoms,
        robot.qpos_stand,
    ):
        a.flags.writeable = False
    return robot


def _standing_qpos(
    desc: RobotDescription,
    model: mujoco.MjModel,
    qpos_adr: np.ndarray,
    geoms: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """Standing qpos: the description's angles, base upright, lowest sphere on the floor."""
    d = mujoco.MjData(model)
    d.qpos[:] = 0.0
    d.qpos[3] = 1.0
    d.qpos[qpos_adr] = desc.standing_angles()
    mujoco.mj_kinematics(model, d)
    ids = np.concatenate(geoms)
    bottom = d.geom_xpos[ids, 2] - model.geom_size[ids, 0]
    height = desc.standing.base_height
    d.qpos[2] = float(-bottom.min()) if height is None else height
    return d.qpos.copy()
