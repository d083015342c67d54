"""The controllers a simulation holds: one per kind, the active one, and the probes."""

from __future__ import annotations

from dataclasses import replace

from etsc_gym.control.config import ControllerConfig, Gains
from etsc_gym.control.native import Controller, make_controller
from etsc_gym.model.robot import Robot


class ControllerSet:
    """Controllers of one robot made on first use, one per kind; one of them is active.

    Args:
        robot: the pinocchio model they share.
        config: the configuration of the first (active) controller; the others differ in kind.
        backend: "python" or "native" (:func:`etsc_gym.control.native.make_controller`).
    """

    def __init__(self, robot: Robot, config: ControllerConfig, backend: str) -> None:
        self._robot, self._config, self._backend = robot, config, backend
        self._held: dict[str, Controller] = {config.kind: make_controller(robot, config, backend)}
        self.active: Controller = self._held[config.kind]
        self._probes: dict[str, Controller] = {}
        self._qp_failures_at_reset: dict[str, int] = {}

    def by_kind(self, kind: str) -> Controller:
        """The held controller of this kind (KeyError if none was made)."""
        return self._held[kind]

    @property
    def kinds(self) -> tuple[str, ...]:
        """The kinds held (the first one and those switched to)."""
        return tuple(self._held)

    @property
    def qp_failures(self) -> int:
        """Contact-QP failures since the last :meth:`reset`, all held controllers."""
        return sum(
            c.qp.failures - self._qp_failures_at_reset.get(k, 0) for k, c in self._held.items()
        )

    def activate(self, kind: str) -> None:
        """Make the controller of this kind active (made on first use), reset it.

        Activating the active kind does nothing.
        """
        if kind == self.active.kind:
            return
        controller = self._held.get(kind)
        if controller is None:
            config = replace(self._config, kind=kind)  # ValueError for a bad kind
            controller = make_controller(self._robot, config, self._backend)
            self._held[kind] = controller
        self.active = controller
        controller.reset()

    def set_gains(self, gains: Gains, kind: str | None = None) -> None:
        """Use these gains from the next tick on, in the active controller (or in ``kind``'s)."""
        if kind is None:
            self.active.set_gains(gains)
            return
        if kind not in self._held:
            raise ValueError(f"no controller of kind {kind!r}; held: {self.kinds}")
        self._held[kind].set_gains(gains)

    def probe(self) -> Controller:
        """A separate controller with the active one's configuration and gains, reset."""
        active = self.active
        probe = self._probes.get(active.kind)
        if probe is None:
            probe = make_controller(self._robot, active.config, self._backend)
            self._probes[active.kind] = probe
        probe.reset()
        probe.set_gains(active.gains)
        return probe

    def reset(self) -> None:
        """Reset every held controller (integrator, ẍ_N,d history, QP warm starts)."""
        for c in self._held.values():
            c.reset()
        self._qp_failures_at_reset = {k: c.qp.failures for k, c in self._held.items()}
