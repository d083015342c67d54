"""Gain presets: registered constant gains of an analytic controller, stored as data.

A preset is a name -> (robot, controller kind, constant gains-mode action a, ``gain_range``):
its gains are gain_i = nominal_i * gain_range ** a_i, the robot's nominal gains
(:func:`etsc_gym.control.config.robot_gains`) scaled exactly as the env's gains action scales
them (:func:`etsc_gym.envs.march.spaces.gains_from_action` of the same numbers), so the env
with ``gains_preset=NAME`` and a zero residual runs bitwise the same as the gains action a.
A preset holds one robot's gains: the env of another robot refuses it (ValueError). Each
preset is a JSON file in ``etsc_gym/control/presets_data/`` holding, beside the action, the
record of the search that produced it (``etsc-gym tune``, docs/benchmark.md); a file without
a ``robot`` (those written before presets named one) is the paper robot's.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

from etsc_gym.control.config import CONTROLLERS, Gains
from etsc_gym.model.described import PAPER_ROBOT

__all__ = [
    "PRESET_DIR",
    "GainPreset",
    "load_preset",
    "preset_names",
    "robot_nominal_gains",
    "write_preset",
]

#: Where the shipped presets are.
PRESET_DIR: Path = Path(__file__).with_name("presets_data")
_GAIN_NAMES: tuple[str, ...] = tuple(f.name for f in fields(Gains))


@dataclass(frozen=True)
class GainPreset:
    """A registered preset (module docs).

    Attributes:
        name: the preset's name.
        controller: the controller kind (a name of ``CONTROLLERS``).
        action: the gains-mode action, one number in [-1, 1] per gain (``Gains`` field order).
        gain_range: the base of the multipliers (gain = nominal * gain_range ** a).
        search: the record of the search that produced it (free-form JSON).
        robot: the robot whose gains it holds (``"humanoid"``, the paper's, or a shipped
            robot's name, ``etsc_gym.robots.ROBOTS``).
    """

    name: str
    controller: str
    action: tuple[float, ...]
    gain_range: float = 4.0
    search: dict[str, Any] | None = None
    robot: str = PAPER_ROBOT

    def __post_init__(self) -> None:
        from etsc_gym.robots.files import robot_names

        if not isinstance(self.robot, str) or self.robot not in robot_names():
            raise ValueError(
                f"GainPreset {self.name!r}: robot must be one of {list(robot_names())}, "
                f"got {self.robot!r}"
            )
        if self.controller not in CONTROLLERS:
            raise ValueError(
                f"GainPreset {self.name!r}: controller must be one of {CONTROLLERS}, "
                f"got {self.controller!r}"
            )
        action = tuple(float(a) for a in self.action)
        if len(action) != len(_GAIN_NAMES) or not all(-1.0 <= a <= 1.0 for a in action):
            raise ValueError(
                f"GainPreset {self.name!r}: action must be {len(_GAIN_NAMES)} numbers in "
                f"[-1, 1] (one per gain {_GAIN_NAMES}), got {self.action!r}"
            )
        if not 1.0 <= float(self.gain_range) <= 100.0:
            raise ValueError(f"GainPreset {self.name!r}: gain_range must be in [1, 100]")
        object.__setattr__(self, "action", action)
        object.__setattr__(self, "gain_range", float(self.gain_range))

    def check_robot(self, robot: str) -> None:
        """ValueError unless the preset holds gains of ``robot`` (a robot's name)."""
        if robot != self.robot:
            raise ValueError(
                f"gains preset {self.name!r} holds gains of robot {self.robot!r}: it needs "
                f"robot={self.robot!r}, got robot={robot!r}"
            )

    def gains(self, nominal: Gains | None = None) -> Gains:
        """The constant gains: nominal_i * gain_range ** a_i (``nominal`` if a = 0).

        ``nominal`` defaults to the robot's nominal gains: ``Gains()`` with its description's
        ``[gains]`` set (``robot_gains``; no shipped robot sets any).
        """
        nominal = robot_nominal_gains(self.robot) if nominal is None else nominal
        if not any(self.action):
            return nominal
        return Gains(
            **{
                name: getattr(nominal, name) * self.gain_range ** float(a)
                for name, a in zip(_GAIN_NAMES, self.action, strict=True)
            }
        )

    def to_json(self) -> dict[str, Any]:
        """The preset file's content."""
        gains = self.gains()
        return {
            "name": self.name,
            "robot": self.robot,
            "controller": self.controller,
            "action_mode": "gains",
            "action": list(self.action),
            "gain_range": self.gain_range,
            "gains": {name: getattr(gains, name) for name in _GAIN_NAMES},
            "search": self.search,
        }


def robot_nominal_gains(robot: str) -> Gains:
    """A shipped robot's nominal gains, from its description file alone (no model is built)."""
    if robot == PAPER_ROBOT:
        return Gains()
    from etsc_gym.robots.files import load_description

    return Gains(**dict(load_description(robot, check=False).gains))


def preset_names(directory: Path = PRESET_DIR) -> tuple[str, ...]:
    """The registered presets' names (the JSON files of ``directory``), sorted."""
    return tuple(sorted(p.stem for p in directory.glob("*.json")))


@lru_cache(maxsize=32)
def _load(path: Path) -> GainPreset:
    data = json.loads(path.read_text())
    return GainPreset(
        name=data["name"],
        controller=data["controller"],
        action=tuple(data["action"]),
        gain_range=data.get("gain_range", 4.0),
        search=data.get("search"),
        robot=data.get("robot", PAPER_ROBOT),
    )


def load_preset(name: str, directory: Path = PRESET_DIR) -> GainPreset:
    """The preset ``name``; ValueError naming the registered presets for an unknown one."""
    if not isinstance(name, str) or name not in preset_names(directory):
        raise ValueError(
            f"unknown gains preset {name!r}; registered: {list(preset_names(directory))}"
        )
    return _load(directory / f"{name}.json")


def write_preset(preset: GainPreset, directory: Path = PRESET_DIR) -> Path:
    """Write a preset's JSON file (``etsc-gym tune`` does); returns its path."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{preset.name}.json"
    path.write_text(json.dumps(preset.to_json(), indent=2) + "\n")
    _load.cache_clear()
    return path
