"""The rewards of ``ETSCMarch-v0`` as pure functions of the step's tick records.

:func:`summarize_ticks` reduces the :class:`~etsc_gym.sim.simulation.TicksRecord` of one env
step to per-tick sums; :func:`get_reward` turns them into the reward and its ``reward_*``
terms (like Gymnasium's Humanoid-v5 ``_get_rew``). The class docs' Rewards section is the
specification.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from etsc_gym.control.controller import ControlOutput
from etsc_gym.sim.simulation import Measured, TicksRecord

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


def summarize_ticks(run: TicksRecord, tau_max: np.ndarray) -> StepSummary:
    """The per-tick reward quantities of a step's ticks, summed (``tau_max`` the motor limits)."""
    e_G = np.einsum("ij,ij->i", run.com_error, run.com_error)
    e_N = np.einsum("ij,ij->i", run.null_rate, run.null_rate)
    tau = run.tau
    tau_n = tau / tau_max
    n_tau = tau_max.size
    # The soles in contact after each tick (ticks that diverged have none).
    touching = run.in_contact & run.measured[:, None]
    vel = run.sole_velocities
    speed = np.hypot(vel[..., 0], vel[..., 1])
    slip_sq = np.minimum((speed / SLIP_SPEED_SCALE) ** 2, PENALTY_CAP)
    planted = touching & run.planned_contact
    gap = run.sole_positions[..., :2] - run.foot_references[..., :2]
    drift = np.hypot(gap[..., 0], gap[..., 1])
    push_rows = np.flatnonzero(run.push_active)
    return StepSummary(
        ticks=run.ticks,
        com=float(np.exp(-e_G / COM_ERROR_SCALE**2).sum()),
        slip=float(slip_sq[touching].sum()),
        null=float(np.minimum(e_N / NULL_ERROR_SCALE**2, PENALTY_CAP).sum()),
        torque=float(np.einsum("ij,ij->i", tau_n, tau_n).sum()) / n_tau,
        com_sq=float(e_G.sum()),
        null_sq=float(e_N.sum()),
        tau_sq=float(np.einsum("ij,ij->i", tau, tau).sum()) / n_tau,
        foot_slip=float(drift[planted].max()) if planted.any() else 0.0,
        foot_slip_speed=float(speed[touching].max()) if touching.any() else 0.0,
        push_active=bool(push_rows.size),
        push_force=run.push_force[push_rows[-1]].copy() if push_rows.size else np.zeros(3),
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
