"""``etsc-gym bench``: how fast the controllers, the simulation and the environment run.

One run measures, on the study's nominal marching scenario (10 s, -0.5 m/s impacts):

- per controller (KDC, IDC, OSC): the control tick [µs], median and p90, split into pinocchio's
  terms (:func:`~etsc_gym.dynamics.state.compute_state`), the extended-space maps
  (:func:`~etsc_gym.dynamics.extended.extended_space`), the contact QP (15) and the rest of the
  controller ("torque": errors, references, torque law, output), from the controller's
  :class:`~etsc_gym.control.controller.TickTimer`; the MuJoCo stepping of the tick (its
  ``control_decimation`` calls of ``mj_step``); the whole simulation loop per tick and its
  real-time factor (:class:`~etsc_gym.sim.simulation.MarchSimulation`, ``log=False``);
- the contact QP backends in lockstep: daqp (the default) and OSQP (the cross-check) on the
  same QP data of the march, their largest difference in λ̃ and δ_G and their median solve
  times;
- ``ETSCMarch-v0`` (residual mode, default rate, zero action): env steps/s of one env (in a
  fresh process, which then reports its resident memory after 1000 steps) and of two envs in
  stable-baselines3's ``SubprocVecEnv``;
- references: raw ``mj_step`` of the same MJCF, and Gymnasium's ``Humanoid-v5`` (random
  actions);
- ``import etsc_gym`` in a fresh interpreter (min and median of a few) and whether it pulled in
  torch.

Timings use ``time.perf_counter_ns``; tick figures are medians and 90th percentiles over every
tick of the march (5000 per controller; ``--quick``: a short version for tests). The machine is
named in the output. Nothing here changes what the controllers compute.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from etsc_gym.control.config import CONTROLLERS

if TYPE_CHECKING:  # the heavy modules are imported by the functions that use them
    import numpy as np

    from etsc_gym.control.controller import ControlOutput, WholeBodyController
    from etsc_gym.control.reference import Reference

#: What a controller's ``compute`` was called with: (q, v, reference, feet, residual).
ComputeArgs = tuple[Any, Any, Any, tuple[int, ...], Any]

#: Per-tick parts reported for each controller (the controller's stages, then MuJoCo).
TICK_PARTS: tuple[str, ...] = ("pinocchio", "extended", "qp", "torque", "mujoco")

#: Targets of the issue on a 2-core machine: (key, comparison, value, unit, label).
TARGETS: tuple[tuple[str, str, float, str, str], ...] = (
    ("idc_tick_median_us", "<=", 150.0, "µs", "IDC tick median (QP incl., MuJoCo excl.)"),
    ("sim_rtf_idc", ">=", 10.0, "x", "simulation loop with IDC, real-time factor"),
    ("env_sps_ratio", ">=", 1.7, "x", "2 envs in SubprocVecEnv / 1 env, steps/s"),
    ("import_time_s", "<", 1.0, "s", "import etsc_gym (median, fresh process)"),
    ("import_pulls_torch", "==", 0.0, "", "import etsc_gym imports torch"),
    ("env_rss_mb", "<", 300.0, "MB", "one env process, RSS after 1000 steps"),
    ("native_idc_tick_median_us", "<=", 75.0, "µs", "IDC tick median, native backend"),
    ("sim_rtf_native_run_idc", ">=", 15.0, "x", "sim loop, native IDC, run_ticks, real-time"),
    ("env_sps_1_native", ">=", 1000.0, "steps/s", "ETSCMarch-v0 native, 1 env"),
    ("env_vs_humanoid_native", ">=", 0.2, "x", "ETSCMarch-v0 native / Humanoid-v5, steps/s"),
    ("env_sps_ratio_native", ">=", 1.7, "x", "native: 2 envs in SubprocVecEnv / 1 env"),
    ("import_time_s", "<", 0.5, "s", "import etsc_gym (median), issue 9"),
)


def machine_info() -> dict[str, Any]:
    """Platform, CPU model (from /proc/cpuinfo where available), core count, versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import mujoco
    import numpy
    import pinocchio

    return {
        "machine_platform": platform.platform(),
        "machine_cpu": cpu,
        "machine_cores": os.cpu_count() or 0,
        "machine_python": platform.python_version(),
        "version_numpy": numpy.__version__,
        "version_pinocchio": pinocchio.__version__,
        "version_mujoco": mujoco.__version__,
    }


# ------------------------------------------------------------------------------ control tick
def _timed_mujoco(module: Any, sink: list[int]) -> Any:
    """A copy of the ``mujoco`` module whose ``mj_step`` adds its duration to sink[0] [ns]."""
    import types

    shim = types.ModuleType(module.__name__)
    shim.__dict__.update(module.__dict__)
    mj_step = module.mj_step
    clock = time.perf_counter_ns

    def timed_step(model: Any, data: Any) -> None:
        t0 = clock()
        mj_step(model, data)
        sink[0] += clock() - t0

    shim.mj_step = timed_step  # type: ignore[attr-defined]
    return shim


#: The nominal march of the study (paper Sec. 4.1): 10 s, swing feet land at -0.5 m/s.
MARCH_DURATION = 10.0


def bench_controller(kind: str, duration: float = MARCH_DURATION) -> dict[str, float]:
    """Tick breakdown and real-time factor of one controller on the nominal march [µs, x].

    Args:
        kind: "kdc", "idc" or "osc".
        duration: simulated time to run [s]; the plan is always the 10 s nominal march.
    """
    import numpy as np

    from etsc_gym.control.config import ControllerConfig
    from etsc_gym.control.controller import TickTimer
    from etsc_gym.control.planner import MarchConfig
    from etsc_gym.sim import simulation, stepping

    sim = simulation.MarchSimulation(
        ControllerConfig(kind=kind),
        MarchConfig(duration=MARCH_DURATION, touchdown_velocity=-0.5),
        log=False,
        backend="python",  # the stages of the Python tick; the native one is bench_native's
    )
    timer = TickTimer()
    sim.controller.timer = timer
    real_mujoco = stepping.mujoco
    step_ns = [0]
    mujoco_ns: list[float] = []
    loop_ns: list[float] = []
    n_ticks = round(duration / sim.dt)
    clock = time.perf_counter_ns
    stepping.mujoco = _timed_mujoco(real_mujoco, step_ns)
    try:
        wall0 = clock()
        for _ in range(n_ticks):
            step_ns[0] = 0
            t0 = clock()
            out = sim.control_step()
            loop_ns.append(clock() - t0)
            if out is None:
                break
            mujoco_ns.append(step_ns[0])
        wall = (clock() - wall0) * 1e-9
    finally:
        stepping.mujoco = real_mujoco
    samples: dict[str, list[float]] = {k: [float(x) for x in v] for k, v in timer.samples.items()}
    samples["mujoco"] = mujoco_ns
    result: dict[str, float] = {}
    for part in (*TICK_PARTS, "total"):
        name = "tick" if part == "total" else part
        values = samples[part]
        result[f"{kind}_{name}_median_us"] = statistics.median(values) / 1e3
        result[f"{kind}_{name}_p90_us"] = float(np.percentile(values, 90.0)) / 1e3
    result[f"{kind}_loop_median_us"] = statistics.median(loop_ns) / 1e3
    # The rest of the loop: sensing (pin_state, measure_contacts), the planner, the checks.
    other = [
        loop - tick - step
        for loop, tick, step in zip(loop_ns, samples["total"], mujoco_ns, strict=False)
    ]
    result[f"{kind}_sim_other_median_us"] = statistics.median(other) / 1e3
    result[f"{kind}_ticks"] = float(len(timer))
    result[f"{kind}_fell"] = float(sim.fell)
    result[f"sim_rtf_{kind}"] = sim.time / wall if wall > 0 else float("nan")
    return result


def _alongside(
    controller: WholeBodyController,
    hook: Callable[[ComputeArgs, ControlOutput, int], None],
) -> None:
    """Make ``controller.compute`` also call hook(its arguments, its output, its time [ns])."""
    compute = controller.compute

    def wrapped(
        q: np.ndarray,
        v: np.ndarray,
        ref: Reference,
        feet: tuple[int, ...],
        xdd_residual: np.ndarray | None = None,
    ) -> ControlOutput:
        t0 = time.perf_counter_ns()
        out = compute(q, v, ref, feet, xdd_residual)
        hook((q, v, ref, feet, xdd_residual), out, time.perf_counter_ns() - t0)
        return out

    controller.compute = wrapped  # type: ignore[method-assign,assignment]


def bench_native(duration: float = MARCH_DURATION) -> dict[str, Any]:
    """The native backend (etsc_gym._native) beside the Python one, in the same run.

    Per controller: the native tick's median and p90 [µs] and the real-time factor of the
    simulation loop with the native controller on the nominal march. For IDC also both ticks
    interleaved on the same states (Python then native at every tick of one march), whose
    ratio is the figure that survives a noisy machine. ``backend_native`` says whether the
    module was available (if not, ``backend_native_error`` why, and no native figures).
    """
    import numpy as np

    from etsc_gym.control.config import ControllerConfig
    from etsc_gym.control.controller import TickTimer, WholeBodyController
    from etsc_gym.control.native import NativeController, native_available
    from etsc_gym.control.planner import MarchConfig
    from etsc_gym.sim.simulation import MarchSimulation

    ok, why = native_available()
    result: dict[str, Any] = {"backends": "python,native" if ok else "python", "backend_native": ok}
    if not ok:
        result["backend_native_error"] = why
        return result
    march = MarchConfig(duration=MARCH_DURATION, touchdown_velocity=-0.5)
    clock = time.perf_counter_ns
    for kind in CONTROLLERS:
        sim = MarchSimulation(ControllerConfig(kind=kind), march, log=False, backend="native")
        timer = TickTimer()
        sim.controller.timer = timer
        loop_ns: list[float] = []
        wall0 = clock()
        for _ in range(round(duration / sim.dt)):
            t0 = clock()
            out = sim.control_step()
            loop_ns.append(clock() - t0)
            if out is None:
                break
        wall = (clock() - wall0) * 1e-9
        ticks = [float(x) for x in timer.samples["total"]]
        result[f"native_{kind}_tick_median_us"] = statistics.median(ticks) / 1e3
        result[f"native_{kind}_tick_p90_us"] = float(np.percentile(ticks, 90.0)) / 1e3
        result[f"native_{kind}_loop_median_us"] = statistics.median(loop_ns) / 1e3
        result[f"native_{kind}_fell"] = float(sim.fell)
        result[f"sim_rtf_native_{kind}"] = sim.time / wall if wall > 0 else float("nan")
        # The same march in runs of 10 ticks per call (the env step's path, run_ticks).
        sim = MarchSimulation(ControllerConfig(kind=kind), march, log=False, backend="native")
        n_ticks = round(duration / sim.dt)
        wall0 = clock()
        done = 0
        while done < n_ticks and not sim.done:
            done += sim.run_ticks(min(10, n_ticks - done)).ticks
        wall = (clock() - wall0) * 1e-9
        result[f"sim_rtf_native_run_{kind}"] = sim.time / wall if wall > 0 else float("nan")
    # IDC, both backends on the same states: Python drives the march, native alongside.
    sim = MarchSimulation(ControllerConfig(kind="idc"), march, log=False, backend="python")
    py = sim.controller
    assert isinstance(py, WholeBodyController)
    nat = NativeController(sim.robot, py.config)
    t_py: list[float] = []
    t_nat: list[float] = []

    def native_too(args: ComputeArgs, _out: ControlOutput, python_ns: int) -> None:
        t0 = clock()
        nat.compute(*args)
        t_nat.append(clock() - t0)
        t_py.append(python_ns)

    _alongside(py, native_too)
    sim.run(duration)
    result["idc_interleaved_python_tick_median_us"] = statistics.median(t_py) / 1e3
    result["idc_interleaved_native_tick_median_us"] = statistics.median(t_nat) / 1e3
    result["idc_native_speedup"] = statistics.median(t_py) / statistics.median(t_nat)
    return result


def bench_native_qp(duration: float = MARCH_DURATION) -> dict[str, Any]:
    """The native QP's two solvers side by side on the QP data of the IDC march.

    The march is driven by the Python IDC (daqp); two native IDC controllers run alongside on
    the same states, one with the exact active set warm started from the previous working set
    ("active_set", the default), one solving every tick with proxsuite's dense ProxQP (warm
    started) polished on its working set ("proxqp"). Reported per solver: the median QP time
    measured inside C++ [µs] (building P and q included) and the largest |Δλ̃| against daqp [N].
    """
    import numpy as np

    from etsc_gym.control.config import ControllerConfig
    from etsc_gym.control.controller import WholeBodyController
    from etsc_gym.control.native import NativeController, native_available
    from etsc_gym.control.planner import MarchConfig
    from etsc_gym.sim.simulation import MarchSimulation

    if not native_available()[0]:
        return {}
    march = MarchConfig(duration=MARCH_DURATION, touchdown_velocity=-0.5)
    sim = MarchSimulation(ControllerConfig(kind="idc"), march, log=False, backend="python")
    py = sim.controller
    assert isinstance(py, WholeBodyController)
    solvers = {
        name: NativeController(sim.robot, py.config, qp_solver=name)
        for name in ("active_set", "proxqp")
    }
    times: dict[str, list[float]] = {name: [] for name in solvers}
    d_lam = dict.fromkeys(solvers, 0.0)

    def lockstep(args: ComputeArgs, out: ControlOutput, _python_ns: int) -> None:
        for name, nat in solvers.items():
            o = nat.compute(*args)
            if args[3]:  # a QP was solved (some foot in contact)
                times[name].append(float(nat._core.qp_last_solve_ns))
                d_lam[name] = max(
                    d_lam[name], float(np.abs(o.lambda_tilde - out.lambda_tilde).max())
                )

    _alongside(py, lockstep)
    sim.run(duration)
    result: dict[str, Any] = {}
    for name in solvers:
        result[f"native_qp_{name}_median_us"] = statistics.median(times[name]) / 1e3
        result[f"native_qp_{name}_max_dlambda_N"] = d_lam[name]
    return result


def bench_qp_backends(duration: float = MARCH_DURATION) -> dict[str, float]:
    """daqp and OSQP in lockstep on the QP data of the march of each controller.

    The march is driven by the default backend, daqp; at every tick OSQP, warm started along
    the same sequence, solves the same (b, Q_c, offsets, feet). Reported: the largest |Δλ̃|
    [N], the largest |Δδ_G| [N, N m] and each backend's median solve time [µs].
    """
    import numpy as np

    from etsc_gym.control.config import ControllerConfig
    from etsc_gym.control.controller import WholeBodyController
    from etsc_gym.control.planner import MarchConfig
    from etsc_gym.control.qp import ContactQP, ContactQPConfig, ContactQPResult
    from etsc_gym.sim.simulation import MarchSimulation

    d_lam = d_delta = 0.0
    t_osqp: list[float] = []
    t_daqp: list[float] = []
    failures = 0
    for kind in CONTROLLERS:
        sim = MarchSimulation(
            ControllerConfig(kind=kind, qp=ContactQPConfig(backend="daqp")),
            MarchConfig(duration=MARCH_DURATION, touchdown_velocity=-0.5),
            log=False,
            backend="python",
        )
        assert isinstance(sim.controller, WholeBodyController)
        daqp_qp = sim.controller.qp
        osqp_qp = ContactQP(ContactQPConfig(backend="osqp"))
        solve_daqp = daqp_qp.solve_stacked

        def lockstep(
            b: Any,
            Q_c: Any,
            p: Any,
            feet: tuple[int, ...],
            solve_daqp: Callable[..., ContactQPResult] = solve_daqp,
            osqp_qp: ContactQP = osqp_qp,
        ) -> ContactQPResult:
            nonlocal d_lam, d_delta, failures
            t0 = time.perf_counter_ns()
            r_d = solve_daqp(b, Q_c, p, feet)
            t1 = time.perf_counter_ns()
            r_o = osqp_qp.solve_stacked(b, Q_c, p, feet)
            t2 = time.perf_counter_ns()
            t_daqp.append(t1 - t0)
            t_osqp.append(t2 - t1)
            failures += int(not r_o.solved) + int(not r_d.solved)
            d_lam = max(d_lam, float(np.abs(r_o.lambda_tilde - r_d.lambda_tilde).max()))
            d_delta = max(d_delta, float(np.abs(r_o.delta_G - r_d.delta_G).max()))
            return r_d

        daqp_qp.solve_stacked = lockstep  # type: ignore[method-assign]
        sim.run(duration)
    return {
        "qp_lockstep_solves": float(len(t_osqp)),
        "qp_lockstep_failures": float(failures),
        "qp_daqp_vs_osqp_max_dlambda_N": d_lam,
        "qp_daqp_vs_osqp_max_ddelta_G": d_delta,
        "qp_osqp_median_us": statistics.median(t_osqp) / 1e3 if t_osqp else float("nan"),
        "qp_daqp_median_us": statistics.median(t_daqp) / 1e3 if t_daqp else float("nan"),
    }


# ------------------------------------------------------------------------------ environments
def make_march_env(backend: str | None = None) -> Any:
    """``gymnasium.make("ETSCMarch-v0", backend=...)``, registering the envs first.

    Picklable for worker processes (with ``functools.partial`` for the backend).
    """
    import gymnasium

    from etsc_gym.envs.registration import register_envs

    register_envs()
    return gymnasium.make("ETSCMarch-v0", backend=backend)


def _rss_mb() -> tuple[float, float]:
    """(current, peak) resident memory of this process [MB] from /proc/self/status."""
    values = {"VmRSS": float("nan"), "VmHWM": float("nan")}
    try:
        with open("/proc/self/status", encoding="utf-8") as f:
            for line in f:
                key = line.split(":", 1)[0]
                if key in values:
                    values[key] = float(line.split()[1]) / 1024.0
    except OSError:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        values = {"VmRSS": peak, "VmHWM": peak}
    return values["VmRSS"], values["VmHWM"]


def env_probe(n_steps: int, n_timed: int, backend: str = "python") -> dict[str, float]:
    """In this process: one env's steps/s over `n_timed` steps, RSS after `n_steps` steps."""
    import numpy as np

    env = make_march_env(backend)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    step()  # first step outside the timing
    t0 = time.perf_counter_ns()
    for _ in range(n_timed):
        step()
    wall = (time.perf_counter_ns() - t0) * 1e-9
    for _ in range(max(0, n_steps - n_timed - 1)):
        step()
    rss, peak = _rss_mb()
    env.close()
    return {"env_sps_1": n_timed / wall, "env_rss_mb": rss, "env_rss_peak_mb": peak}


def _run_python(code: str, timeout: float = 600.0) -> dict[str, Any]:
    """Run `code` in a fresh interpreter; it prints one JSON object as its last line."""
    return _run_python_together(code, 1, timeout)[0]


def _run_python_together(code: str, n: int, timeout: float = 600.0) -> list[dict[str, Any]]:
    """Run `code` in `n` fresh interpreters at the same time; their JSON results."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(n)
    ]
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=timeout)
        if proc.returncode != 0:
            raise RuntimeError(err.strip().splitlines()[-1] if err else "failed")
        results.append(dict(json.loads(out.strip().splitlines()[-1])))
    return results


def bench_env(
    n_steps: int, n_timed: int, n_vec_steps: int, backend: str = "python"
) -> dict[str, Any]:
    """Env steps/s: 1 env, 2 in SubprocVecEnv, 2 env processes at once; ratios; RSS.

    Keys end in ``_native`` for the native backend (none for Python). The two independent
    processes (``env_sps_2proc``) show what the cores give without SubprocVecEnv's per-step
    round trip between processes.
    """
    import functools

    tag = "" if backend == "python" else f"_{backend}"
    keys = ("env_sps_1", "env_sps_subproc_2", "env_sps_ratio", "env_rss_mb", "env_rss_peak_mb")
    out: dict[str, Any] = {}
    try:
        probe = _run_python(
            "import json; from etsc_gym.bench import env_probe; "
            f"print(json.dumps(env_probe({n_steps}, {n_timed}, {backend!r})))"
        )
    except Exception as exc:  # the env module (or the native one) may not be importable
        return {f"{key}{tag}": f"unavailable: {exc}" for key in keys}
    out.update({f"{key}{tag}": value for key, value in probe.items()})
    try:
        code = (
            "import json; from etsc_gym.bench import env_probe; "
            f"print(json.dumps(env_probe({n_timed + 1}, {n_timed}, {backend!r})))"
        )
        pair = _run_python_together(code, 2)
        out[f"env_sps_2proc{tag}"] = sum(float(p["env_sps_1"]) for p in pair)
        out[f"env_sps_2proc_ratio{tag}"] = out[f"env_sps_2proc{tag}"] / out[f"env_sps_1{tag}"]
    except Exception as exc:
        out[f"env_sps_2proc{tag}"] = out[f"env_sps_2proc_ratio{tag}"] = f"unavailable: {exc}"
    try:
        import numpy as np
        from stable_baselines3.common.vec_env import SubprocVecEnv

        make = functools.partial(make_march_env, backend)
        vec = SubprocVecEnv([make, make])
        try:
            vec.reset()
            shape = tuple(vec.action_space.shape or ())
            actions = np.zeros((2, *shape), dtype=vec.action_space.dtype)
            vec.step(actions)
            t0 = time.perf_counter_ns()
            for _ in range(n_vec_steps):
                vec.step(actions)  # SubprocVecEnv resets finished envs itself
            wall = (time.perf_counter_ns() - t0) * 1e-9
        finally:
            vec.close()
        out[f"env_sps_subproc_2{tag}"] = 2 * n_vec_steps / wall
        out[f"env_sps_ratio{tag}"] = out[f"env_sps_subproc_2{tag}"] / out[f"env_sps_1{tag}"]
    except Exception as exc:
        out[f"env_sps_subproc_2{tag}"] = out[f"env_sps_ratio{tag}"] = f"unavailable: {exc}"
    return out


# ------------------------------------------------------------------------------ references
def bench_mujoco_raw(n_steps: int) -> dict[str, float]:
    """Raw ``mj_step`` of the robot's MJCF [steps/s], zero control, reset to standing each 200."""
    import mujoco
    import numpy as np

    from etsc_gym.dynamics.coordinates import pin_to_mj
    from etsc_gym.model.paths import mjcf_path
    from etsc_gym.model.robot import load_robot

    robot = load_robot()
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    data = mujoco.MjData(model)
    qpos, qvel = pin_to_mj(robot.q_stand, np.zeros(robot.nv))
    total = 0
    for _ in range(max(1, n_steps // 200)):
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        t0 = time.perf_counter_ns()
        for _ in range(200):
            mujoco.mj_step(model, data)
        total += time.perf_counter_ns() - t0
    return {"mujoco_raw_sps": 200 * max(1, n_steps // 200) / (total * 1e-9)}


def bench_humanoid_v5(n_steps: int) -> dict[str, Any]:
    """Gymnasium's ``Humanoid-v5`` with random actions [env steps/s]."""
    try:
        import gymnasium

        env = gymnasium.make("Humanoid-v5")
        env.reset(seed=0)
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(n_steps)]
        t0 = time.perf_counter_ns()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        wall = (time.perf_counter_ns() - t0) * 1e-9
        env.close()
        return {"humanoid_v5_sps": n_steps / wall}
    except Exception as exc:
        return {"humanoid_v5_sps": f"unavailable: {exc}"}


def bench_import(repeats: int) -> dict[str, Any]:
    """``import etsc_gym`` in fresh interpreters: min and median time [s]; was torch imported."""
    code = (
        "import json, sys, time; t = time.perf_counter(); import etsc_gym; "
        "dt = time.perf_counter() - t; "
        "print(json.dumps({'t': dt, 'torch': 'torch' in sys.modules}))"
    )
    times: list[float] = []
    torch = False
    for _ in range(repeats):
        res = _run_python(code, timeout=120.0)
        times.append(float(res["t"]))
        torch = torch or bool(res["torch"])
    return {
        "import_time_s": statistics.median(times),
        "import_time_min_s": min(times),
        "import_pulls_torch": torch,
    }


# ------------------------------------------------------------------------------ the command
def run_bench(quick: bool = False, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Measure everything listed in the module docstring in one run; one flat key per figure.

    Args:
        quick: a short version (a few hundred ticks, tens of env steps) for tests.
        progress: optional callable receiving the name of each stage as it starts.
    """
    say = progress if progress is not None else (lambda _msg: None)
    duration = 0.4 if quick else MARCH_DURATION
    results: dict[str, Any] = {"quick": quick}
    results.update(machine_info())
    for kind in CONTROLLERS:
        say(f"{kind} march")
        results.update(bench_controller(kind, duration))
    say("native backend")
    results.update(bench_native(duration))
    results.update(bench_native_qp(0.2 if quick else 10.0))
    say("QP backends in lockstep")
    results.update(bench_qp_backends(0.2 if quick else 10.0))
    say("ETSCMarch-v0")
    for backend in ("python", "native") if results["backend_native"] else ("python",):
        if quick:
            results.update(bench_env(n_steps=30, n_timed=20, n_vec_steps=10, backend=backend))
        else:
            results.update(bench_env(1000, 600, 600, backend=backend))
    say("references")
    results.update(bench_mujoco_raw(1000 if quick else 20000))
    results.update(bench_humanoid_v5(100 if quick else 3000))
    native_sps = _number(results.get("env_sps_1_native"))
    humanoid_sps = _number(results.get("humanoid_v5_sps"))
    if native_sps is not None and humanoid_sps:
        results["env_vs_humanoid_native"] = native_sps / humanoid_sps
    say("import etsc_gym")
    results.update(bench_import(2 if quick else 5))
    return results


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)):
        return float(value)
    return None


def target_verdicts(results: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(label, value, target, PASS | MISS | n/a) for each target of :data:`TARGETS`."""
    rows = []
    for key, op, target, unit, label in TARGETS:
        value = _number(results.get(key))
        if key == "import_pulls_torch":
            shown = "n/a" if value is None else ("yes" if value else "no")
            goal = "no"
        else:
            digits = ".2f" if unit == "x" else ".3g"
            shown = "n/a" if value is None else f"{value:{digits}} {unit}".strip()
            goal = f"{op} {target:g} {unit}".strip()
        if value is None:
            verdict = "n/a"
        else:
            ok = {
                "<=": value <= target,
                ">=": value >= target,
                "<": value < target,
                "==": value == target,
            }[op]
            verdict = "PASS" if ok else "MISS"
        rows.append((label, shown, goal, verdict))
    return rows


def format_report(results: dict[str, Any]) -> str:
    """The readable table of :func:`run_bench`'s results, targets beside the figures."""
    lines = [
        "etsc-gym bench"
        + ("  (--quick: short runs, figures are rough)" if results["quick"] else ""),
        f"machine: {results['machine_cpu']}, {results['machine_cores']} cores, "
        f"{results['machine_platform']}, Python {results['machine_python']}",
        "",
        "control tick on the nominal march [µs]    "
        + "".join(f"{kind.upper():>17s}" for kind in CONTROLLERS),
        " " * 41 + "   median    p90" * len(CONTROLLERS),
    ]
    labels = {
        "pinocchio": "pinocchio terms (compute_state)",
        "extended": "extended-space maps",
        "qp": "contact QP (15)",
        "torque": "torque and the rest",
        "tick": "controller tick (MuJoCo excluded)",
        "mujoco": "MuJoCo stepping (2 x mj_step)",
    }
    for part in ("pinocchio", "extended", "qp", "torque", "tick", "mujoco"):
        row = f"  {labels[part]:<39s}"
        for kind in CONTROLLERS:
            median, p90 = results[f"{kind}_{part}_median_us"], results[f"{kind}_{part}_p90_us"]
            row += f"  {median:7.1f} {p90:6.1f}"
        lines.append(row)
    for label, key, fmt in (
        ("simulation glue (sensing, planner...)", "{kind}_sim_other_median_us", "7.1f"),
        ("simulation loop per tick", "{kind}_loop_median_us", "7.1f"),
        ("real-time factor", "sim_rtf_{kind}", "6.2f"),
    ):
        row = f"  {label:<39s}"
        for kind in CONTROLLERS:
            value = format(results[key.format(kind=kind)], fmt)
            row += f"  {value}{'x' if key.startswith('sim_rtf') else ''} {'':6s}"
        lines.append(row)
    lines += _native_rows(results)
    lines += [
        "",
        "contact QP backends in lockstep (same QP data, warm started)",
        f"  solves {results['qp_lockstep_solves']:.0f}, failures "
        f"{results['qp_lockstep_failures']:.0f}; max |Δλ̃| "
        f"{results['qp_daqp_vs_osqp_max_dlambda_N']:.2e} N, max |Δδ_G| "
        f"{results['qp_daqp_vs_osqp_max_ddelta_G']:.2e}; median solve: daqp "
        f"{results['qp_daqp_median_us']:.1f} µs, OSQP "
        f"{results['qp_osqp_median_us']:.1f} µs",
        "",
        "environment and references",
    ]

    def fig(key: str, fmt: str, unit: str) -> str:
        value = results.get(key)
        return f"{value:{fmt}} {unit}" if _number(value) is not None else str(value)

    lines += [
        f"  ETSCMarch-v0, 1 env                     python {fig('env_sps_1', '.0f', 'steps/s')}"
        f", native {fig('env_sps_1_native', '.0f', 'steps/s')}",
        f"  ETSCMarch-v0, 2 envs in SubprocVecEnv   python "
        f"{fig('env_sps_subproc_2', '.0f', 'steps/s')}, native "
        f"{fig('env_sps_subproc_2_native', '.0f', 'steps/s')}",
        f"  ETSCMarch-v0, 2 env processes at once   python "
        f"{fig('env_sps_2proc', '.0f', 'steps/s')}, native "
        f"{fig('env_sps_2proc_native', '.0f', 'steps/s')}",
        f"  raw mj_step of the same model           {fig('mujoco_raw_sps', '.0f', 'steps/s')}",
        f"  Humanoid-v5 (random actions)            {fig('humanoid_v5_sps', '.0f', 'steps/s')}",
        f"  import etsc_gym (min / median)          {results['import_time_min_s']:.3f} / "
        f"{results['import_time_s']:.3f} s",
        f"  one env process RSS (peak)              python {fig('env_rss_mb', '.0f', 'MB')} "
        f"({fig('env_rss_peak_mb', '.0f', 'MB')}), native {fig('env_rss_mb_native', '.0f', 'MB')}",
        "",
        "targets" + " " * 44 + "value        target     ",
    ]
    for label, value, goal, verdict in target_verdicts(results):
        lines.append(f"  {label:<48s} {value:>12s} {goal:>10s}   {verdict}")
    return "\n".join(lines)


def _native_rows(results: dict[str, Any]) -> list[str]:
    """The report's rows of the native backend (from :func:`bench_native`)."""
    if not results.get("backend_native"):
        return ["", f"native backend: not available ({results.get('backend_native_error', '')})"]
    lines = [
        "",
        "native backend (etsc_gym._native) [µs]   "
        + "".join(f"{kind.upper():>17s}" for kind in CONTROLLERS),
    ]
    for label, key, unit in (
        ("controller tick, median", "native_{kind}_tick_median_us", ""),
        ("controller tick, p90", "native_{kind}_tick_p90_us", ""),
        ("simulation loop per tick", "native_{kind}_loop_median_us", ""),
        ("real-time factor", "sim_rtf_native_{kind}", "x"),
        ("real-time factor, run_ticks(10)", "sim_rtf_native_run_{kind}", "x"),
    ):
        row = f"  {label:<39s}"
        for kind in CONTROLLERS:
            row += f"  {results[key.format(kind=kind)]:7.2f}{unit or ' '} {'':6s}"
        lines.append(row)
    lines.append(
        f"  IDC, both on the same states: python "
        f"{results['idc_interleaved_python_tick_median_us']:.1f} µs, native "
        f"{results['idc_interleaved_native_tick_median_us']:.1f} µs "
        f"({results['idc_native_speedup']:.2f}x)"
    )
    if "native_qp_active_set_median_us" in results:
        lines.append(
            "  native QP on the IDC march: active set "
            f"{results['native_qp_active_set_median_us']:.1f} µs (max |Δλ̃| vs daqp "
            f"{results['native_qp_active_set_max_dlambda_N']:.1e} N), ProxQP + polish "
            f"{results['native_qp_proxqp_median_us']:.1f} µs "
            f"({results['native_qp_proxqp_max_dlambda_N']:.1e} N)"
        )
    return lines


def _cmd_bench(args: argparse.Namespace) -> int:
    progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr))
    results = run_bench(quick=args.quick, progress=progress)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print(format_report(results))
    return 0


def add_bench_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``bench [--json] [--quick]`` on an ``argparse`` sub-parser collection."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "bench",
        help="measure controller tick, simulation and env speed against the targets",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("--json", action="store_true", help="print one flat JSON object")
    parser.add_argument("--quick", action="store_true", help="short runs (for tests)")
    parser.set_defaults(func=_cmd_bench)
    return parser
