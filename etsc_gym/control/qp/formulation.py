"""The formulation of the contact-force QP (15): G, the friction pyramid, and P, q of a tick.

Each foot in contact touches the flat floor (normal +z) at ``N_POINTS_PER_FOOT = 4`` sole
corners. The decision variables are the world-frame point forces f_i [N], stacked foot by foot
(left first), point by point, (f_x, f_y, f_z) per point: 12 variables in single stance, 24 in
double stance. The wrench of one foot (force then moment, world axes, moment about the foot
frame origin p_foot) is

    w = Σ_i [f_i ; (p_i - p_foot) × f_i] = G_foot f_foot            (:func:`foot_wrench_map`)

and λ̃ = G f stacks the wrenches of the k contact feet (G block diagonal, 6k × 12k). With the
required base wrench b ∈ R^6 and the base rows Q_c ∈ R^{6 × 6k} of the transposed task
Jacobian restricted to the contact wrench rows, the residual of the unactuated (base)
dynamics is δ_G = b - Q_c λ̃ = b - Q_c G f. The QP (15) is

    minimize_f   δ_Gᵀ W_G δ_G + λ̃ᵀ W_C λ̃ + ε ‖f‖²
    subject to   0 ≤ f_z (≤ f_max if configured),  |f_x| ≤ μ f_z,  |f_y| ≤ μ f_z   per point

(:func:`friction_constraints`). f_z ≥ 0 at the four corners keeps the centre of pressure
inside the sole; the tangential forces stay in a linearised friction pyramid.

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

Scaling: the QP is solved for x = f / ``force_scale`` (default 100 N, so x = O(1) for a 46 kg
robot, ≈ 56 N per corner in double stance) with the objective divided by force_scale²:
½ xᵀ P x + qᵀ x with P = 2 (Mᵀ W_G M + Gᵀ W_C G + ε I), M = Q_c G and
q = -2 Mᵀ W_G b / force_scale, under l ≤ A x ≤ u with the bounds divided by force_scale (A is
homogeneous). :class:`QPProblem` holds these data for one contact mode and refills them every
tick with a handful of BLAS products (P = KᵀK + 2εI with the factor 2 folded into K); P and q
share one buffer, so a single check tells whether they are finite.
"""

from __future__ import annotations

import math

import numpy as np

from etsc_gym.control.qp.config import ContactQPConfig, FloatArray

#: Contact points (sole corners) per foot.
N_POINTS_PER_FOOT: int = 4
#: The valid ``feet`` tuples (contact modes), 0 = left, 1 = right, () = no contact.
CONTACT_MODES: tuple[tuple[int, ...], ...] = ((), (0,), (1,), (0, 1))

_VARS_PER_FOOT = 3 * N_POINTS_PER_FOOT
# Entries of [p]_× in the moment rows of G_foot: (moment row, force column, component of p,
# sign), from [p]_× = [[0, -p_z, p_y], [p_z, 0, -p_x], [-p_y, p_x, 0]].
_SKEW_ROW = np.array([3, 3, 4, 4, 5, 5])
_SKEW_COL = np.array([1, 2, 0, 2, 0, 1])
_SKEW_SRC = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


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


def project_onto_constraints(forces: FloatArray, mu: float, f_max: float | None) -> None:
    """Clip point forces (n, 3) [N] in place: f_z into [0, f_max], then f_x, f_y into ±μ f_z.

    Applied to every solver result, it removes violations at the level of the solver
    tolerance, so the returned forces are exactly feasible.
    """
    fz = forces[:, 2]
    np.maximum(fz, 0.0, out=fz)
    if f_max is not None:
        np.minimum(fz, f_max, out=fz)
    bound = mu * fz
    for c in (0, 1):
        col = forces[:, c]
        np.minimum(col, bound, out=col)
        np.maximum(col, -bound, out=col)


def _face_projections(y: FloatArray, mu: float, f_max: float | None) -> FloatArray:
    """Projections of points y (n, 3) onto the affine hulls of one point's constraint faces.

    The faces of {|f_x|, |f_y| <= μ f_z, f_z <= f_max}: the interior, the apex, the four side
    faces and side edges, and with f_max the cap, its four edges and four corners. Returns
    (n, m, 3) candidates.
    """
    n = y.shape[0]
    cands = [y, np.zeros_like(y)]
    nn, dd = 1.0 + mu * mu, 1.0 + 2.0 * mu * mu
    yx, yy, yz = y[:, 0], y[:, 1], y[:, 2]
    for s in (-1.0, 1.0):
        ax = (s * yx - mu * yz) / nn
        ay = (s * yy - mu * yz) / nn
        cands.append(np.stack([yx - s * ax, yy, yz + mu * ax], axis=1))
        cands.append(np.stack([yx, yy - s * ay, yz + mu * ay], axis=1))
        for t in (-1.0, 1.0):
            a = np.maximum(0.0, (s * mu * yx + t * mu * yy + yz) / dd)
            cands.append(np.stack([s * mu * a, t * mu * a, a], axis=1))
            if f_max is not None:
                cands.append(np.tile([s * mu * f_max, t * mu * f_max, f_max], (n, 1)))
        if f_max is not None:
            cands.append(np.stack([np.full(n, s * mu * f_max), yy, np.full(n, f_max)], axis=1))
            cands.append(np.stack([yx, np.full(n, s * mu * f_max), np.full(n, f_max)], axis=1))
    if f_max is not None:
        cands.append(np.stack([yx, yy, np.full(n, f_max)], axis=1))
    return np.stack(cands, axis=1)


def project_onto_pyramid(y: FloatArray, mu: float, f_max: float | None) -> FloatArray:
    """Euclidean projection of point forces y (n, 3) onto each point's constraints of (15).

    The constraint set of a point is {|f_x|, |f_y| <= μ f_z, 0 <= f_z (<= f_max)}, in the
    units of y. Unlike :func:`project_onto_constraints` (a clipping, not the nearest point),
    this is the nearest feasible point: the closest feasible of the projections onto the
    affine hulls of the set's faces (the nearest point lies inside one face).
    """
    y = np.asarray(y, dtype=float)
    cands = _face_projections(y, mu, f_max)
    tol = 1e-12 * (1.0 + np.abs(y).sum(axis=1))[:, None]
    bound = mu * cands[..., 2] + tol
    ok = (np.abs(cands[..., 0]) <= bound) & (np.abs(cands[..., 1]) <= bound)
    if f_max is not None:
        ok &= cands[..., 2] <= f_max + tol
    dist = np.where(ok, ((cands - y[:, None, :]) ** 2).sum(axis=2), np.inf)
    best = np.argmin(dist, axis=1)
    return cands[np.arange(y.shape[0]), best]


def kkt_residual(
    P: FloatArray, q: FloatArray, x: FloatArray, mu: float, f_max_scaled: float | None
) -> float:
    """The KKT residual of the scaled QP (15) at x: ‖x - Π_C(x - (P x + q))‖_∞.

    The natural residual: Π_C is the Euclidean projection onto the per-point constraints
    (:func:`project_onto_pyramid`, with the scaled bound ``f_max_scaled`` = f_max /
    force_scale or None), P x + q the gradient. It is 0 exactly at the minimiser of the convex
    QP and positive elsewhere; it is in the QP's scaled units (force / force_scale, a step of
    1 along the negative gradient). Non-finite data give +inf. The C++ twin is
    ``etsc_gym._native.qp_kkt_residual``.
    """
    P, q, x = (np.asarray(a, dtype=float) for a in (P, q, x))
    if not (np.isfinite(P).all() and np.isfinite(q).all() and np.isfinite(x).all()):
        return math.inf
    y = (x - (P @ x + q)).reshape(-1, 3)
    proj = project_onto_pyramid(y, mu, f_max_scaled)
    return float(np.max(np.abs(x.reshape(-1, 3) - proj), initial=0.0))


class QPProblem:
    """The scaled QP (15) of one contact mode: fixed structure, P and q refilled every tick.

    Attributes (all in the scaled units of the module docstring): ``feet``, ``k`` (feet in
    contact), ``n_points`` (4k), ``n`` (12k variables); ``G`` (6k × n, the moment rows written
    by :meth:`build`); ``P`` (n × n, full symmetric) and ``q`` (n), views into one buffer
    ``Pq`` ((n + 1) × n); ``A`` (5·4k × n), ``l``, ``u`` (±inf on the open sides). Backends read
    ``P`` and ``q`` and must not write them.
    """

    def __init__(self, feet: tuple[int, ...], config: ContactQPConfig) -> None:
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
        self.sqrt2_wG_col = (math.sqrt(2.0) * np.sqrt(config.W_G_diag))[:, None].copy()
        self.sqrt2_wC_col = (math.sqrt(2.0) * np.sqrt(np.tile(config.W_C_diag, k)))[:, None].copy()
        # q = -2 (Q_c G)ᵀ W_G b / force_scale = K_Gᵀ (q_coef ∘ b).
        self.q_coef = -math.sqrt(2.0) * np.sqrt(config.W_G_diag) / config.force_scale
        self.eps2 = 2.0 * config.regularization
        # P (full symmetric Hessian of the scaled QP) and q share one buffer, so one check
        # tells whether the QP data are finite.
        self.Pq = np.empty((n + 1, n))
        self.P = self.Pq[:n]
        self.q = self.Pq[n]
        A, lower, upper = friction_constraints(self.n_points, config.mu, config.f_max)
        self.A = A
        self.l = lower / config.force_scale  # scaled bounds (A is homogeneous)
        self.u = upper / config.force_scale

    def build(self, b: FloatArray, Q_c: FloatArray, p: FloatArray) -> None:
        """Fill G, P and q for this tick (b (6,), Q_c (6, 6k), p: stacked offsets (4k, 3))."""
        G, K = self.G, self.K
        G.reshape(-1)[self.skew_flat] = (p[:, _SKEW_SRC] * _SKEW_SIGN).reshape(-1)
        np.dot(Q_c * self.sqrt2_wG_col, G, out=K[:6])
        np.multiply(G, self.sqrt2_wC_col, out=K[6:])
        np.dot(K.T, K, out=self.P)
        self.P.reshape(-1)[:: self.n + 1] += self.eps2
        np.dot(K[:6].T, self.q_coef * b, out=self.q)

    # P and q are views into Pq; pickling would turn them into separate copies.
    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        del state["P"], state["q"]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self.P = self.Pq[: self.n]
        self.q = self.Pq[self.n]
