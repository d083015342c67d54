"""Controller configuration: every gain, weight and constant used for the paper study, in one place.

All dataclasses are frozen and validated on construction; a bad value raises a ValueError that
names the field and what is valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from etsc_gym.control.qp import ContactQPConfig
from etsc_gym.dynamics.layout import TASK_ROWS
from etsc_gym.model.robot import N_JOINTS, POSTURE_JOINTS_PAPER, Robot

#: The controllers' default contact-QP backend: daqp, the dense dual active-set solver (a core
#: dependency), exact to round-off. ``ContactQPConfig(backend="osqp")`` selects OSQP, a
#: cross-check accurate to its tolerances only (how far the two agree: the docstring of
#: :mod:`etsc_gym.control.qp`).
DEFAULT_QP_BACKEND: str = "daqp"


def _default_qp() -> ContactQPConfig:
    return ContactQPConfig(backend=DEFAULT_QP_BACKEND)


#: Every controller kind: KDC, IDC (Sec. 3.1), OSC as the paper's (20) and ``osc_full``, the
#: OSC variant that also compensates the coupling Γ_TN ẋ_N (docs/controllers.md).
CONTROLLERS: tuple[str, ...] = ("kdc", "idc", "osc", "osc_full")
#: The three controllers the paper compares.
PAPER_CONTROLLERS: tuple[str, ...] = ("kdc", "idc", "osc")
#: The kinds whose torque is the OSC form (20)-(22).
OSC_KINDS: tuple[str, ...] = ("osc", "osc_full")

#: Gain blocks of the task rows of x_E, in row order (sizes 3, 3, 6, 6, 3, 3).
GAIN_BLOCKS: tuple[str, ...] = ("com", "base", "foot", "hand")


def _check_positive(obj: object) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, (int, float)) and (not math.isfinite(value) or value <= 0):
            raise ValueError(
                f"{type(obj).__name__}.{f.name} must be a finite number > 0, got {value!r}"
            )


@dataclass(frozen=True)
class Gains:
    """Gains of the reference accelerations (14) and (17) [1/s^2, 1/s].

    Task rows: ẍ^ref = ẍ_d + kd ė + kp e per block. Null rows: ẍ_N^ref = ẍ_N,d + kd_null ė_N +
    ki_null ∫ė_N dt. Defaults are critically damped: ω_n = 10 rad/s for CoM, base, hands and the
    null space, ω_n = 20 rad/s for the feet (which must hold the contact and land cleanly).
    """

    kp_com: float = 100.0
    kd_com: float = 20.0
    kp_base: float = 100.0
    kd_base: float = 20.0
    kp_foot: float = 400.0
    kd_foot: float = 40.0
    kp_hand: float = 100.0
    kd_hand: float = 20.0
    kd_null: float = 20.0
    ki_null: float = 100.0

    def __post_init__(self) -> None:
        _check_positive(self)

    def K_P(self) -> np.ndarray:
        """Diagonal of K_P for the 24 task rows of x_E."""
        return TASK_ROWS.per_gain({g: getattr(self, f"kp_{g}") for g in GAIN_BLOCKS})

    def K_D(self) -> np.ndarray:
        """Diagonal of K_D for the 24 task rows of x_E."""
        return TASK_ROWS.per_gain({g: getattr(self, f"kd_{g}") for g in GAIN_BLOCKS})

    def scaled(self, multipliers: dict[str, float]) -> Gains:
        """Gains with each named field multiplied, e.g. ``{"kp_com": 2.0}``."""
        unknown = set(multipliers) - {f.name for f in fields(self)}
        if unknown:
            valid = [f.name for f in fields(self)]
            raise ValueError(f"unknown gain names {sorted(unknown)}; valid: {valid}")
        return replace(self, **{k: getattr(self, k) * m for k, m in multipliers.items()})


def _default_eta() -> tuple[float, ...]:
    eta = [0.0] * N_JOINTS
    for k in POSTURE_JOINTS_PAPER:
        eta[k - 1] = 1.0
    return tuple(eta)


@dataclass(frozen=True)
class ControllerConfig:
    """A whole-body controller of the study (Sec. 3, 4).

    Attributes:
        kind: one of :data:`CONTROLLERS`: "kdc", "idc" (both (28)-(29), differing in W_T, W_N),
            "osc" ((20)-(22) as written: the coupling Γ_TN ẋ_N is left in the loop, (24)) or
            "osc_full" (the same with the task forces on the full ξ, Γ_TN ẋ_N compensated).
        gains: task and null-space gains.
        eta: η_i of the potential U of (26) per joint, pinocchio joint order [N m / rad]. Sec.
            4.1 (the paper robot, the default): 1 on joints 13, 14, 16, 20, else 0. Another
            robot's: :func:`robot_controller_config` (1 on its posture joints).
        q_d: desired joint angles of U [rad]; Sec. 4.1: 0 (another robot's: its standing pose).
            ``eta`` and ``q_d`` have one entry per joint of the robot (22 for the paper's; the
            controller checks the size against its robot).
        kappa: the OSC scalar gain κ of Sec. 3.2 (K_N = κ diag(η), D_N = κ M_22) [1/s]; None
            means kd_null, which makes (27) the same null damping as KDC/IDC.
        control_dt: controller period [s] (500 Hz), used by the integrator and ẍ_N,d.
        null_integral_limit: anti-windup bound on each component of ∫ė_N dt.
        qp: the contact-force QP (15); backend :data:`DEFAULT_QP_BACKEND` by default.
        clip_torque: clip τ to the motor limits of the MJCF (saturation is counted).
    """

    kind: str = "idc"
    gains: Gains = field(default_factory=Gains)
    eta: tuple[float, ...] = field(default_factory=_default_eta)
    q_d: tuple[float, ...] = (0.0,) * N_JOINTS
    kappa: float | None = None
    control_dt: float = 0.002
    null_integral_limit: float = 0.5
    qp: ContactQPConfig = field(default_factory=_default_qp)
    clip_torque: bool = True

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLERS:
            raise ValueError(
                f"ControllerConfig.kind must be one of {CONTROLLERS}, got {self.kind!r}"
            )
        for name in ("eta", "q_d"):
            value = getattr(self, name)
            if len(value) < 19 or not all(math.isfinite(x) for x in value):
                raise ValueError(
                    f"ControllerConfig.{name} must be one finite number per joint (n >= 19; "
                    f"{N_JOINTS} for the paper robot, pinocchio joint order)"
                )
        if len(self.eta) != len(self.q_d):
            raise ValueError(
                f"ControllerConfig.eta ({len(self.eta)}) and q_d ({len(self.q_d)}) must have the "
                f"same size (one entry per joint)"
            )
        if any(x < 0 for x in self.eta):
            raise ValueError("ControllerConfig.eta must be >= 0")
        for name in ("control_dt", "null_integral_limit"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"ControllerConfig.{name} must be > 0, got {value!r}")
        if self.kappa is not None and (not math.isfinite(self.kappa) or self.kappa <= 0):
            raise ValueError(f"ControllerConfig.kappa must be None or > 0, got {self.kappa!r}")

    @property
    def kappa_value(self) -> float:
        """κ actually used by OSC."""
        return self.gains.kd_null if self.kappa is None else self.kappa

    @property
    def weighting(self) -> str:
        """The W_T, W_N weighting: KDC's identities, or IDC's inertia (also used by OSC)."""
        return "kdc" if self.kind == "kdc" else "idc"


#: The paper robot's lightest posture joint inertia, M_ii of its shoulder roll joints at the
#: standing pose [kg m²]: η_i = 1 N m/rad there makes the null-space motion (26) decay at
#: η_i / M_ii = 6.3 1/s, the paper's fastest.
ETA_REFERENCE_INERTIA = 0.1593


def posture_eta(robot: Robot) -> tuple[float, ...]:
    """η_i of (26) per joint: min(1, M_ii / 0.1593 kg m²) on the posture joints, else 0.

    (26) makes the null motion a first-order decay ẋ_N,d ~ -Λ_NN^-1 η (q - q_d): its rate
    η / M_ii is 1.6-6.3 1/s on the paper robot (η = 1, M_ii >= 0.159 kg m²), so the rule
    gives it η = 1 on its four posture joints (the paper's values). A light distal joint
    with η = 1 decays faster than the 2 ms tick can follow: G1's wrist roll (M_ii = 0.0004
    kg m²) has dt η / M_ii = 5 > 2, and the discrete loop diverges within 10 ticks (each
    tick multiplying ė_N by about -3). Capping η / M_ii at the paper's 6.3 1/s keeps every
    robot's null motion as slow as the paper robot's fastest joint.
    """
    import pinocchio as pin

    data = robot.model.createData()
    M = pin.crba(robot.model, data, robot.q_stand)
    eta = [0.0] * robot.n
    for k in robot.posture_joint_indices():
        eta[k] = min(1.0, float(M[6 + k, 6 + k]) / ETA_REFERENCE_INERTIA)
    return tuple(eta)


def robot_gains(robot: Robot) -> Gains:
    """The default gains of a robot: :class:`Gains` with its description's ``[gains]`` set.

    The paper robot's (no description) are ``Gains()``.
    """
    if robot.description is None or not robot.description.gains:
        return Gains()
    return Gains(**dict(robot.description.gains))


def robot_controller_config(robot: Robot, **kwargs: object) -> ControllerConfig:
    """A :class:`ControllerConfig` sized for `robot` (keyword arguments as the class's).

    For the paper robot ``ControllerConfig(**kwargs)`` itself. For another robot the posture
    potential U of (26) has η of :func:`posture_eta` on its posture joints (those spanning V̂,
    as the paper's 13, 14, 16, 20) and q_d its standing angles (the paper's posture joints
    stand at q_d = 0), and the gains default to :func:`robot_gains`.
    """
    if robot.is_paper:
        return ControllerConfig(**kwargs)  # type: ignore[arg-type]
    eta = list(posture_eta(robot))
    values: dict[str, object] = {
        "eta": tuple(eta),
        "q_d": tuple(float(x) for x in robot.q_stand[7:]),
        "gains": robot_gains(robot),
    }
    values.update(kwargs)
    return ControllerConfig(**values)  # type: ignore[arg-type]
