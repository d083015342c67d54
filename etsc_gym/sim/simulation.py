"""The simulation loop (DESIGN.md Sec. 7): MuJoCo at 1 kHz, a controller at 500 Hz.

The controller reads the base pose and velocity from the simulator (the paper's ideal IMU and
estimator) and the joint states, and uses only its pinocchio model: it never reads MuJoCo's own
dynamics quantities. Its torque is held over the MuJoCo steps of one control period. Contact
wrenches measured in MuJoCo are logged so δ_C = λ̃^opt - λ̃ can be reported.

A simulation failure (non-finite state, MuJoCo's divergence warning) ends the run cleanly:
:attr:`MarchSimulation.diverged` is set, never an exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from etsc_gym.control.config import ControllerConfig
from etsc_gym.control.controller import ControlOutput, WholeBodyController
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


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings.

    Attributes:
        control_decimation: MuJoCo steps per control tick (MuJoCo 1 kHz / 2 = 500 Hz).
        fall_com_height: the run counts as a fall when the CoM drops below this height [m].
        fall_tilt: ... or when the base tilts more than this from upright [rad].
        floor_friction: sliding friction coefficient of the floor and feet in MuJoCo.
    """

    control_decimation: int = 2
    fall_com_height: float = 0.55
    fall_tilt: float = 0.7
    floor_friction: float = 1.0

    def __post_init__(self) -> None:
        if self.control_decimation < 1:
            raise ValueError(
                f"SimConfig.control_decimation must be >= 1, got {self.control_decimation}"
            )
        for name in ("fall_com_height", "fall_tilt", "floor_friction"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"SimConfig.{name} must be > 0, got {value!r}")


@dataclass
class Measured:
    """Contacts measured in MuJoCo for each foot (left, right)."""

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


class MarchSimulation:
    """The robot in MuJoCo, marching in place under one controller (Sec. 4)."""

    def __init__(
        self,
        controller: ControllerConfig | None = None,
        march: MarchConfig | None = None,
        sim: SimConfig | None = None,
        robot: Robot | None = None,
        log: bool = True,
        log_coupling: bool = False,
    ) -> None:
        self.robot = robot if robot is not None else load_robot()
        self.sim_config = sim if sim is not None else SimConfig()
        self.march_config = march if march is not None else MarchConfig()
        self.model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
        self.model.geom_friction[:, 0] = self.sim_config.floor_friction
        self.data = mujoco.MjData(self.model)
        self.controller = WholeBodyController(self.robot, controller)
        self._log_enabled = log
        self._log_coupling = log_coupling
        self._geom_foot = self._contact_geoms()
        self._sole_sites = np.array([self.model.site(name).id for name in FOOT_FRAMES])
        self._pelvis = self.model.body("pelvis").id
        self._f6 = np.zeros(6)  # one contact's force in its contact frame (mj_contactForce)
        self._measured: Measured | None = None  # measure_contacts() of the current state ...
        self._measured_key: tuple[int, float] | None = None  # ... and its (tick, time)
        self._pin_data = self.robot.model.createData()
        self.reset()

    # ------------------------------------------------------------------ set-up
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

    @property
    def dt(self) -> float:
        """Duration of one control tick [s]."""
        return float(self.model.opt.timestep * self.sim_config.control_decimation)

    @property
    def time(self) -> float:
        """Simulated time since reset [s]."""
        return float(self.data.time)

    def reset(
        self,
        q: np.ndarray | None = None,
        v: np.ndarray | None = None,
        march: MarchConfig | None = None,
    ) -> None:
        """Put the robot at (q, v) (default: standing still) and plan the march from there."""
        if march is not None:
            self.march_config = march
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
        self.controller.reset()
        self.log = TickLog()
        self.fell = False
        self.diverged = False
        self.last_output: ControlOutput | None = None
        self._tick = 0
        self._measured = None

    # ------------------------------------------------------------------ sensing
    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimator: pinocchio (q, v) of the simulated robot."""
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

    # ------------------------------------------------------------------ stepping
    @property
    def done(self) -> bool:
        """True after a fall or a divergence."""
        return self.fell or self.diverged

    def control_step(
        self, xdd_residual: np.ndarray | None = None, reference: Reference | None = None
    ) -> ControlOutput | None:
        """One controller tick followed by ``control_decimation`` MuJoCo steps.

        Args:
            xdd_residual: optional residual δẍ_E (n + 6) added to the controller's ẍ_E^ref.
            reference: a reference to use instead of the planner's at this time.

        Returns the controller's output, or None when the simulation has ended (fall or
        divergence).
        """
        if self.done:
            return None
        t = self.time
        q, v = self.pin_state()
        ref = self.planner.reference(t) if reference is None else reference
        measured = self.measure_contacts()
        mode = contact_mode(ref.planned_contact, measured.in_contact)
        feet = tuple(k for k in (0, 1) if mode[k])
        try:
            out = self.controller.compute(q, v, ref, feet, xdd_residual)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            self.diverged = True
            self.fell = True
            return None
        if not np.all(np.isfinite(out.tau)):
            self.diverged = True
            self.fell = True
            return None
        self.data.ctrl[:] = out.tau
        for _ in range(self.sim_config.control_decimation):
            mujoco.mj_step(self.model, self.data)
        self._check_failure()
        self.last_output = out
        self._tick += 1
        if self._log_enabled:
            self._record(t, ref, measured, out)
        return out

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
            posture_error=np.asarray(self.controller.config.q_d)[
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
