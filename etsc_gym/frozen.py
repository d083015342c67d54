"""Fast construction of frozen dataclass instances for the per-tick outputs.

:func:`fast_frozen` builds an instance of a ``@dataclass(frozen=True)`` class from a dict of
all its field values without running the generated ``__init__``. That ``__init__`` assigns each
field through ``object.__setattr__`` (the frozen class blocks ordinary assignment), which costs
≈ 2.5 µs for the 19 fields of :class:`~etsc_gym.dynamics.state.DynamicsState`; writing the
instance ``__dict__`` in one update takes ≈ 0.3 µs. The control loop builds several such
records every 2 ms tick (the dynamics state, the extended space, the task errors, the QP
result, the controller output), so this is a measurable share of the tick.

Why the result is an ordinary instance: a frozen dataclass without ``slots`` stores its fields
in the instance ``__dict__``; ``frozen`` only replaces ``__setattr__``/``__delattr__`` so that
they raise, and ``__eq__``, ``__hash__``, ``__repr__`` and pickling read the attributes from that
``__dict__``. For a class whose ``__init__`` does nothing but assign the fields, the object made
here is indistinguishable from ``cls(**values)`` and is as immutable.

Conditions (checked by nobody at run time, which is the point): ``cls`` is a frozen dataclass
without ``slots=True`` and without ``__post_init__`` (no validation or derived fields would
run), and ``values`` holds every field (defaults are not filled in). Use it only for internal
records whose values the code itself computes; anything built from user input goes through the
validating constructor.

This module sits below every layer (it imports nothing from the package), so ``dynamics`` and
``control`` can both use it.
"""

from __future__ import annotations

from typing import TypeVar

_T = TypeVar("_T")


def fast_frozen(cls: type[_T], values: dict[str, object]) -> _T:
    """An instance of the frozen dataclass `cls` with the given field values (all of them).

    Bypasses the generated ``__init__`` (see the module docstring for when that is safe).

    Args:
        cls: a ``@dataclass(frozen=True)`` class without ``slots`` and ``__post_init__``.
        values: every field of `cls` by name.

    Returns:
        The instance, equal to ``cls(**values)``.
    """
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj
