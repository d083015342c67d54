"""What the env reports about its controller each step: the diagnostics and the health.

The diagnostics (``delta_G_norm``, ``delta_C_norm``, ``Lambda_N_norm``, ``qp_status``, ...) and
the controller-health values (``qp_failed``, ``qp_fallbacks``, ``qp_iterations``,
``qp_kkt_residual``, ``task_jacobian_sigma_min``, ``torque_saturation_frac``,
``torque_over_limit_max``) of ``info``, as the env's class docs ("Diagnostics") define them.
On the compiled backend the step's norms and σ_min(Ĵ_T) come from the compiled step; the
numpy code here is their reference and serves the Python backend.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from etsc_gym.control.controller import ControlOutput
from etsc_gym.control.native import Controller
from etsc_gym.dynamics import extended as ext
from etsc_gym.envs.march.spaces import GAIN_NAMES
from etsc_gym.sim.records import Measured
from etsc_gym.sim.simulation import MarchSimulation

__all__ = ["diagnostics", "reset_health", "start_health", "step_health"]


def start_health(controllers: Iterable[Controller]) -> int:
    """Zero the controllers' torque-over-limit peaks; their saturated ticks so far."""
    total = 0
    for c in controllers:
        c.torque_over_limit_peak = 0.0
        total += c.torque_saturations
    return total


def step_health(
    controllers: Iterable[Controller],
    active: Controller,
    saturations0: int,
    ticks: int,
    qp_failed: bool,
    failures: int,
    sigma_min: float | None = None,
) -> dict[str, Any]:
    """The controller-health values of a step.

    Args:
        controllers: the env's held controllers.
        active: the controller of the step's last tick.
        saturations0: :func:`start_health` before the step.
        ticks: the step's control ticks.
        qp_failed: a contact QP of the step failed.
        failures: ``sim.qp_failures`` after the step (this episode's fallbacks).
        sigma_min: σ_min(Ĵ_T) of the last tick when the compiled step computed it (None: ask
            the controller).
    """
    held = list(controllers)
    saturated = sum(c.torque_saturations for c in held) - saturations0
    return {
        "qp_failed": bool(qp_failed),
        "qp_fallbacks": failures,
        "qp_iterations": int(active.qp_iterations),
        "qp_kkt_residual": float(active.qp_kkt_residual()),
        "task_jacobian_sigma_min": (
            float(active.task_jacobian_sigma_min()) if sigma_min is None else sigma_min
        ),
        "torque_saturation_frac": saturated / ticks if ticks else 0.0,
        "torque_over_limit_max": max(c.torque_over_limit_peak for c in held),
    }


def reset_health(out: ControlOutput | None) -> dict[str, Any]:
    """The health values of ``reset()``: the probe's σ_min(Ĵ_T), no tick yet."""
    sigma = 0.0
    if out is not None:
        sigma = float(np.linalg.svd(out.state.J_hat_T, compute_uv=False)[-1])
    return {
        "qp_failed": False,
        "qp_fallbacks": 0,
        "qp_iterations": 0,
        "qp_kkt_residual": 0.0,
        "task_jacobian_sigma_min": sigma,
        "torque_saturation_frac": 0.0,
        "torque_over_limit_max": 0.0,
    }


def diagnostics(
    sim: MarchSimulation,
    out: ControlOutput | None,
    measured: Measured | None,
    norms: tuple[float, float, float] | None = None,
    failures: int | None = None,
) -> dict[str, Any]:
    """The diagnostics of `out` against `measured`, and the simulation's state.

    Args:
        sim: the env's simulation.
        out: the last tick's controller output (None before any tick).
        measured: the contact wrenches measured after it.
        norms: (‖δ_G‖, ‖δ_C‖, ‖Λ̃_N‖_F) of `out` computed by the compiled step against the
            same `measured` (then not computed again here).
        failures: ``sim.qp_failures`` (None: read it).
    """
    info: dict[str, Any] = {
        "delta_G_norm": 0.0,
        "delta_C_norm": 0.0,
        "Lambda_N_norm": 0.0,
        "qp_status": "none",
    }
    if out is not None and norms is not None:
        info["delta_G_norm"], info["delta_C_norm"], info["Lambda_N_norm"] = norms
        info["qp_status"] = out.qp_status
    elif out is not None:
        info["delta_G_norm"] = float(np.linalg.norm(out.delta_G))
        if measured is not None:
            planned = out.lambda_tilde[:12].reshape(2, 6)[:, :3]
            info["delta_C_norm"] = float(np.linalg.norm(planned - measured.wrenches[:, :3]))
        L_N = ext.null_task_inertia(out.space.T_E_inv, out.state.M_xi, out.space.r)
        info["Lambda_N_norm"] = float(np.linalg.norm(L_N))
        info["qp_status"] = out.qp_status
    info.update(
        qp_failures=sim.qp_failures if failures is None else failures,
        controller=sim.controller_kind,
        gains={name: getattr(sim.gains, name) for name in GAIN_NAMES},
        fell=bool(sim.fell),
        diverged=bool(sim.diverged),
        time=sim.time,
    )
    for key in ("delta_G_norm", "delta_C_norm", "Lambda_N_norm"):
        if not math.isfinite(info[key]):
            info[key] = float("inf")
    return info
