"""Settings of the contact-force QP (15): :class:`ContactQPConfig`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The valid ``ContactQPConfig.backend`` values (one module each in this package).
BACKENDS: tuple[str, ...] = ("daqp", "osqp")
#: The valid ``ContactQPConfig.on_failure`` values: the fallback's contact forces.
FAILURE_POLICIES: tuple[str, ...] = ("hold_last", "zero_force")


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
        OSQP's absolute (scaled units) and relative stopping tolerances, > 0. ``eps_abs`` is
        also daqp's primal feasibility tolerance.
    max_iter : int
        Iteration limit of daqp (active-set changes) or OSQP (ADMM iterations), >= 1.
    accept_inaccurate : bool
        Whether OSQP's "solved inaccurate" (max_iter reached with residuals within 10× the
        tolerances) counts as success. Accepted results are projected like solved ones and
        counted in ``ContactQP.inaccurate``; if False they use the fallback. daqp has no such
        status.
    backend : str
        "daqp" (the default: dense dual active set, exact) or "osqp" (ADMM, to its
        tolerances; a cross-check). Both are core dependencies, imported when the
        ContactQP is constructed. See the ``etsc_gym.control.qp`` docstring for how far
        they agree.
    on_failure : str
        The fallback's point forces after a failed solve (see ``ContactQP.solve``):
        "hold_last" (the default: the last successful forces of the same contact mode, else
        the static distribution) or "zero_force" (all zero: the torque then carries no
        contact-force term).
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
    backend: str = "daqp"
    on_failure: str = "hold_last"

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
        if not isinstance(self.accept_inaccurate, bool):
            raise ValueError(
                "ContactQPConfig.accept_inaccurate must be True or False, "
                f"got {self.accept_inaccurate!r}"
            )
        if self.backend not in BACKENDS:
            raise ValueError(
                f"ContactQPConfig.backend must be one of {BACKENDS}, got {self.backend!r}"
            )

        if self.on_failure not in FAILURE_POLICIES:
            raise ValueError(
                f"ContactQPConfig.on_failure must be one of {FAILURE_POLICIES}, "
                f"got {self.on_failure!r}"
            )

    @property
    def W_G_diag(self) -> FloatArray:
        """Diagonal of W_G, shape (6,)."""
        return np.array(self.W_G, dtype=float)

    @property
    def W_C_diag(self) -> FloatArray:
        """Diagonal of the per-foot block of W_C, shape (6,)."""
        return np.broadcast_to(np.asarray(self.W_C, dtype=float), (6,)).copy()
