"""Metrics of one simulated run, computed from its tick log.

Null-space metrics in a common space (docs/simulation.md): KDC's and IDC's null coordinates x_N
differ (different J_N, Sec. 2.2). ``null_error_*`` use the joint-space null velocity error
V̂ ė_N [rad/s], a vector of the same joint space with the same basis V̂ for all three controllers
(V̂ depends only on Ĵ_T). Because V̂ is orthonormal its norm equals the norm of each
controller's own ė_N, what the controller tracks and the paper's Figs. 5-7 show. Two further
views: ``null_error_idc_coords_*`` evaluate every controller's motion in IDC's null coordinates
(J_N with W_N = M, also used by OSC; for KDC this includes task motion that KDC's decomposition
counts as task-space, so it is not a tracking error of KDC), and ``posture_error_*`` are the
posture joints' angle errors (paper joints 13, 14, 16, 20), independent of any J_N.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Window after each planned touchdown in which the landing peaks are taken [s].
LANDING_WINDOW = 0.1


def _rms_norm(x: np.ndarray) -> float:
    """RMS over ticks of the Euclidean norm over the last axes."""
    if x.size == 0:
        return float("nan")
    flat = x.reshape(x.shape[0], -1)
    return float(np.sqrt(np.mean(np.sum(flat**2, axis=1))))


def landing_mask(
    t: np.ndarray, touchdowns: list[float], window: float = LANDING_WINDOW
) -> np.ndarray:
    """Ticks within `window` after a planned touchdown."""
    mask = np.zeros(t.shape, dtype=bool)
    for td in touchdowns:
        mask |= (t >= td) & (t < td + window)
    return mask


def foot_slip(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """Per tick and foot, the horizontal distance [m] of a foot in contact from its reference.

    A foot counts as in contact when it is both planned and measured in contact; elsewhere 0.
    """
    drift = np.linalg.norm(arrays["foot_pos"][:, :, :2] - arrays["foot_ref"][:, :, :2], axis=2)
    in_contact = (arrays["planned_contact"] > 0.5) & (arrays["measured_contact"] > 0.5)
    return np.asarray(np.where(in_contact, drift, 0.0))


def run_metrics(
    arrays: dict[str, np.ndarray],
    *,
    fell: bool,
    diverged: bool,
    touchdowns: list[float],
    qp_failures: int,
    torque_saturations: int,
) -> dict[str, Any]:
    """The study's metrics of one run (see the module docstring for the null-space space)."""
    t = arrays["t"]
    n = len(t)
    mask = landing_mask(t, touchdowns)
    null_joint = np.linalg.norm(arrays["null_velocity_error_joint"], axis=1)
    null_idc = np.linalg.norm(arrays["e_N_dot_idc"], axis=1)
    posture = np.linalg.norm(arrays["posture_error"], axis=1)
    com_err = np.linalg.norm(arrays["com_error"], axis=1)
    delta_C_force = arrays["delta_C"][:, :, :3]
    out: dict[str, Any] = {
        "fell": bool(fell),
        "diverged": bool(diverged),
        "duration_s": float(t[-1] + (t[1] - t[0]) if n > 1 else 0.0),
        "ticks": int(n),
        "com_error_rms_m": _rms_norm(arrays["com_error"]),
        "com_error_max_m": float(com_err.max()) if n else float("nan"),
        "null_error_rms": float(np.sqrt(np.mean(null_joint**2))),
        "null_error_peak_after_landing": float(null_joint[mask].max()) if mask.any() else 0.0,
        "null_error_idc_coords_rms": float(np.sqrt(np.mean(null_idc**2))),
        "null_error_idc_coords_peak_after_landing": (
            float(null_idc[mask].max()) if mask.any() else 0.0
        ),
        "posture_error_rms_rad": _rms_norm(arrays["posture_error"]),
        "posture_error_max_rad": float(posture.max()) if n else float("nan"),
        "foot_slip_max_m": float(foot_slip(arrays).max()) if n else 0.0,
        "delta_C_rms_N": _rms_norm(delta_C_force),
        "delta_C_peak_N": float(np.linalg.norm(delta_C_force.reshape(n, -1), axis=1).max()),
        "delta_G_rms": _rms_norm(arrays["delta_G"]),
        "torque_rms_Nm": float(np.sqrt(np.mean(arrays["tau"] ** 2))),
        "qp_failures": int(qp_failures),
        "torque_saturations": int(torque_saturations),
    }
    if "Lambda_N_norm" in arrays:
        out["Lambda_N_norm_mean"] = float(np.mean(arrays["Lambda_N_norm"]))
        out["Gamma_N_norm_mean"] = float(np.mean(arrays["Gamma_N_norm"]))
    return out
