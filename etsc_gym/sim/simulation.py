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
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from etsc_gym.control.config import ControllerConfig, Gains
from etsc_gym.control.controller import ControlOutput
from etsc_gym.control.march_config import InitialPoses, MarchConfig
from etsc_gym.control.native import Controller, NativeController, resolve_robot_backend
from etsc_gym.control.planner import MarchPlanner
from etsc_gym.control.reference import Reference, contact_mode
from etsc_gym.dynamics.coordinates import pin_to_mj
from etsc_gym.dynamics.coupling import coupling
from etsc_gym.dynamics.state import compute_state
from etsc_gym.model.paths import mjcf_path
from etsc_gym.model.robot import Robot, load_robot
from etsc_gym.robots.maps import StateMap
from etsc_gym.robots.mujoco_model import MujocoRobot, build_mujoco
from etsc_gym.sim.actuators import hold_torque, load_model
from etsc_gym.sim.contacts import ContactSensor, described_contact_geoms
from etsc_gym.sim.controllers import ControllerSet
from etsc_gym.sim.model_draw import NominalModel
from etsc_gym.sim.randomization import EpisodeDraw, Pushes
from etsc_gym.sim.records import (
    Measured,
    RunLayout,
    TickLog,
    TickRecord,
    TicksRecord,
    run_layout,
    ticks_record,
)
from etsc_gym.sim.rendering import OffscreenRenderer, launch_viewer
from etsc_gym.sim.stepping import NativeStepper, PythonStepper, StepBackend
from etsc_gym.sim.tick_plan import TickPlan, tick_plan

#: Standing CoM height of the paper robot [m] (``load_robot().standing_com_height()``).
PAPER_COM_HEIGHT = 0.8071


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

    @classmethod
    def for_robot(cls, robot: Robot, **kwargs: object) -> SimConfig:
        """Settings for `robot`: the paper robot's defaults, the fall height scaled.

        For a robot other than the paper's, ``fall_com_height`` (unless given) is the paper's
        0.55 m scaled by the ratio of the standing CoM heights (0.55 / 0.8071 of the robot's:
        G1 0.456 m, Talos 0.598 m), so that a fall means the same crouch on every robot.
        """
        if not robot.is_paper and "fall_com_height" not in kwargs:
            kwargs["fall_com_height"] = round(
                cls.fall_com_height / PAPER_COM_HEIGHT * robot.standing_com_height(), 4
            )
        return cls(**kwargs)  # type: ignore[arg-type]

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
        robot: the pinocchio model (default: the paper robot). The paper robot is simulated
            from ``assets/humanoid.xml``; a robot built from a description
            (:func:`etsc_gym.model.described.load_robot_for`) from its description's MuJoCo
            build (``etsc_gym.robots.build_mujoco``), its joint order mapped by name.
        log: record every tick in :attr:`log` (the study's per-tick arrays).
        log_coupling: also record ‖Λ̃_N‖ and ‖Γ̃_N‖ per tick (slower).
        backend: "python" or "native": with "native" the controllers are the compiled tick
            and the sensing, contact measurement, MuJoCo stepping and failure check of each tick
            run in C++ on this object's MjData (``etsc_gym._native.Stepper``); None reads
            ``ETSC_GYM_BACKEND`` (:func:`etsc_gym.control.native.resolve_robot_backend`); a
            described robot's native Stepper permutes between MuJoCo's and pinocchio's joint
            order as the Python one does.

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
        self.robot = robot if robot is not None else load_robot()
        self.backend = resolve_robot_backend(self.robot, backend)
        self.sim_config = sim if sim is not None else SimConfig.for_robot(self.robot)
        self.march_config = march if march is not None else MarchConfig()
        self._state_map: StateMap | None = None  # MuJoCo <-> pinocchio of a described robot
        if self.robot.is_paper:
            self.model = load_model(mjcf_path(), self.sim_config.actuator_time_constant)
            sensor = ContactSensor(self.model)
            self._pelvis = self.model.body("pelvis").id
            self._joint_qpos: np.ndarray | None = None
            self._ctrl_of_tau: np.ndarray | None = None
        else:
            mj, self._state_map = self._build_described()
            self.model = mj.model
            sensor = ContactSensor(
                self.model, described_contact_geoms(self.model, mj.contact_geoms), mj.foot_sites
            )
            self._pelvis = int(self.model.jnt_bodyid[0])  # the root body (its free joint)
            self._joint_qpos = np.asarray(self._state_map.mj_of_pin_q[7:])
            self._ctrl_of_tau = np.asarray(self._state_map.pin_v) - 6
        self.model.geom_friction[:, 0] = self.sim_config.floor_friction
        self.data = mujoco.MjData(self.model)
        config = controller if controller is not None else ControllerConfig()
        self._check_tick(config)
        self._controllers = ControllerSet(self.robot, config, self.backend)
        self._log_enabled = log
        self._log_coupling = log_coupling
        self._sensor = sensor
        self._measured: Measured | None = None  # measure_contacts() of the current state ...
        self._measured_key: tuple[int, float] | None = None  # ... and its (tick, time)
        self._pin_data = self.robot.model.createData()
        self._backend: StepBackend = self._make_backend()
        self._view = OffscreenRenderer()
        self._init_randomization()
        self.reset()

    def _make_backend(self) -> StepBackend:
        """The step backend on this object's MjModel/MjData (:mod:`etsc_gym.sim.stepping`).

        The native one holds the two by address, so a copy of the simulation makes its own
        (:meth:`__setstate__`).
        """
        return self.stepper_on(self.data, native=self.backend == "native")

    def stepper_on(self, data: mujoco.MjData, native: bool) -> StepBackend:
        """A step backend of this simulation's model on another ``MjData`` of it.

        The simulation's own sensor, root body, decimation, fall limits and joint maps; the
        bench's floor replays recorded states through it.
        """
        args = (
            self.model,
            data,
            self._sensor,
            self._pelvis,
            self.sim_config.control_decimation,
            self.sim_config.fall_com_height,
            self.sim_config.fall_tilt,
        )
        if native:
            return NativeStepper(*args, state_map=self._state_map)
        return PythonStepper(*args, state_map=self._state_map)

    def _build_described(self) -> tuple[MujocoRobot, StateMap]:
        """The MuJoCo build of the robot's description and its map to the pinocchio build."""
        robot = self.robot
        assert robot.description is not None and robot.pinocchio is not None
        mj = build_mujoco(
            robot.description, actuator_time_constant=self.sim_config.actuator_time_constant
        )
        return mj, StateMap.between(robot.pinocchio, mj)

    @property
    def _stepper(self) -> Any:
        """The native backend's ``etsc_gym._native.Stepper``; None with ``backend="python"``."""
        backend = self._backend
        return backend._stepper if isinstance(backend, NativeStepper) else None

    @property
    def _geom_foot(self) -> np.ndarray:
        return self._sensor.geom_foot

    @property
    def _sole_sites(self) -> np.ndarray:
        return self._sensor.sole_sites

    @property
    def _sole_site_ids(self) -> tuple[int, ...]:
        return self._sensor.sole_site_ids

    def __getstate__(self) -> dict[str, Any]:
        """All but the renderer (a GL context), scratch data and the step backend.

        A copy continues bitwise, on either backend: the native controllers pickle their C++
        core's state (:meth:`NativeController.__getstate__`), and the backend, the native one
        bound to the MjModel/MjData by address, is rebuilt on the copy's own ones.
        """
        state = self.__dict__.copy()
        state["_view"] = OffscreenRenderer()
        state["_pin_data"] = None  # scratch, recomputed wherever it is used
        state["_backend"] = None  # rebuilt by __setstate__
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore `state`; a native simulation builds its Stepper (ImportError without it)."""
        self.__dict__.update(state)
        self._pin_data = self.robot.model.createData()
        self._backend = self._make_backend()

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
        self._nominal = NominalModel(self.model)
        self._pushes = Pushes.none()
        self._push_body = -1
        self.draw: EpisodeDraw | None = None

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
        return self._controllers.active

    def controller_by_kind(self, kind: str) -> Controller:
        """The held controller of this kind (KeyError if none was made)."""
        return self._controllers.by_kind(kind)

    @property
    def n_bodies(self) -> int:
        """MuJoCo bodies, the world body included."""
        return int(self.model.nbody)

    @property
    def controller_kind(self) -> str:
        """The active controller's kind."""
        return self._controllers.active.kind

    @property
    def controller_kinds(self) -> tuple[str, ...]:
        """The kinds of the controllers held (the active one and those switched to)."""
        return self._controllers.kinds

    @property
    def gains(self) -> Gains:
        """The active controller's gains."""
        return self._controllers.active.gains

    @property
    def qp_failures(self) -> int:
        """Contact-QP failures since the last :meth:`reset`, all held controllers."""
        return self._controllers.qp_failures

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
        t = float(self.data.time)
        q, v, R_B, omega_B, e_N_int = self.observe_views()
        return SimObservation(
            time=t,
            joint_positions=_frozen_copy(q),
            joint_velocities=_frozen_copy(v),
            base_rotation=_frozen_copy(R_B),
            base_angular_velocity=_frozen_copy(omega_B),
            null_error_integral=_frozen_copy(e_N_int),
            reference=self.planner.reference(t) if math.isfinite(t) else None,
        )

    def observe_views(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The arrays of :meth:`observe` without copies: views valid until the next tick.

        Returns (q (n,) [rad], q̇ (n,) [rad/s], R_B (3, 3), ω_B (3,) [rad/s], ∫ė_N dt (r,));
        do not write to them. Joints in pinocchio order (a described robot's: copies,
        permuted from MuJoCo's order).
        """
        d = self.data
        joints = self._joint_qpos
        if joints is not None:
            assert self._state_map is not None
            return (
                d.qpos[joints],
                d.qvel[self._state_map.mj_of_pin_v[6:]],
                d.xmat[self._pelvis].reshape(3, 3),
                d.qvel[3:6],
                self._controllers.active.e_N_int,
            )
        return (
            d.qpos[7:],
            d.qvel[6:],
            d.xmat[self._pelvis].reshape(3, 3),
            d.qvel[3:6],
            self._controllers.active.e_N_int,
        )

    def plan_now(self) -> tuple[float, tuple[bool, bool]] | None:
        """(gait phase in [0, 1), planned contact (left, right)) of the plan at the current time.

        The same as ``reference_at(time)``'s ``gait_phase`` and ``planned_contact``, read from
        the native run's table of the ticks ahead when it holds the current tick at this time
        (bit for bit the same values), else from the planner. None if the time is not finite.
        """
        t = float(self.data.time)
        if not math.isfinite(t):
            return None
        plan = self._plan
        if plan is not None:
            row = self._tick - plan.tick0
            if 0 <= row < len(plan.times) and plan.times[row] == t:
                left, right = plan.planned[row].tolist()
                return float(plan.gait_phase[row]), (bool(left), bool(right))
        ref = self.planner.reference(t)
        return ref.gait_phase, ref.planned_contact

    # ------------------------------------------------------------------ controllers
    def set_controller(self, kind: str) -> None:
        """Make the controller of this kind active.

        It is made on first use, with this simulation's controller configuration and the kind
        changed (one per kind, the same ``Robot``). A controller that becomes active is reset
        before its first tick: its null-space integrator ∫ė_N, its ẍ_N,d history and its QP
        warm starts are forgotten. Switching to the active kind does nothing.
        """
        self._controllers.activate(kind)

    def set_gains(self, gains: Gains, kind: str | None = None) -> None:
        """Use these gains from the next tick on, in the active controller (or in ``kind``'s)."""
        self._controllers.set_gains(gains, kind)

    def probe(self) -> ControlOutput | None:
        """The active controller's law at the current state, evaluated by a separate controller.

        The probe has the active controller's configuration and gains and a fresh integrator;
        the active controller and the simulation are untouched. None when the evaluation fails.
        """
        probe = self._controllers.probe()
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
        to_mj = pin_to_mj if self._state_map is None else self._state_map.pin_to_mj
        self.data.qpos[:], self.data.qvel[:] = to_mj(q0, v0)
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
        self._controllers.reset()
        self.log = TickLog()
        self.fell = False
        self.diverged = False
        self.last_output: ControlOutput | None = None
        self._tick = 0
        self._measured = None
        self._plan: TickPlan | None = None  # the native run_ticks' plan, made on first use
        self._set_push(self.time)

    def _apply_draw(self, draw: EpisodeDraw | None) -> None:
        model = self.model
        self._nominal.apply(model, draw)
        self._pushes = Pushes.none() if draw is None else draw.pushes
        self._push_body = model.body(self._pushes.body).id if len(self._pushes) else -1
        if draw is not None and draw.touchdown_velocity != self.march_config.touchdown_velocity:
            self.march_config = replace(
                self.march_config, touchdown_velocity=draw.touchdown_velocity
            )
        self.draw = draw

    def hold_torque(self, tau: np.ndarray) -> None:
        """Start lagged motors at the torque `tau` (pinocchio joint order) [N m].

        :func:`etsc_gym.sim.actuators.hold_torque` with τ put in the motors' order.
        """
        perm = self._ctrl_of_tau
        hold_torque(self.model, self.data, tau if perm is None else np.asarray(tau)[perm])

    @property
    def run_layout(self) -> RunLayout:
        """The per-tick row of :meth:`run_ticks` records for this robot."""
        return run_layout(self.robot.n, self.robot.r)

    @property
    def nominal_friction(self) -> float:
        """The floor's friction coefficient when no draw changes it."""
        return float(self._nominal.friction[0])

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
        return self._view.render(self.model, self.data, width, height, camera)

    def launch_viewer(self, camera: str = "track") -> Any:
        """A passive ``mujoco.viewer`` on this simulation, looking through an MJCF camera.

        Needs a display; call the handle's ``sync()`` after steps and ``close()`` at the end.
        """
        return launch_viewer(self.model, self.data, camera)

    @property
    def renderer_open(self) -> bool:
        """True while an offscreen renderer is held (after :meth:`render`, until :meth:`close`)."""
        return self._view.is_open

    def close(self) -> None:
        """Release the offscreen renderer (if one was made)."""
        self._view.close()

    # ------------------------------------------------------------------ sensing
    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimator: pinocchio (q, v) of the simulated robot."""
        return self._backend.pin_state()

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
        measured = self._backend.measure()
        self._measured, self._measured_key = measured, key
        return measured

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
        return self._sensor.soles(self.model, self.data)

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
            out = self._controllers.active.compute(q, v, ref, feet, xdd_residual)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            self.diverged = True
            self.fell = True
            return None
        if not np.all(np.isfinite(out.tau)):
            self.diverged = True
            self.fell = True
            return None
        fell, diverged = self._backend.step(out.tau)  # ctrl, MuJoCo steps, failure check
        self.fell = self.fell or fell or diverged
        self.diverged = self.diverged or diverged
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

    def run_ticks(
        self,
        n: int,
        xdd_residual: np.ndarray | None = None,
        tau_max: np.ndarray | None = None,
    ) -> TicksRecord:
        """Up to `n` control ticks with the same residual, as one record.

        The same as :meth:`control_step` called n times, stopping after a tick that fell or
        diverged.

        With the native backend and the log off the ticks run in one call of
        ``etsc_gym._native.run_ticks`` (the twin of this loop, reading the plan's references
        and the pushes from a table of the ticks ahead made in chunks of a fixed length:
        :meth:`MarchPlanner.reference_table`, :meth:`Pushes.force_table`); otherwise
        :meth:`control_step` is called n times. Both give the same record
        (tests/test_native_run.py).

        Args:
            n: ticks to run (>= 0).
            xdd_residual: optional residual δẍ_E (n + 6) added to ẍ_E^ref at every tick.
            tau_max: optional (n,) motor limits [N m]: on the native run the record then also
                holds the step summary computed in C++ (:attr:`TicksRecord.summary`).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be an int >= 0 (ticks), got {n!r}")
        n = int(n)
        if self.backend == "native" and not self._log_enabled and not self.done:
            return self._run_ticks_native(n, xdd_residual, tau_max)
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

    def _ticks_record(self, records: list[TickRecord]) -> TicksRecord:
        """A :class:`TicksRecord` of control_step records."""
        return ticks_record(records, self.fell, self.diverged, layout=self.run_layout)

    def _tick_plan(self, n: int) -> TickPlan:
        """The plan of the ticks from now on: the current one while it covers n more ticks.

        Else a new one from now on (:func:`etsc_gym.sim.tick_plan.tick_plan`: max(n,
        PLAN_CHUNK) + 2 ticks, whatever the episode's length).
        """
        plan = self._plan
        if plan is not None and plan.covers(self._tick, n):
            return plan
        plan = tick_plan(
            self.planner,
            self._pushes,
            self._tick,
            float(self.data.time),
            float(self.model.opt.timestep),
            self.sim_config.control_decimation,
            n,
        )
        self._plan = plan
        return plan

    def _run_ticks_native(
        self, n: int, xdd_residual: np.ndarray | None, tau_max: np.ndarray | None = None
    ) -> TicksRecord:
        """:meth:`run_ticks` in one call of ``etsc_gym._native.run_ticks``."""
        controller, backend = self._controllers.active, self._backend
        if not isinstance(controller, NativeController) or not isinstance(
            backend, NativeStepper
        ):  # pragma: no cover - made by the backend
            raise TypeError("the native run needs the native controller and stepper")
        res = None
        if xdd_residual is not None:
            res = np.ascontiguousarray(xdd_residual, dtype=float)
            if res.shape != (self.robot.nv,):
                raise ValueError(
                    f"xdd_residual must have shape ({self.robot.nv},), got {res.shape}"
                )
        plan = self._tick_plan(n)
        row0 = self._tick - plan.tick0
        push_body = self._push_body if len(self._pushes) else -1
        run = backend.run_ticks(controller, plan, push_body, row0, n, res, tau_max)
        self._tick += run.ticks
        self.fell = self.fell or run.fell
        self.diverged = self.diverged or run.diverged
        if run.last_output is not None:
            self.last_output = run.last_output
        if run.measured is not None and not self.diverged:
            self._measured, self._measured_key = run.measured, (self._tick, self.time)
        records: list[TickRecord] = []
        if run.time_mismatch:  # not expected: finish with control_step, plan anew
            self._plan = None
            records = self._control_steps(n - run.ticks, xdd_residual)
        return ticks_record(
            records,
            self.fell,
            self.diverged,
            run.rows,
            run.planned,
            run.feet,
            run.measured,
            run.last_output,
            run.summary,
            layout=self.run_layout,
        )

    def _record(self, t: float, ref: Reference, measured: Measured, out: ControlOutput) -> None:
        posture = list(self.robot.posture_joint_indices())
        self.log.append_tick(t, ref, measured, out, posture, self._controllers.active.config.q_d)
        if self._log_coupling:
            c = coupling(self.robot, self._pin_data, out.state, out.space)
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
