"""The files of a trained policy: a run directory of ``etsc-gym train`` or one of its checkpoints.

A run directory holds ``model.zip`` (stable-baselines3), ``vecnormalize.pkl`` (the frozen
observation normalization) and ``train_config.json``; ``checkpoints/`` holds
``model_<N>_steps.zip`` beside ``model_vecnormalize_<N>_steps.pkl`` and ``best/`` the
evaluation's best model. Nothing here imports torch or stable-baselines3.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

__all__ = [
    "BEST_MODEL_FILE",
    "BUDGET_FILE",
    "CONFIG_FILE",
    "MODEL_FILE",
    "NORMALIZE_FILE",
    "checkpoint_files",
    "checkpoint_steps",
    "policy_files",
    "run_config",
]

MODEL_FILE = "model.zip"
NORMALIZE_FILE = "vecnormalize.pkl"
BEST_MODEL_FILE = "best_model.zip"  # written by EvalCallback into best/
CONFIG_FILE = "train_config.json"
#: A run trained under a CoM budget: the multiplier's trajectory (`etsc_gym.rl.budget`).
BUDGET_FILE = "budget.csv"
_CHECKPOINT_RE = re.compile(r"model_(\d+)_steps\.zip")


def checkpoint_files(path: Path) -> tuple[Path, Path]:
    """(model .zip, vecnormalize .pkl) of a run directory or of any policy file a run writes.

    Every policy file ``train`` writes is accepted:

    - a run directory: its model.zip and vecnormalize.pkl;
    - ``model_<N>_steps.zip`` (SB3's CheckpointCallback) beside
      ``model_vecnormalize_<N>_steps.pkl``;
    - any other ``.zip`` (the final ``model.zip``, the evaluation's best
      ``best/best_model.zip``) beside ``vecnormalize.pkl``.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"no such run directory or checkpoint: {path} (expected a run directory with "
            f"{MODEL_FILE} and {NORMALIZE_FILE}, a model_<N>_steps.zip checkpoint, "
            f"{MODEL_FILE} or best/{BEST_MODEL_FILE})"
        )
    if path.is_dir():
        model, norm = path / MODEL_FILE, path / NORMALIZE_FILE
    else:
        model = path
        match = _CHECKPOINT_RE.fullmatch(path.name)
        if match is not None:
            norm = path.with_name(f"model_vecnormalize_{match.group(1)}_steps.pkl")
        else:
            norm = path.with_name(NORMALIZE_FILE)
    missing = [str(p) for p in (model, norm) if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"checkpoint files not found: {missing}")
    return model, norm


def checkpoint_steps(path: Path) -> int | None:
    """N of a model_<N>_steps.zip checkpoint, None for any other file."""
    match = _CHECKPOINT_RE.fullmatch(Path(path).name)
    return None if match is None else int(match.group(1))


def policy_files(run: Path) -> list[Path]:
    """Every policy file of a run directory: checkpoints by step, best, then model.zip."""
    run = Path(run)
    found = (run / "checkpoints").glob("model_*_steps.zip")
    checkpoints = sorted(
        (p for p in found if checkpoint_steps(p) is not None),
        key=lambda p: checkpoint_steps(p) or 0,
    )
    others = [run / "best" / BEST_MODEL_FILE, run / MODEL_FILE]
    return [*checkpoints, *(p for p in others if p.is_file())]


def run_config(path: Path) -> dict[str, Any]:
    """The train_config.json of a run directory, or of the run a checkpoint file belongs to."""
    path = Path(path)
    for folder in (path, path.parent, path.parent.parent):
        candidate = folder / CONFIG_FILE
        if folder.is_dir() and candidate.is_file():
            data: dict[str, Any] = json.loads(candidate.read_text())
            return data
    raise FileNotFoundError(f"no {CONFIG_FILE} in {path} or the run directory above it")
