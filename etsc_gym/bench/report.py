"""The bench's readable report: the figures and the current targets beside them."""

from __future__ import annotations

from typing import Any

from etsc_gym.bench.timing import number
from etsc_gym.control.config import CONTROLLERS

#: The current targets on a 2-core machine: (key, comparison, value, unit, label).
TARGETS: tuple[tuple[str, str, float, str, str], ...] = (
    ("native_idc_tick_median_us", "<=", 75.0, "µs", "IDC tick median, native backend"),
    ("sim_rtf_native_run_idc", ">=", 15.0, "x", "sim loop, native IDC, run_ticks, real-time"),
    ("env_sps_1_native", ">=", 1000.0, "steps/s", "ETSCMarch-v0 native, 1 env"),
    ("env_vs_humanoid_native", ">=", 0.3, "x", "ETSCMarch-v0 native / Humanoid-v5, steps/s"),
    ("floor_ratio", "<=", 1.3, "x", "native env step / floor (20 mj_step + 10 ticks)"),
    ("vector_ratio_2", ">=", 1.75, "x", "native: 2 envs on 2 threads (vector env) / 1 env"),
    ("ppo_vs_humanoid", ">=", 0.8, "x", "SB3 PPO training steps/s, march / Humanoid (--ppo)"),
    ("ppo_threads_vs_1", ">=", 1.5, "x", "SB3 PPO steps/s, 2 threaded envs / 1 env (--ppo)"),
    ("vector_serial_fraction", "<=", 0.05, "x", "native: Python share of a 2-env vector step"),
    ("env_rss_mb", "<", 300.0, "MB", "one env process, RSS after 1000 steps"),
    ("import_time_s", "<", 0.25, "s", "import etsc_gym (median, fresh process)"),
    ("import_pulls_torch", "==", 0.0, "", "import etsc_gym imports torch"),
)


def target_verdicts(results: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(label, value, target, PASS | MISS | n/a) for each target of :data:`TARGETS`."""
    rows = []
    for key, op, target, unit, label in TARGETS:
        value = number(results.get(key))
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
        return f"{value:{fmt}} {unit}" if number(value) is not None else str(value)

    lines += [
        f"  ETSCMarch-v0, 1 env                     python {fig('env_sps_1', '.0f', 'steps/s')}"
        f", native {fig('env_sps_1_native', '.0f', 'steps/s')}",
        f"  ETSCMarch-v0, 2 envs in SubprocVecEnv   python "
        f"{fig('env_sps_subproc_2', '.0f', 'steps/s')}, native "
        f"{fig('env_sps_subproc_2_native', '.0f', 'steps/s')}",
        f"  ETSCMarch-v0, 2 env processes at once   python "
        f"{fig('env_sps_2proc', '.0f', 'steps/s')}, native "
        f"{fig('env_sps_2proc_native', '.0f', 'steps/s')}",
        f"  native env step / its floor, CPU        {fig('floor_env_step_us', '.0f', 'µs')} / "
        f"{fig('floor_us', '.0f', 'µs')} (10 ticks {fig('floor_tick_us', '.0f', 'µs')}, "
        f"20 mj_step {fig('floor_mujoco_us', '.0f', 'µs')})",
        f"  raw mj_step of the same model           {fig('mujoco_raw_sps', '.0f', 'steps/s')}",
        f"  Humanoid-v5 (random actions)            {fig('humanoid_v5_sps', '.0f', 'steps/s')}",
        *_ppo_rows(results, fig),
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


def _ppo_rows(results: dict[str, Any], fig: Any) -> list[str]:
    """The report's rows of SB3 PPO training (``bench --ppo``; none without it)."""
    if "ppo_steps" not in results:
        return []
    lines = [f"  SB3 PPO training, {results['ppo_steps']} env steps, 1 env (wall / CPU steps/s)"]
    for tag, label in (
        ("march_native", "ETSCMarch-v0 native"),
        ("humanoid_v5", "Humanoid-v5"),
        ("march_threads_2", "ETSCMarch-v0 native, 2 envs, 2 threads"),
    ):
        if f"ppo_sps_wall_{tag}" in results:
            lines.append(
                f"    {label:<36s}  {fig(f'ppo_sps_wall_{tag}', '.0f', '')}/ "
                f"{fig(f'ppo_sps_cpu_{tag}', '.0f', '')}"
            )
    return lines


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
