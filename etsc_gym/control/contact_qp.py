"""Contact-force QP of eq. (15): distribute the required base wrench over the feet.

Formulation
-----------
Each foot in contact touches the flat floor (normal +z) at ``N_POINTS_PER_FOOT = 4`` sole
corners. The decision variables are the world-frame point forces f_i [N], stacked foot by foot
(left first), point by point, (f_x, f_y, f_z) per point: 12 variables in single stance, 24 in
double stance. The wrench of one foot (force then moment, world axes, moment about the foot
frame origin p_foot) is

    w = Σ_i [f_i ; (p_i - p_foot) × f_i] = G_foot f_foot            (``foot_wrench_map``)

and λ̃ = G f stacks the wrenches of the k contact feet (G block diagonal, 6k × 12k). With the
required base wrench b ∈ R^6 and the base rows Q_c ∈ R^{6 × 6k} of the transposed task
Jacobian restricted to the contact wrench rows, the residual of the unactuated (base)
dynamics is δ_G = b - Q_c λ̃ = b - Q_c G f. Every control tick the QP (15)

    minimize_f   δ_Gᵀ W_G δ_G + λ̃ᵀ W_C λ̃ + ε ‖f‖²
    subject to   0 ≤ f_z (≤ f_max if configured),  |f_x| ≤ μ f_z,  |f_y| ≤ μ f_z   per point

is solved (``friction_constraints``). f_z ≥ 0 at the four corners keeps the centre of
pressure inside the sole; the tangential forces stay in a linearised friction pyramid.

* W_G (diagonal, 6) weights the residual of the base dynamics: the contact forces should
  produce b as well as the constraints allow.
* W_C (diagonal, the same 6 weights for every foot) is a small penalty on the wrenches. It
  selects the least-effort split of b between the feet in double stance (12 wrench
  components, 6 base equations).
* ε ‖f‖² (``ContactQPConfig.regularization``) is a tiny Tikhonov term. Four points per foot
  give 12 forces but only 6 wrench components, so G has a null space (internal "squeeze"
  forces, the diagonal f_z pattern) and GᵀW_C G is singular in f. ε > 0 makes the Hessian
  positive definite, so the solution is unique: within the null space of G, the
  minimum-norm corner distribution. With the default ε = 1e-8 (1e-4 of W_C) it biases λ̃ and
  δ_G by far less than the solver tolerance.

Numerics
--------
* Scaling: the QP is solved for x = f / ``force_scale`` (default 100 N, so x = O(1) for a
  46 kg robot, ≈ 56 N per corner in double stance) with the objective divided by
  force_scale²: ½ xᵀ P x + qᵀ x with P = 2 (Mᵀ W_G M + Gᵀ W_C G + ε I), M = Q_c G and
  q = -2 Mᵀ W_G b / force_scale.
* OSQP backend (default): one solver per contact mode (left, right, both), set up on first use
  with a fixed sparsity pattern (dense upper triangle of P, constant A); every tick only the
  values of P and q are updated, and the solver is warm started from its previous solution.
  The weights span 8 orders of magnitude (W_G : W_C : ε = 1 : 1e-4 : 1e-8), so ADMM stops
  (at tolerance 1e-7) long before the weakly weighted directions have converged: the split
  of b between the feet can be off by ~1 N and the split over the corners by ~0.1 N, although
  the objective is within ~1e-10 of the optimum. The OSQP solution is therefore *refined*
  (``ContactQPConfig.polish``, on by default) by a small active-set method on the per-point
  constraints (``_ActiveSetRefiner``): the equality-constrained QP of a working set is solved
  exactly in reduced variables, starting with the working set of the previous tick (almost
  always still optimal: one 24 × 24 Cholesky solve), then the one read off the OSQP
  solution, and a candidate is accepted only if it is feasible and satisfies the KKT sign
  conditions, i.e. it is the optimum. If no candidate is certified the plain OSQP solution
  is returned (counted in ``ContactQP.unpolished``). The certificate also rescues the rare
  cold solve that hits max_iter (status "refined:maximum iterations reached"). OSQP's own
  polishing is not used: it prints "Polishing not needed" on stdout, even with
  verbose=False, whenever no constraint is active. What remains unresolved, for both
  backends, is only what double precision cannot resolve: directions weighted by ε alone
  (the corner split within a foot) to ~1e-5 N.
* daqp backend: a dense dual active-set solver; exact, warm started from the previous active
  set, and about three times faster than OSQP + refinement here (its P and q are the
  workspace's own buffers, no copies). The controllers use it by default
  (``etsc_gym.control.config.DEFAULT_QP_BACKEND``); over the 10 s study march of each
  controller the two backends, run in lockstep on the same QP data, agree to
  max |Δλ̃| ≈ 1e-5 N and max |Δδ_G| ≈ 2e-9 (``etsc-gym bench``, docs/speed.md).
* Per tick the QP data are built with a handful of BLAS products (P = KᵀK + 2εI with the
  factor 2 folded into K), and P and q share one buffer, so a single check tells whether they
  are finite. :meth:`ContactQP.solve_stacked` is the control loop's entry (no argument
  validation); :meth:`ContactQP.solve` validates and then calls it.
* Finally the forces are projected onto the constraints (clip f_z into [0, f_max], then f_x,
  f_y into [-μ f_z, μ f_z]), which removes violations at the level of the solver tolerance
  (≤ 1e-5 N), so the returned forces are exactly feasible.

Failures never raise inside the control loop: on non-finite data, an unsuccessful solver
status or a solver exception, the *fallback* described in ``ContactQP.solve`` is used.
"""

from __future__ import annotations

import collections
import contextlib
import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from etsc_gym.frozen import fast_frozen

FloatArray = NDArray[np.float64]

#: Contact points (sole corners) per foot.
N_POINTS_PER_FOOT: int = 4
#: The valid ``feet`` tuples (contact modes), 0 = left, 1 = right, () = no contact.
CONTACT_MODES: tuple[tuple[int, ...], ...] = ((), (0,), (1,), (0, 1))
#: The valid ``ContactQPConfig.backend`` values.
BACKENDS: tuple[str, ...] = ("osqp", "daqp")

_VARS_PER_FOOT = 3 * N_POINTS_PER_FOOT
_DAQP_INF = 1e30  # daqp's "infinite" bound
_DAQP_EXITFLAGS = {
    2: "solved (soft)",
    1: "solved",
    -1: "primal infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "maximum iterations reached",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
}
# Entries of [p]_× in the moment rows of G_foot: (moment row, force column, component of p,
# sign), from [p]_× = [[0, -p_z, p_y], [p_z, 0, -p_x], [-p_y, p_x, 0]].
_SKEW_ROW = np.array([3, 3, 4, 4, 5, 5])
_SKEW_COL = np.array([1, 2, 0, 2, 0, 1])
_SKEW_SRC = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


# --------------------------------------------------------------------------------------------
# Configuration and result
# --------------------------------------------------------------------------------------------


def _finite_number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"ContactQPConfig.{name} must be a real number, got {value!r}")
    value_f = float(value)
    if not math.isfinite(value_f):
        raise ValueError(f"ContactQPConfig.{name} must be finite, got {value!r}")
    return value_f


def _weights(name: str, value: object, allow_scalar: bool) -> float | tuple[float, ...]:
    valid = "a number >= 0 or 6 numbers >= 0" if allow_scalar else "6 numbers >= 0"
    if np.ndim(value) == 0:  # type: ignore[arg-type]
        if not allow_scalar:
            raise ValueError(f"ContactQPConfig.{name} must be {valid}, got {value!r}")
        w = _finite_number(name, value)
        if w < 0:
            raise ValueError(f"ContactQPConfig.{name} must be {valid}, got {value!r}")
        return w
    try:
        values = tuple(_finite_number(name, v) for v in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise ValueError(f"ContactQPConfig.{name} must be {valid}, got {value!r}") from None
    if len(values) != 6 or any(v < 0 for v in values):
        raise ValueError(f"ContactQPConfig.{name} must be {valid}, got {value!r}")
    return values


@dataclass(frozen=True)
class ContactQPConfig:
    """Settings of the contact-force QP (15).

    Attributes
    ----------
    mu : float
        Friction coefficient of the linearised pyramid |f_x|, |f_y| ≤ μ f_z [-], > 0. The
        default 0.7 keeps a margin to MuJoCo's floor friction 1.0: the pyramid's corners have
        ‖f_t‖ = √2 · 0.7 f_z ≈ 0.99 f_z, so the whole pyramid lies inside the μ = 1 cone.
    W_G : tuple of float
        Diagonal of W_G (6 values >= 0): weights of the base-dynamics residual δ_G, force
        [1/N²] then moment [1/(N m)²]. Unit weights: with the CoM ≈ 0.8 m above the feet, a
        1 N m moment error and a ≈ 1.25 N force error disturb the CoM acceleration about
        equally, so neither block needs to dominate.
    W_C : float or tuple of float
        W_C: one weight for every wrench component, or 6 values (force [1/N²] then moment
        [1/(N m)²]) used for every contact foot; >= 0. The default 1e-4 is four orders below
        W_G: it fixes the split between the feet while leaving δ_G ≈ 5e-5 of the weight.
    regularization : float
        Tikhonov weight ε on ‖f‖² [1/N²], > 0; makes the point-force problem strictly convex.
    f_max : float or None
        Upper bound of the normal force at each contact point [N], > 0; None: no bound.
    force_scale : float
        Force unit of the scaled QP [N], > 0 (the variables f / force_scale are O(1)).
    eps_abs, eps_rel : float
        OSQP absolute (scaled units) and relative stopping tolerances, > 0. ``eps_abs`` is
        also daqp's primal feasibility tolerance.
    max_iter : int
        Iteration limit of OSQP (ADMM iterations) or daqp (active-set changes), >= 1.
    accept_inaccurate : bool
        Whether OSQP's "solved inaccurate" (max_iter reached with residuals within 10× the
        tolerances) counts as success as it is. Accepted results are refined and projected
        like solved ones and counted in ``ContactQP.inaccurate``; if False they are treated
        like any unconverged OSQP result (see ``polish``).
    polish : bool
        Refine OSQP solutions with the KKT-certified active-set method (see the module
        docstring). An unconverged OSQP result (e.g. "maximum iterations reached") whose
        refinement is certified optimal is returned as solved, with status
        "refined:<OSQP status>" (counted in ``ContactQP.rescued``); only uncertified ones use
        the fallback. Ignored by daqp, which is exact anyway.
    backend : str
        "osqp" (ADMM) or "daqp" (dense dual active set, imported when the ContactQP is
        constructed); both are core dependencies. This dataclass defaults to OSQP; the
        controllers' ``ControllerConfig`` defaults to daqp (``DEFAULT_QP_BACKEND``).
    """

    mu: float = 0.7
    W_G: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    W_C: float | tuple[float, ...] = 1e-4
    regularization: float = 1e-8
    f_max: float | None = None
    force_scale: float = 100.0
    eps_abs: float = 1e-7
    eps_rel: float = 1e-7
    max_iter: int = 4000
    accept_inaccurate: bool = True
    polish: bool = True
    backend: str = "osqp"

    def __post_init__(self) -> None:
        for name in ("mu", "regularization", "force_scale", "eps_abs", "eps_rel"):
            value = getattr(self, name)
            if _finite_number(name, value) <= 0:
                raise ValueError(
                    f"ContactQPConfig.{name} must be a finite number > 0, got {value!r}"
                )
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "W_G", _weights("W_G", self.W_G, allow_scalar=False))
        object.__setattr__(self, "W_C", _weights("W_C", self.W_C, allow_scalar=True))
        if self.f_max is not None:
            if _finite_number("f_max", self.f_max) <= 0:
                raise ValueError(
                    f"ContactQPConfig.f_max must be None or a finite number > 0 [N], "
                    f"got {self.f_max!r}"
                )
            object.__setattr__(self, "f_max", float(self.f_max))
        if (
            isinstance(self.max_iter, bool)
            or not isinstance(self.max_iter, (int, np.integer))
            or self.max_iter < 1
        ):
            raise ValueError(
                f"ContactQPConfig.max_iter must be an integer >= 1, got {self.max_iter!r}"
            )
        for name in ("accept_inaccurate", "polish"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"ContactQPConfig.{name} must be True or False, got {getattr(self, name)!r}"
                )
        if self.backend not in BACKENDS:
            raise ValueError(
                f"ContactQPConfig.backend must be one of {BACKENDS}, got {self.backend!r}"
            )

    @property
    def W_G_diag(self) -> FloatArray:
        """Diagonal of W_G, shape (6,)."""
        return np.array(self.W_G, dtype=float)

    @property
    def W_C_diag(self) -> FloatArray:
        """Diagonal of the per-foot block of W_C, shape (6,)."""
        return np.broadcast_to(np.asarray(self.W_C, dtype=float), (6,)).copy()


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
        "solved", "solved inaccurate", "refined:<OSQP status>" (OSQP did not converge but
        the refinement of its last iterate is certified optimal), "no_contact", or
        "fallback:<reason>".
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


# --------------------------------------------------------------------------------------------
# Pure building blocks
# --------------------------------------------------------------------------------------------


def foot_wrench_map(point_offsets: np.ndarray) -> FloatArray:
    """Map G_foot from a foot's point forces to its wrench (one diagonal block of G in (15)).

    Parameters
    ----------
    point_offsets : array_like, shape (n, 3)
        p_i - p_foot of each contact point in world axes [m] (n = 4 sole corners).

    Returns
    -------
    ndarray, shape (6, 3n)
        G_foot with [F; M] = G_foot f for f = (f_1x, f_1y, f_1z, f_2x, ...) [N]:
        F = Σ f_i [N] and M = Σ (p_i - p_foot) × f_i [N m] (moment about p_foot).
    """
    p = np.asarray(point_offsets, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"point_offsets must have shape (n, 3), got {p.shape}")
    n = p.shape[0]
    G = np.zeros((6, 3 * n))
    G[:3] = np.tile(np.eye(3), n)
    cols = 3 * np.arange(n)[:, None] + _SKEW_COL
    G[np.broadcast_to(_SKEW_ROW, cols.shape), cols] = p[:, _SKEW_SRC] * _SKEW_SIGN
    return G


def friction_constraints(
    n_points: int, mu: float, f_max: float | None = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Linear constraints l ≤ A f ≤ u of (15) for ``n_points`` points on a flat floor.

    Five rows per point i, acting on its variables (f_x, f_y, f_z) at columns 3i..3i+2:

    ===  ===============  ====  ==============
    row  A f              l     u
    ===  ===============  ====  ==============
    0    f_z              0     f_max (or +∞)
    1    f_x - μ f_z      -∞    0
    2    f_x + μ f_z      0     +∞
    3    f_y - μ f_z      -∞    0
    4    f_y + μ f_z      0     +∞
    ===  ===============  ====  ==============

    Parameters
    ----------
    n_points : int
        Number of contact points (4 per foot in contact), >= 0.
    mu : float
        Friction coefficient of the linearised pyramid [-], > 0.
    f_max : float or None
        Upper bound of each normal force [N], > 0; None for no bound.

    Returns
    -------
    A : ndarray, shape (5 n_points, 3 n_points)
        Dense constraint matrix [-].
    l, u : ndarray, shape (5 n_points,)
        Lower and upper bounds [N], ±inf for the open sides.
    """
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 0:
        raise ValueError(f"n_points must be an integer >= 0, got {n_points!r}")
    if not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be a finite number > 0, got {mu!r}")
    if f_max is not None and not (math.isfinite(f_max) and f_max > 0):
        raise ValueError(f"f_max must be None or a finite number > 0 [N], got {f_max!r}")
    block = np.array(
        [[0.0, 0.0, 1.0], [1.0, 0.0, -mu], [1.0, 0.0, mu], [0.0, 1.0, -mu], [0.0, 1.0, mu]]
    )
    A = np.kron(np.eye(n_points), block)
    l_block = np.array([0.0, -np.inf, 0.0, -np.inf, 0.0])
    u_block = np.array([np.inf if f_max is None else float(f_max), 0.0, np.inf, 0.0, np.inf])
    return A, np.tile(l_block, n_points), np.tile(u_block, n_points)


def _project_onto_constraints(forces: FloatArray, mu: float, f_max: float | None) -> None:
    """Clip point forces (n, 3) in place: f_z into [0, f_max], then f_x, f_y into ±μ f_z."""
    fz = forces[:, 2]
    np.maximum(fz, 0.0, out=fz)
    if f_max is not None:
        np.minimum(fz, f_max, out=fz)
    bound = mu * fz
    for c in (0, 1):
        col = forces[:, c]
        np.minimum(col, bound, out=col)
        np.maximum(col, -bound, out=col)


class _ActiveSetRefiner:
    """Exact solution of the scaled QP by an active-set method on the per-point constraints.

    The constraints of (15) are separable per point, so a working (active) set is described
    per point by ``on`` (else the point force is fixed at 0: f_z ≥ 0 and the four friction
    rows, a degenerate vertex, are active together), the active friction sides
    ``sx``, ``sy`` ∈ {-1, 0, +1} (f_x = s_x μ f_z; 0 = inactive) and ``top`` (f_z = f_max).
    On a working set the point forces are x = T z + c and the QP reduces to the positive
    definite system TᵀPT z = -Tᵀ(P c + q) (Cholesky). A point is accepted only if it is
    primal feasible and all KKT multipliers have the right sign, i.e. it is the global
    optimum of the convex QP.

    ``refine`` first tries the primal-dual active-set iteration (every violation corrected
    at once), started from the working set of the previous solve (in the control loop it is
    almost always still optimal: one linear solve) and then from the one read off the OSQP
    solution; if neither converges within ``PDAS_ROUNDS`` it runs the safe primal active-set
    method (Nocedal & Wright, Algorithm 16.3) from the projected OSQP solution. All
    quantities are in the scaled units of the QP.
    """

    PDAS_ROUNDS = 3

    def __init__(self, n_points: int, mu: float, f_max: float | None) -> None:
        from scipy.linalg.lapack import dposv  # a LAPACK handle: no scipy work per call

        self._dposv = dposv
        self.n_pts = n_points
        self.mu = mu
        self.f_max = f_max
        n = 3 * n_points
        self.ix = 3 * np.arange(n_points)
        self.iy, self.iz = self.ix + 1, self.ix + 2
        self.T_full = np.eye(n)
        self.keep = np.empty(n, dtype=bool)
        self._key: bytes | None = None
        self._T = self.T_full
        self._c = np.zeros(n)
        self._identity = True
        self.last: tuple[Any, Any, Any, Any] | None = None  # working set of the last solve

    def _subspace(self, on: Any, sx: Any, sy: Any, top: Any) -> None:
        """T and c of the working set (cached: it usually repeats from tick to tick)."""
        key = on.tobytes() + sx.tobytes() + sy.tobytes() + top.tobytes()
        if key == self._key:
            return
        mu, ix, iy, iz = self.mu, self.ix, self.iy, self.iz
        self.T_full[ix, iz] = sx * mu
        self.T_full[iy, iz] = sy * mu
        self.keep[ix] = on & (sx == 0)
        self.keep[iy] = on & (sy == 0)
        self.keep[iz] = on & ~top
        self._identity = bool(self.keep.all())
        self._T = self.T_full if self._identity else self.T_full[:, self.keep]
        c = np.zeros_like(self._c)
        if self.f_max is not None:
            c[iz] = np.where(top, self.f_max, 0.0)
            c[ix] = sx * mu * c[iz]
            c[iy] = sy * mu * c[iz]
        self._c = c
        self._key = key

    def minimize(
        self, P: FloatArray, q: FloatArray, on: Any, sx: Any, sy: Any, top: Any
    ) -> FloatArray | None:
        """Minimiser of the QP on the working set's affine subspace, shape (n,)."""
        self._subspace(on, sx, sy, top)
        if self._identity:  # nothing active: the unconstrained minimiser
            _, z, info = self._dposv(P, -q)
            return z if info == 0 else None
        T, c = self._T, self._c
        if T.shape[1] == 0:
            return c.copy()
        TP = T.T @ P
        _, z, info = self._dposv(TP @ T, -(TP @ c + T.T @ q))
        if info != 0:
            return None
        return T @ z + c

    def multipliers(self, g: FloatArray, on: Any, sx: Any, sy: Any, top: Any) -> FloatArray:
        """KKT multipliers (n_pts, 4) of the working set; +inf where not in it.

        Columns: friction x side, friction y side, f_z ≤ f_max, point at rest. A point at
        rest (f = 0) needs g·r ≥ 0 on the pyramid's edges r = (±μ, ±μ, 1), i.e.
        g_z - μ (|g_x| + |g_y|) ≥ 0, which is the value of its column.
        """
        mu = self.mu
        nu_x = -sx * g[:, 0]  # 0 where the side is inactive
        nu_y = -sy * g[:, 1]
        nu = np.full((self.n_pts, 4), np.inf)
        nu[:, 0] = np.where(sx != 0, nu_x, np.inf)
        nu[:, 1] = np.where(sy != 0, nu_y, np.inf)
        nu[:, 2] = np.where(top, -g[:, 2] + mu * (nu_x + nu_y), np.inf)
        nu[:, 3] = np.where(on, np.inf, g[:, 2] - mu * (np.abs(g[:, 0]) + np.abs(g[:, 1])))
        return nu

    def working_set_of(self, x: FloatArray, tau: float) -> tuple[Any, Any, Any, Any]:
        """Constraints active within ``tau`` at the feasible point forces x (n_pts, 3)."""
        mu, fz = self.mu, x[:, 2]
        on = fz > tau
        sx = np.where(x[:, 0] >= mu * fz - tau, 1, np.where(-x[:, 0] >= mu * fz - tau, -1, 0))
        sy = np.where(x[:, 1] >= mu * fz - tau, 1, np.where(-x[:, 1] >= mu * fz - tau, -1, 0))
        if self.f_max is None:
            top = np.zeros(self.n_pts, dtype=bool)
        else:
            top = on & (fz >= self.f_max - tau)
        return on, sx * on, sy * on, top

    def refine(self, x0: FloatArray, P: FloatArray, q: FloatArray) -> FloatArray | None:
        """The exact optimum (n,) near the OSQP solution x0, or None if not found."""
        f_scale = max(1.0, float(x0[2::3].max()))
        tol_p = 1e-7 * f_scale  # primal feasibility of a subspace minimiser
        tol_d = 1e-12 * max(1.0, float(np.abs(q).max()))  # sign tolerance of multipliers
        if self.last is not None:
            xw = self._pdas(P, q, self.last, tol_p, tol_d)
            if xw is not None:
                return xw
        x = x0.reshape(self.n_pts, 3).copy()
        _project_onto_constraints(x, self.mu, self.f_max)
        start = self.working_set_of(x, 1e-6 * f_scale)  # active within the OSQP accuracy
        xw = self._pdas(P, q, start, tol_p, tol_d)
        if xw is None:
            xw = self._primal(x, start, P, q, tol_d)
        if xw is None:
            self.last = None
        return xw

    def _pdas(
        self,
        P: FloatArray,
        q: FloatArray,
        working_set: tuple[Any, Any, Any, Any],
        tol_p: float,
        tol_d: float,
    ) -> FloatArray | None:
        """Primal-dual active set: correct every violation at once, PDAS_ROUNDS times."""
        on, sx, sy, top = working_set
        mu, f_max = self.mu, self.f_max
        for _ in range(self.PDAS_ROUNDS):
            xw = self.minimize(P, q, on, sx, sy, top)
            if xw is None:
                return None
            f = xw.reshape(self.n_pts, 3)
            g = (P @ xw + q).reshape(self.n_pts, 3)
            fz = f[:, 2]
            bound = mu * fz + tol_p
            neg = on & (fz < -tol_p)
            bad_x = (sx == 0) & on & (np.abs(f[:, 0]) > bound)
            bad_y = (sy == 0) & on & (np.abs(f[:, 1]) > bound)
            over = ~top & on & (fz > f_max + tol_p) if f_max is not None else neg & False
            nu_x = -sx * g[:, 0]
            nu_y = -sy * g[:, 1]
            drop_x = nu_x < -tol_d
            drop_y = nu_y < -tol_d
            drop_top = top & (mu * (nu_x + nu_y) - g[:, 2] < -tol_d)
            wake = ~on & (g[:, 2] - mu * (np.abs(g[:, 0]) + np.abs(g[:, 1])) < -tol_d)
            if not (neg | bad_x | bad_y | over | drop_x | drop_y | drop_top | wake).any():
                self.last = (on, sx, sy, top)
                return xw
            sx = np.where(bad_x, np.sign(f[:, 0]).astype(int), np.where(drop_x, 0, sx))
            sy = np.where(bad_y, np.sign(f[:, 1]).astype(int), np.where(drop_y, 0, sy))
            top = (top | over) & ~drop_top
            on = (on & ~neg) | wake
            # A point leaving rest starts on the steepest edge of the pyramid.
            sx = np.where(wake, np.where(g[:, 0] > 0, -1, 1), np.where(neg, 0, sx))
            sy = np.where(wake, np.where(g[:, 1] > 0, -1, 1), np.where(neg, 0, sy))
            top &= ~(neg | wake)
        return None

    def _primal(
        self,
        x: FloatArray,
        working_set: tuple[Any, Any, Any, Any],
        P: FloatArray,
        q: FloatArray,
        tol_d: float,
    ) -> FloatArray | None:
        """Primal active-set method from the feasible point forces x (n_pts, 3)."""
        mu, f_max, n_pts = self.mu, self.f_max, self.n_pts
        on, sx, sy, top = (a.copy() for a in working_set)
        # Put x exactly on its working set (it stays feasible).
        x[~on] = 0.0
        if f_max is not None:
            x[top, 2] = f_max
        x[:, 0] = np.where(sx != 0, sx * mu * x[:, 2], x[:, 0])
        x[:, 1] = np.where(sy != 0, sy * mu * x[:, 2], x[:, 1])
        slack = np.empty((n_pts, 6))
        rate = np.empty((n_pts, 6))
        for _ in range(4 * n_pts + 8):
            xw = self.minimize(P, q, on, sx, sy, top)
            if xw is None:
                return None
            d = xw.reshape(n_pts, 3) - x
            # Step to the first constraint outside the working set; kinds per point:
            # 0: f_z >= 0, 1/2: ±f_x <= μ f_z, 3/4: ±f_y <= μ f_z, 5: f_z <= f_max.
            slack[:, 0], rate[:, 0] = x[:, 2], -d[:, 2]
            slack[:, 1], rate[:, 1] = mu * x[:, 2] - x[:, 0], d[:, 0] - mu * d[:, 2]
            slack[:, 2], rate[:, 2] = mu * x[:, 2] + x[:, 0], -d[:, 0] - mu * d[:, 2]
            slack[:, 3], rate[:, 3] = mu * x[:, 2] - x[:, 1], d[:, 1] - mu * d[:, 2]
            slack[:, 4], rate[:, 4] = mu * x[:, 2] + x[:, 1], -d[:, 1] - mu * d[:, 2]
            slack[:, 5] = np.inf if f_max is None else f_max - x[:, 2]
            rate[:, 5] = d[:, 2]
            free_x, free_y = on & (sx == 0), on & (sy == 0)
            outside = np.stack([on, free_x, free_x, free_y, free_y, on & ~top], axis=1)
            blocking = outside & (rate > 1e-14)
            steps = np.full((n_pts, 6), np.inf)
            steps[blocking] = np.maximum(slack[blocking], 0.0) / rate[blocking]
            j = int(np.argmin(steps))
            alpha = float(steps.flat[j])
            if alpha < 1.0:
                x += alpha * d
                i, kind = divmod(j, 6)
                if kind == 0:
                    on[i], sx[i], sy[i], top[i] = False, 0, 0, False
                    x[i] = 0.0
                elif kind == 5 and f_max is not None:
                    top[i] = True
                    x[i, 2] = f_max
                elif kind in (1, 2):
                    sx[i] = 1 if kind == 1 else -1
                else:
                    sy[i] = 1 if kind == 3 else -1
                if sx[i]:
                    x[i, 0] = sx[i] * mu * x[i, 2]
                if sy[i]:
                    x[i, 1] = sy[i] * mu * x[i, 2]
                continue
            x = xw.reshape(n_pts, 3)
            g = (P @ xw + q).reshape(n_pts, 3)
            nu = self.multipliers(g, on, sx, sy, top)
            j = int(np.argmin(nu))
            if nu.flat[j] >= -tol_d:
                self.last = (on, sx, sy, top)
                return xw
            i, kind = divmod(j, 4)  # drop the most negative multiplier
            if kind == 0:
                sx[i] = 0
            elif kind == 1:
                sy[i] = 0
            elif kind == 2:
                top[i] = False
            else:  # leave the rest point along the steepest edge of the pyramid
                on[i] = True
                sx[i] = -1 if g[i, 0] > 0 else 1
                sy[i] = -1 if g[i, 1] > 0 else 1
        return None


# --------------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------------


class _ModeWorkspace:
    """Preallocated data and the solver of one contact mode (feet tuple)."""

    def __init__(self, feet: tuple[int, ...], cfg: ContactQPConfig) -> None:
        k = len(feet)
        self.feet = feet
        self.k = k
        self.n_points = N_POINTS_PER_FOOT * k
        self.n = 3 * self.n_points
        n = self.n
        # G: identity blocks from foot_wrench_map, moment rows written every tick through
        # flat indices (the same entries foot_wrench_map fills).
        self.G = np.zeros((6 * k, n))
        zero_offsets = np.zeros((N_POINTS_PER_FOOT, 3))
        for j in range(k):
            self.G[6 * j : 6 * j + 6, _VARS_PER_FOOT * j : _VARS_PER_FOOT * (j + 1)] = (
                foot_wrench_map(zero_offsets)
            )
        point = np.arange(self.n_points)[:, None]
        rows = 6 * (point // N_POINTS_PER_FOOT) + _SKEW_ROW
        cols = 3 * point + _SKEW_COL
        self.skew_flat = (rows * n + cols).ravel()
        # K = √2 [W_G^½ Q_c G ; W_C^½ G], so that P - 2ε I = KᵀK (the factor 2 of P folded in).
        self.K = np.empty((6 + 6 * k, n))
        self.sqrt2_wG_col = (math.sqrt(2.0) * np.sqrt(cfg.W_G_diag))[:, None].copy()
        self.sqrt2_wC_col = (math.sqrt(2.0) * np.sqrt(np.tile(cfg.W_C_diag, k)))[:, None].copy()
        # q = -2 (Q_c G)ᵀ W_G b / force_scale = K_Gᵀ (q_coef ∘ b).
        self.q_coef = -math.sqrt(2.0) * np.sqrt(cfg.W_G_diag) / cfg.force_scale
        self.eps2 = 2.0 * cfg.regularization
        # P (full symmetric Hessian of the scaled QP) and q share one buffer, so one check
        # tells whether the QP data are finite.
        self.Pq = np.empty((n + 1, n))
        self.P = self.Pq[:n]
        self.q = self.Pq[n]
        A, lower, upper = friction_constraints(self.n_points, cfg.mu, cfg.f_max)
        self.A = A
        self.l = lower / cfg.force_scale  # scaled bounds (A is homogeneous)
        self.u = upper / cfg.force_scale
        f_max_scaled = None if cfg.f_max is None else cfg.f_max / cfg.force_scale
        self.refiner = _ActiveSetRefiner(self.n_points, cfg.mu, f_max_scaled)
        # Upper triangle of P in CSC order (column j holds rows 0..j). np.tril_indices lists
        # (i, j), i >= j, row by row, i.e. the upper triangle column by column with i the
        # column; P is symmetric, so P[tril] are the upper-triangular values in CSC order.
        tri_i, tri_j = np.tril_indices(n)
        self.triu_csc_flat = tri_i * n + tri_j
        self.triu_csc_rows = tri_j.astype(np.int64)  # CSC row index of each value
        self.triu_csc_indptr = np.concatenate(([0], np.cumsum(np.arange(1, n + 1))))
        self.Px = np.empty(tri_i.size)
        self.solver: Any = None
        self.last_x: FloatArray | None = None  # last good OSQP iterate (scaled) ...
        self.last_y: FloatArray | None = None  # ... and its duals, to re-warm-start OSQP
        self.last_forces: FloatArray | None = None  # last successful forces [N], (n_points, 3)
        # daqp data, owned here for the model's lifetime (daqp may keep pointers to it). daqp
        # does not modify H and f; it reads them again on every update.
        self.daqp_H = self.P
        self.daqp_f = self.q
        self.daqp_A = np.ascontiguousarray(A)
        self.daqp_bu = np.minimum(self.u, _DAQP_INF)
        self.daqp_bl = np.maximum(self.l, -_DAQP_INF)
        self.daqp_sense = np.zeros(A.shape[0], dtype=np.int32)

    def build(self, b: FloatArray, Q_c: FloatArray, p: FloatArray) -> None:
        """Fill G, P and q of the scaled QP for this tick (p: stacked offsets, (4k, 3))."""
        G, K = self.G, self.K
        G.reshape(-1)[self.skew_flat] = (p[:, _SKEW_SRC] * _SKEW_SIGN).reshape(-1)
        np.dot(Q_c * self.sqrt2_wG_col, G, out=K[:6])
        np.multiply(G, self.sqrt2_wC_col, out=K[6:])
        np.dot(K.T, K, out=self.P)
        self.P.reshape(-1)[:: self.n + 1] += self.eps2
        np.dot(K[:6].T, self.q_coef * b, out=self.q)


class ContactQP:
    """Contact-force QP (15) with one warm-started solver per contact mode.

    Parameters
    ----------
    config : ContactQPConfig, optional
        Weights, friction, tolerances and backend (default ``ContactQPConfig()``).

    Raises
    ------
    ImportError
        If ``config.backend == "daqp"`` and daqp is not installed.

    Notes
    -----
    Counters (lifetime statistics): ``solves`` counts calls with at least one foot in contact;
    ``failures`` those that ended in the fallback (per reason in ``failure_reasons``);
    ``inaccurate`` accepted OSQP "solved inaccurate" results; ``rescued`` unconverged OSQP
    results whose refinement was certified optimal (status "refined:..."); ``unpolished``
    converged OSQP results whose refinement found no certified optimum (the plain, projected
    OSQP solution was returned).
    ``reset()`` (e.g. at an episode reset) forgets the solvers, warm starts and last
    solutions, so the next solve is a cold one, but keeps the counters; ``reset_counters()``
    zeroes them.
    """

    def __init__(self, config: ContactQPConfig | None = None) -> None:
        self.config = ContactQPConfig() if config is None else config
        if not isinstance(self.config, ContactQPConfig):
            raise ValueError(f"config must be a ContactQPConfig, got {type(config).__name__}")
        self._backend: Any
        if self.config.backend == "daqp":
            try:
                self._backend = importlib.import_module("daqp")
            except ImportError as exc:
                raise ImportError(
                    "ContactQPConfig.backend='daqp' needs daqp, a dependency of etsc-gym "
                    "(pip install daqp); use backend='osqp' otherwise"
                ) from exc
        else:
            self._backend = importlib.import_module("osqp")
        self._modes: dict[tuple[int, ...], _ModeWorkspace] = {}
        self.failure_reasons: collections.Counter[str] = collections.Counter()
        self._solves = 0
        self._failures = 0
        self._inaccurate = 0
        self._unpolished = 0
        self._rescued = 0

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

    @property
    def rescued(self) -> int:
        """Number of unconverged OSQP solves whose refinement was certified optimal."""
        return self._rescued

    @property
    def unpolished(self) -> int:
        """Number of OSQP results returned without a successful active-set refinement."""
        return self._unpolished

    def reset(self) -> None:
        """Forget all solvers, warm starts and last solutions; keep the counters."""
        self._modes.clear()

    def reset_counters(self) -> None:
        """Zero all counters and ``failure_reasons``."""
        self._solves = self._failures = self._inaccurate = self._unpolished = self._rescued = 0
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
        for any solver status other than "solved" (and "solved inaccurate" if
        ``accept_inaccurate``) unless the refinement certifies OSQP's last iterate (see
        ``ContactQPConfig.polish``), for a non-finite solution and when the solver raises. It
        returns the last successful point forces of the same contact mode (one control
        period old in the 500 Hz loop), else a static distribution: the unconstrained
        minimiser of (15) projected onto the constraints (f_z clipped to [0, f_max], then
        f_x, f_y into ±μ f_z). Non-finite input entries are replaced by 0 for the fallback,
        so λ̃ and δ_G are finite too (and computed with the current geometry). After a failed
        OSQP solve the solver is re-warm-started from its last successful iterate.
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
        ws = self._modes.get(feet)
        if ws is None:
            ws = self._modes[feet] = _ModeWorkspace(feet, self.config)
        # Non-finite inputs give non-finite QP data (inf * 0 inside the products would warn,
        # hence the errstate); one check of P and q covers both cases.
        with np.errstate(invalid="ignore", over="ignore"):
            ws.build(b, Q_c, p)
        if not np.isfinite(ws.Pq).all():
            finite = np.isfinite(b).all() and np.isfinite(Q_c).all() and np.isfinite(p).all()
            reason = "non-finite QP data" if finite else "non-finite input"  # overflow or not
            return self._fallback(ws, reason, b, Q_c, p, 0)
        try:
            if self.config.backend == "osqp":
                x, status, ok, iters = self._solve_osqp(ws)
            else:
                x, status, ok, iters = self._solve_daqp(ws)
        except Exception as exc:  # a solver error must not stop the control loop
            ws.solver = None  # set the solver up again on the next tick
            reason = f"solver error: {type(exc).__name__}"
            return self._fallback(ws, reason, b, Q_c, p, 0)
        if not ok:
            return self._fallback(ws, status, b, Q_c, p, iters)

        forces = x.reshape(ws.n_points, 3)
        forces *= self.config.force_scale
        _project_onto_constraints(forces, self.config.mu, self.config.f_max)
        ws.last_forces = forces.copy()
        return self._result(ws, forces, b, Q_c, status, True, iters)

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
        ws: _ModeWorkspace,
        forces: FloatArray,
        b: FloatArray,
        Q_c: FloatArray,
        status: str,
        solved: bool,
        iters: int,
    ) -> ContactQPResult:
        lam = np.dot(ws.G, forces.reshape(-1))
        return fast_frozen(
            ContactQPResult,
            {
                "point_forces": forces.reshape(ws.k, N_POINTS_PER_FOOT, 3),
                "wrenches": lam.reshape(ws.k, 6),
                "lambda_tilde": lam,
                "delta_G": b - np.dot(Q_c, lam),
                "status": status,
                "solved": solved,
                "iterations": int(iters),
            },
        )

    def _fallback(
        self,
        ws: _ModeWorkspace,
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
        with np.errstate(all="ignore"):  # absurdly large inputs may still overflow
            ws.build(b, Q_c, p)  # G, P, q of the sanitised data
            if ws.last_forces is not None:
                forces = ws.last_forces.copy()
            else:
                x: FloatArray = np.zeros(ws.n)
                if np.isfinite(ws.P).all() and np.isfinite(ws.q).all():
                    with contextlib.suppress(np.linalg.LinAlgError):
                        x = np.asarray(np.linalg.solve(ws.P, -ws.q), dtype=float)
                    if not np.isfinite(x).all():
                        x = np.zeros(ws.n)
                forces = (x * self.config.force_scale).reshape(ws.n_points, 3)
                _project_onto_constraints(forces, self.config.mu, self.config.f_max)
            return self._result(ws, forces, b, Q_c, f"fallback:{reason}", False, iters)

    def _solve_osqp(self, ws: _ModeWorkspace) -> tuple[FloatArray, str, bool, int]:
        osqp = self._backend
        np.take(ws.P, ws.triu_csc_flat, out=ws.Px)
        if ws.solver is None:
            import scipy.sparse as sp  # setup only

            # Dense upper triangle with an explicit pattern: entries that happen to be zero
            # now are stored too, so the pattern (and every Px update) never changes.
            P_csc = sp.csc_matrix(
                (ws.Px.copy(), ws.triu_csc_rows, ws.triu_csc_indptr), shape=(ws.n, ws.n)
            )
            solver = osqp.OSQP()
            solver.setup(
                P_csc,
                ws.q.copy(),
                sp.csc_matrix(ws.A),
                ws.l,
                ws.u,
                verbose=False,
                eps_abs=self.config.eps_abs,
                eps_rel=self.config.eps_rel,
                max_iter=int(self.config.max_iter),
                polishing=False,  # OSQP's polish prints even with verbose=False
                warm_starting=True,
            )
            ws.solver = solver
        else:
            # The wrapper keeps a reference to Px (for derivatives): hand it a copy.
            ws.solver.update(q=ws.q, Px=ws.Px.copy())
        res = ws.solver.solve(raise_error=False)
        status_val = int(res.info.status_val)
        status = str(res.info.status)
        iters = int(res.info.iter)
        x = np.asarray(res.x, dtype=float)
        solved = status_val == int(osqp.SolverStatus.OSQP_SOLVED)
        inaccurate = status_val == int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        finite = bool(np.isfinite(x).all())
        if finite and (solved or (inaccurate and self.config.accept_inaccurate)):
            if inaccurate:
                self._inaccurate += 1
            ws.last_x = x
            ws.last_y = np.asarray(res.y, dtype=float)
            if self.config.polish:
                refined = ws.refiner.refine(x, ws.P, ws.q)
                if refined is None:
                    self._unpolished += 1
                else:
                    x = refined
                    ws.solver.warm_start(x=x)
            return x, status, True, iters
        if finite and self.config.polish:
            # OSQP did not converge, but a KKT-certified refinement of its last iterate is
            # the exact optimum all the same.
            refined = ws.refiner.refine(x, ws.P, ws.q)
            if refined is not None:
                self._rescued += 1
                return refined, f"refined:{status}", True, iters
        if not finite:
            status = "non-finite solution"
        # Do not continue from a diverged or unconverged iterate.
        if ws.last_x is not None and ws.last_y is not None:
            ws.solver.warm_start(x=ws.last_x, y=ws.last_y)
        else:
            ws.solver.warm_start(x=np.zeros(ws.n), y=np.zeros(ws.A.shape[0]))
        return x, status, False, iters

    def _solve_daqp(self, ws: _ModeWorkspace) -> tuple[FloatArray, str, bool, int]:
        # ws.daqp_H and ws.daqp_f are ws.P and ws.q themselves: no copies.
        if ws.solver is None:
            model = self._backend.Model()
            model.settings = {
                "iter_limit": int(self.config.max_iter),
                "primal_tol": self.config.eps_abs,
            }
            ws.daqp_sense[...] = 0
            setup = model.setup(
                ws.daqp_H, ws.daqp_f, ws.daqp_A, ws.daqp_bu, ws.daqp_bl, ws.daqp_sense
            )
            flag = int(setup[0] if isinstance(setup, tuple) else setup)
            if flag < 0:
                raise RuntimeError(f"daqp setup failed with exit flag {flag}")
            ws.solver = model
        else:
            ws.solver.update(H=ws.daqp_H, f=ws.daqp_f)  # keeps the previous active set
        x, _fval, exitflag, info = ws.solver.solve()
        exitflag = int(exitflag)
        status = _DAQP_EXITFLAGS.get(exitflag, f"daqp exit flag {exitflag}")
        x = np.asarray(x, dtype=float)
        ok = exitflag == 1 and bool(np.isfinite(x).all())
        if exitflag == 1 and not ok:
            status = "non-finite solution"
        return x, status, ok, int(info["iterations"])
