"""The optional extras of etsc-gym: how each is installed and what a command says without it."""

from __future__ import annotations

import sys

#: How each optional extra is installed (torch first: a CPU build, not SB3's CUDA default).
EXTRA_INSTALL: dict[str, str] = {
    "rl": "pip install torch==2.13.0 && pip install -e '.[rl]'",
    "sweep": "pip install -e '.[sweep]'",
    "video": "pip install -e '.[video]'",
    "plots": "pip install -e '.[plots]'",
    "robots": "pip install -e '.[robots]'",
}

#: The modules each extra brings, checked before a command that needs them starts working.
EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "rl": ("torch", "stable_baselines3"),
    "sweep": ("ray",),
    "video": ("imageio",),
    "plots": ("matplotlib",),
    "robots": (),
}

#: The distributions without a Python module that each extra brings (data only, checked by
#: importlib.metadata): example-robot-data installs URDFs under its cmeel prefix.
EXTRA_DISTRIBUTIONS: dict[str, tuple[str, ...]] = {
    "robots": ("example-robot-data",),
}


def missing_extra(extra: str) -> str | None:
    """The first module (or data distribution) of `extra` that is missing, or None."""
    import importlib.metadata
    import importlib.util

    for module in EXTRA_MODULES[extra]:
        if importlib.util.find_spec(module) is None:
            return module
    for dist in EXTRA_DISTRIBUTIONS.get(extra, ()):
        try:
            importlib.metadata.distribution(dist)
        except importlib.metadata.PackageNotFoundError:
            return dist
    return None


def extra_error(command: str, extra: str, module: str) -> int:
    """One line saying that `command` needs `extra` and how to install it; the exit code 2."""
    print(
        f"etsc-gym {command}: error: needs the {extra} extra (no module {module!r}): "
        f"{EXTRA_INSTALL[extra]}",
        file=sys.stderr,
    )
    return 2


def missing_rl_extra(command: str, exc: ImportError) -> int:
    """Say that `command` needs the rl extra (torch, stable-baselines3); the exit code 2."""
    return extra_error(command, "rl", exc.name or str(exc))
