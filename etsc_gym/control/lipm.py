"""The CoM of the linear inverted pendulum over a piecewise-linear ZMP (paper eq. (30)).

``ÿ_G = ω² (y_G - y_zmp)`` on segments ``[t_k, t_{k+1}]`` where the ZMP moves linearly, with
``y_G`` and ``ẏ_G`` continuous and the CoM over the ZMP at both ends of the plan. Solved exactly
in O(N) by the divergent ``ξ = y + ẏ/ω`` (swept backward) and convergent ``ζ = y - ẏ/ω``
(swept forward) components (see :mod:`etsc_gym.control.planner`).
"""

from __future__ import annotations

import math


def lipm_segments(
    t0: list[float], t1: list[float], p0: list[float], p1: list[float], omega: float
) -> tuple[list[float], list[float], list[float], list[float]]:
    """The LIPM two-point boundary value problem (30) over ZMP segments, solved exactly.

    Args:
        t0: start time of each segment [s].
        t1: end time of each segment [s] (contiguous: t1[k] = t0[k + 1]).
        p0: the ZMP at the start of each segment [m].
        p1: the ZMP at the end of each segment [m].
        omega: ω = sqrt(g / h_z) [1/s].

    Returns (slope, decay, P, W) per segment: the ZMP slope [m/s], exp(-ω (t1 - t0)), and the
    coefficients of ``y - zmp = P_k exp(-ω (t_{k+1} - t)) + W_k exp(-ω (t - t_k))`` [m].
    """
    w = omega
    n = len(t0)
    dt = [t1[k] - t0[k] for k in range(n)]
    slope = [(p1[k] - p0[k]) / dt[k] for k in range(n)]
    decay = [math.exp(-w * dt[k]) for k in range(n)]
    # ξ(t_k) = xi0[k] + E[k] ξ(T_end);  ζ(t_k) = ze0[k] + F[k] ζ(0); k = 0..n (n = T_end)
    xi0, E = [0.0] * (n + 1), [1.0] * (n + 1)
    for k in range(n - 1, -1, -1):
        off = slope[k] / w
        xi0[k] = p0[k] + off + (xi0[k + 1] - p1[k] - off) * decay[k]
        E[k] = E[k + 1] * decay[k]
    ze0, F = [0.0] * (n + 1), [1.0] * (n + 1)
    for k in range(n):
        off = slope[k] / w
        ze0[k + 1] = p1[k] - off + (ze0[k] - p0[k] + off) * decay[k]
        F[k + 1] = F[k] * decay[k]
    # y(0) = p(0): xi(0) + ze(0) = 2 p(0); y(T) = p(T): xi(T) + ze(T) = 2 p(T)
    e = E[0]  # = F[n] = exp(-ω T_end)
    r1 = 2.0 * p0[0] - xi0[0]
    r2 = 2.0 * p1[-1] - ze0[n]
    xi_T = (r2 - e * r1) / (1.0 - e * e)
    ze_0 = (r1 - e * r2) / (1.0 - e * e)
    xi = [xi0[k] + E[k] * xi_T for k in range(n + 1)]
    ze = [ze0[k] + F[k] * ze_0 for k in range(n + 1)]
    # y - zmp = P_k exp(-ω (t_{k+1} - t)) + W_k exp(-ω (t - t_k))
    P = [0.5 * (xi[k + 1] - p1[k] - slope[k] / w) for k in range(n)]
    W = [0.5 * (ze[k] - p0[k] + slope[k] / w) for k in range(n)]
    return slope, decay, P, W
