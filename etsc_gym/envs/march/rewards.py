"""The rewards of ``ETSCMarch-v0`` as pure functions of the step's tick records.

:func:`summarize_ticks` reduces the :class:`~etsc_gym.sim.records.TicksRecord` of one env
step to per-tick sums (the reference; :func:`step_summary` takes the same sums computed in C++
when the native run made them); :func:`get_reward` turns them into the reward and its ``reward_*``
terms (like Gymnasium's Humanoid-v5 ``_get_rew``). The class docs' Rewards section is the
specification.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from etsc_gym.control.controller import ControlOutput
from etsc_gym.frozen import fast_frozen
from etsc_gym.sim.records import RUN_SLICES, SUMMARY_COLUMNS, Measured, TicksRecord

__all__ = [
    "COM_ERROR_SCALE",
    "LEGACY_REWARD_KWARGS",
    "NULL_ERROR_SCALE",
    "PENALTY_CAP",
    "PENALTY_FORMS",
    "REWARD_TERMS",
    "SLIP_SPEED_SCALE",
    "StepSummary",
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
    for i, row in enumerate(run.rows.tolist()):
        c0, c1, c2 = row[RUN_SLICES["com_error"]]
        e_G = c0 * c0 + c1 * c1 + c2 * c2
        e_N = 0.0
        for x in row[RUN_SLICES["null_rate"]]:
            e_N += x * x
        com += math.exp(-e_G / COM_ERROR_SCALE**2)
        null += min(e_N / NULL_ERROR_SCALE**2, PENALTY_CAP)
        com_sq += e_G
        null_sq += e_N
        if row[RUN_SLICES["push_active"]][0] > 0.5:
            push_force = row[RUN_SLICES["push_force"]]
        if row[RUN_SLICES["measured"]][0] < 0.5:
            continue
        contact = row[RUN_SLICES["in_contact"]]
        positions = row[RUN_SLICES["sole_positions"]]
        velocities = row[RUN_SLICES["sole_velocities"]]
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


def saturate(x: float) -> float:
    """x / (1 + x): a penalty quantity x >= 0 mapped into [0, 1) (half at x = 1)."""
    return x / (1.0 + x)


def get_reward(
    summary: StepSummary,
    terminated: bool,
    weights: Mapping[str, float],
    penalty_form: str = "saturated",
) -> tuple[float, dict[str, float]]:
    """The step's reward and its terms ``{"reward_com": ..., ...}`` (summed in this order).

    The CoM term is its per-tick quantity averaged over the step's ticks times its weight;
    each penalty (slip, null, torque) is its weight times the step mean x of its per-tick
    quantity, saturated as x / (1 + x) (`penalty_form` "saturated", each penalty below its
    weight) or linear, x ("linear", the reward before the healthy-first defaults).
    ``weights`` has the keys of :data:`REWARD_TERMS`; ``reward_healthy`` is the weight unless
    the step terminated. A non-finite term is 0.
    """
    n = max(summary.ticks, 1)
    w = weights
    form = saturate if penalty_form == "saturated" else float
    terms = {
        "com": w["com"] * (summary.com / n),
        "slip": -w["slip"] * form(summary.slip / n),
        "null": -w["null"] * form(summary.null / n),
        "torque": -w["torque"] * form(summary.torque / n),
        "healthy": 0.0 if terminated else w["healthy"],
    }
    for k, x in terms.items():
        if not math.isfinite(x):
            terms[k] = 0.0
    reward = 0.0
    for k in REWARD_TERMS:
        reward += terms[k]
    return reward, {f"reward_{k}": terms[k] for k in REWARD_TERMS}
