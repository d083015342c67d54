"""The bench's control sections: each controller's tick, the native backend, the QP backends."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from etsc_gym.control.config import CONTROLLERS

if TYPE_CHECKING:  # the heavy modules are imported by the functions that use them
    import numpy as np

    from etsc_gym.control.controller import ControlOutput, WholeBodyController
    from etsc_gym.control.reference import Reference

from etsc_gym.bench.timing import timed_mujoco

#: What a controller's ``compute`` was called with: (q, v, reference, feet, residual).
ComputeArgs = tuple[Any, Any, Any, tuple[int, ...], Any]

#: Per-tick parts reported for each controller (the controller's stages, then MuJoCo).
TICK_PARTS: tuple[str, ...] = ("pinocchio", "extended", "qp", "torque", "mujoco")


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
    from etsc_gym.control.march_config import MarchConfig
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
    stepping.mujoco = timed_mujoco(real_mujoco, step_ns)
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
    from etsc_gym.control.march_config import MarchConfig
    from etsc_gym.control.native import NativeController, native_available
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
    from etsc_gym.control.march_config import MarchConfig
    from etsc_gym.control.native import NativeController, native_available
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
    from etsc_gym.control.march_config import MarchConfig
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
