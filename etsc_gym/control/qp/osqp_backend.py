"""OSQP backend (``ContactQPConfig(backend="osqp")``): ADMM, accurate to its tolerances.

One ``osqp.OSQP`` solver per contact mode, set up on the first solve with a fixed sparsity
pattern (the dense upper triangle of P, entries that happen to be zero included, and the
constant A); every tick only the values of P and q are updated and the solver is warm started
from its previous solution. After an unsuccessful solve it is warm started from its last
successful iterate instead. OSQP's own polishing stays off: it prints "Polishing not needed"
on stdout (checked with osqp 1.1.3), with ``verbose=False`` too, whenever no constraint is
active, which is most ticks here, and it can only be silenced by redirecting the process's
file descriptor 1.

Accuracy: ADMM stops on its primal and dual residuals, and the weights of (15) span eight
orders of magnitude (W_G : W_C : ε = 1 : 1e-4 : 1e-8), so at the default tolerances 1e-7 the
weakly weighted directions (the split of b between the feet, of a foot's wrench over its
corners) are not converged: in lockstep with daqp over the study's 10 s march of each
controller (15000 solves, the QP data of the daqp-driven march) the largest differences are
|Δλ̃| ≈ 5 N and |Δδ_G| ≈ 1.5e-3, the objective within 6e-4 relative of daqp's optimum.
Tightening the tolerances makes it worse (1e-9: 203 "solved inaccurate", 33 solves at the
iteration limit), and OSQP's polishing does not help either (it finds no active set on most
ticks, and the error is in unconstrained directions). This backend is therefore a
cross-check by an independent algorithm, not an alternative to daqp; see the
``etsc_gym.control.qp`` docstring.

Pickling: the solver cannot be pickled. :class:`OsqpBackend` keeps its last successful
iterate (x, y) and, after unpickling, sets a new solver up at the next solve and warm starts
it from that iterate. The restored solver agrees with the original to OSQP's tolerances but
not bitwise: its data scaling is computed from the current P (the original's from the P of
its first tick), and ADMM's internal z and step size ρ are not reachable from the Python API.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

import numpy as np

from etsc_gym.control.qp.backend import Solution
from etsc_gym.control.qp.config import ContactQPConfig, FloatArray
from etsc_gym.control.qp.formulation import QPProblem


def load() -> ModuleType:
    """The osqp module."""
    return importlib.import_module("osqp")


class OsqpBackend:
    """OSQP for one contact mode (see the module docstring)."""

    def __init__(self, config: ContactQPConfig) -> None:
        self.config = config
        self._osqp = load()
        self._solver: Any = None
        self._last_x: FloatArray | None = None  # last good iterate (scaled) ...
        self._last_y: FloatArray | None = None  # ... and its duals, to warm start again
        self._Px: FloatArray | None = None
        self.triu_csc_flat: np.ndarray | None = None
        self.triu_csc_rows: np.ndarray | None = None
        self.triu_csc_indptr: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the solver and its warm start."""
        self._solver = None
        self._last_x = self._last_y = None

    def _pattern(self, n: int) -> None:
        # Upper triangle of P in CSC order (column j holds rows 0..j). np.tril_indices lists
        # (i, j), i >= j, row by row, i.e. the upper triangle column by column with i the
        # column; P is symmetric, so P[tril] are the upper-triangular values in CSC order.
        tri_i, tri_j = np.tril_indices(n)
        self.triu_csc_flat = tri_i * n + tri_j
        self.triu_csc_rows = tri_j.astype(np.int64)  # CSC row index of each value
        self.triu_csc_indptr = np.concatenate(([0], np.cumsum(np.arange(1, n + 1))))
        self._Px = np.empty(tri_i.size)

    def upper_triangle_values(self, problem: QPProblem) -> FloatArray:
        """The values of P's upper triangle in the order of the solver's CSC pattern."""
        if self.triu_csc_flat is None or self._Px is None:
            self._pattern(problem.n)
        assert self.triu_csc_flat is not None and self._Px is not None
        np.take(problem.P, self.triu_csc_flat, out=self._Px)
        return self._Px

    def _setup(self, problem: QPProblem, Px: FloatArray) -> None:
        import scipy.sparse as sp  # setup only

        P_csc = sp.csc_matrix(
            (Px.copy(), self.triu_csc_rows, self.triu_csc_indptr), shape=(problem.n, problem.n)
        )
        solver = self._osqp.OSQP()
        solver.setup(
            P_csc,
            problem.q.copy(),
            sp.csc_matrix(problem.A),
            problem.l,
            problem.u,
            verbose=False,
            eps_abs=self.config.eps_abs,
            eps_rel=self.config.eps_rel,
            max_iter=int(self.config.max_iter),
            polishing=False,  # OSQP's polish prints even with verbose=False
            warm_starting=True,
        )
        if self._last_x is not None and self._last_y is not None:  # restored from a pickle
            solver.warm_start(x=self._last_x, y=self._last_y)
        self._solver = solver

    def solve(self, problem: QPProblem) -> Solution:
        """One warm-started OSQP solve of the problem's current P, q."""
        osqp = self._osqp
        Px = self.upper_triangle_values(problem)
        if self._solver is None:
            self._setup(problem, Px)
        else:
            # The wrapper keeps a reference to Px (for derivatives): hand it a copy.
            self._solver.update(q=problem.q, Px=Px.copy())
        res = self._solver.solve(raise_error=False)
        status_val = int(res.info.status_val)
        status = str(res.info.status)
        iters = int(res.info.iter)
        x = np.asarray(res.x, dtype=float)
        solved = status_val == int(osqp.SolverStatus.OSQP_SOLVED)
        inaccurate = status_val == int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        finite = bool(np.isfinite(x).all())
        if finite and (solved or (inaccurate and self.config.accept_inaccurate)):
            self._last_x = x.copy()
            self._last_y = np.asarray(res.y, dtype=float).copy()
            return Solution(x, status, True, iters)
        if not finite:
            status = "non-finite solution"
        # Do not continue from a diverged or unconverged iterate.
        if self._last_x is not None and self._last_y is not None:
            self._solver.warm_start(x=self._last_x, y=self._last_y)
        else:
            self._solver.warm_start(x=np.zeros(problem.n), y=np.zeros(problem.A.shape[0]))
        return Solution(x, status, False, iters)

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        state["_osqp"] = None  # a module
        state["_solver"] = None  # the C workspace; set up again at the next solve
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._osqp = load()
