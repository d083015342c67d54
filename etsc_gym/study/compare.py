"""The paper's comparison study (Sec. 4, Figs. 4-9): KDC, IDC and OSC on one marching scenario.

``osc_full`` (OSC with the coupling Γ_TN ẋ_N compensated) runs beside them by default; the paper's
claims are checked on the paper's three (:data:`PAPER_CONTROLLERS`).

:func:`run_study` simulates each controller on the same scenario (in parallel processes), writes
``metrics.json``, ``metrics.md`` (with the paper's claims beside our numbers), the per-tick logs
as ``logs/<controller>.npz`` and the figures. ``etsc-gym compare`` is its command line.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.control.config import CONTROLLERS, robot_controller_config
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.model.described import PAPER_ROBOT, load_robot_for
from etsc_gym.model.robot import Robot
from etsc_gym.sim.metrics import run_metrics
from etsc_gym.sim.simulation import MarchSimulation, SimConfig

#: Logged series kept for the figures and written to logs/<controller>.npz.
LOG_KEYS = (
    "t",
    "com",
    "com_ref",
    "com_error",
    "zmp_ref",
    "xdot_N",
    "xdot_N_d",
    "e_N_dot",
    "null_velocity_error_joint",
    "e_N_dot_idc",
    "posture_error",
    "foot_pos",
    "foot_ref",
    "planned_contact",
    "measured_contact",
    "planned_wrench",
    "measured_wrench",
    "delta_C",
    "delta_G",
    "tau",
    "Lambda_N_norm",
    "Gamma_N_norm",
)


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """The study's scenario: one march, the controllers to compare, and how to run them.

    Attributes:
        controllers: a subset of :data:`CONTROLLERS` (default all four: the paper's three and
            ``osc_full``, today's OSC variant that also compensates Γ_TN ẋ_N).
        duration: simulated time per controller [s].
        touchdown_velocity: swing-foot speed at impact [m/s] (None: the robot's plan, the
            paper's -0.5 for its robot).
        log_coupling: also log ‖Λ̃_N‖ and ‖Γ̃_N‖ each tick (about 3x slower).
        jobs: parallel processes.
        robot: the robot, a name of ``etsc_gym.robots.robot_names()`` (default the paper's
            humanoid) or the path of a description file.
    """

    controllers: tuple[str, ...] = CONTROLLERS
    duration: float = 10.0
    touchdown_velocity: float | None = None
    log_coupling: bool = True
    jobs: int = 2
    robot: str = PAPER_ROBOT

    def __post_init__(self) -> None:
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad or not self.controllers:
            raise ValueError(f"controllers must be a non-empty subset of {CONTROLLERS}, got {bad}")
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must not repeat, got {self.controllers}")
        if not self.duration >= 2.0:
            raise ValueError(f"duration must be >= 2.0 s (settle + one step), got {self.duration}")
        if self.jobs < 1:
            raise ValueError(f"jobs must be >= 1, got {self.jobs}")
        self.robot_model()  # an unknown robot or a bad description file: its clear error here

    def robot_model(self) -> Robot:
        """The controllers' :class:`Robot` of :attr:`robot` (cached per name)."""
        return load_robot_for(self.robot)

    def march(self) -> MarchConfig:
        """The marching plan of the scenario (the robot's touchdown speed unless given)."""
        touchdown = self.touchdown_velocity
        if touchdown is None:
            desc = self.robot_model().description
            touchdown = -0.5 if desc is None else desc.plan.touchdown_velocity
        return MarchConfig(duration=self.duration, touchdown_velocity=touchdown)


def scenario_summary(config: StudyConfig) -> dict[str, Any]:
    """The scenario as plain data, for metrics.json."""
    march = config.march()
    robot = config.robot_model()
    controller = robot_controller_config(robot)
    return {
        "robot": config.robot,
        "duration_s": config.duration,
        "controllers": list(config.controllers),
        "march": dataclasses.asdict(march),
        "sim": {
            **dataclasses.asdict(SimConfig.for_robot(robot)),
            "sim_dt_s": 0.001,
            "control_dt_s": 0.002,
        },
        "gains": dataclasses.asdict(controller.gains),
        "qp": dataclasses.asdict(controller.qp),
        "eta_joints_paper": [i + 1 for i, e in enumerate(controller.eta) if e > 0],
    }


def simulate_controller(
    kind: str, config: StudyConfig, progress: Any = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Run one controller on the scenario; returns (metrics, logged arrays)."""
    robot = config.robot_model()
    sim = MarchSimulation(
        robot_controller_config(robot, kind=kind),
        config.march(),
        robot=robot,
        log_coupling=config.log_coupling,
    )
    n_ticks = round(config.duration / sim.dt)
    for k in range(n_ticks):
        if sim.control_step() is None:
            break
        if progress is not None and k % 50 == 49:
            progress.put((kind, 50))
    arrays = sim.log.arrays()
    metrics = run_metrics(
        arrays,
        fell=sim.fell,
        diverged=sim.diverged,
        touchdowns=[t for t, _ in sim.planner.touchdown_times],
        qp_failures=sim.controller.qp.failures,
        torque_saturations=sim.controller.torque_saturations,
    )
    metrics["planned_touchdowns_s"] = [t for t, _ in sim.planner.touchdown_times]
    kept = {k: arrays[k] for k in LOG_KEYS if k in arrays}
    return metrics, kept


def _progress_bar(done: int, total: int, started: float, width: int = 30) -> str:
    frac = done / max(total, 1)
    elapsed = time.perf_counter() - started
    eta = elapsed / frac - elapsed if frac > 0 else float("nan")
    bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
    return f"\r[{bar}] {100 * frac:5.1f}%  {elapsed:6.1f}s elapsed, ~{eta:5.1f}s left"


def run_study(config: StudyConfig, out_dir: Path, show_progress: bool = True) -> dict[str, Any]:
    """Run the comparison and write metrics.json, metrics.md, logs/*.npz and the figures."""
    out_dir.mkdir(parents=True, exist_ok=True)
    ticks_each = round(config.duration / 0.002)
    total = ticks_each * len(config.controllers)
    ctx = mp.get_context("spawn")
    manager = ctx.Manager()
    queue = manager.Queue()
    started = time.perf_counter()
    results: dict[str, tuple[dict[str, Any], dict[str, np.ndarray]]] = {}
    with ProcessPoolExecutor(
        max_workers=min(config.jobs, len(config.controllers)), mp_context=ctx
    ) as pool:
        futures = {
            kind: pool.submit(simulate_controller, kind, config, queue)
            for kind in config.controllers
        }
        done, shown = 0, -1
        # On a terminal the bar redraws in place; in a log it is printed every 10 %.
        step = 1 if sys.stderr.isatty() else 10
        while not all(f.done() for f in futures.values()):
            while not queue.empty():
                done += queue.get()[1]
            percent = 100 * min(done, total) // max(total, 1)
            if show_progress and percent // step != shown:
                shown = percent // step
                end = "" if step == 1 else "\n"
                print(
                    _progress_bar(min(done, total), total, started),
                    end=end,
                    file=sys.stderr,
                    flush=True,
                )
            time.sleep(0.2)
        for kind, future in futures.items():
            results[kind] = future.result()
    if show_progress:
        print(_progress_bar(total, total, started), file=sys.stderr)
    manager.shutdown()

    logs_dir = out_dir / "logs"
    logs_dir.mkdir(exist_ok=True)
    for kind, (_, arrays) in results.items():
        np.savez_compressed(logs_dir / f"{kind}.npz", **arrays)  # type: ignore[arg-type]
    summary = {
        "scenario": scenario_summary(config),
        "controllers": {kind: results[kind][0] for kind in config.controllers},
        "wall_time_s": time.perf_counter() - started,
    }
    (out_dir / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    from etsc_gym.study.report import markdown_report

    (out_dir / "metrics.md").write_text(markdown_report(summary))
    try:
        from etsc_gym.study.plots import write_figures
    except ImportError as exc:  # matplotlib is the "plots" extra
        print(f"figures skipped: {exc} (pip install 'etsc-gym[plots]')", file=sys.stderr)
    else:
        summary["figures"] = [
            str(p) for p in write_figures({k: v[1] for k, v in results.items()}, out_dir)
        ]
    return summary


def controllers_arg(values: Sequence[str]) -> tuple[str, ...]:
    """Validate a --controllers list."""
    bad = [v for v in values if v not in CONTROLLERS]
    if bad:
        raise ValueError(f"unknown controllers {bad}; valid: {list(CONTROLLERS)}")
    return tuple(values)
