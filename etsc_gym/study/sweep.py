"""Robustness sweep: controller x touchdown speed x push magnitude x seed, one simulation each.

Each record is one :class:`~etsc_gym.sim.simulation.MarchSimulation` run (the simulation loop,
not the environment) of one *cell-seed*: a controller, a swing-foot touchdown speed, a push
magnitude and a seed. The seed draws the episode from
:class:`~etsc_gym.sim.randomization.Randomization` exactly as ``ETSCMarchPush-v0`` draws it:
horizontal pushes on the chest (push i has a magnitude ``push_N`` x U(0.5, 1), a uniform
direction, 0.1 s long, starting every U(1, 2) s), and optionally the mass error and the floor
friction. ``push_N`` is therefore the largest push force of a cell [N].

Seeds: the random generator of a record is ``default_rng(SeedSequence((SWEEP_ENTROPY, seed)))``.
It depends on the seed only, not on the order of execution nor on the worker, so a Ray run and a
serial run give bitwise the same records. It deliberately does not depend on the controller, the
touchdown speed or the push magnitude: seed k is the *same* episode (the same push times and
directions, the same mass and friction draws, the forces scaled by ``push_N``) in every cell, so
controllers are compared on paired episodes and the survival map varies only with the cell's
parameters (common random numbers).

Engines: :func:`run_sweep` runs the grid with Ray tasks (``ray.init()`` local by default, or an
existing cluster with ``address``) or in one process (``serial=True``, Ray is never imported).
Each finished record is written to ``DIR/sweep.json`` at once (atomically), and a re-run with the
same ``DIR`` skips the records already there (resumable; records with an ``error`` are tried
again). A fall or a divergence is a record (``fell``, ``diverged``); an exception inside a
simulation becomes a record with an ``error`` field; neither stops the sweep.

Mechanism measures of a record (besides :func:`~etsc_gym.sim.metrics.run_metrics`' ones):

- ``Lambda_N_norm_max``, ``Gamma_N_norm_max``: the largest ‖Λ̃_N‖_F and ‖Γ̃_N‖_F (10)-(11) over the
  run, evaluated every ``COUPLING_EVERY`` ticks (the full evaluation costs about two control
  ticks; every tick would triple the run time), and at the last tick.
- ``delta_C_peak_N`` (run_metrics), ``delta_G_max``: the largest ‖δ_C‖ (force rows) and ‖δ_G‖.
- QP saturation, fractions of the ticks: ``delta_G_saturation_frac`` (‖δ_G‖ above
  ``DELTA_G_SATURATION``: the constraints keep the contact forces from producing the required
  base wrench), ``friction_saturation_frac`` (a contact foot's planned tangential force at the
  friction pyramid's limit, max(|F_x|, |F_y|) >= ``SATURATION_LEVEL`` μ F_z, only possible
  when every corner of that foot is at the limit), ``cop_saturation_frac`` (a contact foot's
  planned centre of pressure within ``1 - SATURATION_LEVEL`` of the sole's edge: corners have
  lost their unilateral f_z >= 0 margin; the QP does this in every double-support weight
  shift, so ``cop_saturation_single_frac`` counts single-support ticks only, where it means the
  stance foot is about to tip) and ``qp_saturation_frac`` (any of the three).
- ``onset_time_s``: for a run that fell, the start of the fall: the tick after the last one at
  which the pelvis tilt was below ``ONSET_TILT`` and the CoM no lower than ``ONSET_DROP`` under
  its initial height (the failure check itself fires later, at 0.7 rad or 0.55 m, when the
  robot is already tumbling and every measure is dominated by the tumble).
- ``*_onset``: the same maxima and fractions over the ``ONSET_WINDOW`` seconds up to the
  onset: what the controller and the QP were doing when the fall began (None if no fall).
- ``*_after_push``: the same over the ``PUSH_WINDOW`` seconds after each push start (before
  the onset for a run that fell), the like-for-like measure of the runs that survived a push;
  None without pushes.
- ``fall_com_height_m``, ``fall_tilt_rad``: the CoM height and the pelvis tilt when a run
  ended in a fall (the failure check's two criteria; None if it did not fall).
- ``time_since_push_s`` and ``time_since_touchdown_s``: at the onset of a fall, the time since
  the start of the last push and since the last planned touchdown (None if none or no fall).
- The controller's health over every tick (the env's info keys, aggregated as
  ``etsc-gym evaluate`` does; :mod:`etsc_gym.sim.health`): ``torque_saturation_frac`` (ticks
  with a clipped torque / ticks), ``torque_over_limit_max_Nm``, ``task_jacobian_sigma_min``
  (the smallest σ_min(Ĵ_T)), ``qp_iterations_mean`` (per tick), ``qp_kkt_residual_max`` and
  ``qp_failures``.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.control.config import CONTROLLERS  # noqa: F401  (the grid's default kinds)
from etsc_gym.sim.randomization import Randomization
from etsc_gym.study.sweep_grid import (
    COUPLING_EVERY,
    DELTA_G_SATURATION,
    ONSET_DROP,
    ONSET_TILT,
    ONSET_WINDOW,
    PUSH_WINDOW,
    SATURATION_LEVEL,
    RunKey,
    SweepGrid,
    run_rng,
)
from etsc_gym.study.sweep_store import RecordStore


def _num(x: float | np.floating | None) -> float | None:
    """A JSON-safe float: NaN and infinities become None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


# --------------------------------------------------------------------------------------------
# One simulation
# --------------------------------------------------------------------------------------------


def _randomization(grid: SweepGrid, push_N: float) -> Randomization:
    """The episode randomization of a cell: ETSCMarchPush-v0's draws with the grid's settings."""
    return Randomization(
        push_force=push_N,
        push_duration=grid.push_duration,
        push_interval=grid.push_interval,
        mass_randomization=grid.mass_randomization,
        friction_range=grid.friction_range,
    )


def simulate_run(grid: SweepGrid, key: RunKey) -> dict[str, Any]:
    """The record of one cell-seed; never raises (an exception becomes the ``error`` field)."""
    try:
        return _simulate(grid, key)
    except Exception as exc:  # one broken simulation must not lose the sweep
        record = _base_record(key)
        record["error"] = f"{type(exc).__name__}: {exc}"
        record["traceback"] = traceback.format_exc(limit=8)
        return record


def _base_record(key: RunKey) -> dict[str, Any]:
    return {
        "controller": key.controller,
        "touchdown_velocity": key.touchdown_velocity,
        "push_N": key.push_N,
        "seed": key.seed,
    }


def _simulate(grid: SweepGrid, key: RunKey) -> dict[str, Any]:
    from etsc_gym.control.config import ControllerConfig
    from etsc_gym.control.march_config import MarchConfig
    from etsc_gym.dynamics.coupling import coupling
    from etsc_gym.sim.metrics import run_metrics
    from etsc_gym.sim.simulation import MarchSimulation

    march = MarchConfig(duration=grid.duration, touchdown_velocity=key.touchdown_velocity)
    sim = MarchSimulation(ControllerConfig(kind=key.controller), march)
    draw = _randomization(grid, key.push_N).draw(
        run_rng(key.seed), grid.duration, key.touchdown_velocity
    )
    sim.reset(march=march, draw=draw)
    robot = sim.robot
    pin_data = robot.model.createData()
    mu = float(sim.controller.config.qp.mu)
    half = np.abs(robot.contact_points[:, :2]).max(axis=0)  # sole half length, half width [m]

    n_ticks = round(grid.duration / sim.dt)
    coupling_t: list[float] = []
    coupling_L: list[float] = []
    coupling_G: list[float] = []
    friction_sat: list[bool] = []
    cop_sat: list[bool] = []
    single_sat: list[bool] = []
    tilts: list[float] = []
    com_z: list[float] = []
    pelvis = sim.model.body("pelvis").id
    z0 = float(sim.data.subtree_com[1, 2])
    last_out: Any = None
    controller = sim.controller
    controller.torque_over_limit_peak = 0.0
    saturations0 = controller.torque_saturations
    sigma_min, kkt_max, qp_iterations, health_ticks = math.inf, 0.0, 0, 0
    for k in range(n_ticks):
        t = sim.time
        tick = sim.control_step()
        if tick is None:
            break
        out = tick.output
        last_out = out
        # Controller health of every tick (docs/realism.md; etsc_gym.sim.health).
        sigma_min = min(sigma_min, controller.task_jacobian_sigma_min())
        kkt_max = max(kkt_max, controller.qp_kkt_residual())
        qp_iterations += controller.qp_iterations
        health_ticks += 1
        if k % COUPLING_EVERY == 0:
            c = coupling(robot, pin_data, out.state, out.space)
            coupling_t.append(t)
            coupling_L.append(c.Lambda_norm)
            coupling_G.append(c.Gamma_norm)
        f_sat, c_sat = _contact_saturation(out, mu, half)
        friction_sat.append(f_sat)
        cop_sat.append(c_sat)
        single_sat.append(c_sat and len(out.contact_feet) == 1)
        tilts.append(_tilt(sim, pelvis))
        com_z.append(float(sim.data.subtree_com[1, 2]))
    if last_out is not None and (not coupling_t or coupling_t[-1] != sim.log.records["t"][-1]):
        c = coupling(robot, pin_data, last_out.state, last_out.space)
        coupling_t.append(float(sim.log.records["t"][-1]))
        coupling_L.append(c.Lambda_norm)
        coupling_G.append(c.Gamma_norm)

    record = _base_record(key)
    arrays = sim.log.arrays()
    touchdowns = [t for t, _ in sim.planner.touchdown_times]
    record["fell"] = bool(sim.fell)
    record["diverged"] = bool(sim.diverged)
    record["fall_time_s"] = round(sim.time, 9) if sim.fell else None
    if len(arrays.get("t", ())) < 2:
        record["ticks"] = len(arrays.get("t", ()))
        record["error"] = None
        return record
    metrics = run_metrics(
        arrays,
        fell=sim.fell,
        diverged=sim.diverged,
        touchdowns=touchdowns,
        qp_failures=sim.controller.qp.failures,
        torque_saturations=sim.controller.torque_saturations,
    )
    for name in (
        "ticks",
        "duration_s",
        "com_error_rms_m",
        "com_error_max_m",
        "null_error_rms",
        "null_error_peak_after_landing",
        "posture_error_rms_rad",
        "foot_slip_max_m",
        "torque_rms_Nm",
        "delta_C_rms_N",
        "delta_C_peak_N",
        "delta_G_rms",
        "qp_failures",
        "torque_saturations",
    ):
        value = metrics[name]
        record[name] = value if isinstance(value, (bool, int)) else _num(value)
    ticks = max(health_ticks, 1)
    record.update(
        torque_saturation_frac=_num((controller.torque_saturations - saturations0) / ticks),
        torque_over_limit_max_Nm=_num(controller.torque_over_limit_peak),
        task_jacobian_sigma_min=_num(sigma_min) if math.isfinite(sigma_min) else 0.0,
        qp_iterations_mean=_num(qp_iterations / ticks),
        qp_kkt_residual_max=_num(kkt_max),
    )

    t_log = arrays["t"]
    onset = _onset_time(t_log, np.asarray(tilts), np.asarray(com_z), z0) if sim.fell else None
    before_onset = t_log < (math.inf if onset is None else onset)
    final = (t_log >= (onset or 0.0) - ONSET_WINDOW) & (t_log <= (onset or 0.0))
    dG = np.linalg.norm(arrays["delta_G"], axis=1)
    dC = np.linalg.norm(arrays["delta_C"][:, :, :3].reshape(len(t_log), -1), axis=1)
    g_sat = dG > DELTA_G_SATURATION
    fr_sat = np.asarray(friction_sat, dtype=bool)
    cp_sat = np.asarray(cop_sat, dtype=bool)
    any_sat = g_sat | fr_sat | cp_sat
    ct = np.asarray(coupling_t)
    c_final = (ct >= (onset or 0.0) - ONSET_WINDOW) & (ct <= (onset or 0.0))
    L, G = np.asarray(coupling_L), np.asarray(coupling_G)
    record.update(
        delta_G_max=_num(dG.max()),
        delta_G_saturation_frac=_num(g_sat.mean()),
        friction_saturation_frac=_num(fr_sat.mean()),
        cop_saturation_frac=_num(cp_sat.mean()),
        cop_saturation_single_frac=_num(np.mean(single_sat)),
        qp_saturation_frac=_num(any_sat.mean()),
        Lambda_N_norm_max=_num(L.max()),
        Gamma_N_norm_max=_num(G.max()),
    )
    fell = onset is not None
    record.update(
        onset_time_s=None if onset is None else round(onset, 9),
        Lambda_N_norm_max_onset=_num(L[c_final].max()) if fell and c_final.any() else None,
        Gamma_N_norm_max_onset=_num(G[c_final].max()) if fell and c_final.any() else None,
        delta_C_peak_onset_N=_num(dC[final].max()) if fell else None,
        delta_G_max_onset=_num(dG[final].max()) if fell else None,
        qp_saturation_frac_onset=_num(any_sat[final].mean()) if fell else None,
        cop_saturation_single_frac_onset=(
            _num(np.asarray(single_sat)[final].mean()) if fell else None
        ),
    )
    pushes = draw.pushes
    starts = np.asarray(pushes.start_times, dtype=float)
    forces = np.asarray(pushes.forces, dtype=float).reshape(-1, 3)
    end = float(sim.time) if onset is None else onset
    past_push = starts[starts <= end]
    past_td = [td for td in touchdowns if td <= end]
    after = _windows(t_log, past_push, PUSH_WINDOW) & before_onset
    c_after = _windows(ct, past_push, PUSH_WINDOW) & (ct < (math.inf if onset is None else onset))
    record.update(
        Lambda_N_norm_max_after_push=_num(L[c_after].max()) if c_after.any() else None,
        Gamma_N_norm_max_after_push=_num(G[c_after].max()) if c_after.any() else None,
        delta_C_peak_after_push_N=_num(dC[after].max()) if after.any() else None,
        delta_G_max_after_push=_num(dG[after].max()) if after.any() else None,
        qp_saturation_frac_after_push=_num(any_sat[after].mean()) if after.any() else None,
        fall_com_height_m=_num(sim.data.subtree_com[1, 2]) if sim.fell else None,
        fall_tilt_rad=_num(tilts[-1]) if sim.fell and tilts else None,
    )
    record.update(
        n_pushes=int(np.count_nonzero(starts < grid.duration)),
        push_max_drawn_N=_num(np.linalg.norm(forces, axis=1).max()) if len(forces) else 0.0,
        friction=_num(sim.sim_config.floor_friction if draw.friction is None else draw.friction),
        mass_scale_max_error=(
            0.0 if draw.mass_scale is None else _num(np.abs(draw.mass_scale - 1.0).max())
        ),
        time_since_push_s=(
            round(end - float(past_push[-1]), 9) if sim.fell and len(past_push) else None
        ),
        time_since_touchdown_s=(
            round(end - float(past_td[-1]), 9) if sim.fell and past_td else None
        ),
        error=None,
    )
    return record


def _windows(t: np.ndarray, starts: np.ndarray, length: float) -> np.ndarray:
    """Mask of the times t within [s, s + length) of any start s."""
    mask = np.zeros(t.shape, dtype=bool)
    for s in starts:
        mask |= (t >= s) & (t < s + length)
    return mask


def _tilt(sim: Any, pelvis: int) -> float:
    """Angle of the pelvis z axis from the vertical [rad] (nan if not finite)."""
    up_z = float(sim.data.xmat[pelvis, 8])
    return math.acos(max(-1.0, min(1.0, up_z))) if math.isfinite(up_z) else math.nan


def _onset_time(t: np.ndarray, tilt: np.ndarray, com_z: np.ndarray, z0: float) -> float:
    """Start of a fall: the tick after the last upright one (see the module docstring)."""
    upright = (tilt <= ONSET_TILT) & (com_z >= z0 - ONSET_DROP)  # nan compares False
    idx = np.flatnonzero(upright)
    if idx.size == 0:
        return float(t[0])
    i = min(int(idx[-1]) + 1, len(t) - 1)
    return float(t[i])


def _contact_saturation(out: Any, mu: float, half: np.ndarray) -> tuple[bool, bool]:
    """(friction, CoP) saturation of the QP's planned wrenches of the feet in contact."""
    friction = cop = False
    lam = out.lambda_tilde
    for k in out.contact_feet:
        w = lam[6 * k : 6 * k + 6]
        fz = float(w[2])
        if fz <= 1e-6:
            cop = True
            continue
        R = out.state.foot_poses[k].rotation
        f_local = R.T @ w[0:3]
        m_local = R.T @ w[3:6]
        if max(abs(f_local[0]), abs(f_local[1])) >= SATURATION_LEVEL * mu * f_local[2]:
            friction = True
        # Centre of pressure in the sole frame (the corners lie in its z = 0 plane).
        cop_x, cop_y = -m_local[1] / f_local[2], m_local[0] / f_local[2]
        if abs(cop_x) >= SATURATION_LEVEL * half[0] or abs(cop_y) >= SATURATION_LEVEL * half[1]:
            cop = True
    return friction, cop


# --------------------------------------------------------------------------------------------
# Execution
# --------------------------------------------------------------------------------------------


class _Progress:
    """tqdm's bar when tqdm is installed, else a line on stderr every 10 %."""

    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, initial, enabled
        self.started = time.perf_counter()
        self.bar: Any = None
        self._shown = -1
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            return
        self.bar = tqdm(
            total=total,
            initial=initial,
            unit="run",
            desc="sweep",
            dynamic_ncols=True,
            smoothing=0.05,
        )

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        if not self.enabled:
            return
        label = (
            f"{record['controller']} {record['touchdown_velocity']:+.2f} m/s "
            f"{record['push_N']:.0f} N"
        )
        if self.bar is not None:
            self.bar.set_postfix_str(label, refresh=False)
            self.bar.update(1)
            return
        tenth = 10 * self.done // max(self.total, 1)
        if tenth != self._shown:
            self._shown = tenth
            elapsed = time.perf_counter() - self.started
            print(f"sweep: {self.done}/{self.total} runs, {elapsed:.0f} s", file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(
    grid: SweepGrid,
    out: Path | str | None = None,
    *,
    address: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    progress: bool = True,
    report: bool = True,
) -> list[dict[str, Any]]:
    """Run every cell-seed of the grid; returns the grid's records in grid order.

    Args:
        grid: the sweep.
        out: directory of sweep.json (written after each record, resumed from if present);
            None keeps the records in memory only (e.g. in a notebook).
        address: Ray cluster address to join (``ray.init(address=...)``; ``"auto"`` joins a
            ``ray start`` cluster of this machine); None starts a new local Ray instance.
        workers: CPUs of the local Ray instance (default: all of this machine's); ignored
            with ``address`` and ``serial``.
        serial: run in this process, one simulation after another, without Ray.
        progress: show a progress bar (runs done and the ETA) on stderr.
        report: with ``out``, also write sweep.md and the figures when the grid is done.
    """
    if not isinstance(grid, SweepGrid):
        raise TypeError(f"grid must be a SweepGrid, got {type(grid).__name__}")
    if workers is not None and (
        isinstance(workers, bool) or int(workers) != workers or workers < 1
    ):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if serial and address is not None:
        raise ValueError("serial=True runs without Ray; it cannot be combined with address")
    store = RecordStore(grid, None if out is None else Path(out))
    todo = [k for k in grid.runs() if not store.done(k)]
    store.write()
    bar = _Progress(grid.n_runs, grid.n_runs - len(todo), progress)
    try:
        if serial:
            for key in todo:
                record = simulate_run(grid, key)
                store.add(record)
                bar.update(record)
        elif todo:
            _run_ray(grid, todo, store, bar, address, workers)
    finally:
        bar.close()
    if out is not None and report:
        from etsc_gym.study.sweep_report import write_report

        write_report({"grid": grid.to_json(), "records": store.ordered()}, Path(out))
    return [store.records[k.as_tuple()] for k in grid.runs() if store.done(k)]


def _ray_task(grid_json: dict[str, Any], keys: list[tuple[str, float, float, int]]) -> list:
    grid = SweepGrid.from_json(grid_json)
    return [simulate_run(grid, RunKey(*k)) for k in keys]


def _run_ray(
    grid: SweepGrid,
    todo: Sequence[RunKey],
    store: RecordStore,
    bar: _Progress,
    address: str | None,
    workers: int | None,
) -> None:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            f"the sweep runs on Ray: pip install 'etsc-gym[sweep]' (or run it with --serial): {exc}"
        ) from exc
    started_here = not ray.is_initialized()
    if started_here:
        options: dict[str, Any] = {
            "include_dashboard": False,
            "logging_level": logging.ERROR,
            "log_to_driver": False,
            "configure_logging": True,
        }
        if address is not None:
            try:
                ray.init(address=address, **options)
            except Exception as exc:  # Ray raises ConnectionError, RuntimeError, auth errors
                raise ConnectionError(
                    f"cannot join the Ray cluster at {address!r}: {type(exc).__name__}: {exc}"
                ) from exc
        else:
            # "local": always a new embedded instance, even if a `ray start` cluster runs here.
            cpus = workers if workers is not None else os.cpu_count() or 1
            ray.init(address="local", num_cpus=cpus, **options)
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        task = ray.remote(num_cpus=1, max_retries=1)(_ray_task)
        grid_ref = ray.put(grid.to_json())
        queue = list(todo)
        pending: dict[Any, tuple[str, float, float, int]] = {}
        window = max(2 * cpus, 4)

        def submit() -> None:
            while queue and len(pending) < window:
                key = queue.pop(0).as_tuple()
                pending[task.remote(grid_ref, [key])] = key

        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                key = pending.pop(ref)
                try:
                    records = ray.get(ref)
                except Exception as exc:  # a worker crash: a record, never a lost sweep
                    record = _base_record(RunKey(*key))
                    record["error"] = f"{type(exc).__name__}: {exc}"[:2000]
                    records = [record]
                for record in records:
                    store.add(record)
                    bar.update(record)
            submit()
    finally:
        if started_here:
            ray.shutdown()
