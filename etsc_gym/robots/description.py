"""The robot description: everything the layers above need to know about one humanoid, as data.

A :class:`RobotDescription` is the single source that the builders (pinocchio, MuJoCo), the
extended task space, the plan and the simulation read. It is a frozen dataclass of frozen
parts, checked when it is made (:meth:`RobotDescription.__post_init__`, structure only: names,
counts, signs, shapes). The checks that need the model itself (do the joints and frames exist,
is the standing pose on the floor, is the null space well conditioned) are in
:mod:`etsc_gym.robots.checks`; :func:`etsc_gym.robots.load_description` runs both.

The extended task space fixes the task rows (Sec. 2): x_E = (CoM 3, base orientation 3, each
foot's position and orientation 2 x 6, each hand's position 2 x 3) = 24 task rows, and r =
nv - 24 = n - 18 null-space (posture) rows. A description therefore names exactly two feet
and two hands (left first) and exactly r posture joints.

Every error is a :class:`DescriptionError` (a ValueError) whose message names the field (a
dotted path such as ``feet.left.contact_points``), the offending value and what is valid.

This module imports neither pinocchio nor MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

__all__ = [
    "FORMATS",
    "GAIN_NAMES",
    "INTEGRATORS",
    "N_FEET",
    "N_HANDS",
    "N_TASK_ROWS",
    "SIDES",
    "SOURCES",
    "ContactSettings",
    "DescriptionError",
    "Foot",
    "ModelSource",
    "PlanSettings",
    "RobotDescription",
    "SimulationSettings",
    "StandingPose",
    "TaskFrame",
]

#: Task rows of x_E (CoM 3 + base orientation 3 + feet 2 x 6 + hands 2 x 3), Sec. 2.
N_TASK_ROWS = 24
N_FEET = 2
N_HANDS = 2
#: The order of the two feet and of the two hands.
SIDES: tuple[str, str] = ("left", "right")
#: Model file formats.
FORMATS: tuple[str, ...] = ("mjcf", "urdf")
#: Where a model path is relative to: the project's ``assets/``, the example-robot-data robots
#: folder (the ``robots`` extra), or the directory of the description file (``file``).
SOURCES: tuple[str, ...] = ("assets", "example-robot-data", "file")
#: MuJoCo integrators by their MJCF name.
INTEGRATORS: tuple[str, ...] = ("Euler", "RK4", "implicit", "implicitfast")
CONES: tuple[str, ...] = ("pyramidal", "elliptic")
#: The controller gains a description may set in ``[gains]`` (the fields of
#: :class:`etsc_gym.control.config.Gains`; a test checks that the two agree) [1/s², 1/s].
GAIN_NAMES: tuple[str, ...] = (
    "kp_com",
    "kd_com",
    "kp_base",
    "kd_base",
    "kp_foot",
    "kd_foot",
    "kp_hand",
    "kd_hand",
    "kd_null",
    "ki_null",
)
CONDIMS: tuple[int, ...] = (1, 3, 4, 6)

_TOL = 1e-9  # [m] tolerance of the geometric structure checks (contact points on the sole)


class DescriptionError(ValueError):
    """An invalid robot description; the message names the field, the value and what is valid."""


# ----------------------------------------------------------------------------------------------
# Small checked conversions (each raises DescriptionError naming the field).


def _real(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DescriptionError(f"{where}: must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise DescriptionError(f"{where}: must be a finite number, got {value!r}")
    return x


def _positive(where: str, value: Any, unit: str) -> float:
    x = _real(where, value)
    if x <= 0.0:
        raise DescriptionError(f"{where}: must be > 0 [{unit}], got {value!r}")
    return x


def _nonnegative(where: str, value: Any, unit: str) -> float:
    x = _real(where, value)
    if x < 0.0:
        raise DescriptionError(f"{where}: must be >= 0 [{unit}], got {value!r}")
    return x


def _vector(where: str, value: Any, size: int) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise DescriptionError(f"{where}: must be a list of {size} numbers, got {value!r}")
    items = list(value)
    if len(items) != size:
        raise DescriptionError(f"{where}: must be a list of {size} numbers, got {value!r}")
    return tuple(_real(f"{where}[{i}]", x) for i, x in enumerate(items))


def _name(where: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip() or value != value.strip():
        raise DescriptionError(
            f"{where}: must be a non-empty name without spaces around it, got {value!r}"
        )
    return value


def _names(where: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise DescriptionError(f"{where}: must be a list of names, got {value!r}")
    names = tuple(_name(f"{where}[{i}]", x) for i, x in enumerate(value))
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise DescriptionError(f"{where}: names must be unique, repeated: {dupes}")
    return names


def _pairs(where: str, value: Any, unit: str, positive: bool) -> tuple[tuple[str, float], ...]:
    """A {name: number} table as sorted (name, value) pairs (hashable, order-independent)."""
    if not isinstance(value, Mapping):
        raise DescriptionError(f"{where}: must be a table of joint name = number, got {value!r}")
    check = _positive if positive else _nonnegative
    return tuple(
        sorted((_name(f"{where} key", k), check(f"{where}.{k}", v, unit)) for k, v in value.items())
    )


def _unknown_joints(where: str, names: Iterable[str], joints: tuple[str, ...]) -> None:
    unknown = [n for n in names if n not in joints]
    if unknown:
        raise DescriptionError(
            f"{where}: {unknown} not among the description's joints; valid: {list(joints)}"
        )


# ----------------------------------------------------------------------------------------------
# The parts.


@dataclass(frozen=True)
class ModelSource:
    """Where the robot's kinematics and inertia come from.

    Attributes:
        format: ``"mjcf"`` or ``"urdf"``.
        path: the model file, relative to ``source``'s folder (or absolute for ``"file"``).
        source: ``"assets"`` (the project's ``assets/``), ``"example-robot-data"`` (its robots
            folder, from the ``robots`` extra) or ``"file"`` (relative to ``base_dir``).
        srdf: an optional SRDF beside it (same folder rule), for reference poses and rotors.
        base_dir: the directory of the description file (for ``source = "file"``); not
            compared.
    """

    format: Literal["mjcf", "urdf"]
    path: str
    source: Literal["assets", "example-robot-data", "file"] = "example-robot-data"
    srdf: str | None = None
    base_dir: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise DescriptionError(f"model.format: must be one of {FORMATS}, got {self.format!r}")
        if self.source not in SOURCES:
            raise DescriptionError(f"model.source: must be one of {SOURCES}, got {self.source!r}")
        _name("model.path", self.path)
        if self.srdf is not None:
            _name("model.srdf", self.srdf)

    def folder(self) -> Path:
        """The folder that ``path`` and ``srdf`` are relative to.

        Raises:
            etsc_gym.robots.sources.RobotDataMissingError: example-robot-data is not installed.
        """
        from etsc_gym.robots import sources

        if self.source == "assets":
            from etsc_gym.model.paths import assets_dir

            return assets_dir()
        if self.source == "example-robot-data":
            return sources.example_robot_data_dir(f"the model {self.path}")
        return Path(self.base_dir) if self.base_dir is not None else Path.cwd()

    def resolve(self) -> Path:
        """The model file's absolute path (DescriptionError if it does not exist)."""
        return _existing("model.path", self.folder() / self.path)

    def resolve_srdf(self) -> Path | None:
        """The SRDF's absolute path, or None."""
        if self.srdf is None:
            return None
        return _existing("model.srdf", self.folder() / self.srdf)


def _existing(where: str, path: Path) -> Path:
    if not path.is_file():
        raise DescriptionError(f"{where}: no file {str(path)!r}")
    return path.resolve()


@dataclass(frozen=True)
class TaskFrame:
    """A task frame (a sole or a hand): an existing frame, or one placed on a link.

    Attributes:
        name: the frame's name; a link (URDF) or body or site (MJCF) of the model when
            ``parent`` is None, else a new frame the builders add (a pinocchio frame and a
            MuJoCo site of that name).
        parent: the link (body) the new frame is fixed to, or None.
        offset: its position in the parent link frame [m] (zero without a parent).
        rpy: its orientation in the parent link frame, roll-pitch-yaw [rad] (zero without a
            parent).
    """

    name: str
    parent: str | None = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def check(self, where: str) -> TaskFrame:
        """A copy with converted fields, or DescriptionError naming ``where``."""
        name = _name(f"{where}.frame", self.name)
        parent = None if self.parent is None else _name(f"{where}.parent", self.parent)
        offset = _vector(f"{where}.offset", self.offset, 3)
        rpy = _vector(f"{where}.rpy", self.rpy, 3)
        if parent is None and any(offset + rpy):
            raise DescriptionError(
                f"{where}: offset {offset} / rpy {rpy} need a parent link (the frame "
                f"{name!r} is then created on it); without a parent both must be zero"
            )
        return TaskFrame(name, parent, offset, rpy)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Foot:
    """One foot: its sole frame, the contact points on the sole and the sole's size.

    The sole frame's z axis is the sole normal (pointing up, out of the floor), its origin is
    the sole centre on the sole plane (the point the plan's ZMP and foot placements refer to).

    Attributes:
        frame: the sole frame.
        contact_points: (k, 3) points in the sole frame [m], k >= 3, on the sole plane (z = 0),
            not all on a line; MuJoCo touches the floor there with spheres of radius
            ``ContactSettings.sphere_radius`` that rest on the plane.
        size: (length along x, width along y) of the sole rectangle centred on the origin [m];
            every contact point lies inside it.
    """

    frame: TaskFrame
    contact_points: tuple[tuple[float, float, float], ...]
    size: tuple[float, float]

    def check(self, where: str) -> Foot:
        """A copy with converted fields, or DescriptionError naming ``where``."""
        frame = self.frame.check(where)
        pts_in = self.contact_points
        if isinstance(pts_in, (str, bytes)) or not isinstance(pts_in, Iterable):
            raise DescriptionError(f"{where}.contact_points: must be a list of [x, y, z] points")
        pts = tuple(_vector(f"{where}.contact_points[{i}]", p, 3) for i, p in enumerate(pts_in))
        size = _vector(f"{where}.size", self.size, 2)
        for i, s in enumerate(size):
            _positive(f"{where}.size[{i}]", s, "m")
        if len(pts) < 3:
            raise DescriptionError(
                f"{where}.contact_points: needs at least 3 points (a support polygon), "
                f"got {len(pts)}"
            )
        for i, (x, y, z) in enumerate(pts):
            if abs(z) > _TOL:
                raise DescriptionError(
                    f"{where}.contact_points[{i}] = {[x, y, z]}: must lie on the sole plane "
                    f"(z = 0 in the sole frame)"
                )
            if abs(x) > size[0] / 2 + _TOL or abs(y) > size[1] / 2 + _TOL:
                raise DescriptionError(
                    f"{where}.contact_points[{i}] = {[x, y, z]}: outside the sole "
                    f"|x| <= {size[0] / 2:g}, |y| <= {size[1] / 2:g} m ({where}.size = "
                    f"{list(size)})"
                )
        x0, y0, _ = pts[0]
        area = max(
            abs((b[0] - x0) * (c[1] - y0) - (b[1] - y0) * (c[0] - x0))
            for b in pts[1:]
            for c in pts[1:]
        )
        if area < 1e-6:
            raise DescriptionError(
                f"{where}.contact_points: the points lie on a line (no support area): {pts}"
            )
        return Foot(frame, pts, size)  # type: ignore[arg-type]


@dataclass(frozen=True)
class StandingPose:
    """The standing configuration: joint angles, the base upright above the origin.

    Attributes:
        joints: (joint name, angle [rad]) pairs, sorted by name; joints not listed stand at 0.
        base_height: height of the base (root link) origin above the floor [m], or None to place
            the feet on the floor (the lowest contact point at z = 0).
        floor_tolerance: how far any contact point may be from the floor in the standing pose
            [m] (both soles flat on it).
    """

    joints: tuple[tuple[str, float], ...] = ()
    base_height: float | None = None
    floor_tolerance: float = 1e-3

    @property
    def angles(self) -> dict[str, float]:
        """The listed joint angles by name [rad]."""
        return dict(self.joints)

    def check(self) -> StandingPose:
        """A copy with converted fields, or DescriptionError."""
        joints = self.joints
        pairs = tuple(
            sorted(
                (_name("standing.joints key", k), _real(f"standing.joints.{k}", v))
                for k, v in (joints.items() if isinstance(joints, Mapping) else joints)
            )
        )
        if len({k for k, _ in pairs}) != len(pairs):
            raise DescriptionError(f"standing.joints: a joint is listed twice: {pairs}")
        height = (
            None
            if self.base_height is None
            else _positive("standing.base_height", self.base_height, "m")
        )
        tol = _positive("standing.floor_tolerance", self.floor_tolerance, "m")
        return StandingPose(pairs, height, tol)


@dataclass(frozen=True)
class PlanSettings:
    """What the marching plan needs (see :class:`etsc_gym.control.march_config.MarchConfig`).

    Attributes:
        T_D: double support duration [s].
        T_S: single support (swing) duration [s].
        touchdown_velocity: swing foot z velocity at touchdown [m/s] (< 0).
        lift_height: peak swing height [m], or None for the cubic profile.
        com_height: CoM height of the plan (LIPM) [m], or None for the standing pose's.
    """

    T_D: float = 0.4
    T_S: float = 0.1
    touchdown_velocity: float = -0.5
    lift_height: float | None = None
    com_height: float | None = None

    @property
    def step_period(self) -> float:
        """``T_D + T_S`` [s]."""
        return self.T_D + self.T_S

    def check(self) -> PlanSettings:
        """A copy with converted fields, or DescriptionError."""
        v = _real("plan.touchdown_velocity", self.touchdown_velocity)
        if v >= 0.0:
            raise DescriptionError(
                f"plan.touchdown_velocity: must be < 0 [m/s] (downward), got {v!r}"
            )
        return PlanSettings(
            T_D=_positive("plan.T_D", self.T_D, "s"),
            T_S=_positive("plan.T_S", self.T_S, "s"),
            touchdown_velocity=v,
            lift_height=None
            if self.lift_height is None
            else _positive("plan.lift_height", self.lift_height, "m"),
            com_height=None
            if self.com_height is None
            else _positive("plan.com_height", self.com_height, "m"),
        )


@dataclass(frozen=True)
class ContactSettings:
    """The sole contacts in MuJoCo (defaults: the paper robot's ``assets/humanoid.xml``).

    Attributes:
        friction: (sliding, torsional, rolling) friction of the spheres and the floor.
        solref: MuJoCo (time constant [s], damping ratio) of the contacts.
        solimp: MuJoCo (d0, d_width, width [m], midpoint, power) of the contacts.
        condim: contact dimension (1, 3, 4 or 6).
        sphere_radius: radius of each contact sphere [m].
    """

    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    solref: tuple[float, float] = (0.005, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    condim: int = 3
    sphere_radius: float = 0.005

    def check(self) -> ContactSettings:
        """A copy with converted fields, or DescriptionError."""
        friction = _vector("contact.friction", self.friction, 3)
        for i, f in enumerate(friction):
            _nonnegative(f"contact.friction[{i}]", f, "-")
        _positive("contact.friction[0]", friction[0], "-")
        solref = _vector("contact.solref", self.solref, 2)
        solimp = _vector("contact.solimp", self.solimp, 5)
        if isinstance(self.condim, bool) or self.condim not in CONDIMS:
            raise DescriptionError(f"contact.condim: must be one of {CONDIMS}, got {self.condim!r}")
        return ContactSettings(
            friction,  # type: ignore[arg-type]
            solref,  # type: ignore[arg-type]
            solimp,  # type: ignore[arg-type]
            int(self.condim),
            _positive("contact.sphere_radius", self.sphere_radius, "m"),
        )


JointValues = float | tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class SimulationSettings:
    """MuJoCo's options and the joint dynamics both models share.

    Armature (rotor inertia) enters both models: MuJoCo's ``dof_armature`` and pinocchio's
    ``model.armature``, which ``crba`` adds to M's diagonal. Damping and friction loss are
    simulated by MuJoCo only (pinocchio's dynamics has no such terms): the defaults are zero
    so that the simulated robot is the controllers' model, as for the paper robot. Each is
    one number for every joint or a table joint = value (unlisted joints 0).

    Attributes:
        timestep: MuJoCo time step [s].
        integrator: MuJoCo integrator (``INTEGRATORS``).
        cone: friction cone (``"pyramidal"`` or ``"elliptic"``).
        gravity: gravity vector [m/s²].
        self_collision: keep the model's own collision geoms colliding (with each other and
            the floor); False: only the sole spheres touch anything.
        armature: rotor inertia [kg m²] per joint.
        damping: joint viscous damping [N m s/rad], MuJoCo only.
        frictionloss: joint dry friction [N m], MuJoCo only.
    """

    timestep: float = 0.001
    integrator: str = "Euler"
    cone: str = "pyramidal"
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    self_collision: bool = False
    armature: JointValues = 0.0
    damping: JointValues = 0.0
    frictionloss: JointValues = 0.0

    def check(self) -> SimulationSettings:
        """A copy with converted fields, or DescriptionError."""
        if self.integrator not in INTEGRATORS:
            raise DescriptionError(
                f"simulation.integrator: must be one of {INTEGRATORS}, got {self.integrator!r}"
            )
        if self.cone not in CONES:
            raise DescriptionError(f"simulation.cone: must be one of {CONES}, got {self.cone!r}")
        if not isinstance(self.self_collision, bool):
            raise DescriptionError(
                f"simulation.self_collision: must be true or false, got {self.self_collision!r}"
            )
        values: dict[str, JointValues] = {}
        for key, unit in (("armature", "kg m²"), ("damping", "N m s/rad"), ("frictionloss", "N m")):
            raw = getattr(self, key)
            if isinstance(raw, (Mapping, tuple, list)):
                try:
                    table = dict(raw)
                except (TypeError, ValueError):
                    raise DescriptionError(
                        f"simulation.{key}: must be a number or a table joint = value [{unit}], "
                        f"got {raw!r}"
                    ) from None
                values[key] = _pairs(f"simulation.{key}", table, unit, positive=False)
            else:
                values[key] = _nonnegative(f"simulation.{key}", raw, unit)
        return SimulationSettings(
            timestep=_positive("simulation.timestep", self.timestep, "s"),
            integrator=self.integrator,
            cone=self.cone,
            gravity=_vector("simulation.gravity", self.gravity, 3),  # type: ignore[arg-type]
            self_collision=self.self_collision,
            **values,
        )

    def per_joint(self, key: str, joints: tuple[str, ...]) -> tuple[float, ...]:
        """``armature``, ``damping`` or ``frictionloss`` of each joint, in ``joints`` order."""
        raw = getattr(self, key)
        if isinstance(raw, tuple):
            table = dict(raw)
            return tuple(float(table.get(j, 0.0)) for j in joints)
        return tuple(float(raw) for _ in joints)


# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotDescription:
    """One humanoid as data (module docs): the single source of every layer.

    Attributes:
        name: short name (``etsc_gym.robots.ROBOTS``).
        title: one line saying what it is.
        model: the source model (:class:`ModelSource`).
        joints: the actuated joints, by name, in the description's order (the order of the
            MuJoCo motors, of the torque limits and of every per-joint vector here).
        feet: (left, right) :class:`Foot`.
        hands: (left, right) hand frames (:class:`TaskFrame`).
        standing: the standing pose (:class:`StandingPose`).
        posture_joints: the null-space (posture) joints, exactly r = nv - 24 of them; their unit
            vectors projected onto null(Ĵ_T) span V̂ (Sec. 2.2, (6)).
        torque_limits: (joint, |τ| bound [N m]) overrides, sorted by name; other joints take the
            model's (URDF ``effort``, MJCF motor ``ctrlrange``).
        plan: :class:`PlanSettings`.
        contact: :class:`ContactSettings`.
        simulation: :class:`SimulationSettings`.
        gains: (gain name, value) overrides of the controllers' default gains
            (:data:`GAIN_NAMES`, sorted by name) [1/s², 1/s]; the others keep the paper's.
        push_body: the body the environments' pushes act on (the paper robot's ``"chest"``),
            or None for the root body.
        origin: the file it was read from, if any (not compared).
    """

    name: str
    model: ModelSource
    joints: tuple[str, ...]
    feet: tuple[Foot, Foot]
    hands: tuple[TaskFrame, TaskFrame]
    standing: StandingPose
    posture_joints: tuple[str, ...]
    title: str = ""
    torque_limits: tuple[tuple[str, float], ...] = ()
    plan: PlanSettings = PlanSettings()
    contact: ContactSettings = ContactSettings()
    simulation: SimulationSettings = SimulationSettings()
    gains: tuple[tuple[str, float], ...] = ()
    push_body: str | None = None
    origin: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        put = object.__setattr__
        _name("name", self.name)
        if not isinstance(self.title, str):
            raise DescriptionError(f"title: must be a string, got {self.title!r}")
        if not isinstance(self.model, ModelSource):
            raise DescriptionError(f"model: must be a ModelSource, got {self.model!r}")
        joints = _names("joints", self.joints)
        put(self, "joints", joints)
        n_min = N_TASK_ROWS - 6 + 1
        if len(joints) < n_min:
            raise DescriptionError(
                f"joints: {len(joints)} joints leave no null space (r = n - 18 = "
                f"{len(joints) - 18}); the extended task space needs n >= {n_min}"
            )
        if len(self.feet) != N_FEET or not all(isinstance(f, Foot) for f in self.feet):
            raise DescriptionError(f"feet: must be (left, right) Foot, got {self.feet!r}")
        feet = tuple(f.check(f"feet.{s}") for f, s in zip(self.feet, SIDES, strict=True))
        put(self, "feet", feet)
        if len(self.hands) != N_HANDS or not all(isinstance(h, TaskFrame) for h in self.hands):
            raise DescriptionError(f"hands: must be (left, right) TaskFrame, got {self.hands!r}")
        hands = tuple(h.check(f"hands.{s}") for h, s in zip(self.hands, SIDES, strict=True))
        put(self, "hands", hands)
        frames = [f.frame.name for f in feet] + [h.name for h in hands]
        if len(set(frames)) != len(frames):
            raise DescriptionError(f"feet/hands: the four task frames must differ, got {frames}")
        standing = self.standing.check()
        _unknown_joints("standing.joints", (k for k, _ in standing.joints), joints)
        put(self, "standing", standing)
        posture = _names("posture_joints", self.posture_joints)
        _unknown_joints("posture_joints", posture, joints)
        if len(posture) != self.r:
            raise DescriptionError(
                f"posture_joints: {len(posture)} joints {list(posture)}, but the null space has "
                f"r = nv - {N_TASK_ROWS} = {self.nv} - {N_TASK_ROWS} = {self.r} rows for "
                f"n = {self.n} joints: list exactly {self.r} posture joints"
            )
        put(self, "posture_joints", posture)
        limits = self.torque_limits
        pairs = _pairs(
            "torque_limits",
            dict(limits) if not isinstance(limits, Mapping) else limits,
            "N m",
            positive=True,
        )
        _unknown_joints("torque_limits", (k for k, _ in pairs), joints)
        put(self, "torque_limits", pairs)
        put(self, "plan", self.plan.check())
        put(self, "contact", self.contact.check())
        simulation = self.simulation.check()
        for key in ("armature", "damping", "frictionloss"):
            raw = getattr(simulation, key)
            if isinstance(raw, tuple):
                _unknown_joints(f"simulation.{key}", (k for k, _ in raw), joints)
        put(self, "simulation", simulation)
        gains = self.gains
        gain_pairs = _pairs(
            "gains", dict(gains) if not isinstance(gains, Mapping) else gains, "1/s², 1/s", True
        )
        unknown = [k for k, _ in gain_pairs if k not in GAIN_NAMES]
        if unknown:
            raise DescriptionError(f"gains: unknown gains {unknown}; valid: {list(GAIN_NAMES)}")
        put(self, "gains", gain_pairs)
        if self.push_body is not None:
            _name("push_body", self.push_body)

    # -- sizes (Sec. 2) ------------------------------------------------------------------------

    @property
    def n(self) -> int:
        """Number of actuated joints n."""
        return len(self.joints)

    @property
    def nv(self) -> int:
        """Size of the generalized velocity, n + 6."""
        return self.n + 6

    @property
    def nq(self) -> int:
        """Size of the configuration, n + 7 (unit quaternion base)."""
        return self.n + 7

    @property
    def r(self) -> int:
        """Null-space (posture) rows r = nv - 24 = n - 18."""
        return self.nv - N_TASK_ROWS

    # -- names and indices ---------------------------------------------------------------------

    @property
    def foot_frames(self) -> tuple[str, str]:
        """Names of the (left, right) sole frames."""
        return (self.feet[0].frame.name, self.feet[1].frame.name)

    @property
    def hand_frames(self) -> tuple[str, str]:
        """Names of the (left, right) hand frames."""
        return (self.hands[0].name, self.hands[1].name)

    @property
    def posture_indices(self) -> tuple[int, ...]:
        """0-based indices of the posture joints into ``joints`` (q̇ in description order)."""
        return tuple(self.joints.index(j) for j in self.posture_joints)

    def standing_angles(self) -> tuple[float, ...]:
        """The standing angle of each joint, in ``joints`` order [rad]."""
        angles = self.standing.angles
        return tuple(float(angles.get(j, 0.0)) for j in self.joints)

    def per_joint(self, key: str) -> tuple[float, ...]:
        """Simulation ``armature``, ``damping`` or ``frictionloss`` per joint, ``joints`` order."""
        return self.simulation.per_joint(key, self.joints)

    def summary(self) -> dict[str, Any]:
        """The description's main facts as plain data (for ``etsc-gym`` reports)."""
        return {
            "name": self.name,
            "title": self.title,
            "model": f"{self.model.source}:{self.model.path}",
            "n": self.n,
            "nv": self.nv,
            "r": self.r,
            "feet": list(self.foot_frames),
            "hands": list(self.hand_frames),
            "posture_joints": list(self.posture_joints),
        }
