"""The ``etsc-gym`` command line: clear errors, documented defaults, missing extras, reports."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import pytest

from etsc_gym import cli
from etsc_gym.cli import build_parser, main

SHIPPED_POLICY = Path(__file__).resolve().parents[1] / "examples" / "policies" / "push_ppo_idc"


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("etsc-gym has no sub-commands")


def _options(
    sub: argparse.ArgumentParser,
) -> list[argparse.Action]:
    return [
        a
        for a in sub._actions
        if a.option_strings and a.help is not argparse.SUPPRESS and a.dest != "help"
    ]


def _numeric_options() -> list[tuple[str, str]]:
    """(sub-command, option) of every option that parses a number."""
    out = []
    for name, sub in _subparsers().items():
        for action in _options(sub):
            parse = action.type
            if not callable(parse) or action.choices is not None:
                continue
            try:
                parse("1")
            except (argparse.ArgumentTypeError, ValueError):
                try:
                    parse("-1")
                except (argparse.ArgumentTypeError, ValueError):
                    continue
            out.append((name, action.option_strings[-1]))
    return out


def _exit_code(argv: list[str]) -> int:
    """main's exit code, whether the parser (SystemExit) or the command said it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_every_option_has_help_and_shows_its_default(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every option of every sub-command has help text, and --help names each real default."""
    monkeypatch.setenv("COLUMNS", "2000")  # one line per option: no wrapping inside a default
    for name, sub in _subparsers().items():
        text = " ".join(sub.format_help().split())
        for action in _options(sub):
            assert action.help, f"etsc-gym {name} {action.option_strings[-1]} has no help"
            if action.default in (None, False):
                continue
            shown = cli._HelpFormatter(prog="x")._get_help_string(action) or ""
            assert "default" in shown, (name, action.option_strings, shown)
            assert " ".join(shown.replace("%(default)s", str(action.default)).split()) in text


def test_train_help_names_its_silent_defaults(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`train --help` shows the env, the step count and the output directory it falls back to."""
    monkeypatch.setenv("COLUMNS", "2000")
    assert _exit_code(["train", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for default in ("ETSCMarchPush-v0", "200000", "runs/residual", "ppo"):
        assert f"(default: {default})" in text


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf", "many"])
def test_every_numeric_option_rejects_non_finite_values(
    bad: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every numeric option refuses nan, inf and non-numbers: exit 2 naming the option."""
    options = _numeric_options()
    assert ("compare", "--duration") in options and ("train", "--timesteps") in options
    for command, option in options:
        argv = [command, option, bad]
        if command == "sweep":
            argv += ["--serial", "--quiet"]  # a value the grid accepted would run serially
        if command == "sweep" and option == "--friction-range":
            argv = [command, option, bad, bad, "--serial", "--quiet"]
        assert _exit_code(argv) == 2, argv
        err = capsys.readouterr().err
        flag = option.lstrip("-").replace("-", "_")
        assert option in err or flag in err, (argv, err)
        assert "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["compare", "--duration", "-3"], "--duration"),
        (["compare", "--duration", "1"], "duration must be >= 2.0"),
        (["compare", "--touchdown-velocity", "0.5"], "--touchdown-velocity"),
        (["compare", "--jobs", "0"], "--jobs"),
        (["evaluate", "--episodes", "0"], "--episodes"),
        (["evaluate", "--seed", "-1"], "--seed"),
        (["evaluate", "--episode-duration", "-1"], "--episode-duration"),
        (["train", "--timesteps", "-5"], "--timesteps"),
        (["train", "--learning-rate", "0"], "--learning-rate"),
        (["train", "--initial-action", "2"], "--initial-action"),
    ],
)
def test_bad_numbers_are_one_clear_error(
    argv: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A value out of range exits 2 with a message naming the option, before anything runs."""
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err


def test_evaluate_policy_refuses_baseline_only_flags(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """--controller, --video and --json with --policy are an error naming them, not ignored."""
    for flag, value in (("--controller", "kdc"), ("--video", "x.mp4"), ("--json", "x.json")):
        assert main(["evaluate", "--policy", str(SHIPPED_POLICY), flag, value]) == 2
        err = capsys.readouterr().err
        assert flag in err and "--policy" in err
    assert main(["evaluate", "--out", "somewhere"]) == 2
    assert "--json" in capsys.readouterr().err


def _fail_if_run(*args: object, **kwargs: object) -> None:
    raise AssertionError("episodes ran although an extra is missing")


@pytest.mark.parametrize(
    ("argv", "extra", "module"),
    [
        (["evaluate", "--video", "x.mp4"], "video", "imageio"),
        (["evaluate", "--policy", str(SHIPPED_POLICY)], "rl", "torch"),
        (["evaluate", "--policy", str(SHIPPED_POLICY)], "rl", "stable_baselines3"),
    ],
)
def test_missing_extra_is_one_line_before_any_episode(
    argv: list[str],
    extra: str,
    module: str,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Without an extra's module the command says which extra and how to install it, up front."""
    import importlib.util

    import etsc_gym.envs.evaluate as env_evaluate

    real_find_spec = importlib.util.find_spec

    def find_spec(name: str, *args: object, **kwargs: object) -> object:
        return None if name == module else real_find_spec(name)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    monkeypatch.setattr(env_evaluate, "evaluate_baseline", _fail_if_run)
    monkeypatch.setattr(env_evaluate, "run_episode", _fail_if_run)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{extra} extra" in err and module in err and "pip install" in err


def test_policy_file_report_defaults_beside_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`evaluate --policy DIR/model.zip` without --out writes DIR/model_eval/, labelled by mode."""
    pytest.importorskip("stable_baselines3")
    run = tmp_path / "run"
    shutil.copytree(SHIPPED_POLICY, run)
    argv = ["evaluate", "--policy", str(run / "model.zip"), "--episodes", "1"]
    assert main([*argv, "--episode-duration", "2.0", "--quiet"]) == 0
    out = run / "model_eval"
    report = json.loads((out / "evaluation.json").read_text())
    assert report["policy"] == str(run / "model.zip")
    table = (out / "evaluation.md").read_text()
    mode = report["action_mode"]
    base = report["policy_base_controller"].upper()
    assert (f"policy ({base} + residual)" if mode == "residual" else f"policy ({base} gains)") in (
        table
    )
    assert "wrote" in capsys.readouterr().out


def test_report_dir_default_is_never_inside_a_file(tmp_path: Path) -> None:
    """The default report directory is RUN/eval for a run, FILE_eval beside any policy file."""
    from etsc_gym.rl.evaluate import default_report_dir

    run = tmp_path / "run"
    (run / "best").mkdir(parents=True)
    files = [run / "model.zip", run / "best" / "best_model.zip", run / "model_50_steps.zip"]
    for f in files:
        f.write_bytes(b"")
    assert default_report_dir(run) == run / "eval"
    outs = [default_report_dir(f) for f in files]
    assert len(set(outs)) == len(files)
    for f, out in zip(files, outs, strict=True):
        assert out.parent == f.parent and not out.exists() and out.suffix == ""


def test_report_label_follows_the_action_mode() -> None:
    """The Markdown report names a gains policy by its gains, a residual one by its residual."""
    from etsc_gym.rl.evaluate import markdown_table, summarize_agents

    episode = {
        "return": 1.0,
        "fell": False,
        "com_error_rms_m": 0.01,
        "null_error_rms": 0.1,
        "foot_slip_max_m": 0.001,
        "torque_rms_Nm": 5.0,
    }
    summary = summarize_agents({"policy": [episode, episode], "osc": [episode, episode]})
    labels = {"residual": "OSC + residual", "gains": "OSC gains", "select": "controller choice"}
    for mode, label in labels.items():
        report = {
            "env_id": "ETSCMarchPushHard-v0",
            "episodes": 2,
            "seeds": [0, 1],
            "summary": summary,
            "policy_base_controller": "osc",
            "action_mode": mode,
        }
        table = markdown_table(report)
        assert f"policy ({label}" in table
        others = [v for k, v in labels.items() if k != mode]
        assert not any(f"policy ({o}" in table for o in others)


def test_evaluate_shows_progress(capsys: pytest.CaptureFixture[str]) -> None:
    """`evaluate` reports its progress over the episodes on stderr (tqdm), --quiet silences it."""
    argv = ["evaluate", "--episodes", "2", "--episode-duration", "2.0"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "2/2" in captured.err and "mean" in captured.out
    assert main([*argv, "--quiet"]) == 0
    assert "2/2" not in capsys.readouterr().err


def test_train_choices_are_the_codes_lists() -> None:
    """`etsc-gym train`'s choices are the lists TrainConfig and the env validate against."""
    from etsc_gym.control.config import CONTROLLERS
    from etsc_gym.envs.march.spaces import ACTION_MODES
    from etsc_gym.rl.choices import ALGORITHMS, LR_SCHEDULES, VEC_ENVS

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    options = {
        o: a.choices for a in sub.choices["train"]._actions for o in a.option_strings if a.choices
    }
    assert tuple(options["--algo"]) == ALGORITHMS
    assert tuple(options["--vec-env"]) == VEC_ENVS
    assert tuple(options["--lr-schedule"]) == LR_SCHEDULES
    assert tuple(options["--action-mode"]) == ACTION_MODES
    assert tuple(options["--controller"]) == tuple(CONTROLLERS)


def test_evaluate_agent_writes_what_it_is_asked(tmp_path: Path) -> None:
    """evaluate --agent writes --json (its episodes) and --out (the report beside the baselines)."""
    base = ["evaluate", "--agent", "osc", "--episodes", "1", "--episode-duration", "1.5"]
    assert main([*base, "--json", str(tmp_path / "osc.json")]) == 0
    data = json.loads((tmp_path / "osc.json").read_text())
    assert data["agent"] == "osc" and len(data["episodes"]) == 1
    assert main([*base, "--out", str(tmp_path / "report")]) == 0
    report = json.loads((tmp_path / "report" / "evaluation.json").read_text())
    assert report["policy"] == "osc" and set(report["summary"]) == {"policy", "kdc", "idc", "osc"}
    # The agent is OSC itself: every paired difference with the osc column is exactly zero.
    assert data["episodes"][0]["return"] == report["episodes_detail"]["osc"][0]["return"]
    assert report["episodes_detail"]["policy"] == report["episodes_detail"]["osc"]
