"""The benchmark RL experiment across sessions: --seeds trains a share, --store keeps it in git.

One smoke experiment (experiments/rl_benchmark_smoke.json: 2 seeds x 512 steps, 4 validation
and 4 test episodes) is run twice: seed by seed through a store, each call in a fresh output
directory (as on a new machine that keeps only the committed store), and in one classic call.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("stable_baselines3")

from etsc_gym.cli import main
from etsc_gym.rl.experiment_config import ExperimentConfig

SMOKE = Path(__file__).resolve().parents[1] / "experiments" / "rl_benchmark_smoke.json"


def _mtimes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """Seed 0 (via the CLI), then seed 1 in a fresh OUT, then a re-run in another fresh OUT."""
    import etsc_gym.rl.train as train_module
    from etsc_gym.rl.experiment import run_experiment

    root = tmp_path_factory.mktemp("store")
    store = root / "store"
    config = ExperimentConfig.from_json(SMOKE)
    trained: list[str] = []
    real_train = train_module.train

    def counting_train(*args: Any, **kwargs: Any) -> Path:
        trained.append(Path(args[1]).name)
        return real_train(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train_module, "train", counting_train)
        argv = ["rl-experiment", "--config", str(SMOKE), "--out", str(root / "out_a")]
        argv += ["--summary-dir", str(root / "docs_a"), "--serial", "--seeds", "0"]
        assert main([*argv, "--store", str(store)]) == 0
        after_first = {"trained": list(trained), "mtimes": _mtimes(store)}
        trained.clear()
        second = run_experiment(
            config,
            root / "out_b",
            summary_dir=root / "docs_b",
            backend="serial",
            session_seeds=[1],
            store=store,
        )
        after_second = {"trained": list(trained), "mtimes": _mtimes(store)}
        trained.clear()
        third = run_experiment(config, root / "out_c", backend="serial", store=store)
        after_third = {"trained": list(trained), "mtimes": _mtimes(store)}
    yield {
        "root": root,
        "store": store,
        "first": after_first,
        "second": after_second,
        "third": after_third,
        "summary": second,
        "rerun": third,
    }


@pytest.fixture(scope="module")
def one_call(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The classic run: every seed in one call, no store."""
    from etsc_gym.rl.experiment import run_experiment

    out = tmp_path_factory.mktemp("one_call")
    summary = run_experiment(ExperimentConfig.from_json(SMOKE), out, backend="serial")
    summary["_out"] = str(out)
    return summary


def _comparable(summary: dict[str, Any], runs: Path) -> Any:
    """The summary as JSON without its timings and store, its run paths relative to `runs`."""
    text = json.dumps({k: v for k, v in summary.items() if k not in ("timings_s", "store", "_out")})
    return json.loads(text.replace(str(runs), "RUNS"))


def test_one_seed_is_stored_without_a_summary(sessions: dict[str, Any]) -> None:
    """Training seed 0 alone writes STORE/seed0 (curve, policies, budget.csv) and no summary."""
    root, store = sessions["root"], sessions["store"]
    assert sessions["first"]["trained"] == ["seed0"]
    stored = sessions["first"]["mtimes"]
    assert {f.split("/")[0] for f in stored} == {"seed0"}
    files = {f.removeprefix("seed0/") for f in stored}
    assert {"curve.json", "train_config.json", "run_info.json", "model.zip"} <= files
    assert "vecnormalize.pkl" in files
    budget = (store / "seed0" / "budget.csv").read_bytes()  # the smoke trains under a budget
    assert budget == (root / "out_a" / "seed0" / "budget.csv").read_bytes()
    for steps in (256, 512):
        assert f"checkpoints/model_{steps}_steps.zip" in files
        assert f"checkpoints/model_vecnormalize_{steps}_steps.pkl" in files
    assert not any(f.startswith(("tb/", "eval/", "best/", ".")) for f in files), files
    curve = json.loads((store / "seed0" / "curve.json").read_text())
    assert [r["steps"] for r in curve["rows"]] == [256, 512]
    assert all(r["episodes"] == 4 for r in curve["rows"])
    with zipfile.ZipFile(store / "seed0" / "checkpoints" / "model_512_steps.zip") as zf:
        assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in zf.infolist())
    original = root / "out_a" / "seed0" / "checkpoints" / "model_512_steps.zip"
    assert (store / "seed0" / "model.zip").stat().st_size < original.stat().st_size / 2
    for where in ("docs_a", "out_a"):
        assert not (root / where / "summary.json").exists()


def test_second_seed_in_a_fresh_out_reuses_the_stored_one(sessions: dict[str, Any]) -> None:
    """Seed 1 in a fresh OUT trains only seed 1, leaves seed0's files alone, writes the summary."""
    root, store = sessions["root"], sessions["store"]
    assert sessions["second"]["trained"] == ["seed1"]
    first = sessions["first"]["mtimes"]
    second = sessions["second"]["mtimes"]
    assert {k: v for k, v in second.items() if k in first} == first
    assert not (root / "out_b" / "seed0").exists()
    assert json.loads((root / "docs_b" / "summary.json").read_text())["seeds"]
    summary = sessions["summary"]
    assert [s["run"] for s in summary["seeds"]] == [str(store / "seed0"), str(store / "seed1")]
    assert set(summary["store"]["sittings_s"]) == {"0", "1"}


def test_rerun_from_the_store_is_idempotent(sessions: dict[str, Any]) -> None:
    """All seeds stored: a call in an empty OUT trains and rewrites nothing, same summary."""
    assert sessions["third"]["trained"] == []
    assert sessions["third"]["mtimes"] == sessions["second"]["mtimes"]
    store = sessions["store"]
    assert _comparable(sessions["rerun"], store) == _comparable(sessions["summary"], store)


def test_stored_summary_equals_the_one_call_summary(
    sessions: dict[str, Any], one_call: dict[str, Any]
) -> None:
    """Seed by seed through the store gives the one-call run's summary (curves, picks, tests)."""
    stored = _comparable(sessions["summary"], sessions["store"])
    classic = _comparable(one_call, Path(one_call["_out"]))
    assert [s["selected"] for s in stored["seeds"]] == [s["selected"] for s in classic["seeds"]]
    assert [s["policy"] for s in stored["seeds"]] == [s["policy"] for s in classic["seeds"]]
    assert stored == classic


def test_unknown_seed_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A seed not in the config fails before any work, naming the config's seeds."""
    from etsc_gym.rl.experiment import run_experiment

    argv = ["rl-experiment", "--config", str(SMOKE), "--out", str(tmp_path / "out")]
    assert main([*argv, "--serial", "--seeds", "0", "7"]) == 2
    err = capsys.readouterr().err
    assert "[7]" in err and "[0, 1]" in err, err
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match=r"seeds \[7\] are not in the config's seeds \[0, 1\]"):
        run_experiment(
            ExperimentConfig.from_json(SMOKE), tmp_path / "out", backend="serial", session_seeds=[7]
        )


def test_store_of_another_run_is_a_clear_error(
    sessions: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A store whose runs differ from the config's training is refused, naming the difference."""
    data = json.loads(SMOKE.read_text())
    data["train"]["timesteps"] = 1024
    config = tmp_path / "other.json"
    config.write_text(json.dumps(data))
    argv = ["rl-experiment", "--config", str(config), "--out", str(tmp_path / "out")]
    assert main([*argv, "--serial", "--store", str(sessions["store"])]) == 2
    err = capsys.readouterr().err
    assert "timesteps: stored 512, config 1024" in err, err


def test_seeds_without_a_store_finish_in_the_same_out(
    one_call: dict[str, Any], tmp_path: Path
) -> None:
    """Without a store OUT keeps each share; the last share gives the one-call summary."""
    from etsc_gym.rl.experiment import run_experiment

    config = ExperimentConfig.from_json(SMOKE)
    out = tmp_path / "out"
    first = run_experiment(config, out, backend="serial", session_seeds=[1])
    assert first["pending_seeds"] == [0] and list(first["learning_curve"]) == [1]
    assert (out / "seed1" / "model.zip").is_file() and not (out / "seed0").exists()
    assert not (out / "summary.json").exists()
    last = run_experiment(config, out, backend="serial", session_seeds=[0])
    assert _comparable(last, out) == _comparable(one_call, Path(one_call["_out"]))


def test_session_flags_misuse_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--seeds / --store need a protocol config; --store with --train-only is refused."""
    classic = SMOKE.with_name("rl_experiment_smoke.json")
    argv = ["rl-experiment", "--out", str(tmp_path / "out"), "--serial"]
    assert main([*argv, "--config", str(classic), "--seeds", "0"]) == 2
    assert "has no 'protocol'" in capsys.readouterr().err
    store = ["--store", str(tmp_path / "store")]
    assert main([*argv, "--config", str(SMOKE), *store, "--train-only"]) == 2
    assert "--train-only stops before the learning curves" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "store").exists()


def test_the_suggested_store_is_committed() -> None:
    """git keeps experiments/runs/<name>/ (the docs' store) and ignores runs/ (OUT)."""
    import shutil

    from etsc_gym.rl.experiment_store import ignored_by_git

    repo = SMOKE.parents[1]
    if shutil.which("git") is None or not (repo / ".git").exists():
        pytest.skip("not a git work tree")
    assert not ignored_by_git(repo / "experiments" / "runs" / "rl_benchmark")
    assert ignored_by_git(repo / "runs" / "rl_benchmark")


def test_new_validation_settings_rescore_the_stored_checkpoints(
    sessions: dict[str, Any], tmp_path: Path
) -> None:
    """Another validation_limit rescores the stored checkpoints (no training), not the policies."""
    import shutil

    import etsc_gym.rl.train as train_module
    from etsc_gym.rl.experiment import run_experiment

    store = tmp_path / "store"
    shutil.copytree(sessions["store"], store)
    before = _mtimes(store)
    data = ExperimentConfig.from_json(SMOKE).to_json()
    config = ExperimentConfig(**{**data, "validation_limit": 3})

    def no_training(*args: Any, **kwargs: Any) -> Path:
        raise AssertionError("a stored seed was trained again")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train_module, "train", no_training)
        summary = run_experiment(config, tmp_path / "out", backend="serial", store=store)
    assert summary["validation_limit"] == 3
    after = _mtimes(store)
    changed = {f for f in after if after[f] != before[f]}
    assert changed == {"seed0/curve.json", "seed1/curve.json"}
    for seed in (0, 1):
        curve = json.loads((store / f"seed{seed}" / "curve.json").read_text())
        assert curve["settings"]["validation_limit"] == 3
        assert [r["episodes"] for r in curve["rows"]] == [3, 3]
