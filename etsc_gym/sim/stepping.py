"""The two step backends of a simulation, behind one interface (:class:`StepBackend`).

A backend runs what follows the controller in one control tick: the torque into ``ctrl``,
``control_decimation`` MuJoCo steps and the failure check; it also reads the estimator's
pinocchio state and the sole contacts. :class:`PythonStepper` does it with the ``mujoco``
bindings; :class:`NativeStepper` in C++ (``etsc_gym._native.Stepper``), where it also runs
whole sequences of ticks (:meth:`NativeStepper.run_ticks`). Both act on the MjModel/MjData
they were made with and give the same results bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from etsc_gym.control.controller import ControlOutput
from etsc_gym.control.native import MODE_FEET, NativeController, native_module
from etsc_gym.dynamics.coordinates import mj_to_pin
from etsc_gym.frozen import fast_frozen
from etsc_gym.robots.maps import StateMap
from etsc_gym.sim.contacts import ContactSensor
from etsc_gym.sim.records import (
    PAPER_RUN_LAYOUT,
    RUN_COLUMNS,
    SUMMARY_COLUMNS,
    SUMMARY_WIDTH,
    Measured,
    RunLayout,
    run_layout,
)
from etsc_gym.sim.tick_plan import TickPlan

_RUN_MODULE: Any = None


def run_module() -> Any:
    """``etsc_gym._native``, checked once to write :data:`RUN_COLUMNS` and SUMMARY_COLUMNS."""
    global _RUN_MODULE
    if _RUN_MODULE is None:
        mod = native_module()
        if (
            tuple(tuple(c) for c in mod.RUN_COLUMNS) != RUN_COLUMNS
            or tuple(tuple(c) for c in getattr(mod, "SUMMARY_COLUMNS", ())) != SUMMARY_COLUMNS
        ):
            raise ImportError(
                "etsc_gym._native writes another run_ticks row or step summary layout than "
                "etsc_gym.sim reads; rebuild it (`pip install -e . --no-build-isolation`)"
            )
        _RUN_MODULE = mod
    return _RUN_MODULE


_LAYOUTS: dict[tuple[int, int], RunLayout] = {(22, 4): PAPER_RUN_LAYOUT}


def native_run_layout(n: int, r: int) -> RunLayout:
    """:func:`run_layout` (n, r), checked once against the module's ``run_columns(n, r)``."""
    layout = _LAYOUTS.get((n, r))
    if layout is None:
        layout = run_layout(n, r)
        if tuple(tuple(c) for c in run_module().run_columns(n, r)) != layout.columns:
            raise ImportError(
                f"etsc_gym._native writes another run_ticks row for n = {n}, r = {r} than "
                f"etsc_gym.sim reads; rebuild it (`pip install -e . --no-build-isolation`)"
            )
        _LAYOUTS[(n, r)] = layout
    return layout


@dataclass(frozen=True, eq=False)
class NativeRun:
    """What one :meth:`NativeStepper.run_ticks` did.

    Attributes:
        ticks: ticks run (k).
        fell, diverged: the state after the last tick.
        rows: (k, width) the rows of the robot's :func:`run_layout` (:data:`RUN_COLUMNS`
            for the paper robot).
        planned: (k, 2) bool, the planned contacts; feet: (k, 2, 3) the foot references [m].
        last_output: the output of the last tick that completed (None if none).
        measured: the contacts after the last tick that did not diverge (None if none).
        time_mismatch: the run stopped because MuJoCo's time left the plan's (not expected).
        summary: (SUMMARY_WIDTH,) the :data:`SUMMARY_COLUMNS` of the rows, computed in C++
            when the run was given the motor limits; else None.
    """

    ticks: int
    fell: bool
    diverged: bool
    rows: np.ndarray
    planned: np.ndarray
    feet: np.ndarray
    last_output: ControlOutput | None
    measured: Measured | None
    time_mismatch: bool
    summary: np.ndarray | None = None


class StepBackend(Protocol):
    """What a simulation asks of its step backend."""

    def step(self, tau: np.ndarray) -> tuple[bool, bool]:
        """Apply the torque `tau` [N m] over one tick's MuJoCo steps; returns (fell, diverged)."""
        ...

    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimator: pinocchio (q, v) of the simulated robot."""
        ...

    def measure(self) -> Measured:
        """The sole contacts of the current MuJoCo state (:meth:`ContactSensor.measure`)."""
        ...


class PythonStepper:
    """The step backend on the ``mujoco`` Python bindings.

    Args:
        model, data: the simulation's MjModel and MjData.
        sensor: the feet of `model`.
        pelvis: the pelvis body id (its z axis gives the tilt).
        decimation: MuJoCo steps per control tick.
        fall_com_height: a fall when the CoM drops below this [m] ...
        fall_tilt: ... or the pelvis tilts more than this from upright [rad].
        state_map: MuJoCo <-> pinocchio joint order of a described robot (None: the paper
            robot, whose MJCF, MuJoCo and pinocchio agree); ``ctrl[k]`` is then description
            joint k's torque.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        sensor: ContactSensor,
        pelvis: int,
        decimation: int,
        fall_com_height: float,
        fall_tilt: float,
        state_map: StateMap | None = None,
    ) -> None:
        self.model, self.data, self.sensor = model, data, sensor
        self._map = state_map
        #: ctrl index k -> its joint's index in τ (pinocchio order); None: the same order.
        self._ctrl_of_tau = None if state_map is None else np.asarray(state_map.pin_v) - 6
        self._pelvis = pelvis
        self._decimation = decimation
        self._fall_com_height = fall_com_height
        self._fall_tilt = fall_tilt

    def step(self, tau: np.ndarray) -> tuple[bool, bool]:
        """``ctrl`` = tau, ``decimation`` x ``mj_step``, then the failure check."""
        perm = self._ctrl_of_tau
        self.data.ctrl[:] = tau if perm is None else np.asarray(tau)[perm]
        for _ in range(self._decimation):
            mujoco.mj_step(self.model, self.data)
        return self._failure()

    def _failure(self) -> tuple[bool, bool]:
        """(fell, diverged) of the current state; a divergence counts as a fall."""
        d = self.data
        bad_warning = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        if bad_warning or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return True, True
        com_z = float(d.subtree_com[1, 2])
        up_z = float(d.xmat[self._pelvis, 8])  # z component of the pelvis z axis
        tilt = math.acos(max(-1.0, min(1.0, up_z)))
        return com_z < self._fall_com_height or tilt > self._fall_tilt, False

    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimator: pinocchio (q, v) of the simulated robot."""
        if self._map is not None:
            return self._map.mj_to_pin(self.data.qpos, self.data.qvel)
        return mj_to_pin(self.data.qpos, self.data.qvel)

    def measure(self) -> Measured:
        """The sole contacts of the current MuJoCo state."""
        return self.sensor.measure(self.model, self.data)


class NativeStepper:
    """The step backend in C++: ``etsc_gym._native.Stepper`` on the simulation's MjModel/MjData.

    The Stepper holds the two by address, so a copy of the simulation makes its own.
    Arguments as :class:`PythonStepper`'s; a described robot's `state_map` gives the Stepper
    its joint order (the qpos / qvel index of each pinocchio q / v entry, the τ index of each
    actuator), as :class:`PythonStepper` permutes.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        sensor: ContactSensor,
        pelvis: int,
        decimation: int,
        fall_com_height: float,
        fall_tilt: float,
        state_map: StateMap | None = None,
    ) -> None:
        order: dict[str, np.ndarray] = {}
        if state_map is not None:
            order = {
                "qpos_of_q": np.ascontiguousarray(state_map.mj_of_pin_q, dtype=np.int64),
                "qvel_of_v": np.ascontiguousarray(state_map.mj_of_pin_v, dtype=np.int64),
                "tau_of_ctrl": np.ascontiguousarray(
                    np.asarray(state_map.pin_v) - 6, dtype=np.int64
                ),
            }
        self._stepper = native_module().Stepper(
            model,
            data,
            sensor.geom_foot,
            sensor.sole_site_ids,
            pelvis,
            decimation,
            fall_com_height,
            fall_tilt,
            **order,
        )

    def step(self, tau: np.ndarray) -> tuple[bool, bool]:
        """ctrl, the MuJoCo steps and the failure check in C++; returns (fell, diverged)."""
        fell, diverged = self._stepper.step(tau)
        return bool(fell), bool(diverged)

    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimator: pinocchio (q, v) of the simulated robot."""
        return self._stepper.pin_state()

    def measure(self) -> Measured:
        """The sole contacts of the current MuJoCo state (the Python sensor's loop in C++)."""
        left, right, wrenches = self._stepper.measure()
        wrenches.flags.writeable = False
        return Measured(in_contact=(left, right), wrenches=wrenches)

    def run_ticks(
        self,
        controller: NativeController,
        plan: TickPlan,
        push_body: int,
        row0: int,
        n: int,
        xdd_residual: np.ndarray | None,
        tau_max: np.ndarray | None = None,
    ) -> NativeRun:
        """Up to `n` whole control ticks in one call of ``etsc_gym._native.run_ticks``.

        Args:
            controller: the active (native) controller.
            plan: the references and pushes of the ticks ahead.
            push_body: the pushed body's id, -1 for none.
            row0: the plan row of the first tick.
            n: ticks to run.
            xdd_residual: optional (nv,) residual δẍ_E added at every tick.
            tau_max: the (n,) motor limits [N m]: with them the run also computes its step
                summary in C++ (``etsc_gym._native.run_step``, :attr:`NativeRun.summary`).
        """
        robot = controller.robot
        layout = native_run_layout(robot.n, robot.r)
        out = np.empty((n, layout.width))
        mod = run_module()
        summary: np.ndarray | None = None
        if tau_max is None:
            result = mod.run_ticks(
                controller._core,
                self._stepper,
                plan.times,
                plan.flat,
                plan.planned,
                plan.push,
                plan.push_on,
                push_body,
                row0,
                n,
                xdd_residual,
                out,
            )
        else:
            summary = np.empty(SUMMARY_WIDTH)
            result = mod.run_step(
                controller._core,
                self._stepper,
                plan.times,
                plan.flat,
                plan.planned,
                plan.foot_positions,
                plan.push,
                plan.push_on,
                push_body,
                row0,
                n,
                xdd_residual,
                tau_max,
                out,
                summary,
            )
            summary.flags.writeable = False
        ticks, fell, diverged, has_output, mode, stop, contact, wrenches = result
        rows = out[:ticks]
        last_output: ControlOutput | None = None
        if has_output and ticks:
            last_output = controller.last_tick_output(MODE_FEET[mode])
        measured: Measured | None = None
        if ticks and rows[:, layout.slices["measured"]].any():
            w = np.array(wrenches).reshape(2, 6)
            w.flags.writeable = False
            measured = fast_frozen(
                Measured, {"in_contact": (bool(contact[0]), bool(contact[1])), "wrenches": w}
            )
        # Every field, computed here: the records without their generated __init__ (frozen.py).
        return fast_frozen(
            NativeRun,
            {
                "ticks": int(ticks),
                "fell": bool(fell),
                "diverged": bool(diverged),
                "rows": rows,
                "planned": plan.planned[row0 : row0 + ticks].astype(bool),
                "feet": plan.foot_positions[row0 : row0 + ticks],
                "last_output": last_output,
                "measured": measured,
                "time_mismatch": stop == "time mismatch",
                "summary": summary,
            },
        )
