"""Action and observation delays at the 500 Hz control tick, inside an env step.

One env step runs `n` = ``control_ticks_per_step`` ticks. With an action delay of `da` ticks the
action sent at step k (its first tick k n) takes effect at tick k n + da, i.e. in step
k + da // n at the step offset da % n; until then the action before it stays in effect (the
baseline action before the first one). With an observation delay of `do` ticks the
observation returned at the end of step k (tick (k + 1) n) is the one of tick (k + 1) n - do:
it is taken in step k - do // n at the offset n - do % n, and the reset observation stands
for the ticks before the episode. So a step is split at most at two offsets and runs as up to
three :meth:`MarchSimulation.run_ticks` calls; with no delay it is one call, as without this
module. A delayed env is not Markov in its observation: the actions in flight (and the
ticks since the observation) matter; ``observation_history`` > 1 puts the last actions in the
observation.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from itertools import pairwise
from typing import Generic, TypeVar

import numpy as np

from etsc_gym.sim.simulation import TicksRecord

__all__ = ["DelayLine", "StepSchedule", "join_records"]

T = TypeVar("T")


@dataclass(frozen=True)
class StepSchedule:
    """Where one env step is split: the tick offsets at which the action and observation act.

    Attributes:
        ticks: control ticks per env step (n >= 1).
        action_delay: ticks from sending an action to its first tick (da >= 0).
        observation_delay: ticks from the observed tick to the step's end (do >= 0).
    """

    ticks: int
    action_delay: int = 0
    observation_delay: int = 0

    def __post_init__(self) -> None:
        if self.ticks < 1 or self.action_delay < 0 or self.observation_delay < 0:
            raise ValueError(
                f"StepSchedule needs ticks >= 1 and delays >= 0, got {self.ticks}, "
                f"{self.action_delay}, {self.observation_delay}"
            )

    @property
    def action_offset(self) -> int:
        """The step offset (tick) at which a due action takes effect: da % n."""
        return self.action_delay % self.ticks

    @property
    def action_steps(self) -> int:
        """Whole steps an action waits before the step it takes effect in: da // n."""
        return self.action_delay // self.ticks

    @property
    def observation_offset(self) -> int:
        """The step offset (ticks run, in (0, n]) after which the observation is taken."""
        return self.ticks - self.observation_delay % self.ticks

    @property
    def observation_steps(self) -> int:
        """Whole steps an observation waits before it is returned: do // n."""
        return self.observation_delay // self.ticks

    @property
    def delayed(self) -> bool:
        """True when either delay is not zero."""
        return self.action_delay > 0 or self.observation_delay > 0

    def segments(self) -> list[tuple[int, int]]:
        """The (start, stop) tick offsets of the step's run_ticks calls, in order."""
        cuts = sorted({0, self.action_offset, self.observation_offset, self.ticks})
        return list(pairwise(cuts))


class DelayLine(Generic[T]):
    """A FIFO of `steps` + 1 items: push one, get the one pushed `steps` pushes before.

    Filled with `initial` at :meth:`reset` (the value that stands for the pushes before the
    first).
    """

    def __init__(self, steps: int, initial: T) -> None:
        self._items: deque[T] = deque(maxlen=steps + 1)
        self.reset(initial)

    def reset(self, initial: T) -> None:
        """Forget the pushed items; hold `initial` in every place."""
        maxlen = self._items.maxlen
        assert maxlen is not None
        self._items.clear()
        self._items.extend([initial] * maxlen)

    def push(self, item: T) -> T:
        """Push `item`; the item pushed `steps` pushes ago (`initial` before that)."""
        self._items.append(item)
        return self._items[0]


def join_records(records: list[TicksRecord]) -> TicksRecord:
    """The ticks of consecutive :meth:`MarchSimulation.run_ticks` calls as one record.

    One record is returned as it is; the state fields (last output, last measurement, fell,
    diverged) are those of the last call that had them.
    """
    if len(records) == 1:
        return records[0]
    rows = np.concatenate([r.rows for r in records])
    planned = np.concatenate([r.planned_contact for r in records])
    feet = np.concatenate([r.foot_references for r in records])
    for a in (rows, planned, feet):
        a.flags.writeable = False
    last_output = next(
        (r.last_output for r in reversed(records) if r.last_output is not None), None
    )
    last_measured = next(
        (r.last_measured for r in reversed(records) if r.last_measured is not None), None
    )
    return TicksRecord(
        rows=rows,
        planned_contact=planned,
        foot_references=feet,
        last_output=last_output,
        last_measured=last_measured,
        fell=records[-1].fell,
        diverged=records[-1].diverged,
        layout=records[-1].layout,
    )
