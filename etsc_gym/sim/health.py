"""The controller's health over a set of runs: one aggregation for evaluate, sweep, benchmark.

A run's record (an env episode of :func:`etsc_gym.envs.evaluate.run_episode`, a benchmark
episode, a sweep simulation) holds its controller-health metrics (docs/realism.md):

- ``torque_saturation_frac``: fraction of the run's control ticks with a clipped torque;
- ``torque_over_limit_max_Nm``: the largest excess of a commanded torque over its limit [N m];
- ``task_jacobian_sigma_min``: the smallest σ_min(Ĵ_T) seen;
- ``qp_iterations_mean``: mean QP iterations per step (env episodes) or per tick (sweep runs);
- ``qp_kkt_residual_max``: the largest KKT residual of a contact QP seen (scaled units);
- ``qp_failures``: the run's QP fallbacks.

:func:`aggregate_health` combines them over runs the way a run combines its steps: the
saturation weighted by the run's ticks (its ``duration_s``: ticks x the 2 ms tick), the mean
iterations weighted by the run's steps (or ticks), the maximum, the minimum and the total.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["HEALTH_COLUMNS", "HEALTH_KEYS", "aggregate_health"]

#: The aggregated health keys and how: (key, the records' key, aggregation, title, format).
HEALTH_COLUMNS: tuple[tuple[str, str, str, str, str], ...] = (
    ("torque_saturation_frac", "torque_saturation_frac", "tick_mean", "sat. ticks", "{:.4f}"),
    (
        "torque_over_limit_max_Nm",
        "torque_over_limit_max_Nm",
        "max",
        "over limit max [N m]",
        "{:.3g}",
    ),
    ("task_jacobian_sigma_min", "task_jacobian_sigma_min", "min", "min σ(Ĵ_T)", "{:.4f}"),
    ("qp_iterations_mean", "qp_iterations_mean", "step_mean", "QP iterations", "{:.2f}"),
    ("qp_kkt_residual_max", "qp_kkt_residual_max", "max", "max KKT residual", "{:.1e}"),
    ("qp_fallbacks", "qp_failures", "sum", "QP fallbacks", "{:.0f}"),
)
#: The keys of :func:`aggregate_health`'s result.
HEALTH_KEYS: tuple[str, ...] = tuple(c[0] for c in HEALTH_COLUMNS)


def aggregate_health(
    records: Sequence[dict[str, Any]], steps_key: str = "length"
) -> dict[str, float | int | None]:
    """The health of the runs ``records`` as one run's (see the module docs).

    Args:
        records: run records with ``duration_s`` [s], ``steps_key`` and the health keys; records
            with an ``error`` are left out. A key is aggregated over the records that have it
            (records written before it existed lack it); None when none has it.
        steps_key: the record key counting what ``qp_iterations_mean`` is a mean over: "length"
            (env steps) or "ticks" (sweep runs).

    Returns:
        ``HEALTH_KEYS`` -> the aggregate: tick-weighted mean saturation, max over-limit, min
        σ_min(Ĵ_T), step-weighted mean QP iterations, max KKT residual, total QP fallbacks.
    """
    ok = [r for r in records if r.get("error") is None]
    out: dict[str, float | int | None] = {}
    for key, source, how, *_ in HEALTH_COLUMNS:
        have = [r for r in ok if r.get(source) is not None]
        if not have:
            out[key] = None
            continue
        x = np.array([float(r[source]) for r in have])
        if how in ("tick_mean", "step_mean"):
            w_key = "duration_s" if how == "tick_mean" else steps_key
            w = np.array([float(r[w_key]) for r in have])
            out[key] = float(np.dot(w, x) / w.sum()) if w.sum() > 0 else 0.0
        elif how == "max":
            out[key] = float(x.max())
        elif how == "min":
            out[key] = float(x.min())
        else:
            out[key] = int(x.sum())
    return out
