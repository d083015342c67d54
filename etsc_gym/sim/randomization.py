"""Per-episode randomization of the simulation: pushes, touchdown speed, masses, friction.

:class:`Randomization` is the configuration (its defaults are the nominal task), its
:meth:`Randomization.draw` draws one episode's parameters from a seeded generator as an
:class:`EpisodeDraw`, and :meth:`etsc_gym.sim.simulation.MarchSimulation.reset` applies a draw
(masses and friction on its own ``MjModel``, the touchdown speed to its plan, the
:class:`Pushes` at each control tick). ``ETSCMarchPush-v0`` is the env with such a draw at
every reset; see docs/simulation.md.

The draws, in this order and each only when its setting is not nominal:

1. touchdown speed ~ U(``touchdown_velocity_range``) [m/s];
2. one mass and inertia factor per MuJoCo body (not the world body) ~ U(1 - x, 1 + x),
   x = ``mass_randomization``;
3. the sliding friction of the floor and the soles ~ U(``friction_range``);
4. pushes: start times t_1 < t_2 < ..., t_1 and each t_(i+1) - t_i ~ U(``push_interval``),
   while t_i < the episode duration; push i is a horizontal force of magnitude
   U(0.5, 1) ``push_force`` [N] in a direction of angle U(0, 2π) (world x, y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real
from typing import Any

import numpy as np
import pinocchio as pin

from etsc_gym.model.robot import Robot
from etsc_gym.validation import finite_pair, finite_real

__all__ = [
    "MIN_SOLE_CLEARANCE",
    "N_BODIES",
    "EpisodeDraw",
    "Pushes",
    "Randomization",
    "draw_reset_state",
    "sole_clearance",
]

#: MuJoCo bodies of the shipped MJCF, the world body included (size of a mass scale).
N_BODIES: int = 25

#: Smallest lateral clearance between the soles that a reset-noise draw may leave [m]: the
#: lowest y of the left sole's corners minus the highest y of the right sole's (0.02 m when
#: standing). Below it the feet would overlap or cross, and the plan needs the left foot at
#: larger y than the right one.
MIN_SOLE_CLEARANCE = 0.0

_EPS_T = 1e-9  # [s] MuJoCo's time is a sum of 1 ms steps: window edges up to this tolerance


def _real(owner: str, name: str, value: Any, lo: float, hi: float, hi_open: bool = False) -> float:
    return finite_real(f"{owner}.{name}", value, lo, hi, hi_open)


def _pair(
    owner: str, name: str, value: Any, lo: float, hi: float, hi_open: bool = False
) -> tuple[float, float]:
    return finite_pair(f"{owner}.{name}", value, lo, hi, hi_open)


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Pushes:
    """External forces on one body during time windows of one episode.

    Attributes:
        start_times: (k,) increasing start times t_i [s].
        forces: (k, 3) force of push i [N], world axes, applied at the body's centre of mass
            (MuJoCo ``xfrc_applied``, no torque).
        duration: each push acts during [t_i, t_i + duration) [s]; pushes never overlap
            (t_(i+1) >= t_i + duration).
        body: the MuJoCo body pushed.
    """

    start_times: np.ndarray
    forces: np.ndarray
    duration: float
    body: str = "chest"
    _ends: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _starts: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        starts = _read_only(np.asarray(self.start_times, dtype=np.float64).reshape(-1))
        forces = _read_only(np.asarray(self.forces, dtype=np.float64))
        k = starts.size
        if forces.shape != (k, 3):
            raise ValueError(f"Pushes.forces must have shape ({k}, 3), got {forces.shape}")
        if not (np.isfinite(starts).all() and np.isfinite(forces).all()):
            raise ValueError("Pushes.start_times and Pushes.forces must be finite")
        d = self.duration
        if not isinstance(d, Real) or isinstance(d, bool) or not math.isfinite(d) or d < 0:
            raise ValueError(f"Pushes.duration must be a finite number >= 0 [s], got {d!r}")
        if k and d <= 0:
            raise ValueError(f"Pushes.duration must be > 0 when there are pushes, got {d!r}")
        if k > 1 and np.any(np.diff(starts) < d):
            raise ValueError(
                "Pushes.start_times must increase by at least Pushes.duration (pushes never "
                f"overlap), got {starts.tolist()} with duration {d}"
            )
        if not isinstance(self.body, str) or not self.body:
            raise ValueError(f"Pushes.body must be a body name, got {self.body!r}")
        object.__setattr__(self, "start_times", starts)
        object.__setattr__(self, "forces", forces)
        object.__setattr__(self, "duration", float(d))
        object.__setattr__(self, "_starts", tuple(starts.tolist()))
        object.__setattr__(self, "_ends", tuple((starts + float(d)).tolist()))

    @classmethod
    def none(cls) -> Pushes:
        """No pushes (the nominal task)."""
        return cls(np.zeros(0), np.zeros((0, 3)), 0.0)

    def __len__(self) -> int:
        return len(self._starts)

    def force_at(self, t: float) -> np.ndarray | None:
        """The force (3,) [N] of the push acting at time t [s] (read-only), None if none."""
        ends = self._ends
        for i, start in enumerate(self._starts):
            if t >= ends[i] - _EPS_T:
                continue
            if t >= start - _EPS_T:
                return self.forces[i]
            return None
        return None

    def force_table(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`force_at` at each of ``times`` [s] (k,), as arrays.

        Returns the forces (k, 3) [N] (zero where no push acts) and the (k,) bool mask of the
        times a push acts.
        """
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        forces = np.zeros((t.size, 3))
        active = np.zeros(t.size, dtype=bool)
        if len(self._starts):
            ends = np.asarray(self._ends) - _EPS_T
            starts = np.asarray(self._starts) - _EPS_T
            i = np.searchsorted(ends, t, side="right")  # the first push not over at t
            inside = i < len(self._starts)
            on = np.zeros(t.size, dtype=bool)
            on[inside] = t[inside] >= starts[i[inside]]
            forces[on] = self.forces[i[on]]
            active = on
        return forces, active


@dataclass(frozen=True)
class EpisodeDraw:
    """One episode's randomized parameters (see :meth:`Randomization.draw`).

    Attributes:
        touchdown_velocity: the swing foot's touchdown speed of the plan [m/s] (< 0).
        mass_scale: (nbody,) factor of each MuJoCo body's mass and inertia (1 for the world
            body), or None: the nominal masses.
        friction: sliding friction of the floor and the soles, or None: the nominal one.
        pushes: the episode's pushes.
    """

    touchdown_velocity: float
    mass_scale: np.ndarray | None = None
    friction: float | None = None
    pushes: Pushes = field(default_factory=Pushes.none)

    def __post_init__(self) -> None:
        _real("EpisodeDraw", "touchdown_velocity", self.touchdown_velocity, -5.0, 0.0, True)
        object.__setattr__(self, "touchdown_velocity", float(self.touchdown_velocity))
        if self.mass_scale is not None:
            scale = _read_only(np.asarray(self.mass_scale, dtype=np.float64).reshape(-1))
            if not (np.isfinite(scale).all() and (scale > 0).all()):
                raise ValueError("EpisodeDraw.mass_scale must be finite and > 0")
            object.__setattr__(self, "mass_scale", scale)
        if self.friction is not None:
            friction = _real("EpisodeDraw", "friction", self.friction, 0.0, math.inf, True)
            if friction <= 0:
                raise ValueError(f"EpisodeDraw.friction must be > 0, got {self.friction!r}")
            object.__setattr__(self, "friction", friction)
        if not isinstance(self.pushes, Pushes):
            raise TypeError(f"EpisodeDraw.pushes must be a Pushes, got {type(self.pushes)}")


@dataclass(frozen=True)
class Randomization:
    """What is drawn per episode; the defaults are the nominal task (nothing drawn).

    Attributes:
        push_force: F [N] in [0, 1e4]; 0: no pushes.
        push_duration: length of a push [s] in [0.002, 10].
        push_interval: (lo, hi) [s] of the time to the first push and between pushes,
            push_duration <= lo <= hi <= 600 (so pushes never overlap).
        touchdown_velocity_range: (lo, hi) [m/s] in [-5, 0), or None: the plan's own.
        mass_randomization: x in [0, 0.5); 0: nominal masses.
        friction_range: (lo, hi) in [0.01, 10], or None: the nominal friction.
        push_body: the MuJoCo body pushed (the paper robot's ``"chest"``; another robot's is
            its description's ``push_body``).
    """

    push_force: float = 0.0
    push_duration: float = 0.1
    push_interval: tuple[float, float] = (1.0, 2.0)
    touchdown_velocity_range: tuple[float, float] | None = None
    mass_randomization: float = 0.0
    friction_range: tuple[float, float] | None = None
    push_body: str = "chest"

    def __post_init__(self) -> None:
        name = "Randomization"
        if not isinstance(self.push_body, str) or not self.push_body:
            raise ValueError(f"{name}.push_body must be a body name, got {self.push_body!r}")
        set_ = object.__setattr__
        set_(self, "push_force", _real(name, "push_force", self.push_force, 0.0, 1e4))
        duration = _real(name, "push_duration", self.push_duration, 0.002, 10.0)
        set_(self, "push_duration", duration)
        set_(self, "push_interval", _pair(name, "push_interval", self.push_interval, duration, 600))
        if self.touchdown_velocity_range is not None:
            v = _pair(name, "touchdown_velocity_range", self.touchdown_velocity_range, -5, 0, True)
            set_(self, "touchdown_velocity_range", v)
        x = _real(name, "mass_randomization", self.mass_randomization, 0.0, 0.5, True)
        set_(self, "mass_randomization", x)
        if self.friction_range is not None:
            f = self.friction_range
            set_(self, "friction_range", _pair(name, "friction_range", f, 0.01, 10.0))

    @property
    def nominal(self) -> bool:
        """True when nothing is drawn."""
        return (
            self.push_force == 0.0
            and self.touchdown_velocity_range is None
            and self.mass_randomization == 0.0
            and self.friction_range is None
        )

    def draw(
        self,
        rng: np.random.Generator,
        episode_duration: float,
        touchdown_velocity: float,
        *,
        n_bodies: int = N_BODIES,
    ) -> EpisodeDraw:
        """Draw one episode (module docs for the order and the distributions).

        Args:
            rng: the generator drawn from (e.g. the env's seeded ``np_random``).
            episode_duration: pushes start before this time [s].
            touchdown_velocity: the touchdown speed when it is not drawn [m/s].
            n_bodies: MuJoCo bodies, world body included (size of ``mass_scale``).
        """
        touchdown = float(touchdown_velocity)
        if self.touchdown_velocity_range is not None:
            touchdown = float(rng.uniform(*self.touchdown_velocity_range))

        mass_scale: np.ndarray | None = None
        x = self.mass_randomization
        if x > 0.0:
            mass_scale = np.ones(n_bodies)
            mass_scale[1:] = rng.uniform(1.0 - x, 1.0 + x, size=n_bodies - 1)

        friction: float | None = None
        if self.friction_range is not None:
            friction = float(rng.uniform(*self.friction_range))

        starts: list[float] = []
        forces: list[np.ndarray] = []
        if self.push_force > 0.0:
            t = 0.0
            while True:
                t += float(rng.uniform(*self.push_interval))
                if t >= episode_duration:
                    break
                magnitude = self.push_force * float(rng.uniform(0.5, 1.0))
                angle = float(rng.uniform(0.0, 2.0 * math.pi))
                starts.append(t)
                forces.append(magnitude * np.array([math.cos(angle), math.sin(angle), 0.0]))
        pushes = (
            Pushes(
                np.asarray(starts, dtype=np.float64),
                np.asarray(forces, dtype=np.float64).reshape(-1, 3),
                self.push_duration,
                self.push_body,
            )
            if self.push_force > 0.0
            else Pushes.none()
        )
        return EpisodeDraw(
            touchdown_velocity=touchdown, mass_scale=mass_scale, friction=friction, pushes=pushes
        )


def sole_clearance(robot: Robot, data: pin.Data, q: np.ndarray) -> float:
    """Lowest y of the left sole's corners minus highest y of the right sole's [m], world.

    Positive when the soles are apart laterally (they can neither cross nor overlap).
    """
    pin.framesForwardKinematics(robot.model, data, q)
    ys = []
    for f in robot.foot_frames:
        pose = data.oMf[f]
        ys.append(pose.rotation[1] @ robot.contact_points.T + pose.translation[1])
    return float(ys[0].min() - ys[1].max())


def _leg_rows(robot: Robot) -> np.ndarray:
    """Indices into the joint vector q[7:] of the leg joints (hips, knees, ankles; ``leg_*``)."""
    rows = []
    model = robot.model
    for j in range(2, model.njoints):  # 0: universe, 1: the free flyer
        name = model.names[j]
        if any(part in name for part in ("hip", "knee", "ankle", "leg_")):
            rows.append(model.joints[j].idx_q - 7)
    return np.asarray(rows, dtype=np.intp)


def draw_reset_state(
    robot: Robot, rng: np.random.Generator, scale: float, data: pin.Data | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A standing state with joint noise: (q, v) in pinocchio order, soles apart.

    Each joint angle gets U(-scale, scale) [rad] and each joint velocity U(-scale, scale)
    [rad/s] (two draws of ``n`` from ``rng``, angles first); the base stays level and at rest,
    shifted in height so that the lower sole origin is on the floor. When the angle noise
    would leave the soles closer than :data:`MIN_SOLE_CLEARANCE` laterally (crossed or
    overlapping feet: hip and ankle roll and hip yaw move them sideways), the noise of the leg
    joints is shrunk by the largest factor in [0, 1] (bisection) that keeps them apart. A
    draw that leaves the soles apart is used as drawn.

    Args:
        robot: the model.
        rng: the generator.
        scale: the noise bound, >= 0.
        data: pinocchio scratch data (default: a new one).
    """
    if not math.isfinite(scale) or scale < 0:
        raise ValueError(f"draw_reset_state: scale must be a finite number >= 0, got {scale!r}")
    data = robot.model.createData() if data is None else data
    n = robot.n
    q = robot.q_stand.copy()
    noise = rng.uniform(-scale, scale, size=n)
    q[7:] += noise
    v = np.zeros(robot.nv)
    v[6:] = rng.uniform(-scale, scale, size=n)
    if sole_clearance(robot, data, q) < MIN_SOLE_CLEARANCE:
        legs = 7 + _leg_rows(robot)

        def shrunk(alpha: float) -> np.ndarray:
            out = q.copy()
            out[legs] = robot.q_stand[legs] + alpha * noise[legs - 7]
            return out

        lo, hi = 0.0, 1.0  # the soles are apart at lo (the standing pose), not at hi
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if sole_clearance(robot, data, shrunk(mid)) >= MIN_SOLE_CLEARANCE:
                lo = mid
            else:
                hi = mid
        q = shrunk(lo)
    pin.framesForwardKinematics(robot.model, data, q)
    q[2] -= min(data.oMf[f].translation[2] for f in robot.foot_frames)
    return q, v
