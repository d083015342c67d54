"""The push-recovery protocol: a fixed grid of single chest pushes on the marching task.

A :class:`Protocol` fixes everything an agent is scored on: the environment settings (the
march, the per-episode reset noise, mass and friction draws), the grid of pushes (impulse x
direction x gait phase at onset) and, per split, the seeds of each grid cell. Its episodes
(:meth:`Protocol.episodes`) are a deterministic list: episode ``i`` of a split is always the
same push on the same draw, for every agent (common random numbers), whatever machine,
worker or order runs it. The ``validation`` split is for tuning and model selection, the
``test`` split for reporting only; their seeds are disjoint.

One episode (:class:`BenchEpisode`): ``ETSCMarch-v0`` with :meth:`Protocol.env_kwargs`, reset
with the episode's seed (the env's ``np_random`` draws the reset noise, the body masses and the
friction), and one horizontal force on the chest of magnitude ``impulse / push_duration`` [N]
in the episode's direction (world frame, 0 = +x, the robot's forward; 90 deg = +y, its left),
from the onset time of the episode's gait phase for ``push_duration`` seconds
(:class:`ScheduledPush`, set as the env's ``randomization``). docs/benchmark.md defines the
protocol in words and says how the impulse levels were calibrated.

A protocol names its robot (``Protocol.robot``: the paper's ``"humanoid"``, or a shipped
description, ``"g1"``, ``"talos"``): its episodes run ``ETSCMarch-v0`` with ``robot=`` that
robot, the pushes act on the robot's ``push_body`` (the paper robot's chest) and the gait
phases' onsets follow its plan's timing. ``g1-push-v1`` and ``talos-push-v1`` are push-v1's
grid on G1 and Talos with their own calibrated impulse levels (docs/benchmark.md, "The robot
protocols").
"""

from __future__ import annotations

import itertools
import math
import numbers
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from etsc_gym.control.planner import MarchConfig
from etsc_gym.model.described import PAPER_ROBOT
from etsc_gym.sim.randomization import N_BODIES, EpisodeDraw, Pushes, Randomization

__all__ = [
    "LATENCY_KWARGS",
    "PHASES",
    "PROTOCOLS",
    "REALISM_KWARGS",
    "ROBOT_IMPULSES_NS",
    "SPLITS",
    "BenchEpisode",
    "Protocol",
    "RandomPush",
    "ScheduledPush",
    "get_protocol",
    "robot_plan",
]

#: The push body of the paper robot (its description's ``push_body``).
PAPER_PUSH_BODY = "chest"


def robot_plan(robot: str) -> tuple[float, float, str]:
    """(T_D [s], T_S [s], push body) of a robot: the paper's, or its description's.

    ValueError naming the shipped robots for anything else. Reads the description file only
    (no model is built, so it needs no ``robots`` extra).
    """
    from etsc_gym.robots.files import load_description, robot_names

    if robot == PAPER_ROBOT:
        defaults = MarchConfig()
        return defaults.T_D, defaults.T_S, PAPER_PUSH_BODY
    names = robot_names()
    if not isinstance(robot, str) or robot not in names:
        raise ValueError(f"Protocol.robot must be a shipped robot {list(names)}, got {robot!r}")
    desc = load_description(robot, check=False)
    if desc.push_body is None:
        raise ValueError(f"Protocol.robot {robot!r}: its description names no push_body")
    return desc.plan.T_D, desc.plan.T_S, desc.push_body


#: The splits of a protocol: tuning / model selection, and reporting only.
SPLITS: tuple[str, ...] = ("validation", "test")
#: Gait phases at the push onset, and where in the phase the push starts (fraction of it).
PHASES: tuple[tuple[str, str, float], ...] = (
    ("double_support", "D", 0.5),
    ("early_swing", "S", 0.2),
    ("mid_swing", "S", 0.5),
    ("late_swing", "S", 0.8),
)


#: The hardware-realism env kwargs a protocol may set (``Protocol.realism``; docs/realism.md),
#: with their valid values: numbers (integral?, lowest, highest) or names.
_REALISM_NUMBERS: dict[str, tuple[bool, float, float]] = {
    "action_delay_ticks": (True, 0, 1000),
    "observation_delay_ticks": (True, 0, 1000),
    "observation_history": (True, 1, 64),
    "actuator_time_constant": (False, 0.0, 1.0),
}
_REALISM_CHOICES: dict[str, tuple[str, ...]] = {
    "on_qp_failure": ("hold_last", "terminate", "zero_force"),
}
#: The names of the realism kwargs.
REALISM_KWARGS: tuple[str, ...] = (*_REALISM_NUMBERS, *_REALISM_CHOICES)


def _realism_value(name: str, value: Any) -> Any:
    """One realism kwarg validated (ValueError naming it and what is valid)."""
    if name in _REALISM_CHOICES:
        choices = _REALISM_CHOICES[name]
        if not isinstance(value, str) or value not in choices:
            raise ValueError(f"Protocol.realism: {name} must be one of {choices}, got {value!r}")
        return value
    if name not in _REALISM_NUMBERS:
        raise ValueError(
            f"Protocol.realism: unknown env kwarg {name!r}; valid: {list(REALISM_KWARGS)}"
        )
    integral, lo, hi = _REALISM_NUMBERS[name]
    kind = numbers.Integral if integral else numbers.Real
    ok = isinstance(value, kind) and not isinstance(value, bool)
    if not ok or not (math.isfinite(value) and lo <= value <= hi):
        what = "an int" if integral else "a number"
        raise ValueError(f"Protocol.realism: {name} must be {what} in [{lo}, {hi}], got {value!r}")
    return int(value) if integral else float(value)


def _realism(values: Any) -> tuple[tuple[str, Any], ...]:
    """``Protocol.realism`` validated: (name, value) pairs of :data:`REALISM_KWARGS`, sorted."""
    try:
        pairs = dict(values)
    except (TypeError, ValueError):
        raise ValueError(f"Protocol.realism must be (name, value) pairs, got {values!r}") from None
    return tuple((str(name), _realism_value(name, pairs[name])) for name in sorted(pairs, key=str))


@dataclass(frozen=True)
class ScheduledPush(Randomization):
    """A :class:`Randomization` with one fixed push instead of drawn ones.

    The parent's fields draw the masses and the friction as usual (``push_force`` must stay
    0); :meth:`draw` then adds the push: ``force`` [N] (world x, y, z) on ``push_body`` (the
    paper robot's chest) from ``push_time`` [s] for ``push_duration`` [s].
    """

    push_time: float = 1.0
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.push_force != 0.0:
            raise ValueError("ScheduledPush.push_force must be 0 (its push is `force`)")
        t = float(self.push_time)
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"ScheduledPush.push_time must be a finite time >= 0 [s], got {t!r}")
        f = tuple(float(x) for x in self.force)
        if len(f) != 3 or not all(math.isfinite(x) for x in f):
            raise ValueError(
                f"ScheduledPush.force must be 3 finite numbers [N], got {self.force!r}"
            )
        object.__setattr__(self, "push_time", t)
        object.__setattr__(self, "force", f)

    def draw(
        self,
        rng: np.random.Generator,
        episode_duration: float,
        touchdown_velocity: float,
        *,
        n_bodies: int = N_BODIES,
    ) -> EpisodeDraw:
        """The parent's draw (masses, friction) with the one scheduled push."""
        base = super().draw(rng, episode_duration, touchdown_velocity, n_bodies=n_bodies)
        pushes = Pushes(
            np.array([self.push_time]), np.array([self.force]), self.push_duration, self.push_body
        )
        return replace(base, pushes=pushes)


@dataclass(frozen=True)
class RandomPush(Randomization):
    """A :class:`Randomization` with one push drawn per episode: the protocol's training draw.

    The parent's fields draw the masses and the friction as usual (``push_force`` must stay
    0); :meth:`draw` then draws, from the same generator (the env's seeded ``np_random``),
    the impulse ~ U(``impulse_range``) [N s], the direction ~ U(0, 360) [deg] (world frame,
    0 = +x) and the onset ~ U(``onset_range``) [s], and adds one force of magnitude
    ``impulse / push_duration`` [N] on ``push_body`` from the onset for ``push_duration`` [s].
    """

    impulse_range: tuple[float, float] = (0.0, 0.0)
    onset_range: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.push_force != 0.0:
            raise ValueError("RandomPush.push_force must be 0 (its push is drawn per episode)")
        for name, hi in (("impulse_range", 1e3), ("onset_range", 600.0)):
            lo_hi = tuple(float(x) for x in getattr(self, name))
            if len(lo_hi) != 2 or not all(math.isfinite(x) and 0 <= x <= hi for x in lo_hi):
                raise ValueError(
                    f"RandomPush.{name} must be 2 numbers in [0, {hi:g}], got "
                    f"{getattr(self, name)!r}"
                )
            if lo_hi[1] < lo_hi[0]:
                raise ValueError(f"RandomPush.{name} must be (lo, hi) with lo <= hi, got {lo_hi}")
            object.__setattr__(self, name, lo_hi)

    def draw(
        self,
        rng: np.random.Generator,
        episode_duration: float,
        touchdown_velocity: float,
        *,
        n_bodies: int = N_BODIES,
    ) -> EpisodeDraw:
        """The parent's draw (masses, friction), then impulse, direction and onset."""
        base = super().draw(rng, episode_duration, touchdown_velocity, n_bodies=n_bodies)
        impulse = float(rng.uniform(*self.impulse_range))
        angle = float(rng.uniform(0.0, 2.0 * math.pi))
        onset = float(rng.uniform(*self.onset_range))
        magnitude = impulse / self.push_duration
        force = (magnitude * math.cos(angle), magnitude * math.sin(angle), 0.0)
        pushes = Pushes(np.array([onset]), np.array([force]), self.push_duration, self.push_body)
        return replace(base, pushes=pushes)


@dataclass(frozen=True)
class BenchEpisode:
    """One episode of a protocol's split.

    Attributes:
        split: "validation" or "test".
        index: position in the split's episode list (0-based).
        cell: index of the grid cell (impulse, direction, phase) in :meth:`Protocol.cells`.
        replicate: which of the cell's seeds (0-based).
        seed: the env's reset seed (reset noise, masses, friction).
        impulse_Ns: push impulse [N s].
        direction_deg: push direction [deg], world frame, 0 = +x (forward), 90 = +y (left).
        phase: gait phase at the onset, a name of :data:`PHASES`.
        push_time_s: onset [s].
    """

    split: str
    index: int
    cell: int
    replicate: int
    seed: int
    impulse_Ns: float
    direction_deg: float
    phase: str
    push_time_s: float

    def to_json(self) -> dict[str, Any]:
        """The episode as a JSON object."""
        return {
            "split": self.split,
            "index": self.index,
            "cell": self.cell,
            "replicate": self.replicate,
            "seed": self.seed,
            "impulse_Ns": self.impulse_Ns,
            "direction_deg": self.direction_deg,
            "phase": self.phase,
            "push_time_s": self.push_time_s,
        }


def _tuple(name: str, values: Any, lo: float, hi: float) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if not out or not all(math.isfinite(v) and lo <= v <= hi for v in out):
        raise ValueError(
            f"Protocol.{name} must be non-empty numbers in [{lo}, {hi}], got {values!r}"
        )
    if any(b <= a for a, b in itertools.pairwise(out)):
        raise ValueError(f"Protocol.{name} must increase strictly, got {values!r}")
    return out


@dataclass(frozen=True)
class Protocol:
    """A push-recovery protocol (see the module docs).

    Attributes:
        name: the protocol's name, e.g. "push-v1".
        version: its version (an int; a change of anything below is a new version).
        impulses_Ns: the push impulses [N s], increasing.
        directions: number of push directions, evenly spaced from 0 deg (+x).
        phases: the gait phases at onset, names of :data:`PHASES`.
        step: the step of the march whose double support and swing the pushes start in
            (0 = the first step after the settle phase).
        push_duration: length of each push [s].
        episode_duration: length of an episode [s] (the march plan's duration).
        seeds_per_cell: per split, the number of seeds (episodes) per grid cell.
        seed_base: per split, the first seed; the seeds of the splits are disjoint.
        reset_noise_scale: the env's joint angle / velocity noise at reset [rad, rad/s].
        mass_randomization: the env's per-body mass and inertia scale range (1 ± x).
        friction_range: the env's floor and sole friction range.
        order_seed: seed of the fixed order of the cells in a split's episode list (so that
            the first N episodes spread over the grid).
        realism: hardware-realism env kwargs, (name, value) pairs of :data:`REALISM_KWARGS`
            (e.g. ``(("action_delay_ticks", 2),)``; empty: the env's defaults, no latency). They
            change the env, not the episodes: a protocol differing from another only here has
            the same episodes (seeds, pushes, draws).
        robot: the robot the episodes run (``"humanoid"``, the paper's, or a shipped
            description's name: ``"g1"``, ``"talos"``); the pushes act on its ``push_body``
            and the onsets follow its plan's T_D and T_S.
    """

    name: str
    version: int
    impulses_Ns: tuple[float, ...]
    directions: int = 8
    phases: tuple[str, ...] = tuple(p[0] for p in PHASES)
    step: int = 1
    push_duration: float = 0.1
    episode_duration: float = 2.8
    seeds_per_cell: tuple[tuple[str, int], ...] = (("validation", 2), ("test", 2))
    seed_base: tuple[tuple[str, int], ...] = (("validation", 1_000_000), ("test", 2_000_000))
    reset_noise_scale: float = 0.02
    mass_randomization: float = 0.1
    friction_range: tuple[float, float] = (0.5, 1.0)
    order_seed: int = 20261219
    realism: tuple[tuple[str, Any], ...] = ()
    robot: str = PAPER_ROBOT
    _march: MarchConfig = field(init=False, repr=False, compare=False)
    _push_body: str = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Protocol.name must be a non-empty string, got {self.name!r}")
        object.__setattr__(self, "impulses_Ns", _tuple("impulses_Ns", self.impulses_Ns, 0, 1e3))
        valid = tuple(p[0] for p in PHASES)
        if not self.phases or any(p not in valid for p in self.phases):
            raise ValueError(f"Protocol.phases must be names of {valid}, got {self.phases!r}")
        if not isinstance(self.directions, int) or self.directions < 1:
            raise ValueError(f"Protocol.directions must be an int >= 1, got {self.directions!r}")
        counts, bases = dict(self.seeds_per_cell), dict(self.seed_base)
        if set(counts) != set(SPLITS) or set(bases) != set(SPLITS):
            raise ValueError(f"Protocol.seeds_per_cell and seed_base need the splits {SPLITS}")
        spans = sorted((bases[s], bases[s] + counts[s] * self.n_cells) for s in SPLITS)
        if spans[0][1] > spans[1][0]:
            raise ValueError("Protocol.seed_base: the splits' seeds overlap")
        object.__setattr__(self, "realism", _realism(self.realism))
        t_d, t_s, push_body = robot_plan(self.robot)
        march = replace(MarchConfig(duration=self.episode_duration), T_D=t_d, T_S=t_s)
        object.__setattr__(self, "_march", march)
        object.__setattr__(self, "_push_body", push_body)
        last_onset = max(self.onset_time(p) for p in self.phases)
        if last_onset + self.push_duration > self.episode_duration - march.t_final:
            raise ValueError("Protocol: the pushes must end before the final standing phase")

    # ------------------------------------------------------------------ the grid
    @property
    def direction_degs(self) -> tuple[float, ...]:
        """The push directions [deg], 0 = +x, counter-clockwise."""
        return tuple(360.0 * k / self.directions for k in range(self.directions))

    @property
    def n_cells(self) -> int:
        """Grid cells: impulses x directions x phases."""
        return len(self.impulses_Ns) * self.directions * len(self.phases)

    def cells(self) -> list[tuple[float, float, str]]:
        """(impulse [N s], direction [deg], phase) of each cell, impulse-major."""
        return [
            (j, d, p) for j in self.impulses_Ns for d in self.direction_degs for p in self.phases
        ]

    def onset_time(self, phase: str) -> float:
        """The push onset of a gait phase [s] in the protocol's step (see :data:`PHASES`)."""
        m = self._march
        start = m.t_settle + self.step * m.step_period
        kind, frac = next((k, f) for name, k, f in PHASES if name == phase)
        t = start + frac * m.T_D if kind == "D" else start + m.T_D + frac * m.T_S
        return round(t, 6)

    def n_episodes(self, split: str) -> int:
        """Episodes in a split."""
        return self.n_cells * dict(self.seeds_per_cell)[self._split(split)]

    def _split(self, split: str) -> str:
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; valid: {SPLITS}")
        return split

    def episodes(self, split: str) -> list[BenchEpisode]:
        """The split's episodes in their fixed order (deterministic).

        Replicate 0 of every cell comes first (cells in a fixed pseudo-random order), then
        replicate 1, ...: the first N episodes spread over the grid. Episode seeds are
        ``seed_base + cell * seeds_per_cell + replicate``.
        """
        split = self._split(split)
        k = dict(self.seeds_per_cell)[split]
        base = dict(self.seed_base)[split]
        cells = self.cells()
        order = np.random.default_rng(self.order_seed).permutation(len(cells))
        out: list[BenchEpisode] = []
        for r in range(k):
            for c in order.tolist():
                impulse, direction, phase = cells[c]
                out.append(
                    BenchEpisode(
                        split=split,
                        index=len(out),
                        cell=c,
                        replicate=r,
                        seed=base + c * k + r,
                        impulse_Ns=impulse,
                        direction_deg=direction,
                        phase=phase,
                        push_time_s=self.onset_time(phase),
                    )
                )
        return out

    # ------------------------------------------------------------------ the env
    def env_kwargs(self) -> dict[str, Any]:
        """The ``ETSCMarch-v0`` kwargs of every episode (the agent adds its own).

        ``robot`` is among them for a robot other than the paper's (whose env is the default).
        """
        robot = {} if self.robot == PAPER_ROBOT else {"robot": self.robot}
        return {
            "episode_duration": self.episode_duration,
            "reset_noise_scale": self.reset_noise_scale,
            "mass_randomization": self.mass_randomization,
            "friction_range": self.friction_range,
            **dict(self.realism),
            **robot,
        }

    @property
    def push_body(self) -> str:
        """The MuJoCo body the pushes act on (the robot's ``push_body``)."""
        return self._push_body

    def randomization(self, episode: BenchEpisode) -> ScheduledPush:
        """The env's `randomization` for an episode: the draws and its one push."""
        magnitude = episode.impulse_Ns / self.push_duration
        angle = math.radians(episode.direction_deg)
        return ScheduledPush(
            push_duration=self.push_duration,
            mass_randomization=self.mass_randomization,
            friction_range=self.friction_range,
            push_time=episode.push_time_s,
            force=(magnitude * math.cos(angle), magnitude * math.sin(angle), 0.0),
            push_body=self._push_body,
        )

    def training_randomization(self) -> RandomPush:
        """The env's `randomization` for training on the protocol's distribution.

        Every episode is like the protocol's (the same masses and friction draws, one chest
        push of ``push_duration``), its push drawn from the grid's ranges instead of a cell:
        impulse ~ U(lowest, highest impulse), direction ~ U(0, 360) deg, onset ~ U(earliest,
        latest onset of the protocol's phases). Reset the env with seeds below
        :meth:`min_split_seed` (the splits' seeds never train).
        """
        onsets = [self.onset_time(p) for p in self.phases]
        return RandomPush(
            push_duration=self.push_duration,
            mass_randomization=self.mass_randomization,
            friction_range=self.friction_range,
            impulse_range=(self.impulses_Ns[0], self.impulses_Ns[-1]),
            onset_range=(min(onsets), max(onsets)),
            push_body=self._push_body,
        )

    def min_split_seed(self) -> int:
        """The lowest episode seed of any split (training seeds must stay below it)."""
        return min(base for _, base in self.seed_base)

    def to_json(self) -> dict[str, Any]:
        """The protocol's definition as a JSON object."""
        return {
            "name": self.name,
            "version": self.version,
            "robot": self.robot,
            "impulses_Ns": list(self.impulses_Ns),
            "directions_deg": list(self.direction_degs),
            "phases": {p: self.onset_time(p) for p in self.phases},
            "push_duration_s": self.push_duration,
            "push_body": self._push_body,
            "episode_duration_s": self.episode_duration,
            "seeds_per_cell": dict(self.seeds_per_cell),
            "episodes": {s: self.n_episodes(s) for s in SPLITS},
            "env_id": "ETSCMarch-v0",
            "realism": dict(self.realism),
            "env_kwargs": {
                k: list(v) if isinstance(v, tuple) else v for k, v in self.env_kwargs().items()
            },
        }


_PUSH_V1 = Protocol(name="push-v1", version=1, impulses_Ns=(5.0, 7.5, 10.0, 12.5, 15.0))
#: The latency of ``ETSCMarchPushLatency-v0`` (envs/ETSCMarchPushLatency-v0.json): 4 ms action
#: delay, 2 ms observation delay, 4 ms motor lag, the last 2 observations observed.
LATENCY_KWARGS: tuple[tuple[str, Any], ...] = (
    ("action_delay_ticks", 2),
    ("observation_delay_ticks", 1),
    ("actuator_time_constant", 0.004),
    ("observation_history", 2),
)

#: The robot protocols' seeds per cell: one per split, so that each split is one episode of
#: every cell (160), to fit the compute of a 2-core machine (docs/benchmark.md).
ROBOT_SEEDS_PER_CELL: tuple[tuple[str, int], ...] = (("validation", 1), ("test", 1))
#: The robot protocols' impulse levels [N s], calibrated as push-v1's (docs/benchmark.md, "The
#: robot protocols"; docs/benchmark/<protocol>/calibration.md).
ROBOT_IMPULSES_NS: dict[str, tuple[float, ...]] = {
    "g1": (2.0, 5.0, 8.0, 11.0, 14.0),
    "talos": (10.0, 20.0, 30.0, 40.0, 50.0),
}


#: The robot protocols' joint noise at reset [rad, rad/s]: push-v1's 0.02 on G1; none on
#: Talos, which it alone fells at its first lift-off in 15 of 192 calibration episodes, before
#: any push (docs/benchmark.md, "The robot protocols").
ROBOT_RESET_NOISE: dict[str, float] = {"g1": 0.02, "talos": 0.0}


def _robot_protocol(robot: str) -> Protocol:
    """``<robot>-push-v1``: push-v1's grid and draws on the robot, its own impulse levels."""
    return replace(
        _PUSH_V1,
        name=f"{robot}-push-v1",
        robot=robot,
        impulses_Ns=ROBOT_IMPULSES_NS[robot],
        seeds_per_cell=ROBOT_SEEDS_PER_CELL,
        reset_noise_scale=ROBOT_RESET_NOISE[robot],
    )


#: The registered protocols by name. ``push-latency-v1`` is ``push-v1``'s episodes (the same
#: seeds, pushes and draws) on the latency of ``ETSCMarchPushLatency-v0``; ``g1-push-v1`` and
#: ``talos-push-v1`` are push-v1's grid (directions, phases, draws, seeds) on G1 and Talos with
#: their calibrated impulse levels and one seed per cell and split.
PROTOCOLS: dict[str, Protocol] = {
    "push-v1": _PUSH_V1,
    "push-latency-v1": replace(_PUSH_V1, name="push-latency-v1", realism=LATENCY_KWARGS),
    **{f"{robot}-push-v1": _robot_protocol(robot) for robot in ROBOT_IMPULSES_NS},
}


def get_protocol(name: str) -> Protocol:
    """A registered protocol; ValueError naming the registered ones for anything else."""
    if not isinstance(name, str) or name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; registered: {sorted(PROTOCOLS)}")
    return PROTOCOLS[name]
