"""A committed store of a benchmark RL experiment's finished seeds: one experiment, many sessions.

A session lasts at most a few hours and a new machine keeps only what is in git, while the
benchmark experiment (:mod:`etsc_gym.rl.benchmark_experiment`) trains several seeds of ~35 min
each. So ``etsc-gym rl-experiment --config C --out OUT --store DIR --seeds K ...`` trains only
seeds K, scores their checkpoints on the validation episodes (their learning curves) and writes
into ``DIR/seed<k>/`` what the later stages need; once every seed of the config is stored (or
trained in OUT), the same command runs the selection, the test and the summary from these
files alone (OUT may be an empty directory on a fresh clone). A stored seed is never trained
again, and its files are never rewritten (only its ``curve.json`` when the validation settings
changed).

What ``DIR/seed<k>/`` keeps, and why (a trimmed run directory: ``etsc-gym evaluate --policy
DIR/seed<k>`` and :class:`~etsc_gym.benchmark.agents.PolicyAgent` read it like the original):

- ``curve.json``: the learning curve, the validation row of every checkpoint (steps, path,
  order, episodes, errors, falls, mean return, mean CoM error) with the settings it was scored
  under (protocol, its version, ``validation_limit``, the compute backend) and the wall times
  of the sitting that finished the seed (shared by the seeds trained together). The selection
  reads only these rows and the analytic agents' validation rows (recomputed, they need no
  file), so it runs on validation only, without replaying a checkpoint. Written last: a seed
  directory without it is not stored (a session killed while writing leaves
  ``DIR/.seed<k>.partial/``, removed by the next attempt).
- ``checkpoints/model_<N>_steps.zip`` and ``model_vecnormalize_<N>_steps.pkl`` of every
  checkpoint of the curve: the selection rules pick among all of them ("falls_com_held"
  depends on the best analytic agent's CoM error, so any checkpoint may be picked), and the
  test stage replays the picked one. Exported by :func:`etsc_gym.rl.export.export_policy`:
  deflated and without the optimizer state (Adam's moments are 2/3 of an SB3 file and play no
  part in the deterministic actions), ~0.7 MB each for the 256 x 256 networks.
- ``model.zip`` and ``vecnormalize.pkl``: the final model, exported the same way. Not a
  candidate of the benchmark selection (the curve's checkpoints are), kept as the run's result
  (what ``evaluate --policy DIR/seed<k>`` reads and what a policy would be shipped from).
- ``budget.csv`` of a run trained under a CoM budget: the multiplier λ and the rollouts' mean
  cost at every update (:mod:`etsc_gym.rl.budget`), which the summary reports.
- ``train_config.json`` and ``run_info.json``: the run's settings (checked against the config
  before anything is reused: a store of another training run is an error, not a silent reuse)
  and what ran it (compute backend, torch and SB3 versions).

Not kept: the optimizer state (only a continued training needs it and a stored seed is
finished), the evaluation callback's best model and logs (not a candidate), the TensorBoard
logs, the rollouts and the per-episode validation records (the curve rows summarize them and a
re-run is deterministic), the test episodes (the final stage reruns them into OUT).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from etsc_gym.policy.files import (
    BUDGET_FILE,
    CONFIG_FILE,
    MODEL_FILE,
    NORMALIZE_FILE,
    checkpoint_files,
)
from etsc_gym.rl.experiment_config import ExperimentConfig

__all__ = [
    "CURVE_FILE",
    "StoredSeed",
    "check_seeds",
    "check_store",
    "curve_settings",
    "ignored_by_git",
    "is_stored",
    "is_trained",
    "load_stored",
    "rewrite_curve",
    "store_seed",
    "stored_run",
]

#: A stored seed's learning curve, written last (its presence marks the seed as stored).
CURVE_FILE = "curve.json"
#: The layout version of a stored seed (``curve.json``'s "format").
STORE_FORMAT = 1


@dataclass(frozen=True)
class StoredSeed:
    """A seed of the store: its directory and, if scored under the same settings, its curve.

    Attributes:
        seed: the training seed.
        run: ``DIR/seed<k>``, a run directory of exported policy files.
        curve: the learning curve's rows; None when they were scored under other validation
            settings than the config's (then the checkpoints are scored again).
        timings_s: the wall times [s] of the sitting that finished the seed.
    """

    seed: int
    run: Path
    curve: list[dict[str, Any]] | None
    timings_s: dict[str, float]


def check_seeds(config: ExperimentConfig, seeds: Sequence[int] | None) -> list[int]:
    """The seeds of one call: `seeds` (distinct, each one of the config's), or all of them.

    Raises:
        ValueError: a seed that is not the config's (naming the config's seeds), a repeated
            one or an empty list.
    """
    if seeds is None:
        return list(config.seeds)
    seeds = list(seeds)
    if not seeds:
        raise ValueError(f"no seeds given; the config's seeds are {list(config.seeds)}")
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise ValueError(f"seeds {repeated} given more than once")
    unknown = [s for s in seeds if s not in config.seeds]
    if unknown:
        raise ValueError(
            f"seeds {unknown} are not in the config's seeds {list(config.seeds)} "
            "(--seeds picks among them; to train others, add them to the config's 'seeds')"
        )
    return seeds


def stored_run(store: Path, seed: int) -> Path:
    """The directory of a stored seed: ``store/seed<k>``."""
    return Path(store) / f"seed{seed}"


def is_stored(store: Path, seed: int) -> bool:
    """Whether `seed` is stored (its ``curve.json``, written last, exists)."""
    return (stored_run(store, seed) / CURVE_FILE).is_file()


def is_trained(run: Path) -> bool:
    """Whether a run directory holds a finished training (its final model and statistics)."""
    return (Path(run) / MODEL_FILE).is_file() and (Path(run) / NORMALIZE_FILE).is_file()


def curve_settings(config: ExperimentConfig, compute_backend: str) -> dict[str, Any]:
    """What a learning curve depends on besides the run: the episodes and the backend."""
    from etsc_gym.benchmark.protocol import get_protocol

    if config.protocol is None:
        raise ValueError(
            "a store holds the seeds of a benchmark experiment: the config needs a protocol"
        )
    protocol = get_protocol(config.protocol)
    return {
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        "validation_limit": config.validation_limit,
        "compute_backend": compute_backend,
    }


def _train_json(data: dict[str, Any], where: str) -> dict[str, Any]:
    """A training run's settings in a comparable form (defaults filled in, JSON types)."""
    from etsc_gym.rl.train import config_from_dict

    try:
        config = config_from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: not a valid training config: {exc}") from exc
    parsed: dict[str, Any] = json.loads(json.dumps(dataclasses.asdict(config)))
    return parsed


def _check_train_config(config: ExperimentConfig, store: Path, seed: int) -> None:
    run = stored_run(store, seed)
    path = run / CONFIG_FILE
    if not path.is_file():
        raise ValueError(
            f"{run} has a {CURVE_FILE} but no {CONFIG_FILE}: the stored seed is incomplete "
            f"(restore it from git, or delete {run} to train seed {seed} again)"
        )
    stored = _train_json(json.loads(path.read_text()), str(path))
    wanted = _train_json({**config.train, "seed": seed}, "the config's 'train'")
    differ = sorted(k for k in wanted.keys() | stored.keys() if wanted.get(k) != stored.get(k))
    if differ:
        shown = ", ".join(
            f"{k}: stored {stored.get(k)!r}, config {wanted.get(k)!r}" for k in differ
        )
        raise ValueError(
            f"{run} holds another training run than the config's seed {seed} ({shown}): use "
            f"another --store, or delete {run} to train the seed again"
        )


def load_stored(
    config: ExperimentConfig, store: Path, seed: int, settings: dict[str, Any] | None = None
) -> StoredSeed:
    """A stored seed, checked: its training config is the config's, its policy files exist.

    Args:
        config: the experiment.
        store: the store directory.
        seed: a stored seed (:func:`is_stored`).
        settings: the curve settings the caller scores under (:func:`curve_settings`); the
            stored curve is returned only when they are its own (None: always).

    Raises:
        ValueError: the stored run is another training run than the config's, or it lacks
            a file (naming it and what to do).
    """
    run = stored_run(store, seed)
    _check_train_config(config, store, seed)
    data = json.loads((run / CURVE_FILE).read_text())
    rows: list[dict[str, Any]] = data["rows"]
    missing: list[str] = []
    for rel in [*(r["path"] for r in rows), "."]:
        try:
            checkpoint_files(run / rel)
        except FileNotFoundError:
            missing.append(rel)
    if missing:
        raise ValueError(
            f"{run} lacks the policy files of {missing}: the stored seed is incomplete (restore "
            f"it from git, or delete {run} to train seed {seed} again)"
        )
    same = settings is None or data.get("settings") == settings
    return StoredSeed(
        seed=seed,
        run=run,
        curve=rows if same else None,
        timings_s={k: float(v) for k, v in data.get("timings_s", {}).items()},
    )


def check_store(config: ExperimentConfig, store: Path) -> list[int]:
    """The config's seeds in `store`, each checked by :func:`load_stored` (ValueError)."""
    if config.protocol is None:
        raise ValueError(
            "--store keeps the seeds of a benchmark experiment: the config needs a 'protocol'"
        )
    if Path(store).exists() and not Path(store).is_dir():
        raise ValueError(f"--store {store} is a file; it must be a directory (created if absent)")
    found = [seed for seed in config.seeds if is_stored(store, seed)]
    for seed in found:
        load_stored(config, store, seed)
    return found


def ignored_by_git(store: Path) -> bool:
    """Whether git ignores the store's files (then they are not committed: a lost session).

    False outside a git work tree or without git.
    """
    probe = Path(store).absolute() / "seed0" / CURVE_FILE
    where = probe.parent
    while not where.is_dir():
        where = where.parent
    try:
        done = subprocess.run(
            ["git", "-C", str(where), "check-ignore", "-q", str(probe)],
            capture_output=True,
            check=False,
        )
    except OSError:
        return False
    return done.returncode == 0


def _curve_json(
    seed: int, curve: list[dict[str, Any]], settings: dict[str, Any], timings_s: dict[str, float]
) -> str:
    payload = {
        "format": STORE_FORMAT,
        "seed": seed,
        "settings": settings,
        "timings_s": timings_s,
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "rows": curve,
    }
    return json.dumps(payload, indent=2) + "\n"


def store_seed(
    run: Path,
    store: Path,
    seed: int,
    curve: list[dict[str, Any]],
    settings: dict[str, Any],
    timings_s: dict[str, float],
) -> Path:
    """Write a finished seed's run into ``store/seed<k>/`` (module docs); returns it.

    The files are written into ``store/.seed<k>.partial/`` and moved into place at the end,
    so an interrupted call leaves no half-stored seed.

    Args:
        run: the trained run directory (``OUT/seed<k>``).
        store: the store directory (created).
        seed: the training seed.
        curve: the learning curve's rows (each with its checkpoint's ``path`` in `run`).
        settings: what the curve was scored under (:func:`curve_settings`).
        timings_s: the wall times of the sitting [s].
    """
    from etsc_gym.rl.export import export_policy

    run, store = Path(run), Path(store)
    if not curve:
        raise ValueError(f"seed {seed}: an empty learning curve cannot be stored")
    dest = stored_run(store, seed)
    tmp = store / f".seed{seed}.partial"
    if tmp.exists():
        shutil.rmtree(tmp)
    scratch = tmp / ".export"
    for row in curve:
        model, norm = checkpoint_files(run / row["path"])
        export_policy(model, scratch)
        for src, name in ((MODEL_FILE, model), (NORMALIZE_FILE, norm)):
            target = tmp / name.relative_to(run)
            target.parent.mkdir(parents=True, exist_ok=True)
            (scratch / src).replace(target)
    shutil.rmtree(scratch)
    export_policy(run, tmp)  # the final model, train_config.json and run_info.json
    if (run / BUDGET_FILE).is_file():
        shutil.copyfile(run / BUDGET_FILE, tmp / BUDGET_FILE)
    (tmp / CURVE_FILE).write_text(_curve_json(seed, curve, settings, timings_s))
    if dest.exists():  # not stored (no curve.json): what an older attempt left
        shutil.rmtree(dest)
    os.replace(tmp, dest)
    return dest


def rewrite_curve(
    store: Path, seed: int, curve: list[dict[str, Any]], settings: dict[str, Any]
) -> None:
    """Replace a stored seed's curve (scored again under new settings), keeping its timings."""
    path = stored_run(store, seed) / CURVE_FILE
    old = json.loads(path.read_text())
    tmp = path.with_suffix(".tmp")
    tmp.write_text(_curve_json(seed, curve, settings, old.get("timings_s", {})))
    tmp.replace(path)
