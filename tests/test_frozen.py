"""Tests of etsc_gym.frozen.fast_frozen."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from etsc_gym.control.tasks import TaskErrors
from etsc_gym.frozen import fast_frozen


@dataclasses.dataclass(frozen=True)
class _Record:
    a: int
    b: str
    c: tuple[float, ...]


def test_fast_frozen_equals_the_constructed_instance():
    """fast_frozen(cls, v) == cls(**v): same fields, equality, hash, repr, pickle round trip."""
    values: dict[str, object] = {"a": 3, "b": "x", "c": (1.0, 2.5)}
    fast, built = fast_frozen(_Record, values), _Record(**values)  # type: ignore[arg-type]
    assert type(fast) is _Record
    assert fast == built and hash(fast) == hash(built) and repr(fast) == repr(built)
    assert dataclasses.asdict(fast) == dataclasses.asdict(built)
    assert pickle.loads(pickle.dumps(fast)) == built


def test_fast_frozen_instances_stay_immutable():
    """Assigning or deleting a field of a fast_frozen instance raises FrozenInstanceError."""
    e = np.zeros(24)
    errors = fast_frozen(TaskErrors, {"e": e, "e_dot": e.copy(), "xdd_d": e.copy()})
    with pytest.raises(dataclasses.FrozenInstanceError):
        errors.e = e  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        del errors.e_dot
