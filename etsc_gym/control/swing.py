"""The swing foot's height profile: the polynomial of one single support (docs: the planner).

``z(τ) = c2 τ² + c3 τ³ + c4 τ⁴`` above the foot's initial height with ``z(0) = ż(0) = 0``,
``z(T_S) = 0`` and ``ż(T_S) = touchdown_velocity`` (see :mod:`etsc_gym.control.planner`).
"""

from __future__ import annotations

import math


def quartic_peak(c0: float, gamma: float) -> float:
    """Max over s in [0, 1] of ``c0 s² (1 - s) + γ s² (1 - s)²`` (normalized swing height)."""
    # f'(s) = s (a2 s² + a1 s + a0); the discriminant 9 c0² + 4 c0 γ + 4 γ² is always > 0.
    a2, a1, a0 = 4.0 * gamma, -(3.0 * c0 + 6.0 * gamma), 2.0 * c0 + 2.0 * gamma
    if abs(a2) < 1e-14 * c0:
        roots = [-a0 / a1]
    else:
        sq = math.sqrt(a1 * a1 - 4.0 * a2 * a0)
        roots = [(-a1 - sq) / (2.0 * a2), (-a1 + sq) / (2.0 * a2)]
    peak = 0.0
    for s in roots:
        if 0.0 < s < 1.0:
            peak = max(peak, s * s * (1.0 - s) * (c0 + gamma * (1.0 - s)))
    return peak


def swing_polynomial(
    T_S: float, touchdown_velocity: float, lift_height: float | None = None
) -> tuple[float, float, float]:
    """Coefficients ``(c2, c3, c4)`` of the swing height ``z(τ) = c2 τ² + c3 τ³ + c4 τ⁴`` [m].

    ``z(0) = ż(0) = 0``, ``z(T_S) = 0``, ``ż(T_S) = touchdown_velocity`` [m/s] (< 0). Without
    ``lift_height`` [m] the cubic (``c4 = 0``); with it the quartic whose peak equals it, which
    needs ``lift_height >= -27 touchdown_velocity T_S / 256`` for ``z >= 0`` (ValueError else).
    """
    T, v = float(T_S), float(touchdown_velocity)
    if not (T > 0.0 and v < 0.0):
        raise ValueError(f"swing_polynomial needs T_S > 0 and touchdown_velocity < 0, got {T}, {v}")
    c0 = -v * T  # > 0 [m]
    gamma = 0.0
    if lift_height is not None:
        h = float(lift_height)
        h_min = 27.0 * c0 / 256.0
        if not (math.isfinite(h) and h >= h_min * (1.0 - 1e-12)):
            raise ValueError(
                f"lift_height must be a finite height >= {h_min:.6g} m (= -27 v T_S / 256, the "
                f"lowest peak with z >= 0), got {lift_height!r}"
            )
        lo, hi = -c0, 16.0 * max(h, c0)  # peak(lo) = h_min <= h <= z(1/2) at hi <= peak(hi)
        for _ in range(200):  # the peak is strictly increasing in γ
            mid = 0.5 * (lo + hi)
            if quartic_peak(c0, mid) < h:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-15 * max(1.0, abs(hi)):
                break
        gamma = 0.5 * (lo + hi)
    # z = c0 (s² - s³) + γ (s² - 2 s³ + s⁴), s = τ / T
    c2 = (c0 + gamma) / T**2
    c3 = -(c0 + 2.0 * gamma) / T**3
    c4 = gamma / T**4
    return c2, c3, c4
