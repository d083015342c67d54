"""metrics.md: the study's numbers as a table, and the paper's claims checked against them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from etsc_gym.control.config import PAPER_CONTROLLERS

#: (metric key, column title, format) of the metrics table.
TABLE: tuple[tuple[str, str, str], ...] = (
    ("fell", "fell", "{}"),
    ("duration_s", "simulated [s]", "{:.2f}"),
    ("com_error_rms_m", "CoM error RMS [mm]", "mm"),
    ("com_error_max_m", "CoM error max [mm]", "mm"),
    ("null_error_rms", "null error ‖V̂ ė_N‖ RMS [rad/s]", "{:.4f}"),
    ("null_error_peak_after_landing", "null error ‖V̂ ė_N‖ peak after landing [rad/s]", "{:.4f}"),
    ("null_error_idc_coords_rms", "null error RMS in IDC coordinates [-]", "{:.4f}"),
    ("null_error_idc_coords_peak_after_landing", "... peak after landing [-]", "{:.4f}"),
    ("posture_error_rms_rad", "posture joints error RMS [rad]", "{:.4f}"),
    ("posture_error_max_rad", "posture joints error max [rad]", "{:.4f}"),
    ("foot_slip_max_m", "foot slip max [mm]", "mm"),
    ("delta_C_rms_N", "δ_C RMS [N]", "{:.1f}"),
    ("delta_C_peak_N", "δ_C peak [N]", "{:.0f}"),
    ("delta_G_rms", "δ_G RMS [N, N m]", "{:.3f}"),
    ("torque_rms_Nm", "torque RMS [N m]", "{:.2f}"),
    ("Lambda_N_norm_mean", "mean ‖Λ̃_N‖", "{:.3g}"),
    ("Gamma_N_norm_mean", "mean ‖Γ̃_N‖", "{:.3g}"),
    ("qp_failures", "QP failures", "{}"),
    ("ticks", "ticks", "{}"),
)


def _fmt(value: Any, fmt: str) -> str:
    if value is None:
        return "-"
    if fmt == "mm":
        return f"{1000.0 * value:.2f}"
    return fmt.format(value)


Claim = tuple[str, str, Callable[[dict[str, dict[str, Any]]], tuple[bool | None, str]]]


def _ratio(c: dict[str, dict[str, Any]], key: str, a: str, b: str) -> str:
    return f"{key}: {a} {c[a][key]:.4g}, {b} {c[b][key]:.4g} (ratio {c[a][key] / c[b][key]:.2f})"


def _needs(c: dict[str, dict[str, Any]], *kinds: str) -> bool:
    return all(k in c and not c[k]["fell"] for k in kinds)


def _null_kdc_vs_idc(c: dict[str, dict[str, Any]]) -> tuple[bool | None, str]:
    if not _needs(c, "kdc", "idc"):
        return None, "needs KDC and IDC runs without falls"
    key = "null_error_peak_after_landing"
    return c["idc"][key] < c["kdc"][key], _ratio(c, key, "kdc", "idc")


def _null_osc_vs_idc(c: dict[str, dict[str, Any]]) -> tuple[bool | None, str]:
    if not _needs(c, "osc", "idc"):
        return None, "needs OSC and IDC runs without falls"
    key = "null_error_rms"
    return c["osc"][key] > c["idc"][key], _ratio(c, key, "osc", "idc")


def _com_order(c: dict[str, dict[str, Any]]) -> tuple[bool | None, str]:
    if not _needs(c, *PAPER_CONTROLLERS):
        return None, "needs all three runs without falls"
    key = "com_error_rms_m"
    order = sorted(PAPER_CONTROLLERS, key=lambda k: c[k][key])
    text = ", ".join(f"{k} {1000 * c[k][key]:.3f} mm" for k in order)
    return order[0] == "idc" and order[-1] == "osc", f"{key} ascending: {text}"


def _slip_idc_smallest(c: dict[str, dict[str, Any]]) -> tuple[bool | None, str]:
    if not _needs(c, *PAPER_CONTROLLERS):
        return None, "needs all three runs without falls"
    key = "foot_slip_max_m"
    order = sorted(PAPER_CONTROLLERS, key=lambda k: c[k][key])
    text = ", ".join(f"{k} {1000 * c[k][key]:.3f} mm" for k in order)
    return order[0] == "idc", f"{key} ascending: {text}"


CLAIMS: tuple[Claim, ...] = (
    (
        "Figs. 5-6",
        "The impact residual δ_C disturbs KDC's null-space motion; IDC's null motion is almost "
        "unaffected at landing.",
        _null_kdc_vs_idc,
    ),
    (
        "Fig. 7",
        "OSC's null motion shows neither damping nor convergence, and a larger effect of δ_C "
        "than IDC.",
        _null_osc_vs_idc,
    ),
    (
        "Fig. 8",
        "All controllers track the CoM well; the error is smallest for IDC and largest for OSC.",
        _com_order,
    ),
    ("Fig. 9", "The smallest foot slip appears with IDC.", _slip_idc_smallest),
)


def markdown_report(summary: dict[str, Any]) -> str:
    """metrics.md for a study summary (the content of metrics.json)."""
    ctrl: dict[str, dict[str, Any]] = summary["controllers"]
    kinds = list(ctrl)
    lines = ["# Comparison study: KDC, IDC, OSC marching in place", ""]
    sc = summary["scenario"]
    march = sc["march"]
    lines += [
        f"Scenario: {sc['duration_s']:.1f} s of marching in place (T_D = {march['T_D']} s, "
        f"T_S = {march['T_S']} s), touchdown at {march['touchdown_velocity']} m/s, MuJoCo 1 kHz, "
        "control 500 Hz. The null-space error is compared in joint space, V̂ ė_N, common to all "
        "controllers (its norm equals that of each controller's own ė_N); the IDC-coordinate "
        "rows evaluate every run with IDC's J_N, and the posture rows are the angle errors of "
        "the robot's posture joints (the paper's: joints 13, 14, 16, 20). "
        f"Robot: {sc.get('robot', 'humanoid')}. See docs/results.md.",
        "",
        "| metric | " + " | ".join(k.upper() for k in kinds) + " |",
        "|---|" + "---|" * len(kinds),
    ]
    for key, title, fmt in TABLE:
        if not any(key in ctrl[k] for k in kinds):
            continue
        lines.append(
            f"| {title} | " + " | ".join(_fmt(ctrl[k].get(key), fmt) for k in kinds) + " |"
        )
    lines += [
        "",
        "## The paper's claims against our numbers",
        "",
        "| paper | claim | ours | holds |",
        "|---|---|---|---|",
    ]
    for where, claim, check in CLAIMS:
        holds, evidence = check(ctrl)
        verdict = {True: "yes", False: "**no**", None: "n/a"}[holds]
        lines.append(f"| {where} | {claim} | {evidence} | {verdict} |")
    lines.append("")
    return "\n".join(lines)


def claim_verdicts(summary: dict[str, Any]) -> list[tuple[str, bool | None]]:
    """(figure, holds) for each of the paper's claims."""
    return [(where, check(summary["controllers"])[0]) for where, _, check in CLAIMS]
