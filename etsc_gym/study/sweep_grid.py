"""The sweep's definitions: its grid (:class:`SweepGrid`), its cell-seeds and their seeds.

Also the windows and thresholds the records of :mod:`etsc_gym.study.sweep` measure with (the
report reads them too). The seeds: see :mod:`etsc_gym.study.sweep`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from etsc_gym.control.config import CONTROLLERS

#: Root entropy of the sweep's seed sequences (with the seed: the generator of a record).
SWEEP_ENTROPY: int = 20_251_111
#: The documented grid's touchdown speeds [m/s] and push magnitudes [N] (docs/results.md).
DEFAULT_TOUCHDOWN_VELOCITIES: tuple[float, ...] = (-0.3, -0.7, -1.1, -1.5)
DEFAULT_PUSHES: tuple[float, ...] = (0.0, 50.0, 75.0, 100.0, 150.0)
#: Ticks between two evaluations of the coupling blocks Λ̃_N, Γ̃_N (20 ms at 500 Hz).
COUPLING_EVERY: int = 10
#: ‖δ_G‖ [N, N m] above which a tick counts as saturated (nominal marches stay below 0.25).
DELTA_G_SATURATION: float = 1.0
#: Fraction of a constraint's range from which a friction or CoP bound counts as active.
SATURATION_LEVEL: float = 0.99
#: A fall's onset: the pelvis tilt exceeds this [rad] ...
ONSET_TILT: float = 0.15
#: ... or the CoM drops this far below its initial height [m].
ONSET_DROP: float = 0.1
#: Window up to a fall's onset in which the ``*_onset`` measures are taken [s].
ONSET_WINDOW: float = 0.2
#: Window after each push start in which the ``*_after_push`` measures are taken [s].
PUSH_WINDOW: float = 0.3
#: Settings that must agree between a sweep.json and a run that resumes it.
SETTINGS: tuple[str, ...] = (
    "duration",
    "push_duration",
    "push_interval",
    "mass_randomization",
    "friction_range",
)


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"SweepGrid.{name} must be a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"SweepGrid.{name} must be finite, got {value!r}")
    return out


def _axis(name: str, values: object, check: Callable[[float], bool], valid: str) -> tuple:
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise TypeError(f"SweepGrid.{name} must be a sequence of numbers, got {values!r}")
    out = tuple(_real(name, v) for v in values)
    if not out:
        raise ValueError(f"SweepGrid.{name} must not be empty")
    bad = [v for v in out if not check(v)]
    if bad:
        raise ValueError(f"SweepGrid.{name}: {bad} not valid; each value must be {valid}")
    if len(set(out)) != len(out):
        raise ValueError(f"SweepGrid.{name} must not repeat values, got {out}")
    return out


@dataclasses.dataclass(frozen=True)
class SweepGrid:
    """The sweep's grid and the settings shared by all its simulations.

    The defaults are the documented run of docs/results.md. Its ±5 % mass error makes the
    seeds of a push-free cell different episodes (without any randomization they would all be
    the same simulation).

    Attributes:
        controllers: controllers to compare, a subset of ``CONTROLLERS`` without repeats.
        touchdown_velocities: swing-foot vertical speeds at touchdown [m/s], each in [-5, 0).
        pushes: largest push force of a cell [N], each in [0, 1e4] (0: no pushes).
        seeds: seeds per cell (seed k = 0 ... seeds - 1), >= 1.
        duration: simulated time per run [s], >= 2 (settle, one step, final stand).
        push_duration: length of each push [s], in [0.002, 10].
        push_interval: (lo, hi) of the uniform time between push starts [s],
            push_duration <= lo <= hi <= 600.
        mass_randomization: x, each MuJoCo body's mass and inertia scaled by U(1 - x, 1 + x)
            (the controller keeps its nominal model), in [0, 0.5).
        friction_range: None (nominal floor friction 1.0) or (lo, hi) of the uniform floor and
            sole friction, 0.01 <= lo <= hi <= 10.
    """

    controllers: tuple[str, ...] = CONTROLLERS
    touchdown_velocities: tuple[float, ...] = DEFAULT_TOUCHDOWN_VELOCITIES
    pushes: tuple[float, ...] = DEFAULT_PUSHES
    seeds: int = 10
    duration: float = 5.0
    push_duration: float = 0.1
    push_interval: tuple[float, float] = (1.0, 2.0)
    mass_randomization: float = 0.05
    friction_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        controllers = self.controllers
        if isinstance(controllers, str) or not isinstance(controllers, Iterable):
            raise TypeError(
                f"SweepGrid.controllers must be a sequence of names, got {controllers!r}"
            )
        controllers = tuple(controllers)
        bad = [c for c in controllers if c not in CONTROLLERS]
        if bad or not controllers:
            raise ValueError(
                f"SweepGrid.controllers must be a non-empty subset of {list(CONTROLLERS)}, "
                f"got {list(controllers)}"
            )
        if len(set(controllers)) != len(controllers):
            raise ValueError(f"SweepGrid.controllers must not repeat, got {list(controllers)}")
        set_ = object.__setattr__
        set_(self, "controllers", controllers)
        set_(
            self,
            "touchdown_velocities",
            _axis(
                "touchdown_velocities",
                self.touchdown_velocities,
                lambda v: -5.0 <= v < 0.0,
                "in [-5, 0) m/s",
            ),
        )
        set_(
            self,
            "pushes",
            _axis("pushes", self.pushes, lambda f: 0.0 <= f <= 1e4, "in [0, 1e4] N"),
        )
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, (int, np.integer)):
            raise TypeError(f"SweepGrid.seeds must be an integer, got {self.seeds!r}")
        if self.seeds < 1:
            raise ValueError(f"SweepGrid.seeds must be >= 1, got {self.seeds}")
        set_(self, "seeds", int(self.seeds))
        duration = _real("duration", self.duration)
        if duration < 2.0:
            raise ValueError(f"SweepGrid.duration must be >= 2 s, got {duration}")
        set_(self, "duration", duration)
        push_duration = _real("push_duration", self.push_duration)
        if not 0.002 <= push_duration <= 10.0:
            raise ValueError(
                f"SweepGrid.push_duration must be in [0.002, 10] s, got {push_duration}"
            )
        set_(self, "push_duration", push_duration)
        set_(
            self,
            "push_interval",
            _range("push_interval", self.push_interval, push_duration, 600.0),
        )
        mass = _real("mass_randomization", self.mass_randomization)
        if not 0.0 <= mass < 0.5:
            raise ValueError(f"SweepGrid.mass_randomization must be in [0, 0.5), got {mass}")
        set_(self, "mass_randomization", mass)
        if self.friction_range is not None:
            set_(
                self,
                "friction_range",
                _range("friction_range", self.friction_range, 0.01, 10.0),
            )

    @property
    def n_cells(self) -> int:
        """Number of (controller, touchdown speed, push) cells."""
        return len(self.controllers) * len(self.touchdown_velocities) * len(self.pushes)

    @property
    def n_runs(self) -> int:
        """Number of simulations (cells x seeds)."""
        return self.n_cells * self.seeds

    def runs(self) -> list[RunKey]:
        """Every cell-seed of the grid, in the grid's order."""
        return [
            RunKey(c, v, f, s)
            for c in self.controllers
            for v in self.touchdown_velocities
            for f in self.pushes
            for s in range(self.seeds)
        ]

    def settings(self) -> dict[str, Any]:
        """The settings shared by every run (what a resumed sweep must agree on)."""
        d = self.to_json()
        return {k: d[k] for k in SETTINGS}

    def to_json(self) -> dict[str, Any]:
        """The grid as plain JSON data (``"grid"`` of sweep.json)."""
        d = dataclasses.asdict(self)
        d["controllers"] = list(self.controllers)
        d["touchdown_velocities"] = list(self.touchdown_velocities)
        d["pushes"] = list(self.pushes)
        d["push_interval"] = list(self.push_interval)
        d["friction_range"] = None if self.friction_range is None else list(self.friction_range)
        return d

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SweepGrid:
        """The grid of a sweep.json's ``"grid"``."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown sweep grid keys {sorted(unknown)}; valid: {sorted(names)}")
        kwargs = dict(data)
        for key in ("controllers", "touchdown_velocities", "pushes", "push_interval"):
            if key in kwargs:
                kwargs[key] = tuple(kwargs[key])
        if kwargs.get("friction_range") is not None:
            kwargs["friction_range"] = tuple(kwargs["friction_range"])
        return cls(**kwargs)


def _range(name: str, value: object, lo: float, hi: float) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise TypeError(f"SweepGrid.{name} must be two numbers (lo, hi), got {value!r}")
    pair = tuple(_real(name, v) for v in value)
    if len(pair) != 2 or not lo <= pair[0] <= pair[1] <= hi:
        raise ValueError(
            f"SweepGrid.{name} must be (lo, hi) with {lo:g} <= lo <= hi <= {hi:g}, got {value!r}"
        )
    return (pair[0], pair[1])


@dataclasses.dataclass(frozen=True)
class RunKey:
    """One cell-seed: the identity of one simulation (and of its record)."""

    controller: str
    touchdown_velocity: float
    push_N: float
    seed: int

    def as_tuple(self) -> tuple[str, float, float, int]:
        """(controller, touchdown_velocity, push_N, seed)."""
        return (self.controller, self.touchdown_velocity, self.push_N, self.seed)

    @classmethod
    def of(cls, record: dict[str, Any]) -> RunKey:
        """The key of a record."""
        return cls(
            str(record["controller"]),
            float(record["touchdown_velocity"]),
            float(record["push_N"]),
            int(record["seed"]),
        )


def run_rng(seed: int) -> np.random.Generator:
    """The random generator of every record with this seed (see the module docstring)."""
    return np.random.default_rng(np.random.SeedSequence((SWEEP_ENTROPY, int(seed))))
