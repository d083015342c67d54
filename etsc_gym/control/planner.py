"""Reference planner for marching in place (paper Sec. 4.1, Fig. 4; docs/simulation.md).

Timeline
--------
All times are in seconds from the reset, ``t = 0``::

    | settle | D | S | D | S | ... | D | S | D (back to centre) | final standing ...|
    0     t_settle                                                         duration

* ``settle`` (``t_settle``, default 0.5 s): double support, ZMP at the centre between the feet.
* ``n_steps`` cycles of a double support ``D`` (``T_D`` = 0.4 s) followed by a single support
  ``S`` (``T_S`` = 0.1 s) on one foot while the other (swing) foot lifts off and lands. The swing
  foot alternates, starting with ``first_swing`` (default ``"left"``, i.e. the first stance
  foot is the right one). By default ``n_steps`` is the largest number that fits ``duration``.
* A last double support ``D`` in which the ZMP returns to the centre, then the ``final``
  standing phase (``t_final`` plus whatever is left of ``duration``), so the plan ends exactly
  at ``duration``. After the end the final standing reference is held.

ZMP plan (lateral y only)
-------------------------
Piecewise linear and continuous: at the centre ``y_c`` (midpoint of the two feet's y) during the
settle and final phases; at ``y_c + zmp_fraction * (y_stance - y_c)`` during single support
(``zmp_fraction = 1`` puts it at the stance foot centre); moving linearly during each double
support from the previous target (stance foot or centre) to the next. The ZMP x is fixed at the
initial CoM x.

CoM (linear inverted pendulum, eq. (30))
----------------------------------------
``ÿ_G = ω² (y_G - y_zmp)``, ``ω² = g / h_z``, ``h_z`` the initial CoM height above the ground
(the ground is at the mean z of the two sole frames). CoM x and z and the base orientation are
held at their initial values. For a ZMP that is linear on segment ``k`` (start ``t_k``) the
particular solution is the ZMP itself, so, with ``τ = t - t_k``::

    y_G(t) = y_zmp(t) + A_k cosh(ω τ) + B_k sinh(ω τ)

The coefficients make ``y_G`` and ``ẏ_G`` continuous at every segment boundary and satisfy the
two-point boundary conditions ``y_G(0) = y_zmp(0)`` and ``y_G(T_end) = y_zmp(T_end)`` (CoM over
the centre at both ends of the plan). This is the banded linear system of the continuity
conditions; it is solved exactly and in O(N) by splitting it into its divergent component
``ξ = y + ẏ/ω`` (``ξ̇ = ω (ξ - y_zmp)``, swept backward from ``T_end``) and convergent component
``ζ = y - ẏ/ω`` (``ζ̇ = -ω (ζ - y_zmp)``, swept forward from 0): both sweeps are stable and the two
boundary conditions reduce to a 2x2 system with determinant ``1 - exp(-2 ω T_end)``. Inside a
segment the solution is evaluated as ``P_k exp(-ω (t_{k+1} - t)) + W_k exp(-ω (t - t_k))`` (both
exponentials <= 1, no cancellation); ``A_k``, ``B_k`` are reported by :attr:`MarchPlanner.segments`.
The acceleration is returned as exactly ``ω² (y_G - y_zmp)`` of the returned values.

Because the ZMP is held at the centre during the standing phases, the CoM cannot be both at
rest and centred at the ends (an LIPM at rest over its ZMP stays there): the two-point condition
centres it, and the price is a small velocity at ``t = 0`` and ``t = T_end`` that decays like
``exp(-ω t_settle)`` and ``exp(-ω t_final)``. With ``h_z = 0.8 m`` (``ω = 3.50 1/s``), feet at
``y = ±0.05 m`` and the default timing (``t_settle = 0.5 s``, 9 steps, last standing 0.6 s)
it is ``|ẏ_G(0)| ≈ 11.5 mm/s`` and ``|ẏ_G(T_end)| ≈ 8.1 mm/s``; with 1.0 s standing phases
2.0 and 1.4 mm/s, with 1.5 s phases 0.35 and 0.24 mm/s (``tests/test_planner.py`` checks these
numbers). The lateral CoM sway itself is about ±11 mm (20 mm in the first step). The reference
holds ``y_G = y_c``, ``ẏ_G = 0`` after ``T_end`` (a velocity jump of that size).

Swing foot
----------
Only z moves; x, y and orientation stay at the initial foot pose. During its single support
(``τ`` in ``[0, T_S]``) ``z(τ) = c2 τ² + c3 τ³ + c4 τ⁴`` above its initial height with
``z(0) = ż(0) = 0``, ``z(T_S) = 0`` and ``ż(T_S) = touchdown_velocity`` (default -0.5 m/s, the
impact the paper uses to excite the contact-force residual δ_C). Written with ``s = τ / T_S``::

    z = -v T_S s² (1 - s) + γ s² (1 - s)²,   v = touchdown_velocity < 0

``γ = 0`` is the cubic ``z = a τ² + b τ³`` (``a = -v / T_S``, ``b = v / T_S²``) whose peak is
``-4 v T_S / 27`` at ``τ = 2 T_S / 3``: 7.407 mm for the defaults. If ``lift_height`` is given,
``γ`` (quartic) is solved by bisection so that the peak equals it; ``z >= 0`` on the whole
swing requires ``γ >= v T_S``, i.e. ``lift_height >= -27 v T_S / 256`` (5.27 mm for the
defaults; that extreme profile ``-v T_S s³ (1 - s)`` also starts with zero acceleration). The
reference velocity jumps from ``v`` to 0 at touchdown: that is the intended impact. The stance
foot and both hands are fixed in the world at their initial poses.

Contacts
--------
``Reference.planned_contact`` is ``(left, right)``: a foot is planned in contact except during
its own single-support swing. :func:`contact_mode` combines it with measured contact into the
set of feet the controller's QP uses.
"""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np

from etsc_gym.control.lipm import lipm_segments
from etsc_gym.control.march_config import T_EPS, InitialPoses, MarchConfig
from etsc_gym.control.reference import (
    FLAT_AT,
    FLAT_REFERENCE_SIZE,
    FOOT_NAMES,
    Reference,
    ReferenceTable,
    read_only,
)
from etsc_gym.control.swing import quartic_peak, swing_polynomial


class MarchPlanner:
    """The marching-in-place reference of paper Sec. 4.1 for one episode (see module doc).

    The LIPM segment coefficients are computed once here; :meth:`reference` is O(log N).
    """

    def __init__(self, config: MarchConfig, initial: InitialPoses) -> None:
        if not isinstance(config, MarchConfig):
            raise ValueError(f"config must be a MarchConfig, got {type(config).__name__}")
        if not isinstance(initial, InitialPoses):
            raise ValueError(f"initial must be an InitialPoses, got {type(initial).__name__}")
        self.config = config
        self.initial = initial
        cfg = config
        fl, fr = initial.foot_positions
        self._x0 = float(initial.com[0])
        self._z0 = float(initial.com[2])
        self._ground_z = 0.5 * float(fl[2] + fr[2])
        self._h_z = self._z0 - self._ground_z
        self._omega = math.sqrt(cfg.g / self._h_z)
        self._w2 = self._omega * self._omega
        self._yc = 0.5 * float(fl[1] + fr[1])
        f = float(cfg.zmp_fraction)
        yc = self._yc
        target = (yc + f * (float(fl[1]) - yc), yc + f * (float(fr[1]) - yc))
        self._swing_coeffs = swing_polynomial(cfg.T_S, cfg.touchdown_velocity, cfg.lift_height)
        self._n_steps = cfg.resolved_n_steps

        # ---- timeline: (t0, t1, zmp0, zmp1, phase, swing foot index or -1)
        segs: list[tuple[float, float, float, float, str, int]] = []
        step = cfg.step_period
        ts = float(cfg.t_settle) if cfg.t_settle > T_EPS else 0.0
        if ts > T_EPS:
            segs.append((0.0, ts, yc, yc, "settle", -1))
        first = FOOT_NAMES.index(cfg.first_swing)
        prev = yc
        touchdowns: list[tuple[float, str]] = []
        liftoffs: list[tuple[float, str]] = []
        for i in range(self._n_steps):
            swing = (first + i) % 2
            p = target[1 - swing]
            t_i, t_lo, t_td = ts + i * step, ts + i * step + cfg.T_D, ts + (i + 1) * step
            segs.append((t_i, t_lo, prev, p, "double", -1))
            segs.append((t_lo, t_td, p, p, f"single_{FOOT_NAMES[swing]}_swing", swing))
            liftoffs.append((t_lo, FOOT_NAMES[swing]))
            touchdowns.append((t_td, FOOT_NAMES[swing]))
            prev = p
        t_f = ts + self._n_steps * step
        segs.append((t_f, t_f + cfg.T_D, prev, yc, "double", -1))
        if cfg.duration - (t_f + cfg.T_D) > T_EPS:
            segs.append((t_f + cfg.T_D, float(cfg.duration), yc, yc, "final", -1))
        self._touchdowns = tuple(touchdowns)
        self._liftoffs = tuple(liftoffs)
        self._T_end = segs[-1][1]

        # ---- LIPM two-point BVP, exact, via the divergent/convergent split (module doc)
        t0, t1 = [s[0] for s in segs], [s[1] for s in segs]
        p0, p1 = [s[2] for s in segs], [s[3] for s in segs]
        slope, decay, self._P, self._W = lipm_segments(t0, t1, p0, p1, self._omega)
        n = len(segs)
        self._segments = []
        for k in range(n):
            u = self._P[k] * decay[k]
            self._segments.append((t0[k], segs[k][1], p0[k], p1[k], u + self._W[k], u - self._W[k]))
        self._t0 = t0
        self._t1 = t1
        self._p0 = p0
        self._slope = slope
        self._phase = [s[4] for s in segs]
        self._swing = [s[5] for s in segs]
        self._gait_ref = ts
        self._cycle = cfg.cycle_period

        # ---- constant, read-only output arrays shared by every Reference
        self._zero3 = read_only(np.zeros(3))
        self._zero_pair = (self._zero3, self._zero3)
        self._feet = initial.foot_positions
        self._foot_rot = initial.foot_rotations
        self._hands = initial.hand_positions
        self._base_rot = initial.base_rotation
        self._contact = {-1: (True, True), 0: (False, True), 1: (True, False)}

    # ---------------------------------------------------------------- properties
    @property
    def duration(self) -> float:
        """End of the plan ``T_end`` [s] (= ``config.duration``); held after it."""
        return self._T_end

    @property
    def omega(self) -> float:
        """LIPM natural frequency ``ω = sqrt(g / h_z)`` [1/s]."""
        return self._omega

    @property
    def h_z(self) -> float:
        """CoM height above the ground used in (30) [m]."""
        return self._h_z

    @property
    def centre_y(self) -> float:
        """ZMP y of the standing phases, the midpoint of the feet [m]."""
        return self._yc

    @property
    def n_steps(self) -> int:
        """Number of single-support phases in the plan."""
        return self._n_steps

    @property
    def segments(self) -> list[tuple[float, float, float, float, float, float]]:
        """``(t_start, t_end, zmp_y_start, zmp_y_end, A, B)`` per ZMP segment.

        On a segment ``y_G = y_zmp + A cosh(ω (t - t_start)) + B sinh(ω (t - t_start))``.
        """
        return list(self._segments)

    @property
    def touchdown_times(self) -> tuple[tuple[float, str], ...]:
        """``(t [s], foot)`` of each planned touchdown, foot in :data:`FOOT_NAMES`."""
        return self._touchdowns

    @property
    def liftoff_times(self) -> tuple[tuple[float, str], ...]:
        """``(t [s], foot)`` of each planned lift-off, foot in :data:`FOOT_NAMES`."""
        return self._liftoffs

    @property
    def swing_coefficients(self) -> tuple[float, float, float]:
        """``(c2, c3, c4)`` of the swing height ``z(τ) = c2 τ² + c3 τ³ + c4 τ⁴`` [m]."""
        return self._swing_coeffs

    @property
    def swing_peak_height(self) -> float:
        """Peak height of the swing foot above its initial height [m]."""
        gamma = self._swing_coeffs[2] * float(self.config.T_S) ** 4
        return quartic_peak(-self.config.touchdown_velocity * self.config.T_S, gamma)

    # ---------------------------------------------------------------- evaluation
    def _segment(self, t: float) -> int:
        """Index of the segment containing ``t`` (``t < T_end``), or -1 at/after the end."""
        if t >= self._T_end:
            return -1
        return max(0, bisect_right(self._t0, t) - 1)

    def _com_y(self, k: int, t: float) -> tuple[float, float, float, float]:
        """(zmp_y, y, ẏ, ÿ) on segment ``k`` at time ``t``."""
        if k < 0:
            return self._yc, self._yc, 0.0, 0.0
        tau = t - self._t0[k]
        s = self._slope[k]
        e_div = math.exp(-self._omega * (self._t1[k] - t))
        e_conv = math.exp(-self._omega * tau)
        P, W = self._P[k], self._W[k]
        p = self._p0[k] + s * tau
        y = p + (P * e_div + W * e_conv)
        yd = s + self._omega * (P * e_div - W * e_conv)
        return p, y, yd, self._w2 * (y - p)

    @staticmethod
    def _time(t: float) -> float:
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be a finite time [s], got {t!r}")
        return max(t, 0.0)

    def zmp_y(self, t: float) -> float:
        """Planned ZMP y at ``t`` [m] (``t < 0`` is treated as 0; held after the end)."""
        t = self._time(t)
        k = self._segment(t)
        return self._yc if k < 0 else self._p0[k] + self._slope[k] * (t - self._t0[k])

    def com_y(self, t: float) -> tuple[float, float, float]:
        """CoM ``(y [m], ẏ [m/s], ÿ [m/s²])`` at ``t``, ``ÿ = ω² (y - y_zmp)`` exactly."""
        t = self._time(t)
        _, y, yd, ydd = self._com_y(self._segment(t), t)
        return y, yd, ydd

    def swing_profile(self, tau: float) -> tuple[float, float, float]:
        """Swing height above the ground ``(z [m], ż [m/s], z̈ [m/s²])`` at ``τ`` in [0, T_S] [s]."""
        tau = min(max(float(tau), 0.0), float(self.config.T_S))
        c2, c3, c4 = self._swing_coeffs
        z = ((c4 * tau + c3) * tau + c2) * tau * tau
        zd = ((4.0 * c4 * tau + 3.0 * c3) * tau + 2.0 * c2) * tau
        zdd = (12.0 * c4 * tau + 6.0 * c3) * tau + 2.0 * c2
        return z, zd, zdd

    def reference(self, t: float) -> Reference:
        """The plan at time ``t`` [s] (``t < 0`` is treated as 0; held after the end)."""
        t_in = float(t)
        t = self._time(t_in)
        k = self._segment(t)
        p, y, yd, ydd = self._com_y(k, t)
        if k < 0:
            phase, swing = "final", -1
        else:
            phase, swing = self._phase[k], self._swing[k]
        gait = 0.0
        if phase in ("double", "single_left_swing", "single_right_swing"):
            x = (t - self._gait_ref) / self._cycle
            gait = x - math.floor(x)
            if not 0.0 <= gait < 1.0:
                gait = 0.0
        feet_p: tuple[np.ndarray, np.ndarray] = self._feet
        feet_v: tuple[np.ndarray, np.ndarray] = self._zero_pair
        feet_a: tuple[np.ndarray, np.ndarray] = self._zero_pair
        if swing >= 0:
            z, zd, zdd = self.swing_profile(t - self._t0[k])
            f0 = self._feet[swing]
            pos = read_only(np.array((f0[0], f0[1], f0[2] + z)))
            vel = read_only(np.array((0.0, 0.0, zd)))
            acc = read_only(np.array((0.0, 0.0, zdd)))
            z3 = self._zero3
            if swing == 0:
                feet_p, feet_v, feet_a = (pos, self._feet[1]), (vel, z3), (acc, z3)
            else:
                feet_p, feet_v, feet_a = (self._feet[0], pos), (z3, vel), (z3, acc)
        return Reference(
            t=t_in,
            com=read_only(np.array((self._x0, y, self._z0))),
            com_vel=read_only(np.array((0.0, yd, 0.0))),
            com_acc=read_only(np.array((0.0, ydd, 0.0))),
            base_rotation=self._base_rot,
            base_ang_vel=self._zero3,
            base_ang_acc=self._zero3,
            foot_positions=feet_p,
            foot_velocities=feet_v,
            foot_accelerations=feet_a,
            foot_rotations=self._foot_rot,
            hand_positions=self._hands,
            hand_velocities=self._zero_pair,
            hand_accelerations=self._zero_pair,
            zmp=read_only(np.array((self._x0, p))),
            planned_contact=self._contact[swing],
            phase=phase,
            gait_phase=gait,
        )

    def reference_table(self, times: np.ndarray) -> ReferenceTable:
        """:meth:`reference` at each of ``times`` [s] (k,), as arrays; row i equals it bit for bit.

        The same floating-point operations in the same order, vectorized (the exponentials by
        ``math.exp``, as :meth:`reference`), so a simulation may read its references from the
        table instead of calling :meth:`reference` at every tick.
        """
        t_in = np.asarray(times, dtype=float)
        if t_in.ndim != 1 or not np.isfinite(t_in).all():
            raise ValueError("times must be a 1-D array of finite times [s]")
        t = np.maximum(t_in, 0.0)
        k = np.maximum(np.searchsorted(np.asarray(self._t0), t, side="right") - 1, 0)
        k[t >= self._T_end] = -1
        inside = k >= 0
        ks = k[inside]
        ti = t[inside]
        n = t.shape[0]
        t0 = np.asarray(self._t0)[ks]
        t1 = np.asarray(self._t1)[ks]
        s = np.asarray(self._slope)[ks]
        P, W = np.asarray(self._P)[ks], np.asarray(self._W)[ks]
        w = self._omega
        tau = ti - t0
        e_div = np.array(list(map(math.exp, (-w * (t1 - ti)).tolist())), dtype=float)
        e_conv = np.array(list(map(math.exp, (-w * tau).tolist())), dtype=float)
        p = np.asarray(self._p0)[ks] + s * tau
        y_in = p + (P * e_div + W * e_conv)
        y = np.full(n, self._yc)
        yd = np.zeros(n)
        ydd = np.zeros(n)
        y[inside] = y_in
        yd[inside] = s + w * (P * e_div - W * e_conv)
        ydd[inside] = self._w2 * (y_in - p)

        swing = np.full(n, -1)
        swing[inside] = np.asarray(self._swing)[ks]
        gait = np.zeros(n)
        walking = np.zeros(n, dtype=bool)
        walking_phase = np.array(
            [ph in ("double", "single_left_swing", "single_right_swing") for ph in self._phase]
        )
        walking[inside] = walking_phase[ks]
        x = (t[walking] - self._gait_ref) / self._cycle
        g = x - np.floor(x)
        g[~((g >= 0.0) & (g < 1.0))] = 0.0
        gait[walking] = g

        at = FLAT_AT
        flat = np.zeros((n, FLAT_REFERENCE_SIZE))
        flat[:, at["com"]] = self._x0
        flat[:, at["com"] + 1] = y
        flat[:, at["com"] + 2] = self._z0
        flat[:, at["com_vel"] + 1] = yd
        flat[:, at["com_acc"] + 1] = ydd
        flat[:, at["base_rotation"] : at["base_rotation"] + 9] = self._base_rot.ravel()
        for foot in (0, 1):
            flat[:, at["foot_positions"] + 3 * foot : at["foot_positions"] + 3 * foot + 3] = (
                self._feet[foot]
            )
            r0 = at["foot_rotations"] + 9 * foot
            flat[:, r0 : r0 + 9] = self._foot_rot[foot].ravel()
            h0 = at["hand_positions"] + 3 * foot
            flat[:, h0 : h0 + 3] = self._hands[foot]
        T_S = float(self.config.T_S)
        c2, c3, c4 = self._swing_coeffs
        for foot in (0, 1):
            rows = swing == foot
            if not rows.any():
                continue
            u = np.minimum(np.maximum(t[rows] - np.asarray(self._t0)[k[rows]], 0.0), T_S)
            z = ((c4 * u + c3) * u + c2) * u * u
            zd = ((4.0 * c4 * u + 3.0 * c3) * u + 2.0 * c2) * u
            zdd = (12.0 * c4 * u + 6.0 * c3) * u + 2.0 * c2
            flat[rows, at["foot_positions"] + 3 * foot + 2] = self._feet[foot][2] + z
            flat[rows, at["foot_velocities"] + 3 * foot + 2] = zd
            flat[rows, at["foot_accelerations"] + 3 * foot + 2] = zdd
        planned = np.ones((n, 2), dtype=bool)
        planned[swing == 0, 0] = False
        planned[swing == 1, 1] = False
        table = ReferenceTable(
            times=t_in.copy(), flat=flat, planned_contact=planned, gait_phase=gait
        )
        for a in (table.times, flat, planned, gait):
            a.flags.writeable = False
        return table
