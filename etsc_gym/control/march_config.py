"""The plan's inputs: its configuration (:class:`MarchConfig`) and the initial poses.

See :mod:`etsc_gym.control.planner` for the timeline, the ZMP, CoM and swing-foot plans these
parameters shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral

import numpy as np

from etsc_gym.control.checks import finite_float, float_array, left_right, rotation_matrix
from etsc_gym.control.reference import (
    FOOT_NAMES,
)

T_EPS = 1e-9  # [s] tolerance on time bookkeeping (fitting steps into the duration)


@dataclass(frozen=True)
class MarchConfig:
    """Timing and shape of the marching-in-place plan (paper Sec. 4.1).

    Attributes:
        T_D: double support duration [s] (> 0).
        T_S: single support (swing) duration [s] (> 0).
        t_settle: initial standing duration [s] (>= 0).
        t_final: minimum final standing duration [s] (>= 0); time left over in ``duration``
            is added to it.
        duration: total planned time [s], settle and final phases included; at least
            ``t_settle + T_D + t_final`` (the plan without steps).
        touchdown_velocity: swing foot z velocity at touchdown [m/s] (< 0).
        lift_height: peak swing height [m], or None for the cubic profile (peak
            ``-4 touchdown_velocity T_S / 27``); at least ``-27 touchdown_velocity T_S / 256``.
        first_swing: ``"left"`` or ``"right"``, the first swing foot.
        zmp_fraction: in [0, 1], how far from the centre toward the stance foot centre the ZMP
            goes in single support (1 = foot centre).
        g: gravity [m/s²] (> 0).
        n_steps: number of single-support phases (>= 0), or None for as many as fit.
    """

    T_D: float = 0.4
    T_S: float = 0.1
    t_settle: float = 0.5
    t_final: float = 0.5
    duration: float = 6.0
    touchdown_velocity: float = -0.5
    lift_height: float | None = None
    first_swing: str = "left"
    zmp_fraction: float = 1.0
    g: float = 9.81
    n_steps: int | None = None

    def __post_init__(self) -> None:
        o = "MarchConfig"
        for name in ("T_D", "T_S", "g"):
            if finite_float(o, name, getattr(self, name)) <= 0.0:
                raise ValueError(f"{o}.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("t_settle", "t_final"):
            if finite_float(o, name, getattr(self, name)) < 0.0:
                raise ValueError(f"{o}.{name} must be >= 0 [s], got {getattr(self, name)!r}")
        if finite_float(o, "touchdown_velocity", self.touchdown_velocity) >= 0.0:
            raise ValueError(
                f"{o}.touchdown_velocity must be < 0 [m/s] (downward at touchdown), "
                f"got {self.touchdown_velocity!r}"
            )
        if not 0.0 <= finite_float(o, "zmp_fraction", self.zmp_fraction) <= 1.0:
            raise ValueError(f"{o}.zmp_fraction must be in [0, 1], got {self.zmp_fraction!r}")
        if self.first_swing not in FOOT_NAMES:
            raise ValueError(
                f"{o}.first_swing must be one of {FOOT_NAMES}, got {self.first_swing!r}"
            )
        t_min = self.t_settle + self.T_D + self.t_final
        if finite_float(o, "duration", self.duration) < t_min - T_EPS:
            raise ValueError(
                f"{o}.duration must be >= t_settle + T_D + t_final = {t_min:.6g} s, "
                f"got {self.duration!r}"
            )
        if self.n_steps is not None:
            if isinstance(self.n_steps, bool) or not isinstance(self.n_steps, Integral):
                raise ValueError(f"{o}.n_steps must be None or an int >= 0, got {self.n_steps!r}")
            n_max = self.max_steps
            if not 0 <= self.n_steps <= n_max:
                raise ValueError(
                    f"{o}.n_steps must be None or an int in [0, {n_max}] (the steps that fit "
                    f"duration={self.duration!r} s), got {self.n_steps!r}"
                )
        if self.lift_height is not None:
            h = finite_float(o, "lift_height", self.lift_height)
            if h < self.min_lift_height * (1.0 - 1e-12):
                raise ValueError(
                    f"{o}.lift_height must be None or >= {self.min_lift_height:.6g} m "
                    f"(= -27 touchdown_velocity T_S / 256, the lowest peak keeping z >= 0), "
                    f"got {self.lift_height!r}"
                )

    @property
    def step_period(self) -> float:
        """``T_D + T_S`` [s]: one double plus one single support."""
        return self.T_D + self.T_S

    @property
    def cycle_period(self) -> float:
        """``2 (T_D + T_S)`` [s]: one left and one right step, the period of ``gait_phase``."""
        return 2.0 * self.step_period

    @property
    def max_steps(self) -> int:
        """The number of single-support phases that fit in ``duration``."""
        free = self.duration - self.t_settle - self.T_D - self.t_final
        return max(0, math.floor(free / self.step_period + T_EPS))

    @property
    def resolved_n_steps(self) -> int:
        """``n_steps``, or :attr:`max_steps` if it is None."""
        return self.max_steps if self.n_steps is None else int(self.n_steps)

    @property
    def cubic_peak_height(self) -> float:
        """Peak of the cubic swing profile, ``-4 touchdown_velocity T_S / 27`` [m]."""
        return -4.0 * self.touchdown_velocity * self.T_S / 27.0

    @property
    def min_lift_height(self) -> float:
        """Lowest ``lift_height`` keeping ``z >= 0``, ``-27 touchdown_velocity T_S / 256`` [m]."""
        return -27.0 * self.touchdown_velocity * self.T_S / 256.0


@dataclass(frozen=True, eq=False)
class InitialPoses:
    """Poses measured at reset from the robot, world frame; stored as read-only float copies.

    Attributes:
        com: CoM position (3,) [m].
        base_rotation: base orientation (3, 3).
        foot_positions: sole frame origins (left, right), (3,) each [m]; the ground is at their
            mean z; the left foot must be on the +y side (robot facing +x).
        foot_rotations: sole frame orientations (left, right), (3, 3) each.
        hand_positions: hand positions (left, right), (3,) each [m].
    """

    com: np.ndarray
    base_rotation: np.ndarray
    foot_positions: tuple[np.ndarray, np.ndarray]
    foot_rotations: tuple[np.ndarray, np.ndarray]
    hand_positions: tuple[np.ndarray, np.ndarray]

    def __post_init__(self) -> None:
        o = "InitialPoses"
        object.__setattr__(self, "com", float_array(o, "com", self.com, (3,)))
        object.__setattr__(
            self, "base_rotation", rotation_matrix(o, "base_rotation", self.base_rotation)
        )
        for name in ("foot_positions", "hand_positions"):
            left, right = left_right(o, name, getattr(self, name))
            value = (
                float_array(o, f"{name}[0]", left, (3,)),
                float_array(o, f"{name}[1]", right, (3,)),
            )
            object.__setattr__(self, name, value)
        left, right = left_right(o, "foot_rotations", self.foot_rotations)
        rots = (
            rotation_matrix(o, "foot_rotations[0]", left),
            rotation_matrix(o, "foot_rotations[1]", right),
        )
        object.__setattr__(self, "foot_rotations", rots)
        fl, fr = self.foot_positions
        if not fl[1] > fr[1]:
            raise ValueError(
                f"{o}.foot_positions: the left foot must be at larger y than the right one "
                f"(robot facing +x), got y = {fl[1]!r} (left), {fr[1]!r} (right)"
            )
        ground = 0.5 * (fl[2] + fr[2])
        if not self.com[2] > ground:
            raise ValueError(
                f"{o}.com: the CoM must be above the ground (mean foot z = {ground!r} m), "
                f"got z = {self.com[2]!r}"
            )
