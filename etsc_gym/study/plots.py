"""Figures of the study, analogous to the paper's Figs. 4-9 (needs the ``plots`` extra)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

COLORS = {"kdc": "tab:orange", "idc": "tab:green", "osc": "tab:purple", "osc_full": "tab:gray"}
NAMES = {"kdc": "KDC", "idc": "IDC", "osc": "OSC", "osc_full": "OSC (full ξ)"}


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig4_plan(arrays: dict[str, np.ndarray], path: Path) -> Path:
    """Fig. 4: lateral ZMP and CoM plan, and the feet's z references."""
    t = arrays["t"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    ax1.plot(t, arrays["zmp_ref"][:, 1], label="ZMP y (plan)", color="tab:blue")
    ax1.plot(t, arrays["com_ref"][:, 1], label="CoM y (plan, LIPM (30))", color="tab:red")
    ax1.plot(t, arrays["com"][:, 1], "--", label="CoM y (measured)", color="k", lw=0.8)
    ax1.set_ylabel("y [m]")
    ax1.legend(loc="upper right", fontsize=8)
    ax1.set_title("Fig. 4 analogue: ZMP/CoM in the frontal plane and foot lift")
    ax2.plot(t, arrays["foot_ref"][:, 0, 2], label="z_Lf,d", color="tab:blue")
    ax2.plot(t, arrays["foot_ref"][:, 1, 2], label="z_Rf,d", color="tab:red")
    ax2.set_ylabel("foot z [m]")
    ax2.set_xlabel("t [s]")
    ax2.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def fig_null(kind: str, arrays: dict[str, np.ndarray], path: Path, number: int) -> Path:
    """Figs. 5-7: desired and actual null-space motion ẋ_N,d, ẋ_N of one controller."""
    t = arrays["t"]
    fig, axes = plt.subplots(4, 1, figsize=(8, 7), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, arrays["xdot_N_d"][:, i], color="tab:blue", label="desired ẋ_N,d")
        ax.plot(t, arrays["xdot_N"][:, i], color="tab:red", lw=0.8, label="actual ẋ_N")
        ax.set_ylabel(f"ẋ_N,{i + 1} [-]")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"Fig. {number} analogue: null-space motion, {NAMES[kind]}")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def fig_null_common(runs: dict[str, dict[str, np.ndarray]], path: Path) -> Path:
    """Joint-space null velocity error ‖V̂ ė_N‖ and posture-joint errors, for all controllers."""
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for kind, a in runs.items():
        ax.plot(
            a["t"],
            np.linalg.norm(a["null_velocity_error_joint"], axis=1),
            color=COLORS[kind],
            lw=0.8,
            label=NAMES[kind],
        )
        ax2.plot(a["t"], np.linalg.norm(a["posture_error"], axis=1), color=COLORS[kind], lw=0.8)
    ax.set_ylabel("‖V̂ ė_N‖ [rad/s]")
    ax.set_title("Null-space error in joint space (common to all controllers)")
    ax.legend(fontsize=8)
    ax2.set_ylabel("‖q_d - q‖, joints 13,14,16,20 [rad]")
    ax2.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig8_com_error(runs: dict[str, dict[str, np.ndarray]], path: Path) -> Path:
    """Fig. 8: CoM position error of each controller."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for kind, a in runs.items():
        for i, ax in enumerate(axes):
            ax.plot(
                a["t"], 1000 * a["com_error"][:, i], color=COLORS[kind], lw=0.8, label=NAMES[kind]
            )
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"e_G,{'xyz'[i]} [mm]")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title("Fig. 8 analogue: CoM position error")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def fig9_right_foot(runs: dict[str, dict[str, np.ndarray]], path: Path) -> Path:
    """Fig. 9: right-foot motion (x, y drift from the reference: slip; z: lift) per controller."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for kind, a in runs.items():
        p, r = a["foot_pos"][:, 1], a["foot_ref"][:, 1]
        axes[0].plot(
            a["t"], 1000 * (p[:, 0] - r[0, 0]), color=COLORS[kind], lw=0.8, label=NAMES[kind]
        )
        axes[1].plot(a["t"], 1000 * (p[:, 1] - r[0, 1]), color=COLORS[kind], lw=0.8)
        axes[2].plot(a["t"], 1000 * p[:, 2], color=COLORS[kind], lw=0.8)
    first = next(iter(runs.values()))
    axes[2].plot(first["t"], 1000 * first["foot_ref"][:, 1, 2], "k--", lw=0.7, label="reference")
    axes[0].set_ylabel("Δx [mm]")
    axes[1].set_ylabel("Δy [mm]")
    axes[2].set_ylabel("z [mm]")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[2].legend(fontsize=8, loc="upper right")
    axes[0].set_title("Fig. 9 analogue: right-foot motion (x, y from the initial position)")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def write_figures(runs: dict[str, dict[str, np.ndarray]], out_dir: Path) -> list[Path]:
    """All figures of the study into out_dir; returns their paths."""
    paths = [fig4_plan(next(iter(runs.values())), out_dir / "fig4_zmp_com_plan.png")]
    for number, kind in ((5, "kdc"), (6, "idc"), (7, "osc"), (7, "osc_full")):
        if kind in runs:
            paths.append(
                fig_null(kind, runs[kind], out_dir / f"fig{number}_null_{kind}.png", number)
            )
    paths.append(fig_null_common(runs, out_dir / "null_error_common.png"))
    paths.append(fig8_com_error(runs, out_dir / "fig8_com_error.png"))
    paths.append(fig9_right_foot(runs, out_dir / "fig9_right_foot.png"))
    return paths
