"""Description files: TOML (or JSON) to :class:`RobotDescription`, and the shipped robots.

A description file is one TOML table (docs/robots.md has the schema and a complete example)::

    name = "g1"
    joints = [...]                  # actuated joints, in order
    posture_joints = [...]          # exactly r = n - 18 of them
    [model]       format, path, source, srdf
    [feet.left]   frame, parent, offset, rpy, contact_points, size     (and [feet.right])
    [hands.left]  frame, parent, offset, rpy                           (and [hands.right])
    [standing]    base_height ("feet" or metres), floor_tolerance, [standing.joints]
    [torque_limits]  joint = N m overrides
    [plan]  [contact]  [simulation]

TOML needs Python >= 3.11 (``tomllib``) or the ``tomli`` package; JSON files (``.json``,
the same structure) are read everywhere. Unknown keys are errors (a typo must not pass
silently), as is anything :class:`RobotDescription` rejects.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from etsc_gym.robots.description import (
    SIDES,
    ContactSettings,
    DescriptionError,
    Foot,
    ModelSource,
    PlanSettings,
    RobotDescription,
    SimulationSettings,
    StandingPose,
    TaskFrame,
)

__all__ = [
    "DATA_DIR",
    "ROBOTS",
    "description_from_mapping",
    "load_description",
    "read_description",
    "read_mapping",
    "robot_names",
]

#: Where the shipped descriptions are.
DATA_DIR: Path = Path(__file__).with_name("data")
#: The shipped robots, by name (each ``DATA_DIR / f"{name}.toml"``).
ROBOTS: tuple[str, ...] = ("humanoid", "g1", "talos")

#: Base height value meaning "place the feet on the floor".
FEET_ON_FLOOR = "feet"


def robot_names() -> tuple[str, ...]:
    """Names of the shipped robot descriptions."""
    return ROBOTS


def _load_toml(path: Path) -> dict[str, Any]:
    try:
        import tomllib as toml
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as toml
        except ModuleNotFoundError:
            raise DescriptionError(
                f"{path}: reading TOML needs Python >= 3.11 or the tomli package "
                f"(pip install tomli); or write the description as JSON"
            ) from None
    try:
        with path.open("rb") as fh:
            return toml.load(fh)
    except toml.TOMLDecodeError as exc:
        raise DescriptionError(f"{path}: not valid TOML: {exc}") from None


def read_mapping(path: Path) -> dict[str, Any]:
    """The top-level table of a .toml or .json description file (DescriptionError if not)."""
    if not path.is_file():
        raise DescriptionError(f"no description file {str(path)!r}")
    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise DescriptionError(f"{path}: not valid JSON: {exc}") from None
    elif path.suffix == ".toml":
        data = _load_toml(path)
    else:
        raise DescriptionError(f"{path}: a description is a .toml or .json file")
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: must hold one table, got {type(data).__name__}")
    return data


def _table(where: str, data: Any, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> dict:
    if not isinstance(data, Mapping):
        raise DescriptionError(f"{where}: must be a table, got {data!r}")
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise DescriptionError(f"{where}: unknown keys {unknown}; valid: {list(allowed)}")
    missing = [k for k in required if k not in data]
    if missing:
        raise DescriptionError(f"{where}: missing keys {missing}")
    return dict(data)


def _sided(where: str, data: Any) -> dict:
    return _table(where, data, SIDES, SIDES)


_FRAME_KEYS = ("frame", "parent", "offset", "rpy")


def _frame(data: dict) -> TaskFrame:
    return TaskFrame(
        name=data["frame"],
        parent=data.get("parent"),
        offset=data.get("offset", (0.0, 0.0, 0.0)),
        rpy=data.get("rpy", (0.0, 0.0, 0.0)),
    )


def description_from_mapping(
    data: Mapping[str, Any], base_dir: Path | None = None
) -> RobotDescription:
    """The description held by a parsed file (module docs for the layout).

    Args:
        data: the file's top-level table.
        base_dir: the file's directory (what ``model.source = "file"`` paths are relative to).

    Raises:
        DescriptionError: an unknown or missing key, or an invalid value (naming the field).
    """
    top = _table(
        "description",
        data,
        (
            "name",
            "title",
            "model",
            "joints",
            "posture_joints",
            "feet",
            "hands",
            "standing",
            "torque_limits",
            "plan",
            "contact",
            "simulation",
            "gains",
            "push_body",
        ),
        ("name", "model", "joints", "posture_joints", "feet", "hands", "standing"),
    )
    m = _table("model", top["model"], ("format", "path", "source", "srdf"), ("format", "path"))
    model = ModelSource(
        format=m["format"],
        path=m["path"],
        source=m.get("source", "example-robot-data"),
        srdf=m.get("srdf"),
        base_dir=None if base_dir is None else str(base_dir),
    )
    feet_in = _sided("feet", top["feet"])
    feet = []
    for side in SIDES:
        f = _table(
            f"feet.{side}",
            feet_in[side],
            (*_FRAME_KEYS, "contact_points", "size"),
            ("frame", "contact_points", "size"),
        )
        feet.append(Foot(_frame(f), f["contact_points"], f["size"]))
    hands_in = _sided("hands", top["hands"])
    hands = [_frame(_table(f"hands.{s}", hands_in[s], _FRAME_KEYS, ("frame",))) for s in SIDES]
    st = _table("standing", top["standing"], ("joints", "base_height", "floor_tolerance"))
    height = st.get("base_height", FEET_ON_FLOOR)
    if height == FEET_ON_FLOOR:
        height = None
    elif isinstance(height, str):
        raise DescriptionError(
            f"standing.base_height: must be a height [m] or {FEET_ON_FLOOR!r} (place the feet "
            f"on the floor), got {height!r}"
        )
    joints_table = st.get("joints", {})
    if not isinstance(joints_table, Mapping):
        raise DescriptionError(
            f"standing.joints: must be a table joint = angle, got {joints_table!r}"
        )
    standing = StandingPose(
        joints=tuple(joints_table.items()),
        base_height=height,
        floor_tolerance=st.get("floor_tolerance", StandingPose.floor_tolerance),
    )
    limits = top.get("torque_limits", {})
    if not isinstance(limits, Mapping):
        raise DescriptionError(f"torque_limits: must be a table joint = N m, got {limits!r}")
    plan = PlanSettings(
        **_table("plan", top.get("plan", {}), tuple(PlanSettings.__dataclass_fields__))
    )
    contact = ContactSettings(
        **_table("contact", top.get("contact", {}), tuple(ContactSettings.__dataclass_fields__))
    )
    sim = _table(
        "simulation", top.get("simulation", {}), tuple(SimulationSettings.__dataclass_fields__)
    )
    for key in ("armature", "damping", "frictionloss"):
        if isinstance(sim.get(key), Mapping):
            sim[key] = tuple(sim[key].items())
    simulation = SimulationSettings(**sim)
    gains = top.get("gains", {})
    if not isinstance(gains, Mapping):
        raise DescriptionError(f"gains: must be a table gain name = value, got {gains!r}")
    return RobotDescription(
        name=top["name"],
        title=top.get("title", ""),
        model=model,
        joints=top["joints"],
        feet=(feet[0], feet[1]),
        hands=(hands[0], hands[1]),
        standing=standing,
        posture_joints=top["posture_joints"],
        torque_limits=tuple(limits.items()),
        plan=plan,
        contact=contact,
        simulation=simulation,
        gains=tuple(gains.items()),
        push_body=top.get("push_body"),
        origin=None,
    )


def read_description(path: str | Path) -> RobotDescription:
    """The description in a TOML or JSON file, structure checked (no model is loaded).

    Raises:
        DescriptionError: the file is missing, unreadable or invalid (the message starts with
            the file).
    """
    path = Path(path)
    data = read_mapping(path)
    try:
        desc = description_from_mapping(data, base_dir=path.resolve().parent)
    except DescriptionError as exc:
        raise DescriptionError(f"{path}: {exc}") from None
    object.__setattr__(desc, "origin", str(path))
    return desc


def _path_of(name_or_path: str | Path) -> Path:
    if isinstance(name_or_path, str) and name_or_path in ROBOTS:
        return DATA_DIR / f"{name_or_path}.toml"
    path = Path(name_or_path)
    if path.suffix in (".toml", ".json"):
        return path
    raise DescriptionError(
        f"robot {str(name_or_path)!r}: not a shipped robot {list(ROBOTS)} nor a .toml/.json file"
    )


def load_description(name_or_path: str | Path, check: bool = True) -> RobotDescription:
    """A shipped robot by name (``ROBOTS``) or a user's description file, validated.

    Args:
        name_or_path: ``"humanoid"``, ``"g1"``, ``"talos"``, or the path of a .toml/.json file.
        check: also run the model checks of :func:`etsc_gym.robots.checks.check_description`
            (loads the model: joints and frames exist, the pose stands on the floor, the
            posture joints span the null space); False checks the structure only.

    Raises:
        DescriptionError: an invalid description (naming the field, the value, what is valid).
        etsc_gym.robots.sources.RobotDataMissingError: a G1/Talos-like description without the
            ``robots`` extra installed.
    """
    path = _path_of(name_or_path)
    desc = read_description(path)
    if check:
        from etsc_gym.robots.checks import check_description

        try:
            check_description(desc)
        except DescriptionError as exc:
            raise DescriptionError(f"{path}: {exc}") from None
    return desc
