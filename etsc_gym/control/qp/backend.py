"""The one interface between :class:`~etsc_gym.control.qp.solver.ContactQP` and a QP solver.

A backend instance serves one contact mode: it sets its solver up on the first
:meth:`Backend.solve` (the problem's structure, A, l, u and the size of P, is fixed per mode),
then updates P and q in place every tick and warm starts from its own previous solve. The
solver handles (``daqp.Model``, ``osqp.OSQP``) cannot be pickled, so each backend drops them in
``__getstate__`` and keeps only what it needs to set the solver up again, lazily, at the next
solve, in the state its warm start had.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from etsc_gym.control.qp.config import FloatArray
from etsc_gym.control.qp.formulation import QPProblem


class Solution(NamedTuple):
    """What a backend returns for one tick."""

    #: The solver's x = f / force_scale, shape (n,) (may be non-finite when ``solved`` is False).
    x: FloatArray
    #: "solved", "solved inaccurate" (OSQP), or the reason for the failure.
    status: str
    #: Whether x is a finite solution to be used (else ContactQP uses its fallback).
    solved: bool
    #: Solver iterations of this tick.
    iterations: int


class Backend(Protocol):
    """A warm-started solver of the scaled QP of one contact mode."""

    def solve(self, problem: QPProblem) -> Solution:
        """Solve the QP with the problem's current P and q (set up on first use).

        May raise on a solver error; the caller then calls :meth:`reset`.
        """
        ...

    def reset(self) -> None:
        """Drop the solver and its warm start: the next solve sets up a cold solver."""
        ...
