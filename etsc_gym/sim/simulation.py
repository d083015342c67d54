"""The simulation loop: MuJoCo at 1 kHz, a controller at 500 Hz (docs/simulation.md).

The simulation owns the control tick (:meth:`MarchSimulation.control_step`): the reference from
its planner, the contact measurement, the pushes of the episode, the controller, the MuJoCo
steps and the failure check; it returns one frozen :class:`TickRecord` of the tick. Users (the
environments, the study) read records and the read-only accessors (:meth:`MarchSimulation.observe`,
:attr:`MarchSimulation.time`, ...), the way dm_control's Task reads its Physics.

The controller reads the base pose and velocity from the simulator (the paper's ideal IMU and
estimator) and the joint states, and uses only its pinocchio model: it never reads MuJoCo's own
dynamics quantities. Its torque is held over the MuJoCo steps of one control period. Contact
wrenches measured in MuJoCo are logged so δ_C = λ̃^opt - λ̃ can be reported.

A simulation failure (non-finite state, MuJoCo's divergence warning) ends the run cleanly:
:attr:`MarchSimulation.diverged` is set, never an exception.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np

from etsc_gym.control.config import ControllerConfig, Gains
from etsc_gym.control.controller import ControlOutput
from etsc_gym.control.native import (
    MODE_FEET,
    Controller,
    NativeController,
    make_controller,
    native_module,
    resolve_backend,
)
from etsc_gym.control.planner import (
    InitialPoses,
    MarchConfig,
    MarchPlanner,
    Reference,
    contact_mode,
)
from etsc_gym.dynamics.coordinates import mj_to_pin, pin_to_mj
from etsc_gym.dynamics.coupling import coupling
from etsc_gym.dynamics.state import compute_state
from etsc_gym.model.paths import mjcf_path
from etsc_gym.model.robot import FOOT_FRAMES, Robot, load_robot
from etsc_gym.sim.actuators import load_model
from etsc_gym.sim.randomization import EpisodeDraw, Pushes


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings.

    Attributes:
        control_decimation: MuJoCo steps per control tick (MuJoCo 1 kHz / 2 = 500 Hz); the
            tick, decimation x the MJCF's timestep (1 ms), must equal the controllers'
            ``ControllerConfig.control_dt`` (checked by :class:`MarchSimulation`).
        fall_com_height: the run counts as a fall when the CoM drops below this height [m].
        fall_tilt: ... or when the base tilts more than this from upright [rad].
        floor_friction: sliding friction coefficient of the floor and feet in MuJoCo.
        actuator_time_constant: first-order lag T of every motor [s], >= 0
            (:mod:`etsc_gym.sim.actuators`); 0: none, the MJCF as is.
    """

    control_decimation: int = 2
    fall_com_height: float = 0.55
    fall_tilt: float = 0.7
    floor_friction: float = 1.0
    actuator_time_constant: float = 0.0

    def __post_init__(self) -> None:
        if self.control_decimation < 1:
            raise ValueError(
                f"SimConfig.control_decimation must be >= 1, got {self.control_decimation}"
            )
        for name in ("fall_com_height", "fall_tilt", "floor_friction"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"SimConfig.{name} must be > 0, got {value!r}")
        T = self.actuator_time_constant
        if not math.isfinite(T) or T < 0:
            raise ValueError(f"SimConfig.actuator_time_constant must be >= 0 [s], got {T!r}")


@dataclass(frozen=True)
class Measured:
    """Contacts measured in MuJoCo for each foot (left, right); ``wrenches`` is read-only."""

    in_contact: tuple[bool, bool]
    wrenches: np.ndarray  # (2, 6) world axes, about each sole frame origin [N, N m]


@dataclass
class TickLog:
    """Per-control-tick records, appended by :meth:`MarchSimulation.control_step`."""

    records: dict[str, list[np.ndarray | float | str]] = field(default_factory=dict)

    def append(self, **values: np.ndarray | float | str) -> None:
        """Append one value to each named record."""
        for key, value in values.items():
            self.records.setdefault(key, []).append(value)

    def arrays(self) -> dict[str, np.ndarray]:
        """Each record stacked over ticks."""
        return {key: np.asarray(values) for key, values in self.records.items()}

    def __len__(self) -> int:
        return len(next(iter(self.records.values()), []))


@dataclass(frozen=True)
class TickRecord:
    """One control tick of :meth:`MarchSimulation.control_step` (all arrays read-only).

    Attributes:
        t: simulated time at the start of the tick [s].
        output: the controller's output of the tick (torques, errors, QP result).
        reference: the reference the controller tracked.
        measured_before: the contacts measured before the tick (the controller's).
        measured: the contacts measured after the tick; None when the tick diverged. Like the
            sole positions and velocities, MuJoCo's derived quantities after ``mj_step``: those
            of the forward pass of the tick's last MuJoCo step (1 ms before its end time).
        sole_positions: (2, 3) sole origins (left, right) after the tick [m], world; None when
            the tick diverged.
        sole_velocities: (2, 3) linear velocities of the sole origins after the tick [m/s],
            world axes; None when the tick diverged.
        push_force: (3,) external force on the pushed body during the tick [N], world; None
            when no push acted.
        fell, diverged: the simulation's state after the tick.
    """

    t: float
    output: ControlOutput
    reference: Reference
    measured_before: Measured
    measured: Measured | None
    sole_positions: np.ndarray | None
    sole_velocities: np.ndarray | None
    push_force: np.ndarray | None
    fell: bool
    diverged: bool


#: The per-tick row of :class:`TicksRecord` (and of ``etsc_gym._native.run_ticks``, which is
#: checked to agree): (name, width) in order.
RUN_COLUMNS: tuple[tuple[str, int], ...] = (
    ("t", 1),  # start time of the tick [s]
    ("com_error", 3),  # e_G = x_G,d - x_G [m]
    ("null_rate", 4),  # ė_N [1/s]
    ("tau", 22),  # the applied torque [N m]
    ("measured", 1),  # 1: the tick did not diverge (the columns after the tick are valid)
    ("in_contact", 2),  # feet touching after the tick (left, right), 0/1
    ("sole_positions", 6),  # (2, 3) sole origins after the tick [m], world
    ("sole_velocities", 6),  # (2, 3) their linear velocities [m/s], world axes
    ("push_active", 1),  # 1: a push acted during the tick
    ("push_force", 3),  # its force [N], world (zeros if none)
)
RUN_WIDTH = sum(width for _, width in RUN_COLUMNS)
#: Column name -> its slice of a row.
RUN_SLICES: dict[str, slice] = {}
for _i, (_name, _width) in enumerate(RUN_COLUMNS):
    _start = sum(w for _, w in RUN_COLUMNS[:_i])
    RUN_SLICES[_name] = slice(_start, _start + _width)


@dataclass(frozen=True, eq=False)
class TicksRecord:
    """The control ticks of one :meth:`MarchSimulation.run_ticks` call.

    ``rows`` holds one :data:`RUN_COLUMNS` row per tick run (k rows, read-only); the properties
    are views of its columns. The plan's side of each tick is in ``planned_contact`` (k, 2)
    and ``foot_references`` (k, 2, 3) [m].

    Attributes:
        rows: (k, RUN_WIDTH).
        planned_contact: (k, 2) bool, the feet planned in contact during each tick.
        foot_references: (k, 2, 3) the planned sole origins of each tick [m].
        last_output: the controller output of the last tick that completed (None if none).
        last_measured: the contacts measured after the last tick that did not diverge.
        fell, diverged: the simulation's state after the last tick.
    """

    rows: np.ndarray
    planned_contact: np.ndarray
    foot_references: np.ndarray
    last_output: ControlOutput | None
    last_measured: Measured | None
    fell: bool
    diverged: bool

    def _column(self, name: str) -> np.ndarray:
        return self.rows[:, RUN_SLICES[name]]

    @property
    def ticks(self) -> int:
        """Ticks run."""
        return int(self.rows.shape[0])

    @property
    def t(self) -> np.ndarray:
        """(k,) start time of each tick [s]."""
        return self.rows[:, 0]

    @property
    def com_error(self) -> np.ndarray:
        """(k, 3) e_G [m]."""
        return self._column("com_error")

    @property
    def null_rate(self) -> np.ndarray:
        """(k, r) ė_N [1/s]."""
        return self._column("null_rate")

    @property
    def tau(self) -> np.ndarray:
        """(k, n) the applied torques [N m]."""
        return self._column("tau")

    @property
    def measured(self) -> np.ndarray:
        """(k,) bool: the tick did not diverge (contacts and soles after it are valid)."""
        return self._column("measured")[:, 0] > 0.5

    @property
    def in_contact(self) -> np.ndarray:
        """(k, 2) bool: the feet touching after each tick."""
        return self._column("in_contact") > 0.5

    @property
    def sole_positions(self) -> np.ndarray:
        """(k, 2, 3) sole origins after each tick [m]."""
        return self._column("sole_positions").reshape(-1, 2, 3)

    @property
    def sole_velocities(self) -> np.ndarray:
        """(k, 2, 3) linear velocities of the sole origins after each tick [m/s]."""
        return self._column("sole_velocities").reshape(-1, 2, 3)

    @property
    def push_active(self) -> np.ndarray:
        """(k,) bool: a push acted during the tick."""
        return self._column("push_active")[:, 0] > 0.5

    @property
    def push_force(self) -> np.ndarray:
        """(k, 3) the push force of each tick [N] (zeros if none)."""
        return self._column("push_force")

    @staticmethod
    def row_of(record: TickRecord) -> np.ndarray:
        """The :data:`RUN_COLUMNS` row of one :meth:`MarchSimulation.control_step` record."""
        row = np.zeros(RUN_WIDTH)
        out = record.output
        row[0] = record.t
        row[RUN_SLICES["com_error"]] = out.e[0:3]
        row[RUN_SLICES["null_rate"]] = out.e_N_dot
        row[RUN_SLICES["tau"]] = out.tau
        if record.measured is not None:
            assert record.sole_positions is not None and record.sole_velocities is not None
            row[RUN_SLICES["measured"]] = 1.0
            row[RUN_SLICES["in_contact"]] = record.measured.in_contact
            row[RUN_SLICES["sole_positions"]] = record.sole_positions.ravel()
            row[RUN_SLICES["sole_velocities"]] = record.sole_velocities.ravel()
        if record.push_force is not None:
            row[RUN_SLICES["push_active"]] = 1.0
            row[RUN_SLICES["push_force"]] = record.push_force
        return row


_RUN_MODULE: Any = None


def _joined(arrays: list[np.ndarray], empty: np.ndarray) -> np.ndarray:
    """The arrays stacked along axis 0 (the one array itself, `empty` for none)."""
    if len(arrays) == 1:
        return arrays[0]
    return np.concatenate(arrays) if arrays else empty


def _run_module() -> Any:
    """``etsc_gym._native``, checked once to write the rows of :data:`RUN_COLUMNS`."""
    global _RUN_MODULE
    if _RUN_MODULE is None:
        mod = native_module()
        if tuple(tuple(c) for c in mod.RUN_COLUMNS) != RUN_COLUMNS:
            raise ImportError(
                "etsc_gym._native writes another run_ticks row layout than etsc_gym.sim reads; "
                "rebuild it (`pip install -e . --no-build-isolation`)"
            )
        _RUN_MODULE = mod
    return _RUN_MODULE


@dataclass(frozen=True, eq=False)
class _TickPlan:
    """The references and pushes of the ticks ahead, for ``_native.run_ticks``.

    Row 0 is tick ``tick0``; the times are those MuJoCo reaches, bit for bit.
    """

    tick0: int
    times: np.ndarray
    flat: np.ndarray
    planned: np.ndarray  # (rows, 2) uint8
    foot_positions: np.ndarray  # (rows, 2, 3)
    push: np.ndarray
    push_on: np.ndarray  # (rows,) uint8


@dataclass(frozen=True)
class SimObservation:
    """What an observer reads of the current state (copies, read-only arrays).

    Attributes:
        time: simulated time [s].
        joint_positions: (n,) q [rad], paper joint order; joint_velocities: (n,) q̇ [rad/s].
        base_rotation: (3, 3) world-from-base rotation R_B.
        base_angular_velocity: (3,) ω_B in the base frame [rad/s] (an IMU's).
        null_error_integral: (r,) the active controller's integrator ∫ė_N dt.
        reference: the plan at the current time (the next tick's); None if the time is not
            finite (a diverged simulation).
    """

    time: float
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    base_rotation: np.ndarray
    base_angular_velocity: np.ndarray
    null_error_integral: np.ndarray
    reference: Reference | None


def _frozen_copy(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


class MarchSimulation:
    """The robot in MuJoCo, marching in place under one controller (Sec. 4).

    Args:
        controller: the controller's configuration (its kind is the active controller).
        march: the plan's configuration.
        sim: the simulation settings.
        robot: the pinocchio model (default: the shipped robot).
        log: record every tick in :attr:`log` (the study's per-tick arrays).
        log_coupling: also record ‖Λ̃_N‖ and ‖Γ̃_N‖ per tick (slower).
        backend: "python" or "native": with "native" the controllers are the compiled tick
            and the sensing, contact measurement, MuJoCo stepping and failure check of each tick
            run in C++ on this object's MjData (``etsc_gym._native.Stepper``); None reads
            ``ETSC_GYM_BACKEND`` (:func:`etsc_gym.control.native.resolve_backend`).

    Raises:
        ValueError: when ``sim.control_decimation`` x the MJCF's timestep differs from
            ``controller.control_dt`` (the controller would integrate with another period
            than the one simulated).
    """

    def __init__(
        self,
        controller: ControllerConfig | None = None,
        march: MarchConfig | None = None,
        sim: SimConfig | None = None,
        robot: Robot | None = None,
        log: bool = True,
        log_coupling: bool = False,
        backend: str | None = None,
    ) -> None:
        self.backend = resolve_backend(backend)
        self.robot = robot if robot is not None else load_robot()
        self.sim_config = sim if sim is not None else SimConfig()
        self.march_config = march if march is not None else MarchConfig()
        self.model = load_model(mjcf_path(), self.sim_config.actuator_time_constant)
        self.model.geom_friction[:, 0] = self.sim_config.floor_friction
        self.data = mujoco.MjData(self.model)
        config = controller if controller is not None else ControllerConfig()
        self._check_tick(config)
        self._controller_config = config
        self._controllers: dict[str, Controller] = {
            config.kind: make_controller(self.robot, config, self.backend)
        }
        self._active = self._controllers[config.kind]
        self._probes: dict[str, Controller] = {}
        self._qp_failures_at_reset: dict[str, int] = {}
        self._log_enabled = log
        self._log_coupling = log_coupling
        self._geom_foot = self._contact_geoms()
        self._sole_sites = np.array([self.model.site(name).id for name in FOOT_FRAMES])
        self._sole_site_ids = tuple(int(i) for i in self._sole_sites)
        self._site_vel = np.zeros(6)  # mj_objectVelocity's output
        self._pelvis = self.model.body("pelvis").id
        self._f6 = np.zeros(6)  # one contact's force in its contact frame (mj_contactForce)
        self._measured: Measured | None = None  # measure_contacts() of the current state ...
        self._measured_key: tuple[int, float] | None = None  # ... and its (tick, time)
        self._pin_data = self.robot.model.createData()
        self._stepper: Any = self._make_stepper()
        self._renderer: mujoco.Renderer | None = None
        self._renderer_size: tuple[int, int] = (0, 0)
        self._renderer_finalizer: weakref.finalize[Any, Any] | None = None
        self._init_randomization()
        self.reset()

    def _make_stepper(self) -> Any:
        """The C++ step (``etsc_gym._native.Stepper``) on this object's MjModel/MjData, or None.

        None with ``backend="python"``. The Stepper holds the two by address, so a copy of the
        simulation makes its own (:meth:`__setstate__`).
        """
        if self.backend != "native":
            return None
        return native_module().Stepper(
            self.model,
            self.data,
            self._geom_foot,
            self._sole_site_ids,
            self._pelvis,
            self.sim_config.control_decimation,
            self.sim_config.fall_com_height,
            self.sim_config.fall_tilt,
        )

    def __getstate__(self) -> dict[str, Any]:
        """All but the renderer (a GL context), scratch data and the native Stepper.

        A copy continues bitwise, on either backend: the native controllers pickle their C++
        core's state (:meth:`NativeController.__getstate__`), and the Stepper, bound to the
        MjModel/MjData by address, is rebuilt on the copy's own ones.
        """
        state = self.__dict__.copy()
        state.update(_renderer=None, _renderer_size=(0, 0), _renderer_finalizer=None)
        state["_pin_data"] = None  # scratch, recomputed wherever it is used
        state["_stepper"] = None  # rebuilt by __setstate__
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore `state`; a native simulation builds its Stepper (ImportError without it)."""
        self.__dict__.update(state)
        self._pin_data = self.robot.model.createData()
        self._stepper = self._make_stepper()

    # ------------------------------------------------------------------ set-up
    def _check_tick(self, config: ControllerConfig) -> None:
        tick = self.model.opt.timestep * self.sim_config.control_decimation
        if not math.isclose(tick, config.control_dt, rel_tol=1e-9, abs_tol=0.0):
            raise ValueError(
                f"SimConfig.control_decimation={self.sim_config.control_decimation} x the MJCF "
                f"timestep {self.model.opt.timestep:g} s = {tick:g} s must equal "
                f"ControllerConfig.control_dt={config.control_dt:g} s (the controller integrates "
                f"over control_dt); use control_decimation="
                f"{config.control_dt / self.model.opt.timestep:g} or control_dt={tick:g}"
            )

    def _init_randomization(self) -> None:
        """Remember the nominal MuJoCo model arrays that an :class:`EpisodeDraw` overwrites."""
        model = self.model
        # Friction: every colliding geom, i.e. the floor and the 8 sole contact points (MuJoCo
        # takes the larger coefficient of a contact pair's two geoms).
        self._friction_geoms = np.flatnonzero(
            (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        )
        self._nominal_friction = model.geom_friction[self._friction_geoms, 0].copy()
        self._nominal_mass = model.body_mass.copy()
        self._nominal_inertia = model.body_inertia.copy()
        self._mass_modified = False
        self._const_data = mujoco.MjData(model)  # scratch data of mj_setConst
        self._pushes = Pushes.none()
        self._push_body = -1
        self.draw: EpisodeDraw | None = None

    def _contact_geoms(self) -> np.ndarray:
        """Per MuJoCo geom, the foot (0 left, 1 right) of a sole contact point, else -1."""
        geom_foot = np.full(self.model.ngeom, -1, dtype=np.intp)
        for k, side in enumerate(("left", "right")):
            body = self.model.body(f"{side}_foot").id
            for g in range(self.model.ngeom):
                if self.model.geom_bodyid[g] == body and self.model.geom_contype[g]:
                    geom_foot[g] = k
        if np.count_nonzero(geom_foot >= 0) != 8:
            raise ValueError(f"expected 4 contact geoms per foot, found {np.sum(geom_foot >= 0)}")
        return geom_foot

    # ------------------------------------------------------------------ read-only state
    @property
    def dt(self) -> float:
        """Duration of one control tick [s]."""
        return float(self.model.opt.timestep * self.sim_config.control_decimation)

    @property
    def time(self) -> float:
        """Simulated time since reset [s]."""
        return float(self.data.time)

    @property
    def controller(self) -> Controller:
        """The active controller (read it; switch with :meth:`set_controller`)."""
        return self._active

    def controller_by_kind(self, kind: str) -> Controller:
        """The held controller of this kind (KeyError if none was made)."""
        return self._controllers[kind]

    @property
    def n_bodies(self) -> int:
        """MuJoCo bodies, the world body included."""
        return int(self.model.nbody)

    @property
    def controller_kind(self) -> str:
        """The active controller's kind."""
        return self._active.kind

    @property
    def controller_kinds(self) -> tuple[str, ...]:
        """The kinds of the controllers held (the active one and those switched to)."""
        return tuple(self._controllers)

    @property
    def gains(self) -> Gains:
        """The active controller's gains."""
        return self._active.gains

    @property
    def qp_failures(self) -> int:
        """Contact-QP failures since the last :meth:`reset`, all held controllers."""
        return sum(
            c.qp.failures - self._qp_failures_at_reset.get(k, 0)
            for k, c in self._controllers.items()
        )

    @property
    def pushes(self) -> Pushes:
        """The pushes of this episode."""
        return self._pushes

    @property
    def episode_duration(self) -> float:
        """The plan's duration [s]."""
        return float(self.planner.duration)

    def reference_at(self, t: float) -> Reference:
        """The plan at time t [s]."""
        return self.planner.reference(t)

    def observe(self) -> SimObservation:
        """The current joint and base state, the integrator and the plan now (copies)."""
        d = self.data
        t = float(d.time)
        return SimObservation(
            time=t,
            joint_positions=_frozen_copy(d.qpos[7:]),
            joint_velocities=_frozen_copy(d.qvel[6:]),
            base_rotation=_frozen_copy(d.xmat[self._pelvis].reshape(3, 3)),
            base_angular_velocity=_frozen_copy(d.qvel[3:6]),
            null_error_integral=_frozen_copy(self._active.e_N_int),
            reference=self.planner.reference(t) if math.isfinite(t) else None,
        )

    # ------------------------------------------------------------------ controllers
    def set_controller(self, kind: str) -> None:
        """Make the controller of this kind active.

        It is made on first use, with this simulation's controller configuration and the kind
        changed (one per kind, the same ``Robot``). A controller that becomes active is reset
        before its first tick: its null-space integrator ∫ė_N, its ẍ_N,d history and its QP
        warm starts are forgotten. Switching to the active kind does nothing.
        """
        if kind == self._active.kind:
            return
        controller = self._controllers.get(kind)
        if controller is None:
            config = replace(self._controller_config, kind=kind)  # ValueError for a bad kind
            controller = make_controller(self.robot, config, self.backend)
            self._controllers[kind] = controller
        self._active = controller
        controller.reset()

    def set_gains(self, gains: Gains, kind: str | None = None) -> None:
        """Use these gains from the next tick on, in the active controller (or in ``kind``'s)."""
        if kind is None:
            self._active.set_gains(gains)
            return
        if kind not in self._controllers:
            raise ValueError(f"no controller of kind {kind!r}; held: {self.controller_kinds}")
        self._controllers[kind].set_gains(gains)

    def probe(self) -> ControlOutput | None:
        """The active controller's law at the current state, evaluated by a separate controller.

        The probe has the active controller's configuration and gains and a fresh integrator;
        the active controller and the simulation are untouched. None when the evaluation fails.
        """
        active = self._active
        probe = self._probes.get(active.kind)
        if probe is None:
            probe = make_controller(self.robot, active.config, self.backend)
            self._probes[active.kind] = probe
        probe.reset()
        probe.set_gains(active.gains)
        q, v = self.pin_state()
        ref = self.planner.reference(self.time)
        mode = contact_mode(ref.planned_contact, self.measure_contacts().in_contact)
        feet = tuple(k for k in (0, 1) if mode[k])
        try:
            return probe.compute(q, v, ref, feet)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            return None

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        q: np.ndarray | None = None,
        v: np.ndarray | None = None,
        march: MarchConfig | None = None,
        draw: EpisodeDraw | None = None,
    ) -> None:
        """Put the robot at (q, v) (default: standing still) and plan the march from there.

        Args:
            q: pinocchio configuration (default: ``Robot.q_stand``).
            v: pinocchio velocity (default: at rest).
            march: a new plan configuration (default: keep the current one).
            draw: this episode's randomization: the nominal masses and friction are restored,
                then the draw's applied (masses and inertias scaled, ``mj_setConst`` updating
                the derived constants; the friction of the floor and the soles), the plan's
                touchdown speed set to ``draw.touchdown_velocity`` and the pushes applied at
                each tick by :meth:`control_step`. None: the nominal model, no pushes.

        Every held controller is reset (integrator, ẍ_N,d history, QP warm starts).
        """
        if march is not None:
            self.march_config = march
        self._apply_draw(draw)
        q0 = self.robot.q_stand if q is None else q
        v0 = np.zeros(self.robot.nv) if v is None else v
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = pin_to_mj(q0, v0)
        mujoco.mj_forward(self.model, self.data)
        s = compute_state(self.robot, self._pin_data, q0, v0)
        initial = InitialPoses(
            com=s.p_G.copy(),
            base_rotation=s.R_B.copy(),
            foot_positions=(s.foot_poses[0].translation.copy(), s.foot_poses[1].translation.copy()),
            foot_rotations=(s.foot_poses[0].rotation.copy(), s.foot_poses[1].rotation.copy()),
            hand_positions=(s.hand_positions[0].copy(), s.hand_positions[1].copy()),
        )
        self.initial = initial
        self.planner = MarchPlanner(self.march_config, initial)
        for c in self._controllers.values():
            c.reset()
        self._qp_failures_at_reset = {k: c.qp.failures for k, c in self._controllers.items()}
        self.log = TickLog()
        self.fell = False
        self.diverged = False
        self.last_output: ControlOutput | None = None
        self._tick = 0
        self._measured = None
        self._plan: _TickPlan | None = None  # the native run_ticks' plan, made on first use
        self._set_push(self.time)

    def _apply_draw(self, draw: EpisodeDraw | None) -> None:
        model = self.model
        scale = None if draw is None else draw.mass_scale
        if scale is not None and scale.shape != (model.nbody,):
            raise ValueError(
                f"EpisodeDraw.mass_scale has shape {scale.shape}, expected ({model.nbody},) "
                "(one factor per MuJoCo body, the world body included)"
            )
        if scale is not None or self._mass_modified:
            model.body_mass[:] = self._nominal_mass
            model.body_inertia[:] = self._nominal_inertia
            if scale is not None:
                model.body_mass[:] = self._nominal_mass * scale
                model.body_inertia[:] = self._nominal_inertia * scale[:, None]
            # Body sub-tree masses, inverse weights (constraint softness), mean inertia.
            mujoco.mj_setConst(model, self._const_data)
            self._mass_modified = scale is not None
        model.geom_friction[self._friction_geoms, 0] = self._nominal_friction
        if draw is not None and draw.friction is not None:
            model.geom_friction[self._friction_geoms, 0] = draw.friction
        self._pushes = Pushes.none() if draw is None else draw.pushes
        self._push_body = model.body(self._pushes.body).id if len(self._pushes) else -1
        if draw is not None and draw.touchdown_velocity != self.march_config.touchdown_velocity:
            self.march_config = replace(
                self.march_config, touchdown_velocity=draw.touchdown_velocity
            )
        self.draw = draw

    @property
    def nominal_friction(self) -> float:
        """The floor's friction coefficient when no draw changes it."""
        return float(self._nominal_friction[0])

    @property
    def total_mass(self) -> float:
        """Total mass of the simulated robot now [kg] (a draw may scale it)."""
        return float(self.model.body_mass.sum())

    # ------------------------------------------------------------------ rendering
    def render(self, width: int, height: int, camera: str = "track") -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of the current state from an MJCF camera.

        The offscreen renderer is made on first use (and again for another size) and kept
        until :meth:`close`.
        """
        renderer = self._renderer
        if renderer is None or self._renderer_size != (width, height):
            self.close()
            vis = self.model.vis.global_
            vis.offwidth = max(int(vis.offwidth), width)
            vis.offheight = max(int(vis.offheight), height)
            renderer = mujoco.Renderer(self.model, height=height, width=width)
            self._renderer, self._renderer_size = renderer, (width, height)
            # Free the GL context before interpreter shutdown if close() is never called
            # (the renderer's own __del__ fails then under OSMesa).
            self._renderer_finalizer = weakref.finalize(self, renderer.close)
        renderer.update_scene(self.data, camera=camera)
        return np.asarray(renderer.render(), dtype=np.uint8)

    def launch_viewer(self, camera: str = "track") -> Any:
        """A passive ``mujoco.viewer`` on this simulation, looking through an MJCF camera.

        Needs a display; call the handle's ``sync()`` after steps and ``close()`` at the end.
        """
        import mujoco.viewer

        viewer = mujoco.viewer.launch_passive(
            self.model, self.data, show_left_ui=False, show_right_ui=False
        )
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        viewer.cam.fixedcamid = self.model.camera(camera).id
        return viewer

    @property
    def renderer_open(self) -> bool:
        """True while an offscreen renderer is held (after :meth:`render`, until :meth:`close`)."""
        return self._renderer is not None

    def close(self) -> None:
        """Release the offscreen renderer (if one was made)."""
        if self._renderer_finalizer is not None:
            self._renderer_finalizer()
        self._renderer = None
        self._renderer_finalizer = None

    # ------------------------------------------------------------------ sensing
    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimator: pinocchio (q, v) of the simulated robot."""
        if self._stepper is not None:
            return self._stepper.pin_state()
        return mj_to_pin(self.data.qpos, self.data.qvel)

    def measure_contacts(self) -> Measured:
        """Which feet touch the floor, and each foot's contact wrench about its sole origin.

        A foot touches when one of its sole points has a contact that pushes it up. The
        contact normal points from geom1 to geom2, so the force on the robot is +f when the
        sole point is geom2 and -f when it is geom1. The result is computed once per simulated
        state (the loop and the environments both ask for it after a tick) and returned again
        while the tick count and ``data.time`` are unchanged; treat it as read-only.
        """
        d = self.data
        key = (self._tick, float(d.time))
        if self._measured is not None and self._measured_key == key:
            return self._measured
        if self._stepper is not None:  # the same loop in C++
            left, right, native_wrenches = self._stepper.measure()
            native_wrenches.flags.writeable = False
            measured = Measured(in_contact=(left, right), wrenches=native_wrenches)
            self._measured, self._measured_key = measured, key
            return measured
        sums = [[0.0] * 6, [0.0] * 6]
        touching = [False, False]
        if d.ncon:
            # A handful of contacts: Python floats beat numpy's per-call overhead here.
            con = d.contact
            geoms = con.geom
            foot1, foot2 = self._geom_foot[geoms[:, 0]], self._geom_foot[geoms[:, 1]]
            idx = np.flatnonzero((foot1 >= 0) | (foot2 >= 0)).tolist()
            if idx:
                frames = con.frame[idx].tolist()
                positions = con.pos[idx].tolist()
                soles = d.site_xpos[self._sole_sites].tolist()
                feet1, feet2 = foot1[idx].tolist(), foot2[idx].tolist()
                f6 = self._f6
                for j, i in enumerate(idx):
                    k, sign = (feet1[j], -1.0) if feet1[j] >= 0 else (feet2[j], 1.0)
                    mujoco.mj_contactForce(self.model, d, i, f6)
                    c0, c1, c2 = f6[0:3].tolist()
                    a = frames[j]  # rows: the contact normal and the two tangents
                    fx = sign * (a[0] * c0 + a[3] * c1 + a[6] * c2)
                    fy = sign * (a[1] * c0 + a[4] * c1 + a[7] * c2)
                    fz = sign * (a[2] * c0 + a[5] * c1 + a[8] * c2)
                    if fz <= 0.0:
                        continue
                    touching[k] = True
                    p, o = positions[j], soles[k]
                    rx, ry, rz = p[0] - o[0], p[1] - o[1], p[2] - o[2]
                    w = sums[k]
                    w[0] += fx
                    w[1] += fy
                    w[2] += fz
                    w[3] += ry * fz - rz * fy
                    w[4] += rz * fx - rx * fz
                    w[5] += rx * fy - ry * fx
        wrenches = np.array(sums)
        wrenches.flags.writeable = False
        measured = Measured(in_contact=(touching[0], touching[1]), wrenches=wrenches)
        self._measured, self._measured_key = measured, key
        return measured

    def _check_failure(self) -> None:
        d = self.data
        bad_warning = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        if bad_warning or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            self.diverged = True
            self.fell = True
            return
        com_z = float(d.subtree_com[1, 2])
        up_z = float(d.xmat[self._pelvis, 8])  # z component of the pelvis z axis
        tilt = math.acos(max(-1.0, min(1.0, up_z)))
        if com_z < self.sim_config.fall_com_height or tilt > self.sim_config.fall_tilt:
            self.fell = True

    def _set_push(self, t: float) -> np.ndarray | None:
        """Set the pushed body's applied force to the push acting at time t (zero if none)."""
        if not len(self._pushes):
            return None
        force = self._pushes.force_at(t)
        xfrc = self.data.xfrc_applied[self._push_body]
        xfrc[:] = 0.0
        if force is not None:
            xfrc[:3] = force
        return force

    def _soles(self) -> tuple[np.ndarray, np.ndarray]:
        """Sole origins (2, 3) [m] and their linear velocities (2, 3) [m/s], world axes."""
        d, vel = self.data, self._site_vel
        velocities = np.empty((2, 3))
        for k, site in enumerate(self._sole_site_ids):
            mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
            velocities[k] = vel[3:6]
        positions = d.site_xpos[self._sole_sites]  # fancy indexing: a copy
        positions.flags.writeable = False
        velocities.flags.writeable = False
        return positions, velocities

    # ------------------------------------------------------------------ stepping
    @property
    def done(self) -> bool:
        """True after a fall or a divergence."""
        return self.fell or self.diverged

    def control_step(
        self, xdd_residual: np.ndarray | None = None, *, reference: Reference | None = None
    ) -> TickRecord | None:
        """One controller tick followed by ``control_decimation`` MuJoCo steps.

        The push of the episode acting at the tick's start time is set on its body before the
        MuJoCo steps and the force of the new time after them (so a push is cleared as soon as
        its window is over).

        Args:
            xdd_residual: optional residual δẍ_E (n + 6) added to the controller's ẍ_E^ref.
            reference: a reference to use instead of the planner's at this time.

        Returns the tick's record, or None when the simulation has ended (fall or divergence)
        or the controller failed on this tick (which sets :attr:`diverged`).
        """
        if self.done:
            return None
        t = self.time
        q, v = self.pin_state()
        ref = self.planner.reference(t) if reference is None else reference
        push = self._set_push(t)
        measured = self.measure_contacts()
        mode = contact_mode(ref.planned_contact, measured.in_contact)
        feet = tuple(k for k in (0, 1) if mode[k])
        try:
            out = self._active.compute(q, v, ref, feet, xdd_residual)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            self.diverged = True
            self.fell = True
            return None
        if not np.all(np.isfinite(out.tau)):
            self.diverged = True
            self.fell = True
            return None
        if self._stepper is not None:  # ctrl, the MuJoCo steps and the failure check in C++
            fell, diverged = self._stepper.step(out.tau)
            self.fell = self.fell or fell or diverged
            self.diverged = self.diverged or diverged
        else:
            self.data.ctrl[:] = out.tau
            for _ in range(self.sim_config.control_decimation):
                mujoco.mj_step(self.model, self.data)
            self._check_failure()
        self.last_output = out
        self._tick += 1
        self._set_push(self.time)
        if self._log_enabled:
            self._record(t, ref, measured, out)
        after: Measured | None = None
        positions = velocities = None
        if not self.diverged:
            after = self.measure_contacts()
            positions, velocities = self._soles()
        return TickRecord(
            t=t,
            output=out,
            reference=ref,
            measured_before=measured,
            measured=after,
            sole_positions=positions,
            sole_velocities=velocities,
            push_force=push,
            fell=self.fell,
            diverged=self.diverged,
        )

    def run_ticks(self, n: int, xdd_residual: np.ndarray | None = None) -> TicksRecord:
        """Up to `n` control ticks with the same residual, as one record.

        The same as :meth:`control_step` called n times, stopping after a tick that fell or
        diverged.

        With the native backend and the log off the ticks run in one call of
        ``etsc_gym._native.run_ticks`` (the twin of this loop, reading the plan's references
        and the pushes from a table made once per episode: :meth:`MarchPlanner.reference_table`,
        :meth:`Pushes.force_table`); otherwise :meth:`control_step` is called n times. Both
        give the same record (tests/test_native_run.py).

        Args:
            n: ticks to run (>= 0).
            xdd_residual: optional residual δẍ_E (n + 6) added to ẍ_E^ref at every tick.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be an int >= 0 (ticks), got {n!r}")
        n = int(n)
        if self._stepper is not None and not self._log_enabled and not self.done:
            return self._run_ticks_native(n, xdd_residual)
        return self._ticks_record(self._control_steps(n, xdd_residual))

    def _control_steps(self, n: int, xdd_residual: np.ndarray | None) -> list[TickRecord]:
        """Up to n :meth:`control_step` records, stopping after a fall or a divergence."""
        records: list[TickRecord] = []
        for _ in range(n):
            record = self.control_step(xdd_residual)
            if record is None:
                break
            records.append(record)
            if record.fell or record.diverged:
                break
        return records

    def _ticks_record(
        self,
        records: list[TickRecord],
        rows: np.ndarray | None = None,
        planned: np.ndarray | None = None,
        feet: np.ndarray | None = None,
        last_measured: Measured | None = None,
        last_output: ControlOutput | None = None,
    ) -> TicksRecord:
        """A :class:`TicksRecord` of native rows (optional) followed by control_step records."""
        parts = [] if rows is None else [rows]
        plan_parts = [] if planned is None else [planned]
        feet_parts = [] if feet is None else [feet]
        for record in records:
            parts.append(TicksRecord.row_of(record)[None])
            plan_parts.append(np.array([record.reference.planned_contact], dtype=bool))
            feet_parts.append(np.stack(record.reference.foot_positions)[None])
            if record.measured is not None:
                last_measured = record.measured
        all_rows = _joined(parts, np.zeros((0, RUN_WIDTH)))
        all_planned = _joined(plan_parts, np.zeros((0, 2), dtype=bool))
        all_feet = _joined(feet_parts, np.zeros((0, 2, 3)))
        for a in (all_rows, all_planned, all_feet):
            a.flags.writeable = False
        if records:
            last_output = records[-1].output
        return TicksRecord(
            rows=all_rows,
            planned_contact=all_planned,
            foot_references=all_feet,
            last_output=last_output,
            last_measured=last_measured,
            fell=self.fell,
            diverged=self.diverged,
        )

    def _tick_plan(self, n: int) -> _TickPlan:
        """The plan of the ticks from now on (rows for the rest of the episode and n more)."""
        plan = self._plan
        if plan is not None and self._tick - plan.tick0 + n < len(plan.times):
            return plan
        dec = self.sim_config.control_decimation
        remaining = max(math.ceil((self.planner.duration - self.time) / self.dt), 0)
        rows = remaining + n + 2
        # The times MuJoCo will reach: mj_step adds the timestep to data.time (a sequential
        # sum, as cumsum's), so the table's times equal the simulation's bit for bit.
        t0 = float(self.data.time)
        steps = np.full(rows * dec + 1, float(self.model.opt.timestep))
        steps[0] = t0
        times = np.cumsum(steps)[::dec][:rows]
        table = self.planner.reference_table(times)
        push, push_on = self._pushes.force_table(times)
        plan = _TickPlan(
            tick0=self._tick,
            times=np.ascontiguousarray(times),
            flat=np.ascontiguousarray(table.flat),
            planned=table.planned_contact.astype(np.uint8),
            foot_positions=table.foot_positions,
            push=np.ascontiguousarray(push),
            push_on=push_on.astype(np.uint8),
        )
        self._plan = plan
        return plan

    def _run_ticks_native(self, n: int, xdd_residual: np.ndarray | None) -> TicksRecord:
        """:meth:`run_ticks` in one call of ``etsc_gym._native.run_ticks``."""
        mod = _run_module()
        controller = self._active
        if not isinstance(controller, NativeController):  # pragma: no cover - made by backend
            raise TypeError("the native run needs the native controller")
        res = None
        if xdd_residual is not None:
            res = np.ascontiguousarray(xdd_residual, dtype=float)
            if res.shape != (self.robot.nv,):
                raise ValueError(
                    f"xdd_residual must have shape ({self.robot.nv},), got {res.shape}"
                )
        plan = self._tick_plan(n)
        row0 = self._tick - plan.tick0
        out = np.empty((n, RUN_WIDTH))
        ticks, fell, diverged, has_output, mode, stop, contact, wrenches = mod.run_ticks(
            controller._core,
            self._stepper,
            plan.times,
            plan.flat,
            plan.planned,
            plan.push,
            plan.push_on,
            self._push_body if len(self._pushes) else -1,
            row0,
            n,
            res,
            out,
        )
        self._tick += ticks
        self.fell = self.fell or fell
        self.diverged = self.diverged or diverged
        rows = out[:ticks]
        planned = plan.planned[row0 : row0 + ticks].astype(bool)
        feet = plan.foot_positions[row0 : row0 + ticks]
        last_output: ControlOutput | None = None
        if has_output and ticks:
            last_output = controller.last_tick_output(MODE_FEET[mode])
            self.last_output = last_output
        measured: Measured | None = None
        if ticks and rows[:, RUN_SLICES["measured"]].any():
            w = np.array(wrenches).reshape(2, 6)
            w.flags.writeable = False
            measured = Measured(in_contact=(bool(contact[0]), bool(contact[1])), wrenches=w)
            if not self.diverged:
                self._measured, self._measured_key = measured, (self._tick, self.time)
        records: list[TickRecord] = []
        if stop == "time mismatch":  # not expected: finish with control_step, plan anew
            self._plan = None
            records = self._control_steps(n - ticks, xdd_residual)
        return self._ticks_record(records, rows, planned, feet, measured, last_output)

    def _record(self, t: float, ref: Reference, measured: Measured, out: ControlOutput) -> None:
        s = out.state
        planned_w = out.lambda_tilde[:12].reshape(2, 6)
        measured_w = measured.wrenches
        self.log.append(
            t=t,
            e=out.e,
            e_dot=out.e_dot,
            com_error=out.e[0:3],
            com=s.p_G,
            com_ref=ref.com,
            zmp_ref=ref.zmp,
            xdot_N=out.xdot_N,
            xdot_N_d=out.xdot_N_d,
            e_N_dot=out.e_N_dot,
            e_N_int=out.e_N_int,
            null_velocity_error_joint=out.null_velocity_error_joint,
            e_N_dot_idc=out.e_N_dot_idc,
            posture_error=np.asarray(self._active.config.q_d)[
                list(self.robot.posture_joint_indices())
            ]
            - s.q[7:][list(self.robot.posture_joint_indices())],
            foot_pos=np.stack([s.foot_poses[0].translation, s.foot_poses[1].translation]),
            foot_ref=np.stack(ref.foot_positions),
            planned_wrench=planned_w,
            measured_wrench=measured_w,
            delta_C=planned_w - measured_w,
            delta_G=out.delta_G,
            tau=out.tau,
            qp_status=out.qp_status,
            qp_solved=float(out.qp_solved),
            planned_contact=np.asarray(ref.planned_contact, dtype=float),
            measured_contact=np.asarray(measured.in_contact, dtype=float),
            qp_feet=np.asarray([k in out.contact_feet for k in (0, 1)], dtype=float),
        )
        if self._log_coupling:
            c = coupling(self.robot, self._pin_data, s, out.space)
            self.log.append(Lambda_N_norm=c.Lambda_norm, Gamma_N_norm=c.Gamma_norm)

    def run(self, duration: float | None = None, progress: object = None) -> TickLog:
        """Run until `duration` (default: the plan's) or a fall; returns the log.

        Args:
            duration: simulated time [s].
            progress: optional callable ``progress(n_ticks_done)`` for a progress bar.
        """
        end = self.planner.duration if duration is None else duration
        n_ticks = round(end / self.dt)
        for _ in range(n_ticks):
            if self.control_step() is None:
                break
            if callable(progress):
                progress(1)
        return self.log
