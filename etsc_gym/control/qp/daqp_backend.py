"""daqp backend (the default): a dense dual active-set solver, exact to round-off.

One ``daqp.Model`` per contact mode, set up on the first solve with P, q (the problem's own
buffers: daqp keeps pointers to them and reads them again on every update, no copies), A and
the bounds (±inf clipped to daqp's 1e30). Every later tick calls ``update(H=P, f=q)`` and
``solve()``: the model refactors P and starts from the active set of its previous solve,
which is almost always still optimal (one iteration).

Pickling: the model cannot be pickled. :class:`DaqpBackend` keeps the multipliers λ of its last
solve and, after unpickling, sets a new model up at the next solve with the constraints
λ ≠ 0 marked active in daqp's ``sense`` flags (upper side for λ > 0, lower side for λ < 0),
which is the warm start the live model has after ``update``: on every tick of the study's 10 s
march of each controller (15000 solves) the restored model returns bitwise the live model's
solution (``tests/test_contact_qp.py`` checks a sequence with active constraints).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

import numpy as np

from etsc_gym.control.qp.backend import Solution
from etsc_gym.control.qp.config import ContactQPConfig, FloatArray
from etsc_gym.control.qp.formulation import QPProblem

_DAQP_INF = 1e30  # daqp's "infinite" bound
# daqp's constraint flags (``sense``): active, and which side (set: lower bound).
_ACTIVE = 1
_LOWER = 2
_EXITFLAGS = {
    2: "solved (soft)",
    1: "solved",
    -1: "primal infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "maximum iterations reached",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
}


def load() -> ModuleType:
    """The daqp module; ImportError naming the package if it is missing."""
    try:
        return importlib.import_module("daqp")
    except ImportError as exc:
        raise ImportError(
            "ContactQPConfig.backend='daqp' needs daqp, a dependency of etsc-gym "
            "(pip install daqp); use backend='osqp' otherwise"
        ) from exc


class DaqpBackend:
    """daqp for one contact mode (see the module docstring)."""

    def __init__(self, config: ContactQPConfig) -> None:
        self.config = config
        self._daqp = load()
        self._model: Any = None
        self._A: FloatArray | None = None
        self._bu: FloatArray | None = None
        self._bl: FloatArray | None = None
        self._sense: np.ndarray | None = None
        self._lam: FloatArray | None = None  # multipliers of the last solve (the warm start)

    def reset(self) -> None:
        """Forget the model and its warm start."""
        self._model = None
        self._lam = None

    def _setup(self, problem: QPProblem) -> None:
        # Data owned here for the model's lifetime (daqp may keep pointers to it).
        if self._A is None or self._bu is None or self._bl is None:
            self._A = np.ascontiguousarray(problem.A)
            self._bu = np.minimum(problem.u, _DAQP_INF)
            self._bl = np.maximum(problem.l, -_DAQP_INF)
        self._sense = np.zeros(problem.A.shape[0], dtype=np.int32)
        if self._lam is not None:  # restored from a pickle: the live model's active set
            self._sense[self._lam > 0] = _ACTIVE
            self._sense[self._lam < 0] = _ACTIVE | _LOWER
        model = self._daqp.Model()
        model.settings = {
            "iter_limit": int(self.config.max_iter),
            "primal_tol": self.config.eps_abs,
        }
        setup = model.setup(problem.P, problem.q, self._A, self._bu, self._bl, self._sense)
        flag = int(setup[0] if isinstance(setup, tuple) else setup)
        if flag < 0:
            raise RuntimeError(f"daqp setup failed with exit flag {flag}")
        self._model = model

    def solve(self, problem: QPProblem) -> Solution:
        """One warm-started daqp solve of the problem's current P, q."""
        if self._model is None:
            self._setup(problem)
        else:
            self._model.update(H=problem.P, f=problem.q)  # keeps the previous active set
        x, _fval, exitflag, info = self._model.solve()
        self._lam = info["lam"]
        exitflag = int(exitflag)
        status = _EXITFLAGS.get(exitflag, f"daqp exit flag {exitflag}")
        x = np.asarray(x, dtype=float)
        ok = exitflag == 1 and bool(np.isfinite(x).all())
        if exitflag == 1 and not ok:
            status = "non-finite solution"
        return Solution(x, status, ok, int(info["iterations"]))

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        state["_daqp"] = None  # a module
        state["_model"] = None  # the C workspace; set up again at the next solve
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._daqp = load()
