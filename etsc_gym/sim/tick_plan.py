"""The table of the ticks ahead that the native run reads (references and pushes per tick).

``etsc_gym._native.run_ticks`` reads the plan's reference and the push of each tick from
arrays instead of calling back into Python. :func:`tick_plan` makes them for a fixed number of
ticks from now (:data:`PLAN_CHUNK`, or more when a run asks for more), so that making it costs
the same whatever the episode's length; the simulation makes the next chunk when a run would
pass the end of the current one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from etsc_gym.control.planner import MarchPlanner
from etsc_gym.sim.randomization import Pushes

#: Ticks a plan covers at least (about 2 s at 500 Hz, 102 env steps of 10 ticks). Making a plan
#: costs about 0.13 ms plus 0.3 µs per tick in Python: a longer one is made less often, so it
#: holds the GIL less per step (docs/speed.md); its 1,026 rows of references are 0.6 MB.
PLAN_CHUNK = 1024


@dataclass(frozen=True, eq=False)
class TickPlan:
    """The references and pushes of the ticks ahead, for ``_native.run_ticks``.

    Row 0 is tick ``tick0``; the times are those MuJoCo reaches, bit for bit.
    """

    tick0: int
    times: np.ndarray
    flat: np.ndarray
    planned: np.ndarray  # (rows, 2) uint8
    gait_phase: np.ndarray  # (rows,) in [0, 1)
    foot_positions: np.ndarray  # (rows, 2, 3)
    push: np.ndarray
    push_on: np.ndarray  # (rows,) uint8

    def covers(self, tick: int, n: int) -> bool:
        """True when the rows of ticks ``tick .. tick + n`` (and one more) are in the plan."""
        return tick - self.tick0 + n < len(self.times)


def tick_plan(
    planner: MarchPlanner,
    pushes: Pushes,
    tick0: int,
    t0: float,
    timestep: float,
    decimation: int,
    n: int,
) -> TickPlan:
    """The plan of the ticks from tick `tick0`, starting at MuJoCo's time `t0` [s].

    Args:
        planner: the episode's plan.
        pushes: the episode's pushes.
        tick0: the tick of row 0.
        t0: MuJoCo's ``data.time`` now [s].
        timestep: MuJoCo's timestep [s].
        decimation: MuJoCo steps per tick.
        n: ticks the coming run needs (the plan covers max(n, PLAN_CHUNK) + 2 rows).
    """
    rows = max(n, PLAN_CHUNK) + 2
    # The times MuJoCo will reach: mj_step adds the timestep to data.time (a sequential
    # sum, as cumsum's), so the table's times equal the simulation's bit for bit. A plan made
    # later starts from data.time then, itself such a sum, so chunks continue the same sum.
    steps = np.full(rows * decimation + 1, float(timestep))
    steps[0] = t0
    times = np.cumsum(steps)[::decimation][:rows]
    table = planner.reference_table(times)
    push, push_on = pushes.force_table(times)
    return TickPlan(
        tick0=tick0,
        times=np.ascontiguousarray(times),
        flat=np.ascontiguousarray(table.flat),
        planned=table.planned_contact.astype(np.uint8),
        gait_phase=table.gait_phase,
        foot_positions=table.foot_positions,
        push=np.ascontiguousarray(push),
        push_on=push_on.astype(np.uint8),
    )
