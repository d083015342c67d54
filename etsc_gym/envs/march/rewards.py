"""The rewards of ``ETSCMarch-v0`` as pure functions of the step's tick records.

:func:`summarize_ticks` reduces the :class:`~etsc_gym.sim.records.TicksRecord` of one env
step to per-tick sums (the reference; :func:`step_summary` takes the same sums computed in C++
when the native run made them); :func:`get_reward` turns them into the reward and its ``reward_*``
terms (like Gymnasium's Humanoid-v5 ``_get_rew``). The class docs' Rewards section is the
specification.

The reward options beyond the default reward (:class:`RewardOptions`: a sum of CoM kernels of
several widths, a non-saturating CoM penalty, a fall penalty) need the per-tick CoM error,
which the compiled summary sums only into the 1 cm kernel and ‖e_G‖²; :func:`com_sums`
computes their sums exactly from the step's tick rows (``TicksRecord.rows``, written by both
backends), and only when an option is away from its default, so the default reward is
bitwise the one before the options.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from etsc_gym.control.controller import ControlOutput
from etsc_gym.frozen import fast_frozen
from etsc_gym.sim.records import SUMMARY_COLUMNS, Measured, TicksRecord

__all__ = [
    "COM_ERROR_SCALE",
    "COM_PENALTY_FORMS",
    "LEGACY_REWARD_KWARGS",
    "NULL_ERROR_SCALE",
    "OPTIONAL_REWARD_TERMS",
    "PENALTY_CAP",
    "PENALTY_FORMS",
    "REWARD_TERMS",
    "SLIP_SPEED_SCALE",
    "ComSums",
    "RewardOptions",
    "StepSummary",
    "com_penalty_quantity",
    "com_sums",
    "get_reward",
    "saturate",
    "step_summary",
    "summarize_ticks",
]

#: How the penalties grow with their quantity: "saturated" x / (1 + x) or "linear" x.
PENALTY_FORMS: tuple[str, ...] = ("saturated", "linear")
#: The env kwargs of the reward before the healthy-first defaults (the same com_weight).
LEGACY_REWARD_KWARGS: dict[str, float | str] = {
    "healthy_reward": 1.0,
    "slip_weight": 0.1,
    "null_weight": 0.1,
    "torque_weight": 0.1,
    "penalty_form": "linear",
}
#: Reward terms, in the order they are summed.
REWARD_TERMS: tuple[str, ...] = ("com", "slip", "null", "torque", "healthy")
#: Reward terms with a default weight of 0, summed after REWARD_TERMS in this order and
#: reported (``info["reward_<term>"]``) only when their weight is not 0.
OPTIONAL_REWARD_TERMS: tuple[str, ...] = ("com_penalty", "fall")
#: Shapes of the non-saturating CoM penalty (``com_penalty_form``), see com_penalty_quantity.
COM_PENALTY_FORMS: tuple[str, ...] = ("huber", "l2", "l1")

# Scales of the reward terms (one unit of each normalized quantity).
COM_ERROR_SCALE = 0.01  # [m]
SLIP_SPEED_SCALE = 0.05  # [m/s]
NULL_ERROR_SCALE = 0.1  # [1/s] ė_N (x_N unitless)
#: Cap of each normalized per-tick penalty quantity (per foot for the slip), so that the
#: penalties stay bounded when the robot falls (like Humanoid-v5's contact_cost_range).
PENALTY_CAP = 100.0


@dataclass(frozen=True)
class StepSummary:
    """Sums over the ticks of one env step.

    Attributes:
        ticks: control ticks run.
        com, slip, null, torque: sums over the ticks of exp(-(‖e_G‖ / 0.01 m)²), of
            Σ_k min((‖v_xy,k‖ / 0.05 m/s)², 100) over the feet in contact, of
            min(‖ė_N / 0.1 1/s‖², 100) and of mean_i((τ_i / τ_max,i)²).
        com_sq, null_sq, tau_sq: sums of ‖e_G‖² [m²], ‖ė_N‖² [1/s²], mean_i τ_i² [N² m²].
        foot_slip: max horizontal distance of a sole from its reference while planned and
            measured in contact [m]; foot_slip_speed: max horizontal sole speed in contact [m/s].
        push_active: a push acted during one of the ticks; push_force: the force of the last
            pushed tick [N] (zeros if none).
        last_output: the last tick's controller output (None without ticks).
        last_measured: the contacts measured after the last tick that did not diverge.
        norms: (‖δ_G‖, ‖δ_C‖ [N], ‖Λ̃_N‖_F) of the last tick's output, computed in C++ by the
            native run (δ_C against the run's last measured contacts); None when not computed.
        sigma_min: σ_min(Ĵ_T) at the last tick's state, computed in C++ by the native run
            (None when not computed).
    """

    ticks: int
    com: float
    slip: float
    null: float
    torque: float
    com_sq: float
    null_sq: float
    tau_sq: float
    foot_slip: float
    foot_slip_speed: float
    push_active: bool
    push_force: np.ndarray
    last_output: ControlOutput | None
    last_measured: Measured | None
    norms: tuple[float, float, float] | None = None
    sigma_min: float | None = None


_SUMMARY_AT: dict[str, int] = {}
for _i, (_name, _width) in enumerate(SUMMARY_COLUMNS):
    _SUMMARY_AT[_name] = sum(w for _, w in SUMMARY_COLUMNS[:_i])


#: (field, index in the compiled summary) of the float sums of StepSummary.
_SUM_AT: tuple[tuple[str, int], ...] = tuple(
    (name, _SUMMARY_AT[name])
    for name in (
        "com",
        "slip",
        "null",
        "torque",
        "com_sq",
        "null_sq",
        "tau_sq",
        "foot_slip",
        "foot_slip_speed",
    )
)
_TICKS, _PUSH_ACTIVE, _PUSH_FORCE = (_SUMMARY_AT[k] for k in ("ticks", "push_active", "push_force"))
_HAS_OUTPUT, _SIGMA_MIN = _SUMMARY_AT["has_output"], _SUMMARY_AT["task_jacobian_sigma_min"]
_NORMS = tuple(_SUMMARY_AT[k] for k in ("delta_G_norm", "delta_C_norm", "Lambda_N_norm"))


def step_summary(run: TicksRecord, tau_max: np.ndarray) -> StepSummary:
    """The step's :class:`StepSummary`: the native run's if it made one, else summarize_ticks'.

    The native summary (``run.summary``, the sums of :func:`summarize_ticks` computed in C++ with
    the motor limits `tau_max` the run was given) equals :func:`summarize_ticks` of the same rows
    to round-off (tests/test_native_step_summary.py) and adds the last tick's norms and σ_min.
    """
    values = run.summary
    if values is None:
        return summarize_ticks(run, tau_max)
    x = values.tolist()
    pushed = x[_PUSH_ACTIVE] > 0.5
    norms = sigma = None
    if x[_HAS_OUTPUT] > 0.5:
        norms = (x[_NORMS[0]], x[_NORMS[1]], x[_NORMS[2]])
        sigma = x[_SIGMA_MIN]
    fields: dict[str, object] = {name: x[i] for name, i in _SUM_AT}
    fields.update(
        ticks=int(x[_TICKS]),
        push_active=pushed,
        push_force=np.array(x[_PUSH_FORCE : _PUSH_FORCE + 3]) if pushed else np.zeros(3),
        last_output=run.last_output,
        last_measured=run.last_measured,
        norms=norms,
        sigma_min=sigma,
    )
    # Every field, computed here: the record without its generated __init__ (frozen.py).
    return fast_frozen(StepSummary, fields)


def summarize_ticks(run: TicksRecord, tau_max: np.ndarray) -> StepSummary:
    """The per-tick reward quantities of a step's ticks, summed (``tau_max`` the motor limits).

    A step has a handful of ticks: the torques are reduced by numpy, the rest in Python floats
    (cheaper than numpy's per-call overhead at this size).
    """
    tau = run.tau
    tau_n = tau / tau_max
    n_tau = tau_max.size
    add = np.add.reduce
    com = null = com_sq = null_sq = slip_sum = slip = slip_speed = 0.0
    planned = run.planned_contact.tolist()
    feet = run.foot_references.tolist()
    push_force: list[float] | None = None
    S = run.layout.slices  # RUN_SLICES for the paper robot
    for i, row in enumerate(run.rows.tolist()):
        c0, c1, c2 = row[S["com_error"]]
        e_G = c0 * c0 + c1 * c1 + c2 * c2
        e_N = 0.0
        for x in row[S["null_rate"]]:
            e_N += x * x
        com += math.exp(-e_G / COM_ERROR_SCALE**2)
        null += min(e_N / NULL_ERROR_SCALE**2, PENALTY_CAP)
        com_sq += e_G
        null_sq += e_N
        if row[S["push_active"]][0] > 0.5:
            push_force = row[S["push_force"]]
        if row[S["measured"]][0] < 0.5:
            continue
        contact = row[S["in_contact"]]
        positions = row[S["sole_positions"]]
        velocities = row[S["sole_velocities"]]
        for k in (0, 1):
            if contact[k] < 0.5:
                continue
            v = math.hypot(velocities[3 * k], velocities[3 * k + 1])
            slip_sum += min((v / SLIP_SPEED_SCALE) ** 2, PENALTY_CAP)
            slip_speed = max(slip_speed, v)
            if planned[i][k]:
                r = feet[i][k]
                gap = math.hypot(positions[3 * k] - r[0], positions[3 * k + 1] - r[1])
                slip = max(slip, gap)
    return StepSummary(
        ticks=run.ticks,
        com=com,
        slip=slip_sum,
        null=null,
        torque=float(add(add(tau_n * tau_n, axis=1))) / n_tau,
        com_sq=com_sq,
        null_sq=null_sq,
        tau_sq=float(add(add(tau * tau, axis=1))) / n_tau,
        foot_slip=slip,
        foot_slip_speed=slip_speed,
        push_active=push_force is not None,
        push_force=np.zeros(3) if push_force is None else np.array(push_force),
        last_output=run.last_output,
        last_measured=run.last_measured,
    )


@dataclass(frozen=True)
class RewardOptions:
    """The CoM reward's shape beyond the default (the env's arguments of the same names).

    Attributes:
        com_kernel_widths: widths w_j [m] of the CoM kernels; the per-tick CoM quantity is
            mean_j exp(-(‖e_G‖ / w_j)²), so each kernel has weight com_weight / len(widths) and
            the default (0.01,) is the single 1 cm kernel.
        com_penalty_form: "huber", "l2" or "l1" (:func:`com_penalty_quantity`).
        com_huber_delta: δ of the Huber form [m], where it turns from quadratic to linear.
    """

    com_kernel_widths: tuple[float, ...] = (COM_ERROR_SCALE,)
    com_penalty_form: str = "huber"
    com_huber_delta: float = 0.02

    @property
    def default_kernel(self) -> bool:
        """The kernels are the single 1 cm one (the step summary's ``com`` sum, bitwise)."""
        return self.com_kernel_widths == (COM_ERROR_SCALE,)


@dataclass(frozen=True)
class ComSums:
    """Sums over a step's ticks of the optional CoM quantities (see :func:`com_sums`).

    Attributes:
        kernel: sum of mean_j exp(-(‖e_G‖ / w_j)²) (replaces StepSummary.com in the CoM term).
        penalty: sum of the per-tick penalty quantity :func:`com_penalty_quantity` (unitless).
    """

    kernel: float
    penalty: float


def com_penalty_quantity(e: float, form: str, delta: float) -> float:
    """The per-tick CoM penalty quantity of a CoM error of norm `e` [m] (unitless, capped).

    With x = e / 0.01 m and d = `delta` / 0.01 m: "l2" x², "l1" x, "huber" x² / (2 d) for
    x <= d, x - d / 2 beyond (the Huber loss scaled to slope 1 per cm: quadratic near 0,
    linear and continuously differentiable at d); then min(., PENALTY_CAP) like the other
    penalties, so a falling robot's stays bounded (100: 10 cm of error for "l2").
    """
    x = e / COM_ERROR_SCALE
    if form == "l2":
        q = x * x
    elif form == "l1":
        q = x
    else:
        d = delta / COM_ERROR_SCALE
        q = x * x / (2.0 * d) if x <= d else x - 0.5 * d
    return min(q, PENALTY_CAP)


def com_sums(
    run: TicksRecord,
    options: RewardOptions,
    penalty: bool = True,
    default_com: float | None = None,
) -> ComSums:
    """The kernel and penalty sums of :class:`ComSums` over the ticks of `run`.

    Exact: from each tick's e_G in ``run.rows`` (both backends write them), ‖e_G‖² summed as
    :func:`summarize_ticks` does, so the widths (0.01,) give its ``com`` sum bitwise (the
    compiled summary's to round-off). `penalty` False skips the penalty (0). `default_com`
    (the step summary's ``com``) is taken as the kernel sum when the widths are the default,
    so that the CoM term stays bitwise the default reward's.
    """
    squares = [w**2 for w in options.com_kernel_widths]  # as summarize_ticks: scale**2
    m = len(squares)
    form, delta = options.com_penalty_form, options.com_huber_delta
    own_kernel = default_com is None or not options.default_kernel
    kernel = pen = 0.0
    com_rows = run.layout.slices["com_error"]
    for row in run.rows.tolist():
        c0, c1, c2 = row[com_rows]
        e_G = c0 * c0 + c1 * c1 + c2 * c2
        if own_kernel:
            if m == 1:
                kernel += math.exp(-e_G / squares[0])
            else:
                k = 0.0
                for w2 in squares:
                    k += math.exp(-e_G / w2)
                kernel += k / m
        if penalty:
            pen += com_penalty_quantity(math.sqrt(e_G), form, delta)
    if not own_kernel:
        assert default_com is not None
        kernel = default_com
    return ComSums(kernel=kernel, penalty=pen)


def saturate(x: float) -> float:
    """x / (1 + x): a penalty quantity x >= 0 mapped into [0, 1) (half at x = 1)."""
    return x / (1.0 + x)


def get_reward(
    summary: StepSummary,
    terminated: bool,
    weights: Mapping[str, float],
    penalty_form: str = "saturated",
    com: ComSums | None = None,
) -> tuple[float, dict[str, float]]:
    """The step's reward and its terms ``{"reward_com": ..., ...}`` (summed in this order).

    The CoM term is its per-tick quantity averaged over the step's ticks times its weight
    (the quantity summed in `com`.kernel when given, else StepSummary.com: the 1 cm kernel);
    each penalty (slip, null, torque) is its weight times the step mean x of its per-tick
    quantity, saturated as x / (1 + x) (`penalty_form` "saturated", each penalty below its
    weight) or linear, x ("linear", the reward before the healthy-first defaults).
    ``weights`` has the keys of :data:`REWARD_TERMS` and optionally those of
    :data:`OPTIONAL_REWARD_TERMS` (absent: 0); ``reward_healthy`` is the weight unless the
    step terminated. An optional term is summed and reported only when its weight is not 0:
    ``reward_com_penalty`` = -weight * the step mean of `com`.penalty (`com` is then needed),
    ``reward_fall`` = -weight on a terminated step, else 0. A non-finite term is 0.
    """
    n = max(summary.ticks, 1)
    w = weights
    form = saturate if penalty_form == "saturated" else float
    terms = {
        "com": w["com"] * ((summary.com if com is None else com.kernel) / n),
        "slip": -w["slip"] * form(summary.slip / n),
        "null": -w["null"] * form(summary.null / n),
        "torque": -w["torque"] * form(summary.torque / n),
        "healthy": 0.0 if terminated else w["healthy"],
    }
    names = REWARD_TERMS
    w_pen, w_fall = w.get("com_penalty", 0.0), w.get("fall", 0.0)
    if w_pen != 0.0:
        if com is None:
            raise ValueError("get_reward: a com_penalty weight needs the step's ComSums (com)")
        terms["com_penalty"] = -w_pen * (com.penalty / n)
        names += ("com_penalty",)
    if w_fall != 0.0:
        terms["fall"] = -w_fall if terminated else 0.0
        names += ("fall",)
    for k, x in terms.items():
        if not math.isfinite(x):
            terms[k] = 0.0
    reward = 0.0
    for k in names:
        reward += terms[k]
    return reward, {f"reward_{k}": terms[k] for k in names}
