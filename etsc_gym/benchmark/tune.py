"""Tune an analytic controller's constant gains on a protocol split: CMA-ES, one search per limit.

The searched gains are the gains-mode exponents a_i (gain_i = nominal_i * 4 ** a_i, a_i in
[-1, 1]) of ``TuneSettings.gains`` (default :data:`TUNED_GAINS`; ``--gains all`` searches all
ten of :data:`~etsc_gym.envs.march.spaces.GAIN_NAMES`); the others stay nominal. A trial runs
the first ``episodes`` episodes of the split (validation by default) at its inner impulse
levels (at the lowest every analytic controller stands, at the highest every one falls: they
cannot tell settings apart) with one constant action and scores

    objective = falls + 0.1 * com / com_nominal                 if com <= R * com_nominal
              = episodes + 1 + falls + com / com_nominal        otherwise,

com the mean over the episodes of the per-episode CoM error RMS and R = ``max_com_ratio``:
the fewest falls among the settings whose CoM tracking is within R of the nominal gains' (a
preset cannot buy falls with tracking), ties broken by the CoM error.

The search is Optuna's CMA-ES (``CmaEsSampler``: x0 = 0, the nominal gains, ``sigma0``
(default 0.3) in the exponents' range scaled to [0, 1], seeded) by ask and tell, one
generation (its population: 4 + floor(3 ln d) trials for d gains) per round. The nominal
gains are the study's first trial, told before any sample, so every later trial is a CMA-ES
sample. Each round's settings run as the benchmark runner's jobs
(:func:`etsc_gym.benchmark.runner.run_agents`: Ray tasks on a local Ray by default, on a
cluster with ``address``, or in this process with ``serial``). A record depends only on its
episode and the sampler is told the results in trial order, so Ray and serial searches draw
bitwise the same trials: the seed fixes the search.

:func:`tune_limits` runs the searches of several CoM limits in lockstep in one command, each
its own study. An evaluation does not depend on the limit, so each setting runs once for all
of them (the nominal gains and CMA-ES's first generation, identical at every limit, and any
later coincidence). A setting's episode records are saved in ``OUT/episodes/g<hash>.json`` as
each chunk of 8 finishes (the runner's resumable files) and its row is appended to
``OUT/evaluations.jsonl``; a re-run into the same ``OUT`` reuses both, so an interrupted run
resumes where it stopped (with the same trials: the search is deterministic).
``OUT/tune.log`` logs the progress and ``OUT/<name>.json`` holds each search's record so far
(``complete`` false until its last round).

The winner of a search is its lowest objective (the nominal gains on a tie: they are the first
trial). If no trial is within the CoM limit (possible only for a limit below 1), the winner is
the nominal gains, recorded as the fallback. Exponents are rounded to multiples of 1/256
(exact in float32 and float64, so a preset replays bitwise through either path). The result
is a :class:`~etsc_gym.control.presets.GainPreset` per limit holding the whole search record,
named by :func:`preset_name` and bound to the protocol's robot (``--protocol g1-push-v1``
tunes G1's gains into ``g1_<controller>_tuned``, which only G1's env takes). Its action is
the winner's with 0 for the gains the controller's gains action does not act on
(:func:`inert_gains`: OSC's ``kd_null`` and ``ki_null``; the record keeps the searched action
too): a gains preset's ``kd_null`` would set OSC's null damping κ, which the searched gains
action never changed.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from etsc_gym.control.config import CONTROLLERS, OSC_KINDS
from etsc_gym.control.presets import PRESET_DIR, GainPreset, write_preset
from etsc_gym.envs.march.spaces import GAIN_NAMES
from etsc_gym.model.described import PAPER_ROBOT

__all__ = [
    "ALL_GAINS",
    "TUNED_GAINS",
    "TuneSettings",
    "choose_winner",
    "evaluate_setting",
    "inert_gains",
    "objective",
    "parse_gains",
    "preset_action",
    "preset_name",
    "tune_gains",
    "tune_limits",
]

#: The gains searched by default (the others stay nominal): CoM and base orientation,
#: stiffness and damping.
TUNED_GAINS: tuple[str, ...] = ("kp_com", "kd_com", "kp_base", "kd_base")
#: The ``--gains`` value that searches every gain.
ALL_GAINS = "all"
SIGMA0 = 0.3
QUANTUM = 256
#: Episodes per runner job (one env per job; an env costs about 15 ms to make).
CHUNK = 8
EVALUATIONS = "evaluations.jsonl"
LOG = "tune.log"
INERT_TEXT = (
    "OSC's null space has no reference acceleration (no kd_null damping term, no ki_null "
    "integral) and its kappa is the controller configuration's kd_null, which the gains action "
    "does not change (docs/controllers.md): these exponents act on nothing in the search's "
    "episodes (bitwise), so the preset holds 0 for them and replays the search's episodes "
    "bitwise both as the gains action and as a gains preset (whose kd_null would set kappa)"
)
OBJECTIVE_TEXT = (
    "falls + 0.1 com/com_nominal if com <= max_com_ratio com_nominal, else "
    "episodes + 1 + falls + com/com_nominal"
)


def parse_gains(names: str | Sequence[str]) -> tuple[str, ...]:
    """The gains of ``--gains``: "all" or gain names, in :data:`GAIN_NAMES` order.

    ValueError naming the unknown or repeated names and the valid ones.
    """
    items = [names] if isinstance(names, str) else list(names)
    valid = f"'{ALL_GAINS}' or one or more of {list(GAIN_NAMES)}"
    if items == [ALL_GAINS]:
        return GAIN_NAMES
    unknown = [n for n in items if n not in GAIN_NAMES]
    if not items or unknown:
        what = f"unknown gain(s) {unknown}" if unknown else "no gain"
        raise ValueError(f"--gains: {what}; valid: {valid}")
    repeated = sorted({n for n in items if items.count(n) > 1})
    if repeated:
        raise ValueError(f"--gains: {repeated} given twice; valid: {valid}")
    return tuple(n for n in GAIN_NAMES if n in items)


def preset_name(
    controller: str, max_com_ratio: float | None = None, robot: str = PAPER_ROBOT
) -> str:
    """``<controller>_tuned``, or ``<controller>_tuned_c<100 R>`` for the CoM limit R.

    For a robot other than the paper's the name starts with the robot's: ``g1_osc_tuned``,
    ``talos_osc_tuned_c110``. ValueError unless 100 R is a whole number (the name must
    identify the limit).
    """
    stem = f"{controller}_tuned" if robot == PAPER_ROBOT else f"{robot}_{controller}_tuned"
    if max_com_ratio is None:
        return stem
    scaled = 100.0 * float(max_com_ratio)
    if not (math.isfinite(scaled) and scaled > 0 and abs(scaled - round(scaled)) < 1e-6):
        raise ValueError(
            "--max-com-ratio: a limit naming a preset must be a positive multiple of 0.01 "
            f"(the name is {stem}_c<100 R>), got {max_com_ratio!r}"
        )
    return f"{stem}_c{round(scaled)}"


@dataclass(frozen=True)
class TuneSettings:
    """One search (see the module docs); validated on construction.

    Attributes:
        controller: the controller kind (a name of ``CONTROLLERS``).
        protocol: the protocol whose episodes the trials run.
        split: the split of those episodes.
        budget: trials, the nominal gains included.
        episodes: episodes per trial (the first of :meth:`candidates`).
        max_com_ratio: the CoM limit R (module docs).
        seed: the CMA-ES sampler's seed.
        gains: the searched gains (:func:`parse_gains` of names or "all"), in GAIN_NAMES order.
        sigma0: CMA-ES's initial step, in the exponents' range scaled to [0, 1] (0.3: a
            standard deviation of 0.6 in each exponent).
    """

    controller: str
    protocol: str = "push-v1"
    split: str = "validation"
    budget: int = 24
    episodes: int = 48
    max_com_ratio: float = 1.1
    seed: int = 0
    gains: tuple[str, ...] = TUNED_GAINS
    sigma0: float = SIGMA0

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")
        total = len(self.candidates())
        for name, lo, hi in (("budget", 2, 10_000), ("episodes", 1, total)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise ValueError(f"--{name} must be an int in [{lo}, {hi}], got {value!r}")
        r = self.max_com_ratio
        if isinstance(r, bool) or not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ValueError(f"--max-com-ratio must be a finite number > 0, got {r!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"--seed must be an int >= 0, got {self.seed!r}")
        s0 = self.sigma0
        if isinstance(s0, bool) or not (isinstance(s0, (int, float)) and 0 < s0 <= 1):
            raise ValueError(f"--sigma0 must be a number in (0, 1], got {s0!r}")
        object.__setattr__(self, "sigma0", float(s0))
        object.__setattr__(self, "gains", parse_gains(self.gains))

    @property
    def robot(self) -> str:
        """The protocol's robot: the robot the search's episodes run and the preset's."""
        from etsc_gym.benchmark.protocol import get_protocol

        return get_protocol(self.protocol).robot

    def candidates(self) -> list[int]:
        """The split's episodes at its inner impulse levels (not the lowest nor the highest)."""
        from etsc_gym.benchmark.protocol import get_protocol

        proto = get_protocol(self.protocol)
        levels = proto.impulses_Ns
        inner = set(levels[1:-1]) if len(levels) > 2 else set(levels)
        return [e.index for e in proto.episodes(self.split) if e.impulse_Ns in inner]

    def indices(self) -> list[int]:
        """The search's episodes: the first ``episodes`` of :meth:`candidates`."""
        return self.candidates()[: self.episodes]

    def popsize(self) -> int:
        """CMA-ES's population for the searched gains: 4 + floor(3 ln d)."""
        return 4 + math.floor(3 * math.log(len(self.gains)))

    def command(
        self, ratios: Sequence[float] | None = None, serial: bool = False, limit_names: bool = False
    ) -> str:
        """The ``etsc-gym tune`` command of this search (of ``ratios`` run together)."""
        ratios = list(ratios or [self.max_com_ratio])
        limits = " ".join(f"{r:g}" for r in ratios)
        gains = (
            ""
            if self.gains == TUNED_GAINS
            else " --gains " + (ALL_GAINS if self.gains == GAIN_NAMES else " ".join(self.gains))
        )
        return (
            f"etsc-gym tune --controller {self.controller} --protocol {self.protocol} "
            f"--split {self.split} --budget {self.budget} --episodes {self.episodes}{gains} "
            f"--max-com-ratio {limits} --seed {self.seed}"
            + ("" if self.sigma0 == SIGMA0 else f" --sigma0 {self.sigma0:g}")
            + (" --limit-names" if limit_names and len(ratios) == 1 else "")
            + (" --serial" if serial else "")
        )


def inert_gains(controller: str) -> tuple[str, ...]:
    """The gains a controller's constant gains action does not act on (see INERT_TEXT).

    OSC (``osc``, ``osc_full``): ``kd_null`` and ``ki_null``; KDC and IDC use every gain.
    """
    return ("kd_null", "ki_null") if controller in OSC_KINDS else ()


def preset_action(controller: str, action: Sequence[float]) -> tuple[float, ...]:
    """A searched action as a preset's: 0 for the controller's :func:`inert_gains`."""
    inert = inert_gains(controller)
    return tuple(0.0 if g in inert else float(a) for g, a in zip(GAIN_NAMES, action, strict=True))


def quantize(x: float) -> float:
    """x in [-1, 1] rounded to a multiple of 1/256."""
    return max(-1.0, min(1.0, round(float(x) * QUANTUM) / QUANTUM))


def action_of(params: dict[str, float]) -> tuple[float, ...]:
    """The 10-component gains action of the searched exponents (quantized), others 0."""
    return tuple(quantize(params.get(name, 0.0)) for name in GAIN_NAMES)


def _row(action: tuple[float, ...], records: list[dict[str, Any]]) -> dict[str, Any]:
    """A trial's row from its episode records (an episode that raised counts as a fall)."""
    ok = [r for r in records if "error" not in r]
    com = sum(float(r["com_error_rms_m"]) for r in ok) / max(len(ok), 1)
    return {
        "action": list(action),
        "falls": int(sum(bool(r["fell"]) for r in ok)) + (len(records) - len(ok)),
        "errors": len(records) - len(ok),
        "com_error_rms_m": com,
        "qp_failures": int(sum(int(r["qp_failures"]) for r in ok)),
        "per_episode": [
            {
                "index": int(r["index"]),
                "fell": bool(r["fell"]) if "error" not in r else True,
                "com_error_rms_m": float(r["com_error_rms_m"]) if "error" not in r else None,
            }
            for r in records
        ],
    }


def evaluate_actions(
    settings: TuneSettings,
    actions: Sequence[tuple[float, ...]],
    serial: bool = True,
    address: str | None = None,
    workers: int | None = None,
    out: Path | None = None,
) -> list[dict[str, Any]]:
    """The rows of constant gains actions on the search's episodes, as the runner's jobs.

    A row holds the falls (episodes that raised count), the errors, the mean over the
    episodes of the CoM error RMS, the QP failures and, per episode, its fall and CoM error.
    With ``out`` the episode records are kept in ``out/episodes/<setting_name(a)>.json`` and a
    re-run resumes from them.
    """
    from etsc_gym.benchmark.agents import AnalyticAgent
    from etsc_gym.benchmark.protocol import get_protocol
    from etsc_gym.benchmark.runner import run_agents

    if not actions:
        return []
    names = [setting_name(a) for a in actions]
    agents = {
        n: AnalyticAgent(settings.controller, "gains", tuple(a))
        for n, a in zip(names, actions, strict=True)
    }
    records = run_agents(
        agents,
        get_protocol(settings.protocol),
        settings.split,
        out=out,
        indices=settings.indices(),
        serial=serial,
        address=address,
        workers=workers,
        chunk=CHUNK,
        progress=False,
    )
    return [_row(tuple(a), records[n]) for n, a in zip(names, actions, strict=True)]


def setting_name(action: Sequence[float]) -> str:
    """A constant gains action's file name: "g" and 16 hex digits of its SHA-1."""
    text = json.dumps([float(a) for a in action])
    return "g" + hashlib.sha1(text.encode()).hexdigest()[:16]


def evaluate_setting(settings: TuneSettings, action: tuple[float, ...]) -> dict[str, Any]:
    """Falls and mean CoM error of one constant gains action on the search's episodes."""
    return evaluate_actions(settings, [action])[0]


def objective(row: dict[str, Any], nominal_com: float, settings: TuneSettings) -> float:
    """The trial's objective (module docs); lower is better."""
    ratio = row["com_error_rms_m"] / nominal_com
    if ratio <= settings.max_com_ratio:
        return row["falls"] + 0.1 * ratio
    return settings.episodes + 1 + row["falls"] + ratio


def choose_winner(trials: list[dict[str, Any]], settings: TuneSettings) -> tuple[int, str]:
    """(index of the winning trial, outcome): trials[0] is the nominal gains (module docs).

    The outcome is "search" (a sample won), "nominal" (no sample beat the nominal gains) or
    "nominal_fallback" (no trial was within the CoM limit: the nominal gains, whatever the
    objective).
    """
    nominal_com = trials[0]["com_error_rms_m"]
    feasible = [
        i
        for i, t in enumerate(trials)
        if t["com_error_rms_m"] <= settings.max_com_ratio * nominal_com
    ]
    if not feasible:
        return 0, "nominal_fallback"
    best = min(range(len(trials)), key=lambda i: (trials[i]["objective"], i))
    return best, "nominal" if best == 0 else "search"


OUTCOMES: dict[str, str] = {
    "search": "a CMA-ES sample beat the nominal gains within the CoM limit",
    "nominal": "no sample beat the nominal gains within the CoM limit: the preset is nominal",
    "nominal_fallback": "no trial was within the CoM limit: the preset is the nominal gains",
}


# --------------------------------------------------------------------------------------------
# The searches
# --------------------------------------------------------------------------------------------
def _sampler(settings: TuneSettings) -> Any:
    """Optuna's CMA-ES sampler started at the nominal gains (x0 = 0)."""
    import optuna

    with warnings.catch_warnings():  # x0 / sigma0 are deprecated for Optuna 6, kept in 5.0
        warnings.simplefilter("ignore", FutureWarning)
        return optuna.samplers.CmaEsSampler(
            x0=dict.fromkeys(settings.gains, 0.0),
            sigma0=settings.sigma0,
            seed=settings.seed,
            popsize=settings.popsize(),
        )


class _Evaluations:
    """Evaluated actions of one set of search episodes, kept in OUT/evaluations.jsonl."""

    def __init__(self, settings: TuneSettings, out: Path, run: Callable[..., Any]) -> None:
        from etsc_gym import __version__
        from etsc_gym.benchmark.protocol import get_protocol

        self.path = out / EVALUATIONS
        self.run = run
        self.context = {
            "controller": settings.controller,
            "protocol": settings.protocol,
            "protocol_version": get_protocol(settings.protocol).version,
            "split": settings.split,
            "episode_indices": settings.indices(),
            "package_version": __version__,
        }
        self.rows: dict[str, dict[str, Any]] = {}
        self.reused = 0
        self.evaluated = 0
        if self.path.is_file():
            for line in self.path.read_text().splitlines():
                try:
                    entry = json.loads(line)
                except json.JSONDecodeError:  # a line cut by an interrupted write
                    continue
                if isinstance(entry, dict) and entry.get("context") == self.context:
                    self.rows[self._key(entry["row"]["action"])] = entry["row"]
        self.loaded = len(self.rows)

    @staticmethod
    def _key(action: Sequence[float]) -> str:
        return json.dumps([float(a) for a in action])

    def get(self, actions: list[tuple[float, ...]]) -> list[dict[str, Any]]:
        """The rows of the actions: the new ones run (as one batch) and appended to the file."""
        todo: list[tuple[float, ...]] = []
        for a in actions:
            key = self._key(a)
            if key not in self.rows and a not in todo:
                todo.append(a)
        self.reused += len(actions) - len(todo)
        if todo:
            rows = self.run(todo)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self.path.open("a") as f:
                for row in rows:
                    self.rows[self._key(row["action"])] = row
                    f.write(json.dumps({"context": self.context, "row": row}) + "\n")
            self.evaluated += len(todo)
        return [dict(self.rows[self._key(a)]) for a in actions]


class _Search:
    """One CoM limit's CMA-ES study, asked and told one generation at a time."""

    def __init__(self, settings: TuneSettings, name: str, nominal: dict[str, Any]) -> None:
        import optuna
        from optuna.distributions import BaseDistribution, FloatDistribution

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.settings = settings
        self.name = name
        self.space: dict[str, BaseDistribution] = {
            g: FloatDistribution(-1.0, 1.0) for g in settings.gains
        }
        self.study = optuna.create_study(direction="minimize", sampler=_sampler(settings))
        first = dict(nominal)
        first["objective"] = objective(first, nominal["com_error_rms_m"], settings)
        self.study.add_trial(
            optuna.trial.create_trial(
                params=dict.fromkeys(settings.gains, 0.0),
                distributions=self.space,
                value=first["objective"],
            )
        )
        self.trials: list[dict[str, Any]] = [first]
        self.pending: list[Any] = []
        self.generations = 0

    @property
    def done(self) -> bool:
        return len(self.trials) >= self.settings.budget

    def ask(self) -> list[tuple[float, ...]]:
        """The next generation's actions (at most the budget left)."""
        n = min(self.settings.popsize(), self.settings.budget - len(self.trials))
        self.pending = [self.study.ask(fixed_distributions=self.space) for _ in range(n)]
        return [action_of(t.params) for t in self.pending]

    def tell(self, rows: list[dict[str, Any]]) -> None:
        nominal_com = self.trials[0]["com_error_rms_m"]
        for trial, row in zip(self.pending, rows, strict=True):
            row["objective"] = objective(row, nominal_com, self.settings)
            self.study.tell(trial, row["objective"])
            self.trials.append(row)
        self.pending = []
        self.generations += 1


def _record(
    search: _Search,
    ratios: Sequence[float],
    limit_names: bool,
    serial: bool,
    address: str | None,
    evaluations: _Evaluations,
    wall_time_s: float,
) -> tuple[dict[str, Any], tuple[float, ...]]:
    """The search record so far, and the winner's action."""
    from etsc_gym import __version__

    s = search.settings
    trials = search.trials
    best_i, outcome = choose_winner(trials, s)

    def brief(row: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in row.items() if k != "per_episode"}

    nominal, best = trials[0], trials[best_i]
    record = {
        "command": s.command(ratios, serial, limit_names),
        "package_version": __version__,
        "settings": asdict(s),
        "robot": s.robot,
        "searched_gains": list(s.gains),
        "sampler": (
            f"optuna CmaEsSampler(x0=0, sigma0={s.sigma0:g}, popsize={s.popsize()}, "
            f"seed={s.seed}), ask and tell by generation; the nominal gains told first"
        ),
        "engine": (
            "optuna ask/tell, trials as "
            + ("serial jobs" if serial else "Ray tasks" + (f" on {address}" if address else ""))
            + " of etsc_gym.benchmark.runner"
        ),
        "objective": OBJECTIVE_TEXT,
        "episodes": (
            f"the first {s.episodes} episodes of {s.protocol} {s.split} "
            "at its inner impulse levels (all but the lowest and the highest)"
        ),
        "episode_indices": s.indices(),
        "limits_searched_together": [float(r) for r in ratios],
        "complete": search.done,
        "generations": search.generations,
        "outcome": outcome,
        "outcome_text": OUTCOMES[outcome],
        "best_trial": best_i,
        "best_com_ratio": best["com_error_rms_m"] / nominal["com_error_rms_m"],
        "inert_gains": list(inert_gains(s.controller)),
        "inert_gains_text": INERT_TEXT if inert_gains(s.controller) else None,
        "preset_action": list(preset_action(s.controller, best["action"])),
        "nominal": nominal,
        "best": best,
        "trials": [brief(t) for t in trials],
        "evaluations": {
            "run": evaluations.evaluated,
            "reused": evaluations.reused,
            "loaded_from_file": evaluations.loaded,
            "note": "shared by the limits searched together (module docs)",
        },
        "wall_time_s": round(wall_time_s, 1),
        "wall_time_note": (
            "this invocation's wall time"
            + (
                f"; {evaluations.loaded} evaluations were resumed from OUT/{EVALUATIONS}, run by "
                "an earlier invocation (its OUT/tune.log has their times)"
                if evaluations.loaded
                else ""
            )
        ),
    }
    return record, preset_action(s.controller, best["action"])


def _logger(out: Path) -> Callable[[str], None]:
    path = out / LOG

    def log(message: str) -> None:
        line = f"{time.strftime('%Y-%m-%d %H:%M:%S')} {message}"
        print(line, file=sys.stderr, flush=True)
        with path.open("a") as f:
            f.write(line + "\n")

    return log


def tune_limits(
    settings: TuneSettings,
    ratios: Sequence[float],
    out: Path,
    address: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    install: bool = False,
    limit_names: bool | None = None,
) -> list[tuple[GainPreset, Path]]:
    """One search per CoM limit of ``ratios`` (``settings.max_com_ratio`` ignored), in lockstep.

    Each limit's winner is written as OUT/<name>.json after every round (``complete`` true
    after its last) and registered with ``install``. The names are ``preset_name(controller,
    R, robot)`` (``<controller>_tuned_c<100 R>``) with ``limit_names`` (default: with more
    than one limit), else ``<controller>_tuned``, each prefixed ``<robot>_`` for a protocol of
    another robot than the paper's; the preset records the protocol's robot. Returns (preset,
    path) per limit, in the given order.
    """
    ratios = [float(r) for r in ratios]
    if not ratios:
        raise ValueError("--max-com-ratio: give at least one CoM limit")
    per_limit = [replace(settings, max_com_ratio=r) for r in ratios]  # validates each
    if limit_names is None:
        limit_names = len(ratios) > 1
    robot = settings.robot
    if limit_names:
        names = [preset_name(settings.controller, r, robot) for r in ratios]
    elif len(ratios) == 1:
        names = [preset_name(settings.controller, robot=robot)]
    else:
        raise ValueError("several --max-com-ratio limits need their own preset names")
    if len(set(names)) != len(names):
        raise ValueError(f"--max-com-ratio: the limits {ratios} give repeated names {names}")

    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    log = _logger(out)

    def run(actions: list[tuple[float, ...]]) -> list[dict[str, Any]]:
        return evaluate_actions(
            settings, actions, serial=serial, address=address, workers=workers, out=out
        )

    evaluations = _Evaluations(settings, out, run)
    log(
        f"tune {settings.controller}: limits {ratios} -> {names}; {settings.budget} trials x "
        f"{settings.episodes} episodes, gains {list(settings.gains)}, popsize "
        f"{settings.popsize()}; {evaluations.loaded} evaluations reused from {evaluations.path}"
    )
    zero = tuple(0.0 for _ in GAIN_NAMES)
    nominal = evaluations.get([zero])[0]
    log(
        f"nominal: {nominal['falls']} falls, CoM {1e3 * nominal['com_error_rms_m']:.3f} mm "
        f"({time.perf_counter() - start:.0f} s)"
    )
    searches = [_Search(s, n, nominal) for s, n in zip(per_limit, names, strict=True)]
    paths = {s.name: out / f"{s.name}.json" for s in searches}

    def write(search: _Search) -> GainPreset:
        record, action = _record(
            search, ratios, limit_names, serial, address, evaluations, time.perf_counter() - start
        )
        preset = GainPreset(
            name=search.name,
            controller=settings.controller,
            action=action,
            search=record,
            robot=robot,
        )
        write_preset(preset, out)
        return preset

    presets = {s.name: write(s) for s in searches}
    round_ = 0
    while not all(s.done for s in searches):
        round_ += 1
        t0 = time.perf_counter()
        active = [s for s in searches if not s.done]
        asked = [s.ask() for s in active]
        flat = [a for actions in asked for a in actions]
        before = evaluations.evaluated
        rows = evaluations.get(flat)
        k = 0
        for search, actions in zip(active, asked, strict=True):
            search.tell(rows[k : k + len(actions)])
            k += len(actions)
            presets[search.name] = write(search)
            best_i, outcome = choose_winner(search.trials, search.settings)
            best = search.trials[best_i]
            log(
                f"round {round_} {search.name}: {len(search.trials)}/{settings.budget} trials; "
                f"generation falls {[r['falls'] for r in search.trials[-len(actions) :]]}; best "
                f"trial {best_i} ({outcome}): {best['falls']} falls, CoM x "
                f"{best['com_error_rms_m'] / nominal['com_error_rms_m']:.3f}"
            )
        new = evaluations.evaluated - before
        elapsed = time.perf_counter() - t0
        rate = f" ({elapsed / (new * settings.episodes):.3f} s per episode)" if new else ""
        log(
            f"round {round_}: {new} new settings x {settings.episodes} episodes in "
            f"{elapsed:.0f} s{rate}; total {time.perf_counter() - start:.0f} s"
        )
    result = []
    for search in searches:
        preset = presets[search.name]
        if install:
            write_preset(preset, PRESET_DIR)
        result.append((preset, paths[search.name]))
    log(f"done in {time.perf_counter() - start:.0f} s: " + ", ".join(str(p) for _, p in result))
    return result


def tune_gains(
    settings: TuneSettings,
    out: Path,
    address: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    install: bool = False,
) -> tuple[GainPreset, Path]:
    """One search; write OUT/<controller>_tuned.json (and register it with ``install``)."""
    return tune_limits(
        settings,
        [settings.max_com_ratio],
        out,
        address=address,
        workers=workers,
        serial=serial,
        install=install,
        limit_names=False,
    )[0]
