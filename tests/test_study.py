"""The comparison study: metrics definitions on synthetic logs, and the command end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from etsc_gym.cli import main
from etsc_gym.sim.metrics import foot_slip, landing_mask, run_metrics
from etsc_gym.study.report import CLAIMS, markdown_report

REQUIRED = (
    "fell",
    "duration_s",
    "com_error_rms_m",
    "com_error_max_m",
    "null_error_rms",
    "null_error_peak_after_landing",
    "foot_slip_max_m",
    "delta_C_rms_N",
    "delta_G_rms",
    "torque_rms_Nm",
    "qp_failures",
    "ticks",
)


def _synthetic(n: int = 100) -> dict[str, np.ndarray]:
    t = np.arange(n) * 0.002
    a = {
        "t": t,
        "com_error": np.zeros((n, 3)),
        "null_velocity_error_joint": np.zeros((n, 22)),
        "e_N_dot_idc": np.zeros((n, 4)),
        "posture_error": np.zeros((n, 4)),
        "foot_pos": np.zeros((n, 2, 3)),
        "foot_ref": np.zeros((n, 2, 3)),
        "planned_contact": np.ones((n, 2)),
        "measured_contact": np.ones((n, 2)),
        "delta_C": np.zeros((n, 2, 6)),
        "delta_G": np.zeros((n, 6)),
        "tau": np.zeros((n, 22)),
    }
    return a


def test_slip_counts_only_feet_in_contact() -> None:
    """Foot slip is the horizontal drift from the reference, counted only while in contact."""
    a = _synthetic()
    a["foot_pos"][:, 0, 0] = 0.003  # left foot 3 mm off in x, in contact
    a["foot_pos"][:, 1, 1] = 0.010  # right foot 10 mm off in y ...
    a["measured_contact"][:, 1] = 0.0  # ... but in the air
    a["foot_pos"][:, 0, 2] = 0.5  # height never counts
    slip = foot_slip(a)
    assert slip[:, 0] == pytest.approx(0.003)
    assert np.all(slip[:, 1] == 0.0)


def test_landing_window_and_peaks() -> None:
    """The landing peak is the largest null error within 0.1 s after a planned touchdown."""
    a = _synthetic()
    a["null_velocity_error_joint"][10, 0] = 5.0  # before the touchdown: not a landing peak
    a["null_velocity_error_joint"][60, 0] = 2.0  # 0.02 s after it
    mask = landing_mask(a["t"], [0.1])
    assert mask.sum() == 50 and not mask[49] and mask[50]
    m = run_metrics(
        a, fell=False, diverged=False, touchdowns=[0.1], qp_failures=0, torque_saturations=0
    )
    assert m["null_error_peak_after_landing"] == pytest.approx(2.0)
    assert m["null_error_rms"] == pytest.approx(np.sqrt((25.0 + 4.0) / 100))
    assert set(REQUIRED) <= set(m)


def test_report_names_every_claim() -> None:
    """metrics.md lists all of the paper's claims with a verdict, and n/a when a run fell."""
    m = run_metrics(
        _synthetic(), fell=True, diverged=False, touchdowns=[], qp_failures=0, torque_saturations=0
    )
    summary = {
        "scenario": {
            "duration_s": 1.0,
            "march": {"T_D": 0.4, "T_S": 0.1, "touchdown_velocity": -0.5},
        },
        "controllers": {"kdc": m, "idc": m, "osc": m},
    }
    text = markdown_report(summary)
    for where, _, _ in CLAIMS:
        assert where in text
    assert text.count("| n/a |") == len(CLAIMS)


@pytest.mark.slow
def test_compare_command_writes_outputs(tmp_path: Path) -> None:
    """`etsc-gym compare` writes metrics.json with all metrics, metrics.md and the figures."""
    pytest.importorskip("matplotlib")
    out = tmp_path / "study"
    code = main(
        [
            "compare",
            "--controllers",
            "kdc",
            "idc",
            "--duration",
            "2.5",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    data = json.loads((out / "metrics.json").read_text())
    assert set(data) >= {"scenario", "controllers"}
    assert set(data["controllers"]) == {"kdc", "idc"}
    for metrics in data["controllers"].values():
        assert set(REQUIRED) <= set(metrics)
        assert metrics["fell"] is False and metrics["qp_failures"] == 0
        assert metrics["ticks"] == 1250
    md = (out / "metrics.md").read_text()
    assert "| KDC | IDC |" in md
    for name in (
        "fig4_zmp_com_plan.png",
        "fig5_null_kdc.png",
        "fig6_null_idc.png",
        "fig8_com_error.png",
        "fig9_right_foot.png",
    ):
        assert (out / name).stat().st_size > 10_000, name
    assert (out / "logs" / "kdc.npz").is_file()


def test_study_runs_on_a_described_robot() -> None:
    """The study takes a robot: G1's plan sets the touchdown speed, and IDC marches on it."""
    from etsc_gym.robots import has_example_robot_data
    from etsc_gym.study.compare import StudyConfig, scenario_summary, simulate_controller

    with pytest.raises(ValueError, match="humanoid"):
        StudyConfig(robot="no_such_robot")
    if not has_example_robot_data():
        pytest.skip("the robots extra (example-robot-data) is not installed")
    config = StudyConfig(controllers=("idc",), duration=2.0, log_coupling=False, robot="g1")
    scenario = scenario_summary(config)
    assert scenario["robot"] == "g1" and scenario["march"]["touchdown_velocity"] == -0.3
    metrics, arrays = simulate_controller("idc", config)
    assert not metrics["fell"] and arrays["tau"].shape[1] == 29
