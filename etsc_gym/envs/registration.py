"""Register the environments described by the JSON specs in ``envs/`` with Gymnasium.

Each ``envs/<id>.json`` holds one spec::

    {"id": "ETSCMarch-v0", "entry_point": "etsc_gym.envs.march:ETSCMarchEnv",
     "max_episode_steps": null, "kwargs": {...}}

``max_episode_steps`` is null for the shipped envs: they truncate themselves when the plan
ends (after ceil(episode_duration / dt) steps, whatever ``episode_duration`` and
``control_ticks_per_step`` are), so no ``TimeLimit`` wrapper can cut a longer plan short. An
int adds Gymnasium's ``TimeLimit`` with that many steps.

plus the optional keys ``reward_threshold``, ``nondeterministic`` and ``description`` (free
text, not passed to Gymnasium). The entry point is a string, so registering imports nothing
heavy: the environment module (MuJoCo, pinocchio) is imported by ``gymnasium.make``.

Every spec whose entry point is ``ETSCMarchEnv`` also gets the ``vector_entry_point``
:class:`etsc_gym.envs.vector.ETSCMarchVectorEnv` (set here, not in the JSON files), so
``gymnasium.make_vec(id, num_envs=N)`` returns the threaded vector env; the "sync" and
"async" vectorization modes still make Gymnasium's own.

Registration is idempotent: an id already in ``gymnasium.registry`` is left as it is, so
importing :mod:`etsc_gym` twice (or calling :func:`register_envs` again) neither fails nor warns.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium

from etsc_gym.model.paths import env_specs_dir

_REQUIRED = {"id": str, "entry_point": str, "kwargs": dict}
_OPTIONAL = {"reward_threshold", "nondeterministic", "description"}
ENV_ENTRY_POINT = "etsc_gym.envs.march:ETSCMarchEnv"
VECTOR_ENTRY_POINT = "etsc_gym.envs.vector:ETSCMarchVectorEnv"


def load_spec(path: Path) -> dict[str, Any]:
    """Read and validate one env spec file; ValueError naming the file and the bad key."""
    try:
        spec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"env spec {path}: cannot read it as JSON ({exc})") from exc
    if not isinstance(spec, dict):
        raise ValueError(f"env spec {path}: must be a JSON object, got {type(spec).__name__}")
    for key, kind in _REQUIRED.items():
        value = spec.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise ValueError(f"env spec {path}: {key!r} must be a {kind.__name__}, got {value!r}")
    steps = spec.get("max_episode_steps", "missing")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise ValueError(
            f"env spec {path}: 'max_episode_steps' must be null or an int >= 1, got {steps!r}"
        )
    unknown = set(spec) - set(_REQUIRED) - _OPTIONAL - {"max_episode_steps"}
    if unknown:
        raise ValueError(
            f"env spec {path}: unknown keys {sorted(unknown)}; "
            f"valid: {sorted(set(_REQUIRED) | _OPTIONAL | {'max_episode_steps'})}"
        )
    if path.stem != spec["id"]:
        raise ValueError(f"env spec {path}: the file name must be the id {spec['id']!r}.json")
    return spec


def env_specs() -> list[dict[str, Any]]:
    """All env specs shipped in ``envs/`` (sorted by file name)."""
    return [load_spec(p) for p in sorted(env_specs_dir().glob("*.json"))]


def register_envs() -> list[str]:
    """Register every shipped env spec not registered yet; returns all shipped ids."""
    ids = []
    for spec in env_specs():
        ids.append(spec["id"])
        if spec["id"] in gymnasium.registry:
            continue
        gymnasium.register(
            id=spec["id"],
            entry_point=spec["entry_point"],
            vector_entry_point=(
                VECTOR_ENTRY_POINT if spec["entry_point"] == ENV_ENTRY_POINT else None
            ),
            max_episode_steps=spec["max_episode_steps"],
            reward_threshold=spec.get("reward_threshold"),
            nondeterministic=bool(spec.get("nondeterministic", False)),
            kwargs=dict(spec["kwargs"]),
        )
    return ids
