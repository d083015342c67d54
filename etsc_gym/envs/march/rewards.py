"""The rewards of ``ETSCMarch-v0`` as pure functions of the step's tick records.

:func:`summarize_ticks` reduces the :class:`~etsc_gym.sim.simulation.TickRecord` of one env
step to per-tick sums; :func:`get_reward` turns them into the reward and its ``reward_*``
terms (like Gymnasium's Humanoid-v5 ``_get_rew``). The class docs' Rewards section is the
specification.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from etsc_gym.control.controller import ControlOutput
from etsc_gym.sim.simulation import Measured, TickRecord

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


def _slip(record: TickRecord) -> tuple[float, float, float]:
    """(Σ (‖v_xy‖ / scale)², max ‖v_xy‖ [m/s], max drift [m]) over the feet in contact."""
    sq = speed = drift = 0.0
    measured, ref = record.measured, record.reference
    velocities, positions = record.sole_velocities, record.sole_positions
    assert measured is not None and velocities is not None and positions is not None
    for k in (0, 1):
        if not measured.in_contact[k]:
            continue
        vel = velocities[k]
        v = math.hypot(vel[0], vel[1])
        sq += min((v / SLIP_SPEED_SCALE) ** 2, PENALTY_CAP)
        speed = max(speed, v)
        if ref.planned_contact[k]:
            p = positions[k]
            r = ref.foot_positions[k]
            drift = max(drift, math.hypot(p[0] - r[0], p[1] - r[1]))
    return sq, speed, drift


def summarize_ticks(records: Sequence[TickRecord], tau_max: np.ndarray) -> StepSummary:
    """The per-tick reward quantities of a step, summed (``tau_max`` the motor limits)."""
    com = slip_sum = null = torque = 0.0
    com_sq = null_sq = tau_sq = 0.0
    slip = slip_speed = 0.0
    push_active = False
    push_vector = np.zeros(3)
    last: ControlOutput | None = None
    measured: Measured | None = None
    add_reduce = np.add.reduce  # np.mean(x) is add_reduce(x) / x.size, with less overhead
    n_tau = tau_max.size
    for record in records:
        if record.push_force is not None:
            push_active = True
            push_vector = record.push_force.copy()
        out = record.output
        last = out
        e_G = float(np.dot(out.e[0:3], out.e[0:3]))
        e_N = float(np.dot(out.e_N_dot, out.e_N_dot))
        tau_n = out.tau / tau_max
        com += math.exp(-e_G / COM_ERROR_SCALE**2)
        null += min(e_N / NULL_ERROR_SCALE**2, PENALTY_CAP)
        torque += float(add_reduce(tau_n * tau_n)) / n_tau
        com_sq += e_G
        null_sq += e_N
        tau_sq += float(add_reduce(out.tau * out.tau)) / n_tau
        if record.measured is not None:
            measured = record.measured
            s2, spd, drift = _slip(record)
            slip_sum += s2
            slip_speed = max(slip_speed, spd)
            slip = max(slip, drift)
    return StepSummary(
        ticks=len(records),
        com=com,
        slip=slip_sum,
        null=null,
        torque=torque,
        com_sq=com_sq,
        null_sq=null_sq,
        tau_sq=tau_sq,
        foot_slip=slip,
        foot_slip_speed=slip_speed,
        push_active=push_active,
        push_force=push_vector,
        last_output=last,
        last_measured=measured,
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
