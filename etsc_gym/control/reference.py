"""The plan's output: :class:`Reference` (one time), its flat row and :class:`ReferenceTable`.

Also :func:`contact_mode`, the rule combining the planned and the measured contacts into the
feet of the controller's QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from etsc_gym.control.checks import left_right

FOOT_NAMES: tuple[str, str] = ("left", "right")
"""Foot order used in every ``(left, right)`` pair."""

PHASES: tuple[str, ...] = ("settle", "double", "single_left_swing", "single_right_swing", "final")
"""Phase names reported by :attr:`Reference.phase`."""


@dataclass(frozen=True, eq=False)
class Reference:
    """The plan at one time ``t`` [s], world frame. All arrays are read-only.

    Attributes:
        t: time [s].
        com, com_vel, com_acc: CoM position [m], velocity [m/s], acceleration [m/s²], (3,).
        base_rotation: (3, 3); base_ang_vel [rad/s], base_ang_acc [rad/s²]: (3,), zero.
        foot_positions, foot_velocities, foot_accelerations: (left, right) sole origins,
            (3,) each [m], [m/s], [m/s²].
        foot_rotations: (left, right) (3, 3).
        hand_positions, hand_velocities, hand_accelerations: (left, right) (3,) each; the
            velocities and accelerations are zero.
        zmp: (2,) x, y [m].
        planned_contact: (left, right) feet planned in contact.
        phase: one of :data:`PHASES`.
        gait_phase: in [0, 1), position within the current ``2 (T_D + T_S)`` cycle counted
            from the end of the settle phase; 0 during settle and final standing.
    """

    t: float
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    base_rotation: np.ndarray
    base_ang_vel: np.ndarray
    base_ang_acc: np.ndarray
    foot_positions: tuple[np.ndarray, np.ndarray]
    foot_velocities: tuple[np.ndarray, np.ndarray]
    foot_accelerations: tuple[np.ndarray, np.ndarray]
    foot_rotations: tuple[np.ndarray, np.ndarray]
    hand_positions: tuple[np.ndarray, np.ndarray]
    hand_velocities: tuple[np.ndarray, np.ndarray]
    hand_accelerations: tuple[np.ndarray, np.ndarray]
    zmp: np.ndarray
    planned_contact: tuple[bool, bool]
    phase: str
    gait_phase: float

    def __post_init__(self) -> None:
        # Cheap checks only: a Reference is built at 500 Hz.
        if self.phase not in PHASES:
            raise ValueError(f"Reference.phase must be one of {PHASES}, got {self.phase!r}")
        if not 0.0 <= self.gait_phase < 1.0:
            raise ValueError(f"Reference.gait_phase must be in [0, 1), got {self.gait_phase!r}")
        if len(self.planned_contact) != 2:
            raise ValueError(
                f"Reference.planned_contact must be a (left, right) pair, "
                f"got {self.planned_contact!r}"
            )


def contact_mode(planned: tuple[bool, bool], measured: tuple[bool, bool]) -> tuple[bool, bool]:
    """The feet ``(left, right)`` the controller's QP treats as in contact.

    Rule: a foot is in the QP when it is planned in contact AND measured in contact (a foot
    landing late stays out until it touches; a foot landing early is NOT added before its
    planned touchdown). If that leaves no foot at all (e.g. the stance foot bounces), fall back
    to the planned set; if the planned set is empty too, the result is empty.
    """
    pl, pr = left_right("contact_mode", "planned", planned)
    ml, mr = left_right("contact_mode", "measured", measured)
    pl, pr = bool(pl), bool(pr)
    active = (pl and bool(ml), pr and bool(mr))
    if active[0] or active[1]:
        return active
    return (pl, pr)


#: The reference as one flat vector (the compiled tick's input): (Reference field, size) in
#: order, (left, right) pairs one after the other, rotations row-major.
FLAT_REFERENCE_FIELDS: tuple[tuple[str, int], ...] = (
    ("com", 3),
    ("com_vel", 3),
    ("com_acc", 3),
    ("base_rotation", 9),
    ("base_ang_vel", 3),
    ("base_ang_acc", 3),
    ("foot_positions", 6),
    ("foot_velocities", 6),
    ("foot_accelerations", 6),
    ("foot_rotations", 18),
    ("hand_positions", 6),
    ("hand_velocities", 6),
    ("hand_accelerations", 6),
)
#: Length of :func:`flat_reference` (78).
FLAT_REFERENCE_SIZE: int = sum(size for _, size in FLAT_REFERENCE_FIELDS)
#: Where each field starts in the flat vector.
FLAT_AT: dict[str, int] = {
    name: sum(size for _, size in FLAT_REFERENCE_FIELDS[:i])
    for i, (name, _) in enumerate(FLAT_REFERENCE_FIELDS)
}
_FLAT_FEET = slice(FLAT_AT["foot_positions"], FLAT_AT["foot_positions"] + 6)


def flat_reference(ref: Reference) -> np.ndarray:
    """``ref`` as the flat vector of :data:`FLAT_REFERENCE_FIELDS` (78,)."""
    return np.concatenate(
        (
            ref.com,
            ref.com_vel,
            ref.com_acc,
            ref.base_rotation.ravel(),
            ref.base_ang_vel,
            ref.base_ang_acc,
            *ref.foot_positions,
            *ref.foot_velocities,
            *ref.foot_accelerations,
            ref.foot_rotations[0].ravel(),
            ref.foot_rotations[1].ravel(),
            *ref.hand_positions,
            *ref.hand_velocities,
            *ref.hand_accelerations,
        )
    )


@dataclass(frozen=True, eq=False)
class ReferenceTable:
    """The plan at many times at once (:meth:`MarchPlanner.reference_table`), read-only arrays.

    Row i is :meth:`MarchPlanner.reference` at ``times[i]``, bit for bit.

    Attributes:
        times: (k,) [s].
        flat: (k, 78) :func:`flat_reference` of each row.
        planned_contact: (k, 2) bool, (left, right).
        gait_phase: (k,) in [0, 1).
    """

    times: np.ndarray
    flat: np.ndarray
    planned_contact: np.ndarray
    gait_phase: np.ndarray

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def foot_positions(self) -> np.ndarray:
        """(k, 2, 3) planned sole origins [m]."""
        return self.flat[:, _FLAT_FEET].reshape(-1, 2, 3)


# --------------------------------------------------------------------------------------------
# Planner
# --------------------------------------------------------------------------------------------


def read_only(a: np.ndarray) -> np.ndarray:
    """`a` itself, made read-only."""
    a.flags.writeable = False
    return a
