"""The simulation: MuJoCo at 1 kHz under a 500 Hz controller, and what it records.

The modules, one job each: :mod:`.simulation` (:class:`MarchSimulation`, the loop),
:mod:`.records` (what a tick records), :mod:`.contacts` (the feet read from MuJoCo),
:mod:`.stepping` (the Python and native step backends), :mod:`.tick_plan` (the native run's
table of the ticks ahead), :mod:`.model_draw` (a draw applied to the MjModel),
:mod:`.rendering`, :mod:`.randomization` (episode draws) and :mod:`.metrics`.

The names below are imported on first use (``import etsc_gym.sim`` imports neither MuJoCo nor
pinocchio).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from etsc_gym.sim.records import (
        RUN_COLUMNS,
        RUN_SLICES,
        RUN_WIDTH,
        Measured,
        TickLog,
        TickRecord,
        TicksRecord,
    )
    from etsc_gym.sim.simulation import MarchSimulation, SimConfig, SimObservation

_HOMES = {
    "MarchSimulation": "etsc_gym.sim.simulation",
    "SimConfig": "etsc_gym.sim.simulation",
    "SimObservation": "etsc_gym.sim.simulation",
    "Measured": "etsc_gym.sim.records",
    "RUN_COLUMNS": "etsc_gym.sim.records",
    "RUN_SLICES": "etsc_gym.sim.records",
    "RUN_WIDTH": "etsc_gym.sim.records",
    "TickLog": "etsc_gym.sim.records",
    "TickRecord": "etsc_gym.sim.records",
    "TicksRecord": "etsc_gym.sim.records",
}

__all__ = [
    "RUN_COLUMNS",
    "RUN_SLICES",
    "RUN_WIDTH",
    "MarchSimulation",
    "Measured",
    "SimConfig",
    "SimObservation",
    "TickLog",
    "TickRecord",
    "TicksRecord",
]


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        import importlib

        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
