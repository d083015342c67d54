"""What the simulation records: the contacts measured, the per-tick log and the tick records.

:class:`TickRecord` is one :meth:`~etsc_gym.sim.simulation.MarchSimulation.control_step`;
:class:`TicksRecord` holds the ticks of one ``run_ticks`` call as rows of :data:`RUN_COLUMNS`
(the layout ``etsc_gym._native.run_ticks`` writes too); :func:`ticks_record` joins native rows
and control-step records into one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from etsc_gym.control.controller import ControlOutput
from etsc_gym.control.reference import Reference
from etsc_gym.frozen import fast_frozen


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

    def append_tick(
        self,
        t: float,
        ref: Reference,
        measured: Measured,
        out: ControlOutput,
        posture_joints: list[int],
        q_d: np.ndarray | tuple[float, ...],
    ) -> None:
        """Append the records of one control tick (the study's per-tick arrays).

        Args:
            t: the tick's start time [s].
            ref: the reference tracked.
            measured: the contacts measured before the tick.
            out: the controller's output.
            posture_joints: the joints of the posture task (indices into q_d).
            q_d: the controller's desired joint posture [rad].
        """
        s = out.state
        planned_w = out.lambda_tilde[:12].reshape(2, 6)
        measured_w = measured.wrenches
        self.append(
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
            posture_error=np.asarray(q_d)[posture_joints] - s.q[7:][posture_joints],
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
#: The step summary ``etsc_gym._native.run_step`` computes from the rows of one run (checked to
#: agree): (name, width) in order. The sums are those of
#: :func:`etsc_gym.envs.march.rewards.summarize_ticks`; the norms those of the last tick.
SUMMARY_COLUMNS: tuple[tuple[str, int], ...] = (
    ("ticks", 1),  # ticks summarized
    ("com", 1),  # sum of exp(-(|e_G| / 0.01 m)^2)
    ("slip", 1),  # sum over ticks and feet in contact of min((|v_xy| / 0.05 m/s)^2, 100)
    ("null", 1),  # sum of min(|e_N_dot / 0.1 1/s|^2, 100)
    ("torque", 1),  # sum of mean_i (tau_i / tau_max,i)^2
    ("com_sq", 1),  # sum of |e_G|^2 [m^2]
    ("null_sq", 1),  # sum of |e_N_dot|^2 [1/s^2]
    ("tau_sq", 1),  # sum of mean_i tau_i^2 [N^2 m^2]
    ("foot_slip", 1),  # max horizontal sole-to-reference distance, planned and in contact [m]
    ("foot_slip_speed", 1),  # max horizontal sole speed in contact [m/s]
    ("push_active", 1),  # 1: a push acted during one of the ticks
    ("push_force", 3),  # the force of the last pushed tick [N] (zeros if none)
    ("has_output", 1),  # 1: the norms are of the last tick's output
    ("delta_G_norm", 1),  # |delta_G| of the last tick
    ("delta_C_norm", 1),  # |planned - measured foot forces| [N], 0 if no tick was measured
    ("Lambda_N_norm", 1),  # |Lambda_N|_F of (10) at the last tick
    ("task_jacobian_sigma_min", 1),  # sigma_min of J_hat_T at the last tick's state
)
SUMMARY_WIDTH = sum(width for _, width in SUMMARY_COLUMNS)
#: Column name -> its slice of a row.
RUN_SLICES: dict[str, slice] = {}
for _i, (_name, _width) in enumerate(RUN_COLUMNS):
    _start = sum(w for _, w in RUN_COLUMNS[:_i])
    RUN_SLICES[_name] = slice(_start, _start + _width)


@dataclass(frozen=True, eq=False)
class RunLayout:
    """The per-tick row of a robot with n joints and r null rows: :data:`RUN_COLUMNS` resized.

    Only ``null_rate`` (r) and ``tau`` (n) depend on the robot; the paper robot's layout
    (:data:`PAPER_RUN_LAYOUT`) is :data:`RUN_COLUMNS` itself, which the compiled run writes.

    Attributes:
        n: joints; r: null-space rows.
        columns: (name, width) in order.
        slices: column name -> its slice of a row.
        width: the row's length.
    """

    n: int
    r: int
    columns: tuple[tuple[str, int], ...] = ()
    slices: dict[str, slice] = field(default_factory=dict)
    width: int = 0

    def __post_init__(self) -> None:
        for name in ("n", "r"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"RunLayout.{name} must be an int >= 1, got {value!r}")
        sizes = {"null_rate": self.r, "tau": self.n}
        columns = tuple((name, sizes.get(name, width)) for name, width in RUN_COLUMNS)
        slices: dict[str, slice] = {}
        start = 0
        for name, width in columns:
            slices[name] = slice(start, start + width)
            start += width
        object.__setattr__(self, "columns", columns)
        object.__setattr__(self, "slices", slices)
        object.__setattr__(self, "width", start)


def run_layout(n: int, r: int) -> RunLayout:
    """The :class:`RunLayout` of a robot (the paper robot's: :data:`PAPER_RUN_LAYOUT`)."""
    if (n, r) == (PAPER_RUN_LAYOUT.n, PAPER_RUN_LAYOUT.r):
        return PAPER_RUN_LAYOUT
    return RunLayout(n, r)


#: The paper robot's row (n = 22, r = 4): :data:`RUN_COLUMNS`.
PAPER_RUN_LAYOUT = RunLayout(22, 4)
assert PAPER_RUN_LAYOUT.columns == RUN_COLUMNS and PAPER_RUN_LAYOUT.slices == RUN_SLICES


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
        summary: the (SUMMARY_WIDTH,) :data:`SUMMARY_COLUMNS` of these rows computed in C++
            (read-only), when the run was asked for it on the native backend; else None.
        layout: the rows' columns (:class:`RunLayout`; the paper robot's by default).
    """

    rows: np.ndarray
    planned_contact: np.ndarray
    foot_references: np.ndarray
    last_output: ControlOutput | None
    last_measured: Measured | None
    fell: bool
    diverged: bool
    summary: np.ndarray | None = None
    layout: RunLayout = PAPER_RUN_LAYOUT

    def _column(self, name: str) -> np.ndarray:
        return self.rows[:, self.layout.slices[name]]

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
    def row_of(record: TickRecord, layout: RunLayout = PAPER_RUN_LAYOUT) -> np.ndarray:
        """The row (:data:`RUN_COLUMNS`, or `layout`'s) of one ``control_step`` record."""
        S = layout.slices
        row = np.zeros(layout.width)
        out = record.output
        row[0] = record.t
        row[S["com_error"]] = out.e[0:3]
        row[S["null_rate"]] = out.e_N_dot
        row[S["tau"]] = out.tau
        if record.measured is not None:
            assert record.sole_positions is not None and record.sole_velocities is not None
            row[S["measured"]] = 1.0
            row[S["in_contact"]] = record.measured.in_contact
            row[S["sole_positions"]] = record.sole_positions.ravel()
            row[S["sole_velocities"]] = record.sole_velocities.ravel()
        if record.push_force is not None:
            row[S["push_active"]] = 1.0
            row[S["push_force"]] = record.push_force
        return row


def _joined(arrays: list[np.ndarray], empty: np.ndarray) -> np.ndarray:
    """The arrays stacked along axis 0 (the one array itself, `empty` for none)."""
    if len(arrays) == 1:
        return arrays[0]
    return np.concatenate(arrays) if arrays else empty


def ticks_record(
    records: list[TickRecord],
    fell: bool,
    diverged: bool,
    rows: np.ndarray | None = None,
    planned: np.ndarray | None = None,
    feet: np.ndarray | None = None,
    last_measured: Measured | None = None,
    last_output: ControlOutput | None = None,
    summary: np.ndarray | None = None,
    layout: RunLayout = PAPER_RUN_LAYOUT,
) -> TicksRecord:
    """A :class:`TicksRecord` of native rows (optional) followed by control_step records.

    Args:
        records: the control_step records after the native rows.
        fell: the simulation fell (after the last tick).
        diverged: the simulation diverged (after the last tick).
        rows: the native run's (k, RUN_WIDTH) rows.
        planned: the native run's (k, 2) planned contacts.
        feet: the native run's (k, 2, 3) foot references [m].
        last_measured: the native run's last measured contacts.
        last_output: the native run's last controller output.
        summary: the native run's step summary (dropped when `records` follow its rows).
        layout: the rows' columns (the robot's :func:`run_layout`).
    """
    if not records and rows is not None and planned is not None and feet is not None:
        for a in (rows, planned, feet):  # the native run's arrays themselves, as below
            a.flags.writeable = False
        # Every field, computed here: the record without its generated __init__ (frozen.py).
        return fast_frozen(
            TicksRecord,
            {
                "rows": rows,
                "planned_contact": planned,
                "foot_references": feet,
                "last_output": last_output,
                "last_measured": last_measured,
                "fell": fell,
                "diverged": diverged,
                "summary": summary,
                "layout": layout,
            },
        )
    parts = [] if rows is None else [rows]
    plan_parts = [] if planned is None else [planned]
    feet_parts = [] if feet is None else [feet]
    for record in records:
        parts.append(TicksRecord.row_of(record, layout)[None])
        plan_parts.append(np.array([record.reference.planned_contact], dtype=bool))
        feet_parts.append(np.stack(record.reference.foot_positions)[None])
        if record.measured is not None:
            last_measured = record.measured
    all_rows = _joined(parts, np.zeros((0, layout.width)))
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
        fell=fell,
        diverged=diverged,
        summary=summary if not records else None,
        layout=layout,
    )
