"""The action and observation spaces of ``ETSCMarch-v0``: their tables and the builders.

The tables are the single source of the class docs' Action Space and Observation Space
sections: the residual blocks follow the x_E layout (:data:`etsc_gym.dynamics.layout.X_E`), the
gain multipliers the fields of :class:`etsc_gym.control.config.Gains`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache
from typing import Any

import numpy as np

from etsc_gym.control.config import PAPER_CONTROLLERS, Gains
from etsc_gym.control.controller import ControlOutput
from etsc_gym.dynamics.layout import TASK_ROWS, X_E, extended_layout
from etsc_gym.sim.records import Measured
from etsc_gym.sim.simulation import SimObservation

__all__ = [
    "ACTION_MODES",
    "GAIN_NAMES",
    "OBSERVATION_FIELDS",
    "OBSERVATION_STRUCTURE",
    "PAPER_OBSERVATION",
    "RESIDUAL_BLOCKS",
    "RESIDUAL_SCALES",
    "SELECT_CONTROLLERS",
    "action_dim",
    "build_observation",
    "check_action",
    "gains_from_action",
    "history_bounds",
    "history_structure",
    "number_array",
    "observation_layout",
    "observation_vector",
    "residual_scales",
    "select_controller",
    "stack_history",
]

#: The three action modes.
ACTION_MODES: tuple[str, ...] = ("residual", "gains", "select")
#: The controllers of the select action, by thirds of [-1, 1].
SELECT_CONTROLLERS: tuple[str, ...] = PAPER_CONTROLLERS

# --------------------------------------------------------------------------------------------
# Actions
# --------------------------------------------------------------------------------------------
#: Scale of the residual δẍ_E per unit action, per block of x_E [unit/s²].
_RESIDUAL_SCALE = {
    "com": 2.0,
    "base_orientation": 5.0,
    "left_foot_linear": 10.0,
    "left_foot_angular": 10.0,
    "right_foot_linear": 10.0,
    "right_foot_angular": 10.0,
    "left_hand": 5.0,
    "right_hand": 5.0,
    "null": 5.0,
}
_ACC_UNIT = {"m": "m/s²", "rad": "rad/s²", "1": "1/s² (x_N is unitless)"}

#: Residual blocks of δẍ_E in row order of x_E: (name, size, scale per unit action, unit).
RESIDUAL_BLOCKS: tuple[tuple[str, int, float, str], ...] = tuple(
    (b.name, b.size, _RESIDUAL_SCALE[b.name], _ACC_UNIT[b.unit]) for b in X_E
)
#: The (28,) residual scale per unit action, row by row.
RESIDUAL_SCALES: np.ndarray = X_E.per_block(_RESIDUAL_SCALE)
RESIDUAL_SCALES.flags.writeable = False

#: Gain multipliers of the gains / select actions, in action order (the fields of ``Gains``).
GAIN_NAMES: tuple[str, ...] = tuple(f.name for f in fields(Gains))


def residual_scales(r: int) -> np.ndarray:
    """The (24 + r,) residual scale per unit action of a robot with r null rows (read-only).

    The paper robot's (r = 4) is :data:`RESIDUAL_SCALES`.
    """
    if r == X_E["null"].size:
        return RESIDUAL_SCALES
    out = extended_layout(r).per_block(_RESIDUAL_SCALE)
    out.flags.writeable = False
    return out


def action_dim(action_mode: str, nv: int = X_E.size) -> int:
    """The action's size: nv = n + 6 (residual; the paper robot's 28), 10 (gains), 11 (select)."""
    return {"residual": nv, "gains": len(GAIN_NAMES)}.get(action_mode, 1 + len(GAIN_NAMES))


def constant_action(value: Any, action_mode: str, owner: str) -> tuple[float, ...]:
    """A constant action given in a config, as floats in [-1, 1] of `action_mode`'s size.

    ValueError naming `owner` (e.g. "Agent.action") for anything else: not a sequence of
    numbers, empty, a value outside [-1, 1] or NaN, or the wrong number of components (checked
    when `action_mode` is one of ACTION_MODES; an unknown mode is its owner's error).
    """
    try:
        action = tuple(float(a) for a in value)
    except (TypeError, ValueError):
        action = ()
    if not action or not all(-1.0 <= a <= 1.0 for a in action):  # NaN fails the comparison
        raise ValueError(
            f"{owner} must be a non-empty sequence of finite numbers in [-1, 1], got {value!r}"
        )
    if action_mode in ACTION_MODES and len(action) != action_dim(action_mode):
        raise ValueError(
            f"{owner} has {len(action)} components; the action mode {action_mode!r} has "
            f"{action_dim(action_mode)}"
        )
    return action


def check_action(action: Any, shape: tuple[int], action_mode: str) -> np.ndarray:
    """The action as float64, clipped to [-1, 1]; ValueError for a bad shape, dtype or value.

    Numbers only: a bool, object, string or other non-numeric array is a ValueError, as is a
    NaN or inf.
    """
    if type(action) is np.ndarray and action.dtype.kind == "f" and action.shape == shape:
        a = action.astype(np.float64)  # a copy: the caller's array is not clipped
        if np.isfinite(a).all():  # np.clip to [-1, 1] in two ufunc calls
            return np.minimum(np.maximum(a, -1.0, out=a), 1.0, out=a)
    return _checked_action(action, shape, action_mode)


def number_array(value: Any, what: str, expected: str) -> np.ndarray:
    """`value` as a NumPy array of numbers (int, uint or float dtype); else a ValueError.

    The error says "`what` must be `expected`, got ..." (the value, or its dtype: bool, object
    and string arrays are rejected).
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be {expected}, got {value!r}") from exc
    if raw.dtype.kind not in "iuf":
        raise ValueError(
            f"{what} must be {expected}, got dtype {raw.dtype} (a number array is needed: "
            f"bool, object and string arrays are rejected): {value!r}"
        )
    return raw


def _checked_action(action: Any, shape: tuple[int], action_mode: str) -> np.ndarray:
    """:func:`check_action` for any input: the errors."""
    expected = f"an array of {shape[0]} floats (shape {shape}) for action_mode={action_mode!r}"
    a = number_array(action, "action", expected).astype(np.float64, copy=False)
    if a.shape != shape:
        raise ValueError(
            f"action has shape {a.shape}, expected {shape} for action_mode={action_mode!r}"
        )
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(
            f"action has non-finite values (NaN or inf) at indices "
            f"{np.flatnonzero(bad).tolist()}; "
            f"expected {shape[0]} finite values in [-1, 1] (shape {shape})"
        )
    return np.clip(a, -1.0, 1.0)


def gains_from_action(a: np.ndarray, nominal: Gains, gain_range: float) -> Gains:
    """gain_i = nominal_i * gain_range ** a_i (exactly ``nominal`` for a zero action)."""
    if not a.any():
        return nominal
    return Gains(
        **{
            name: getattr(nominal, name) * gain_range ** float(x)
            for name, x in zip(GAIN_NAMES, a, strict=True)
        }
    )


def select_controller(a0: float) -> str:
    """The controller of the select action's component 0 (thirds of [-1, 1])."""
    if a0 < -1.0 / 3.0:
        return SELECT_CONTROLLERS[0]
    return SELECT_CONTROLLERS[1] if a0 < 1.0 / 3.0 else SELECT_CONTROLLERS[2]


def select_action_value(kind: str) -> float:
    """Component 0 of the select action that picks this controller (its third's centre)."""
    return {"kdc": -2.0 / 3.0, "idc": 0.0, "osc": 2.0 / 3.0}[kind]


# --------------------------------------------------------------------------------------------
# Observations
# --------------------------------------------------------------------------------------------
#: Observation scale of e per unit of the block: 0.01 m, 0.05 rad.
_E_SCALE = np.array([{"m": 0.01, "rad": 0.05}[b.unit] for b in TASK_ROWS for _ in range(b.size)])
#: Observation scale of ė per task block [unit/s].
_E_DOT_SCALE = TASK_ROWS.per_block(
    {
        "com": 0.1,
        "base_orientation": 0.5,
        "left_foot_linear": 0.5,
        "left_foot_angular": 0.5,
        "right_foot_linear": 0.5,
        "right_foot_angular": 0.5,
        "left_hand": 0.1,
        "right_hand": 0.1,
    }
)
_NULL_RATE_SCALE = 0.1  # [1/s] ė_N (x_N unitless)
_NULL_INTEGRAL_SCALE = 0.01
OBS_LIMIT = 100.0  # bound of the scaled unbounded fields

#: Observation fields in order: (name, size, scale, low, high, description).
#: The observation is (raw value) / scale, clipped to [low, high].
OBSERVATION_FIELDS: tuple[tuple[str, int, str, float, float, str], ...] = (
    ("task_error", 24, "0.01 m | 0.05 rad", -OBS_LIMIT, OBS_LIMIT, "e = x_d - x"),
    ("task_error_rate", 24, "0.1 m/s | 0.5 m/s | 0.5 rad/s", -OBS_LIMIT, OBS_LIMIT, "ė"),
    ("null_error_rate", 4, "0.1 1/s", -OBS_LIMIT, OBS_LIMIT, "ė_N"),
    ("null_error_integral", 4, "0.01", -OBS_LIMIT, OBS_LIMIT, "∫ė_N dt"),
    ("joint_positions", 22, "1 rad", -OBS_LIMIT, OBS_LIMIT, "q (paper order)"),
    ("joint_velocities", 22, "2 rad/s", -OBS_LIMIT, OBS_LIMIT, "q̇"),
    ("gravity_in_base", 3, "1", -1.0, 1.0, "R_B^T (0, 0, -1)"),
    ("base_angular_velocity", 3, "0.5 rad/s", -OBS_LIMIT, OBS_LIMIT, "ω_B, base frame"),
    ("gait_phase", 2, "1", -1.0, 1.0, "(sin 2πφ, cos 2πφ)"),
    ("planned_contact", 2, "1", 0.0, 1.0, "(left, right)"),
    ("measured_contact", 2, "1", 0.0, 1.0, "(left, right)"),
)


def _structure() -> dict[str, slice]:
    out, start = {}, 0
    for name, size, *_ in OBSERVATION_FIELDS:
        out[name] = slice(start, start + size)
        start += size
    return out


#: Field name -> slice of the observation.
OBSERVATION_STRUCTURE: dict[str, slice] = _structure()
OBS_DIM = sum(f[1] for f in OBSERVATION_FIELDS)
OBS_LOW = np.concatenate([np.full(f[1], f[3]) for f in OBSERVATION_FIELDS])
OBS_HIGH = np.concatenate([np.full(f[1], f[4]) for f in OBSERVATION_FIELDS])
#: The fields observation noise is added to (not the plan's, which is known exactly).
OBS_NOISE_MASK = np.ones(OBS_DIM, dtype=bool)
for _name in ("gait_phase", "planned_contact"):
    OBS_NOISE_MASK[OBSERVATION_STRUCTURE[_name]] = False
for _a in (OBS_LOW, OBS_HIGH, OBS_NOISE_MASK):
    _a.flags.writeable = False


#: The divisors of the observation's first fields, task_error .. base_angular_velocity in order
#: (dividing by a vector of equal scalars rounds as dividing by the scalar).
_SCALED_STOP = OBSERVATION_STRUCTURE["base_angular_velocity"].stop
_SCALE_DIVISORS = np.concatenate(
    [
        _E_SCALE,
        _E_DOT_SCALE,
        np.full(4, _NULL_RATE_SCALE),
        np.full(4, _NULL_INTEGRAL_SCALE),
        np.full(22, 1.0),
        np.full(22, 2.0),
        np.full(3, 1.0),
        np.full(3, 0.5),
    ]
)
assert _SCALE_DIVISORS.shape == (_SCALED_STOP,)
_SCALE_DIVISORS.flags.writeable = False


@dataclass(frozen=True, eq=False)
class ObservationLayout:
    """The observation of a robot with n joints and r null rows: the fields' table resized.

    ``null_error_rate`` and ``null_error_integral`` have r entries, ``joint_positions`` and
    ``joint_velocities`` n (pinocchio joint order); every other field is the paper robot's.
    :data:`PAPER_OBSERVATION` (n = 22, r = 4) is the module constants (``OBSERVATION_FIELDS``,
    ``OBS_LOW``, ...) themselves.

    Attributes:
        n, r: the robot's sizes.
        fields: (name, size, scale, low, high, description) in order.
        structure: field name -> slice.
        dim: the observation's size.
        low, high: (dim,) bounds; noise_mask: (dim,) the fields noise is added to.
        scale_divisors: divisors of the fields task_error .. base_angular_velocity.
    """

    n: int
    r: int
    fields: tuple[tuple[str, int, str, float, float, str], ...]
    structure: dict[str, slice]
    dim: int
    low: np.ndarray
    high: np.ndarray
    noise_mask: np.ndarray
    scale_divisors: np.ndarray

    def __post_init__(self) -> None:
        if sum(f[1] for f in self.fields) != self.dim or self.low.shape != (self.dim,):
            raise ValueError("ObservationLayout: the fields, dim and bounds disagree")
        if (
            self.structure["null_error_rate"].stop - self.structure["null_error_rate"].start
            != (self.r)
            or self.structure["joint_positions"].stop - self.structure["joint_positions"].start
            != self.n
        ):
            raise ValueError("ObservationLayout: field sizes differ from n and r")

    @property
    def scaled_stop(self) -> int:
        """End of the fields divided by their scales (base_angular_velocity's stop)."""
        return self.structure["base_angular_velocity"].stop

    @property
    def no_errors(self) -> np.ndarray:
        """Zeros for the error fields (task_error .. null_error_rate) before any tick."""
        return np.zeros(self.structure["null_error_integral"].start)

    @property
    def noiseless(self) -> np.ndarray:
        """Indices that observation noise does not touch (the plan's fields)."""
        return np.flatnonzero(~self.noise_mask)


def _layout_of(n: int, r: int) -> ObservationLayout:
    sizes = {
        "null_error_rate": r,
        "null_error_integral": r,
        "joint_positions": n,
        "joint_velocities": n,
    }
    table = tuple(
        (name, sizes.get(name, size), scale, lo, hi, text)
        for name, size, scale, lo, hi, text in OBSERVATION_FIELDS
    )
    structure, start = {}, 0
    for name, size, *_ in table:
        structure[name] = slice(start, start + size)
        start += size
    low = np.concatenate([np.full(f[1], f[3]) for f in table])
    high = np.concatenate([np.full(f[1], f[4]) for f in table])
    mask = np.ones(start, dtype=bool)
    for name in ("gait_phase", "planned_contact"):
        mask[structure[name]] = False
    divisors = np.concatenate(
        [
            _E_SCALE,
            _E_DOT_SCALE,
            np.full(r, _NULL_RATE_SCALE),
            np.full(r, _NULL_INTEGRAL_SCALE),
            np.full(n, 1.0),
            np.full(n, 2.0),
            np.full(3, 1.0),
            np.full(3, 0.5),
        ]
    )
    for a in (low, high, mask, divisors):
        a.flags.writeable = False
    return ObservationLayout(n, r, table, structure, start, low, high, mask, divisors)


#: The paper robot's observation layout: the module constants.
PAPER_OBSERVATION = ObservationLayout(
    22,
    4,
    OBSERVATION_FIELDS,
    OBSERVATION_STRUCTURE,
    OBS_DIM,
    OBS_LOW,
    OBS_HIGH,
    OBS_NOISE_MASK,
    _SCALE_DIVISORS,
)
_check = _layout_of(22, 4)
assert _check.structure == OBSERVATION_STRUCTURE and _check.fields == OBSERVATION_FIELDS
assert np.array_equal(_check.scale_divisors, _SCALE_DIVISORS)
del _check


@lru_cache(maxsize=16)
def observation_layout(n: int, r: int) -> ObservationLayout:
    """The observation layout of a robot (:data:`PAPER_OBSERVATION` for n = 22, r = 4)."""
    if (n, r) == (PAPER_OBSERVATION.n, PAPER_OBSERVATION.r):
        return PAPER_OBSERVATION
    return _layout_of(n, r)


def build_observation(
    out: ControlOutput | None,
    now: SimObservation,
    measured: Measured | None,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The (112,) float32 observation (class docs' table).

    Args:
        out: the controller output the errors come from (None: zeros).
        now: the simulation's current state (:meth:`MarchSimulation.observe`).
        measured: the contacts measured last (None: zeros).
        noise: std of the Gaussian noise on the scaled fields of :data:`OBS_NOISE_MASK`.
        rng: the generator of the noise (needed when ``noise > 0``).
    """
    obs = np.zeros(OBS_DIM)
    S = OBSERVATION_STRUCTURE
    if out is not None:
        obs[S["task_error"]] = out.e / _E_SCALE
        obs[S["task_error_rate"]] = out.e_dot / _E_DOT_SCALE
        obs[S["null_error_rate"]] = out.e_N_dot / _NULL_RATE_SCALE
    obs[S["null_error_integral"]] = now.null_error_integral / _NULL_INTEGRAL_SCALE
    obs[S["joint_positions"]] = now.joint_positions
    obs[S["joint_velocities"]] = now.joint_velocities / 2.0
    obs[S["gravity_in_base"]] = -now.base_rotation[2, :]
    obs[S["base_angular_velocity"]] = now.base_angular_velocity / 0.5
    ref = now.reference
    if ref is not None:
        phi = 2.0 * math.pi * ref.gait_phase
        obs[S["gait_phase"]] = (math.sin(phi), math.cos(phi))
        obs[S["planned_contact"]] = ref.planned_contact
    if measured is not None:
        obs[S["measured_contact"]] = measured.in_contact
    if not np.isfinite(obs).all():
        np.nan_to_num(obs, copy=False, nan=0.0, posinf=OBS_LIMIT, neginf=-OBS_LIMIT)
    if noise > 0.0:
        if rng is None:
            raise ValueError("build_observation: noise > 0 needs an rng")
        draws = rng.normal(0.0, noise, size=OBS_DIM)
        obs += np.where(OBS_NOISE_MASK, draws, 0.0)
    np.clip(obs, OBS_LOW, OBS_HIGH, out=obs)
    return obs.astype(np.float32)


def observation_vector(
    out: ControlOutput | None,
    state: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    plan: tuple[float, tuple[bool, bool]] | None,
    measured: Measured | None,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
    layout: ObservationLayout = PAPER_OBSERVATION,
) -> np.ndarray:
    """:func:`build_observation` from the pieces (the env step's path), bit for bit the same.

    Fewer numpy calls: the scaled fields in one division (by a vector of the scales, which
    rounds as dividing by each scale), the clip as minimum and maximum. build_observation stays
    the readable reference (tests/test_native_step_summary.py compares them at every step).

    Args:
        out: the controller output the errors come from (None: zeros).
        state: (q [rad], q̇ [rad/s], R_B, ω_B [rad/s], ∫ė_N dt), as
            :meth:`MarchSimulation.observe_views`.
        plan: (gait phase, planned contact) now (:meth:`MarchSimulation.plan_now`); None: zeros.
        measured: the contacts measured last (None: zeros).
        noise: std of the Gaussian noise on the scaled fields of :data:`OBS_NOISE_MASK`.
        rng: the generator of the noise (needed when ``noise > 0``).
        layout: the robot's fields (:func:`observation_layout`; the paper robot's default).
    """
    q, v, R_B, omega_B, e_N_int = state
    S = layout.structure
    errors = (layout.no_errors,) if out is None else (out.e, out.e_dot, out.e_N_dot)
    obs = np.empty(layout.dim)
    stop = layout.scaled_stop
    np.divide(
        np.concatenate((*errors, e_N_int, q, v, -R_B[2, :], omega_B)),
        layout.scale_divisors,
        out=obs[:stop],
    )
    gait, planned = S["gait_phase"].start, S["planned_contact"].start
    measured_at = S["measured_contact"].start
    if plan is None:
        obs[gait : planned + 2] = 0.0
    else:
        phi = 2.0 * math.pi * plan[0]
        obs[gait] = math.sin(phi)
        obs[gait + 1] = math.cos(phi)
        obs[planned : planned + 2] = plan[1]
    obs[measured_at : measured_at + 2] = (0.0, 0.0) if measured is None else measured.in_contact
    if not np.isfinite(obs).all():
        np.nan_to_num(obs, copy=False, nan=0.0, posinf=OBS_LIMIT, neginf=-OBS_LIMIT)
    if noise > 0.0:
        if rng is None:
            raise ValueError("build_observation: noise > 0 needs an rng")
        draws = rng.normal(0.0, noise, size=layout.dim)
        draws[layout.noiseless] = 0.0
        obs += draws
    np.minimum(np.maximum(obs, layout.low, out=obs), layout.high, out=obs)
    return obs.astype(np.float32)


# --------------------------------------------------------------------------------------------
# Observation history
# --------------------------------------------------------------------------------------------
def _history_parts(k: int, action_size: int) -> list[tuple[str, int, int]]:
    """(suffix, age j, size) of each part, oldest first: o_{t-k+1}, a_{t-k+1}, ..., a_{t-1}, o_t.

    Size 0 marks an observation part (its fields are OBSERVATION_FIELDS), else an action.
    """
    parts: list[tuple[str, int, int]] = []
    for j in range(k - 1, -1, -1):
        parts.append(("" if j == 0 else f"@-{j}", j, 0))
        if j > 0:
            parts.append((f"@-{j}", j, action_size))
    return parts


def history_structure(
    k: int, action_size: int, layout: ObservationLayout | None = None
) -> dict[str, slice]:
    """Field name -> slice of an observation holding the last `k` observations and actions.

    Oldest first: o_{t-k+1}, a_{t-k+1}, o_{t-k+2}, ..., o_{t-1}, a_{t-1}, o_t, where o_t is
    the newest observation and a_{t-j} the action sent together with o_{t-j} seen (so a_{t-1},
    the last action sent, led to o_t). The newest observation's fields keep their names
    (:data:`OBSERVATION_STRUCTURE`), an older one's are ``"<field>@-j"``, the actions
    ``"action@-j"``. With k = 1 this is :data:`OBSERVATION_STRUCTURE` itself (`layout`'s
    structure for another robot).
    """
    lay = PAPER_OBSERVATION if layout is None else layout
    if k == 1:
        return dict(lay.structure)
    out: dict[str, slice] = {}
    start = 0
    for suffix, _, size in _history_parts(k, action_size):
        if size == 0:
            for name, field_slice in lay.structure.items():
                out[name + suffix] = slice(start + field_slice.start, start + field_slice.stop)
            start += lay.dim
        else:
            out["action" + suffix] = slice(start, start + size)
            start += size
    return out


def history_bounds(
    k: int, action_size: int, layout: ObservationLayout | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of the history observation of :func:`history_structure`."""
    lay = PAPER_OBSERVATION if layout is None else layout
    lows, highs = [], []
    for _, _, size in _history_parts(k, action_size):
        lows.append(lay.low if size == 0 else np.full(size, -1.0))
        highs.append(lay.high if size == 0 else np.full(size, 1.0))
    return (
        np.concatenate(lows).astype(np.float32),
        np.concatenate(highs).astype(np.float32),
    )


def stack_history(observations: Any, actions: Any) -> np.ndarray:
    """The history observation of k observations and k - 1 actions (each oldest first).

    The layout of :func:`history_structure`; with one observation, that observation itself.
    """
    obs = list(observations)
    acts = list(actions)
    if len(acts) != len(obs) - 1:
        raise ValueError(
            f"a history of {len(obs)} observations holds {len(obs) - 1} actions, got {len(acts)}"
        )
    if len(obs) == 1:
        return np.asarray(obs[0])
    parts: list[np.ndarray] = []
    for o, a in zip(obs[:-1], acts, strict=True):
        parts.append(o)
        parts.append(a)
    parts.append(obs[-1])
    return np.concatenate(parts).astype(np.float32)
