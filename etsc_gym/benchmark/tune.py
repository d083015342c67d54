"""Tune an analytic controller's constant gains on a protocol split: Ray Tune + CMA-ES.

The searched gains are the gains-mode exponents a_i (gain_i = nominal_i * 4 ** a_i, a_i in
[-1, 1]) of :data:`TUNED_GAINS`; the others stay nominal. A trial runs the first
``episodes`` episodes of the split (validation by default) at its inner impulse levels (at the
lowest every analytic controller stands, at the highest every one falls: they cannot tell
settings apart) with one constant action and scores

    objective = falls + 0.1 * com / com_nominal                 if com <= R * com_nominal
              = episodes + 1 + falls + com / com_nominal        otherwise,

com the mean over the episodes of the per-episode CoM error RMS and R = ``max_com_ratio``:
the fewest falls among the settings whose CoM tracking is within R of the nominal gains' (a
preset cannot buy falls with tracking), ties broken by the CoM error. The nominal gains are
the first trial (the sampler's start, x0 = 0). The sampler is Optuna's CMA-ES
(``CmaEsSampler``, sigma0 = 0.3, seeded) inside Ray Tune's ``OptunaSearch``; trials run as Ray
Tune trials (local Ray by default, ``address`` for a cluster) or, with ``serial``, as an
Optuna study in this process. Exponents are rounded to multiples of 1/256 (exact in float32
and float64, so a preset replays bitwise through either path). The result is a
:class:`~etsc_gym.control.presets.GainPreset` holding the whole search record.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from etsc_gym.control.config import CONTROLLERS
from etsc_gym.control.presets import PRESET_DIR, GainPreset, write_preset
from etsc_gym.envs.march.spaces import GAIN_NAMES

__all__ = ["TUNED_GAINS", "TuneSettings", "evaluate_setting", "objective", "tune_gains"]

#: The gains searched (the others stay nominal): CoM and base orientation, stiffness and damping.
TUNED_GAINS: tuple[str, ...] = ("kp_com", "kd_com", "kp_base", "kd_base")
SIGMA0 = 0.3
QUANTUM = 256


@dataclass(frozen=True)
class TuneSettings:
    """One search (see the module docs); validated on construction."""

    controller: str
    protocol: str = "push-v1"
    split: str = "validation"
    budget: int = 24
    episodes: int = 48
    max_com_ratio: float = 1.1
    seed: int = 0

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")
        total = len(self.candidates())
        for name, lo, hi in (("budget", 2, 10_000), ("episodes", 1, total)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise ValueError(f"--{name} must be an int in [{lo}, {hi}], got {value!r}")
        r = self.max_com_ratio
        if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ValueError(f"--max-com-ratio must be a finite number > 0, got {r!r}")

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


def quantize(x: float) -> float:
    """x in [-1, 1] rounded to a multiple of 1/256."""
    return max(-1.0, min(1.0, round(float(x) * QUANTUM) / QUANTUM))


def action_of(params: dict[str, float]) -> tuple[float, ...]:
    """The 10-component gains action of the searched exponents (quantized), others 0."""
    return tuple(quantize(params.get(name, 0.0)) for name in GAIN_NAMES)


def evaluate_setting(settings: TuneSettings, action: tuple[float, ...]) -> dict[str, Any]:
    """Falls and mean CoM error of a constant gains action on the search's episodes."""
    from etsc_gym.benchmark.agents import AnalyticAgent
    from etsc_gym.benchmark.protocol import get_protocol
    from etsc_gym.benchmark.runner import run_agents

    agent = AnalyticAgent(settings.controller, "gains", action)
    records = run_agents(
        {"trial": agent},
        get_protocol(settings.protocol),
        settings.split,
        indices=settings.indices(),
        serial=True,
        progress=False,
    )["trial"]
    ok = [r for r in records if "error" not in r]
    com = sum(float(r["com_error_rms_m"]) for r in ok) / max(len(ok), 1)
    return {
        "action": list(action),
        "falls": int(sum(bool(r["fell"]) for r in ok)) + (len(records) - len(ok)),
        "errors": len(records) - len(ok),
        "com_error_rms_m": com,
        "qp_failures": int(sum(int(r["qp_failures"]) for r in ok)),
    }


def objective(row: dict[str, Any], nominal_com: float, settings: TuneSettings) -> float:
    """The trial's objective (module docs); lower is better."""
    ratio = row["com_error_rms_m"] / nominal_com
    if ratio <= settings.max_com_ratio:
        return row["falls"] + 0.1 * ratio
    return settings.episodes + 1 + row["falls"] + ratio


def _trainable(config: dict[str, Any]) -> None:
    """One Ray Tune trial: the setting's episodes, reported once."""
    from ray import tune

    settings = TuneSettings(**config["settings"])
    params = {name: config[name] for name in TUNED_GAINS}
    row = evaluate_setting(settings, action_of(params))
    row["objective"] = objective(row, config["nominal_com"], settings)
    tune.report(
        {k: v for k, v in row.items() if k != "action"} | {"action": json.dumps(row["action"])}
    )


def _sampler(settings: TuneSettings) -> Any:
    """Optuna's CMA-ES sampler started at the nominal gains (x0 = 0)."""
    import optuna

    with warnings.catch_warnings():  # x0 / sigma0 are deprecated for Optuna 6, kept in 5.0
        warnings.simplefilter("ignore", FutureWarning)
        return optuna.samplers.CmaEsSampler(
            x0=dict.fromkeys(TUNED_GAINS, 0.0), sigma0=SIGMA0, seed=settings.seed
        )


def _search_ray(
    settings: TuneSettings, nominal_com: float, out: Path, address: str | None, workers: int | None
) -> list[dict[str, Any]]:
    import ray
    from ray import tune
    from ray.tune.search import ConcurrencyLimiter
    from ray.tune.search.optuna import OptunaSearch

    if not ray.is_initialized():
        if address is None:
            ray.init(
                num_cpus=workers or os.cpu_count() or 1,
                include_dashboard=False,
                configure_logging=False,
            )
        else:
            ray.init(address=address, configure_logging=False)
    sampler = _sampler(settings)
    space: dict[str, Any] = {name: tune.uniform(-1.0, 1.0) for name in TUNED_GAINS}
    search = OptunaSearch(metric="objective", mode="min", sampler=sampler)
    concurrent = max(1, int(ray.available_resources().get("CPU", 1)))
    tuner = tune.Tuner(
        tune.with_resources(_trainable, {"cpu": 1}),
        param_space={**space, "settings": asdict(settings), "nominal_com": nominal_com},
        tune_config=tune.TuneConfig(
            search_alg=ConcurrencyLimiter(search, max_concurrent=concurrent),
            num_samples=settings.budget - 1,
        ),
        run_config=tune.RunConfig(
            name=f"tune_{settings.controller}",
            storage_path=str((out / "ray_tune").resolve()),
            verbose=0,
        ),
    )
    results = tuner.fit()
    rows = []
    for i in range(len(results)):
        result = results[i]
        m = result.metrics or {}
        if "objective" not in m:
            continue
        rows.append(
            {
                "action": json.loads(m["action"]),
                "falls": int(m["falls"]),
                "errors": int(m["errors"]),
                "com_error_rms_m": float(m["com_error_rms_m"]),
                "qp_failures": int(m["qp_failures"]),
                "objective": float(m["objective"]),
            }
        )
    return rows


def _search_serial(settings: TuneSettings, nominal_com: float) -> list[dict[str, Any]]:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=_sampler(settings))
    rows: list[dict[str, Any]] = []

    def run(trial: optuna.Trial) -> float:
        params = {name: trial.suggest_float(name, -1.0, 1.0) for name in TUNED_GAINS}
        row = evaluate_setting(settings, action_of(params))
        row["objective"] = objective(row, nominal_com, settings)
        rows.append(row)
        return float(row["objective"])

    study.optimize(run, n_trials=settings.budget - 1)
    return rows


def tune_gains(
    settings: TuneSettings,
    out: Path,
    address: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    install: bool = False,
) -> tuple[GainPreset, Path]:
    """Run the search; write OUT/<controller>_tuned.json (and register it with ``install``)."""
    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    zero = tuple(0.0 for _ in GAIN_NAMES)
    nominal = evaluate_setting(settings, zero)
    nominal["objective"] = objective(nominal, nominal["com_error_rms_m"], settings)
    if serial:
        rows = _search_serial(settings, nominal["com_error_rms_m"])
    else:
        rows = _search_ray(settings, nominal["com_error_rms_m"], out, address, workers)
    trials = [nominal, *rows]
    best = min(trials, key=lambda r: r["objective"])
    from etsc_gym import __version__

    record = {
        "command": (
            f"etsc-gym tune --controller {settings.controller} --protocol {settings.protocol} "
            f"--split {settings.split} --budget {settings.budget} --episodes "
            f"{settings.episodes} --max-com-ratio {settings.max_com_ratio:g} --seed "
            f"{settings.seed}" + (" --serial" if serial else "")
        ),
        "package_version": __version__,
        "settings": asdict(settings),
        "searched_gains": list(TUNED_GAINS),
        "sampler": f"optuna CmaEsSampler(x0=0, sigma0={SIGMA0}, seed={settings.seed})",
        "engine": "optuna (serial)" if serial else "ray tune + OptunaSearch",
        "objective": "falls + 0.1 com/com_nominal if com <= max_com_ratio com_nominal, else "
        "episodes + 1 + falls + com/com_nominal",
        "episodes": (
            f"the first {settings.episodes} episodes of {settings.protocol} {settings.split} "
            "at its inner impulse levels (all but the lowest and the highest)"
        ),
        "episode_indices": settings.indices(),
        "nominal": nominal,
        "best": best,
        "trials": trials,
        "wall_time_s": round(time.perf_counter() - start, 1),
    }
    preset = GainPreset(
        name=f"{settings.controller}_tuned",
        controller=settings.controller,
        action=tuple(best["action"]),
        search=record,
    )
    path = write_preset(preset, out)
    if install:
        write_preset(preset, PRESET_DIR)
    return preset, path
