"""The contact-force QP (15) of one control tick: :class:`ContactQP` and its result.

:class:`ContactQP` keeps one :class:`~etsc_gym.control.qp.formulation.QPProblem` and one
warm-started backend per contact mode (left, right, both feet), set up on first use.
:meth:`ContactQP.solve_stacked` is the control loop's entry (no argument validation);
:meth:`ContactQP.solve` validates and then calls it. The solver's x is scaled back to forces
and projected onto the constraints (``project_onto_constraints``), so the returned forces are
exactly feasible. Failures never raise inside the control loop: on non-finite data, an
unsuccessful solver status or a solver exception the *fallback* described in
:meth:`ContactQP.solve` is used, and counted.
"""

from __future__ import annotations

import collections
import contextlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from etsc_gym.control.qp import daqp_backend, osqp_backend
from etsc_gym.control.qp.backend import Backend
from etsc_gym.control.qp.config import ContactQPConfig, FloatArray
from etsc_gym.control.qp.formulation import (
    CONTACT_MODES,
    N_POINTS_PER_FOOT,
    QPProblem,
    kkt_residual,
    project_onto_constraints,
)
from etsc_gym.frozen import fast_frozen


@dataclass(frozen=True)
class ContactQPResult:
    """Solution of the contact-force QP (15) for one tick.

    Attributes
    ----------
    point_forces : ndarray, shape (k, 4, 3)
        World-frame force at each sole corner of each contact foot [N].
    wrenches : ndarray, shape (k, 6)
        λ̃ per contact foot: force [N] then moment about the foot frame origin [N m].
    lambda_tilde : ndarray, shape (6k,)
        The wrenches stacked (the λ̃ of (15)).
    delta_G : ndarray, shape (6,)
        Residual of the base dynamics b - Q_c λ̃ [N, N m].
    status : str
        "solved", "solved inaccurate" (OSQP only), "no_contact", or "fallback:<reason>".
    solved : bool
        False when the fallback was used.
    iterations : int
        Solver iterations of this tick (0 when no solver ran).
    """

    point_forces: FloatArray
    wrenches: FloatArray
    lambda_tilde: FloatArray
    delta_G: FloatArray
    status: str
    solved: bool
    iterations: int


def make_backend(config: ContactQPConfig) -> Backend:
    """A new backend of ``config.backend`` for one contact mode."""
    if config.backend == "daqp":
        return daqp_backend.DaqpBackend(config)
    return osqp_backend.OsqpBackend(config)


class _Mode:
    """The problem, the backend and the last successful forces of one contact mode."""

    def __init__(self, feet: tuple[int, ...], config: ContactQPConfig) -> None:
        self.problem = QPProblem(feet, config)
        self.backend = make_backend(config)
        self.last_forces: FloatArray | None = None  # [N], (n_points, 3)


class ContactQP:
    """Contact-force QP (15) with one warm-started solver per contact mode.

    Parameters
    ----------
    config : ContactQPConfig, optional
        Weights, friction, tolerances and backend (default ``ContactQPConfig()``: daqp).

    Raises
    ------
    ImportError
        If the backend's solver library is not installed.

    Notes
    -----
    Counters (lifetime statistics): ``solves`` counts calls with at least one foot in contact;
    ``failures`` those that ended in the fallback (per reason in ``failure_reasons``);
    ``inaccurate`` accepted OSQP "solved inaccurate" results.
    ``reset()`` (e.g. at an episode reset) forgets the solvers, warm starts and last
    solutions, so the next solve is a cold one, but keeps the counters; ``reset_counters()``
    zeroes them.

    A ContactQP can be pickled and deep-copied at any time: the backends drop their solver
    handles and set them up again at the next solve, from their warm-start state (see
    :mod:`~etsc_gym.control.qp.daqp_backend`: with daqp the copy, fed the same data, returns
    bitwise the original's results; with OSQP to its tolerances).
    """

    def __init__(self, config: ContactQPConfig | None = None) -> None:
        self.config = ContactQPConfig() if config is None else config
        if not isinstance(self.config, ContactQPConfig):
            raise ValueError(f"config must be a ContactQPConfig, got {type(config).__name__}")
        if self.config.backend == "daqp":
            daqp_backend.load()  # ImportError now rather than at the first solve
        else:
            osqp_backend.load()
        self._modes: dict[tuple[int, ...], _Mode] = {}
        self.failure_reasons: collections.Counter[str] = collections.Counter()
        self._solves = 0
        self._failures = 0
        self._inaccurate = 0
        #: Fault injection: the next ``inject_failures`` solves use the fallback (status
        #: "fallback:injected"), for testing the failure policies end to end.
        self.inject_failures = 0
        # The mode and the forces [N] of the last solve (for kkt_residual).
        self._last: tuple[tuple[int, ...], FloatArray] | None = None

    # ---- counters --------------------------------------------------------------------------

    @property
    def solves(self) -> int:
        """Number of QP solves (calls with at least one foot in contact)."""
        return self._solves

    @property
    def failures(self) -> int:
        """Number of solves that ended in the fallback."""
        return self._failures

    @property
    def inaccurate(self) -> int:
        """Number of accepted OSQP "solved inaccurate" results (not failures)."""
        return self._inaccurate

    def reset(self) -> None:
        """Forget all solvers, warm starts and last solutions; keep the counters."""
        self._modes.clear()
        self._last = None

    def kkt_residual(self) -> float:
        """The KKT residual of the last solve's QP at its returned forces (fallback included).

        :func:`~etsc_gym.control.qp.formulation.kkt_residual` (the natural residual, in the
        scaled units: force / force_scale) of the last :meth:`solve_stacked`'s P, q at the
        returned point forces / force_scale; 0 before any solve since the last reset.
        """
        if self._last is None:
            return 0.0
        feet, forces = self._last
        problem = self._modes[feet].problem
        cfg = self.config
        f_max = None if cfg.f_max is None else cfg.f_max / cfg.force_scale
        with np.errstate(all="ignore"):
            return kkt_residual(
                problem.P, problem.q, forces.reshape(-1) / cfg.force_scale, cfg.mu, f_max
            )

    def reset_counters(self) -> None:
        """Zero all counters and ``failure_reasons``."""
        self._solves = self._failures = self._inaccurate = 0
        self.failure_reasons.clear()

    # ---- solve -----------------------------------------------------------------------------

    def solve(
        self,
        b: np.ndarray,
        Q_c: np.ndarray,
        point_offsets: Sequence[np.ndarray],
        feet: tuple[int, ...],
    ) -> ContactQPResult:
        """Solve (15) for one control tick.

        Parameters
        ----------
        b : array_like, shape (6,)
            Required base wrench: force [N] then moment [N m].
        Q_c : array_like, shape (6, 6k)
            Base rows of the transposed task Jacobian restricted to the wrench rows of the k
            contact feet, in the order of ``feet`` (the base receives Q_c λ̃).
        point_offsets : sequence of k arrays of shape (4, 3)
            p_i - p_foot of the four sole corners of each contact foot, world axes [m].
        feet : tuple of int
            Feet in contact, sorted and distinct, 0 = left, 1 = right: (0,), (1,), (0, 1),
            or () for no contact (no QP: empty arrays, delta_G = b as given, solved True,
            status "no_contact").

        Returns
        -------
        ContactQPResult
            Point forces, wrenches λ̃ and the residual δ_G = b - Q_c λ̃. With a foot in
            contact all arrays are finite and the forces satisfy the constraints exactly.

        Raises
        ------
        ValueError
            On wrong shapes, a wrong number of point_offsets, or an invalid ``feet`` tuple
            (programming errors). Non-finite values do not raise: they use the fallback.

        Notes
        -----
        Fallback (never raises; counted in ``failures`` and ``failure_reasons``; status
        "fallback:<reason>", ``solved`` False). It is used for non-finite b, Q_c or offsets,
        for any solver status other than "solved" (and OSQP's "solved inaccurate" if
        ``accept_inaccurate``), for a non-finite solution and when the solver raises. With
        ``config.on_failure="zero_force"`` its point forces are all zero; with "hold_last"
        (the default) it returns the last successful point forces of the same contact mode
        (one control period old in the 500 Hz loop), else a static distribution: the unconstrained
        minimiser of (15) projected onto the constraints (f_z clipped to [0, f_max], then
        f_x, f_y into ±μ f_z). Non-finite input entries are replaced by 0 for the fallback,
        so λ̃ and δ_G are finite too (and computed with the current geometry). After a failed
        OSQP solve the solver is warm started from its last successful iterate; after a
        solver exception the mode's solver is set up again, cold, at the next tick.
        """
        feet = self._check_feet(feet)
        k = len(feet)
        b_arr = self._as_array("b", b, (6,))
        Q_arr = self._as_array("Q_c", Q_c, (6, 6 * k))
        if isinstance(point_offsets, np.ndarray) and point_offsets.ndim != 3:
            raise ValueError(
                f"point_offsets must be a sequence of {k} arrays of shape "
                f"({N_POINTS_PER_FOOT}, 3), one per foot in feet={feet}; got an array of "
                f"shape {point_offsets.shape}"
            )
        if len(point_offsets) != k:
            raise ValueError(
                f"point_offsets must hold one ({N_POINTS_PER_FOOT}, 3) array per contact "
                f"foot: feet={feet} needs {k}, got {len(point_offsets)}"
            )
        offsets = [
            self._as_array(f"point_offsets[{j}]", p, (N_POINTS_PER_FOOT, 3))
            for j, p in enumerate(point_offsets)
        ]
        if k == 0:
            return ContactQPResult(
                point_forces=np.zeros((0, N_POINTS_PER_FOOT, 3)),
                wrenches=np.zeros((0, 6)),
                lambda_tilde=np.zeros(0),
                delta_G=b_arr.copy(),
                status="no_contact",
                solved=True,
                iterations=0,
            )

        p = offsets[0] if k == 1 else np.concatenate(offsets)
        return self.solve_stacked(b_arr, Q_arr, p, feet)

    def solve_stacked(
        self, b: FloatArray, Q_c: FloatArray, p: FloatArray, feet: tuple[int, ...]
    ) -> ContactQPResult:
        """:meth:`solve` for arguments known to be valid, with the offsets stacked (4k, 3).

        The control loop's entry: no shape or type checks (a wrong shape raises somewhere
        inside), ``feet`` must be one of (0,), (1,), (0, 1). Non-finite values still use the
        fallback, as in :meth:`solve`.
        """
        self._solves += 1
        mode = self._modes.get(feet)
        if mode is None:
            mode = self._modes[feet] = _Mode(feet, self.config)
        problem = mode.problem
        # Non-finite inputs give non-finite QP data (inf * 0 inside the products would warn,
        # hence the errstate); one check of P and q covers both cases.
        with np.errstate(invalid="ignore", over="ignore"):
            problem.build(b, Q_c, p)
        if not np.isfinite(problem.Pq).all():
            finite = np.isfinite(b).all() and np.isfinite(Q_c).all() and np.isfinite(p).all()
            reason = "non-finite QP data" if finite else "non-finite input"  # overflow or not
            return self._fallback(mode, reason, b, Q_c, p, 0)
        if self.inject_failures > 0:
            self.inject_failures -= 1
            return self._fallback(mode, "injected", b, Q_c, p, 0)
        try:
            x, status, ok, iters = mode.backend.solve(problem)
        except Exception as exc:  # a solver error must not stop the control loop
            mode.backend.reset()  # set the solver up again on the next tick
            reason = f"solver error: {type(exc).__name__}"
            return self._fallback(mode, reason, b, Q_c, p, 0)
        if not ok:
            return self._fallback(mode, status, b, Q_c, p, iters)
        if status == "solved inaccurate":
            self._inaccurate += 1

        forces = x.reshape(problem.n_points, 3)
        forces *= self.config.force_scale
        project_onto_constraints(forces, self.config.mu, self.config.f_max)
        mode.last_forces = forces.copy()
        return self._result(problem, forces, b, Q_c, status, True, iters)

    # ---- helpers ---------------------------------------------------------------------------

    @staticmethod
    def _check_feet(feet: object) -> tuple[int, ...]:
        valid = "a sorted tuple of distinct foot ids (0 = left, 1 = right): (), (0,), (1,), (0, 1)"
        if not isinstance(feet, tuple):
            raise ValueError(f"feet must be {valid}; got {feet!r} of type {type(feet).__name__}")
        if any(isinstance(f, bool) or not isinstance(f, (int, np.integer)) for f in feet):
            raise ValueError(f"feet must be {valid}; got {feet!r}")
        mode = tuple(int(f) for f in feet)
        if mode not in CONTACT_MODES:
            raise ValueError(f"feet must be {valid}; got {feet!r}")
        return mode

    @staticmethod
    def _as_array(name: str, value: object, shape: tuple[int, ...]) -> FloatArray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"{name} must be a real array of shape {shape}, got {type(value).__name__}"
            ) from None
        if arr.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
        return arr

    def _result(
        self,
        problem: QPProblem,
        forces: FloatArray,
        b: FloatArray,
        Q_c: FloatArray,
        status: str,
        solved: bool,
        iters: int,
    ) -> ContactQPResult:
        lam = np.dot(problem.G, forces.reshape(-1))
        self._last = (problem.feet, forces)
        return fast_frozen(
            ContactQPResult,
            {
                "point_forces": forces.reshape(problem.k, N_POINTS_PER_FOOT, 3),
                "wrenches": lam.reshape(problem.k, 6),
                "lambda_tilde": lam,
                "delta_G": b - np.dot(Q_c, lam),
                "status": status,
                "solved": solved,
                "iterations": int(iters),
            },
        )

    def _fallback(
        self,
        mode: _Mode,
        reason: str,
        b: FloatArray,
        Q_c: FloatArray,
        p: FloatArray,
        iters: int,
    ) -> ContactQPResult:
        self._failures += 1
        self.failure_reasons[reason] += 1
        b = np.nan_to_num(b, nan=0.0, posinf=0.0, neginf=0.0)
        Q_c = np.nan_to_num(Q_c, nan=0.0, posinf=0.0, neginf=0.0)
        p = np.nan_to_num(p, nan=0.0, posinf=0.0, neginf=0.0)
        problem = mode.problem
        with np.errstate(all="ignore"):  # absurdly large inputs may still overflow
            problem.build(b, Q_c, p)  # G, P, q of the sanitised data
            if self.config.on_failure == "zero_force":
                forces = np.zeros((problem.n_points, 3))
            elif mode.last_forces is not None:
                forces = mode.last_forces.copy()
            else:
                x: FloatArray = np.zeros(problem.n)
                if np.isfinite(problem.P).all() and np.isfinite(problem.q).all():
                    with contextlib.suppress(np.linalg.LinAlgError):
                        x = np.asarray(np.linalg.solve(problem.P, -problem.q), dtype=float)
                    if not np.isfinite(x).all():
                        x = np.zeros(problem.n)
                forces = (x * self.config.force_scale).reshape(problem.n_points, 3)
                project_onto_constraints(forces, self.config.mu, self.config.f_max)
            return self._result(problem, forces, b, Q_c, f"fallback:{reason}", False, iters)
