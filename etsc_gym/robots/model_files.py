"""Facts read from the model file itself (URDF or MJCF XML), shared by both builders."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from etsc_gym.robots.description import DescriptionError, RobotDescription

__all__ = ["file_torque_limits", "torque_limits"]


def file_torque_limits(fmt: str, path: Path) -> dict[str, float]:
    """|τ| bound of each joint named in the file [N m].

    URDF: ``<joint><limit effort>``. MJCF: a ``<motor>``/``<general>``'s ``ctrlrange`` times its
    gear, else the joint's ``actuatorfrcrange``.
    """
    root = ET.parse(path).getroot()
    limits: dict[str, float] = {}
    if fmt == "urdf":
        for joint in root.iter("joint"):
            limit = joint.find("limit")
            if "name" in joint.attrib and limit is not None and "effort" in limit.attrib:
                limits[joint.attrib["name"]] = float(limit.attrib["effort"])
        return limits
    for joint in root.iter("joint"):
        rng = joint.attrib.get("actuatorfrcrange")
        if rng and "name" in joint.attrib:
            lo, hi = (float(x) for x in rng.split())
            limits[joint.attrib["name"]] = min(-lo, hi)
    for tag in ("motor", "general"):
        for act in root.iter(tag):
            if "joint" not in act.attrib or "ctrlrange" not in act.attrib:
                continue  # e.g. a <default> class
            lo, hi = (float(x) for x in act.attrib["ctrlrange"].split())
            gear = abs(float(act.attrib.get("gear", "1").split()[0]))
            limits[act.attrib["joint"]] = min(-lo, hi) * gear
    return limits


def torque_limits(desc: RobotDescription, path: Path) -> np.ndarray:
    """(n,) |τ| bound of each description joint [N m]: its override, else the file's.

    Raises:
        DescriptionError: a joint without a positive finite limit in either.
    """
    from_file = file_torque_limits(desc.model.format, path)
    overrides = dict(desc.torque_limits)
    limits = []
    for j in desc.joints:
        tau = overrides.get(j, from_file.get(j, 0.0))
        if not (math.isfinite(tau) and tau > 0.0):
            raise DescriptionError(
                f"torque_limits: joint {j!r} has no torque limit in the model file (got "
                f"{tau!r}); give one in [torque_limits] ({j} = N m)"
            )
        limits.append(tau)
    return np.array(limits)
