"""Pinned calls: compiled code called on arguments unboxed once (``model.fastcall.Pinned``)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from swarm_forage.model.fastcall import Pinned
from swarm_forage.model.jit import PLAIN_PYTHON
from swarm_forage.model.state import Sight


@numba.njit(_nrt=False)
def _add_and_total(values, step, sight):
    """Add ``step`` and sight.free to every value, in place; the total after."""
    if step < 0:
        raise ValueError("a negative step")
    total = 0.0
    for k in range(values.shape[0]):
        values[k] += step + sight.free
        total += values[k]
    return total


def _sight(free: int) -> Sight:
    return Sight((1, 2, 3, 4), (5, 6, 7, 8), (0, 0, 1, 1), free)


def test_a_pinned_call_is_the_call_on_its_arguments_and_writes_them_in_place():
    values = np.arange(4.0)
    pinned = Pinned(_add_and_total, values, 2.0, _sight(1))
    assert pinned.call() == 0 + 1 + 2 + 3 + 4 * 3.0
    assert pinned.call() == 6 + 4 * 6.0  # the same array, written twice
    assert np.array_equal(values, np.arange(4.0) + 6)


def test_holding_new_arguments_calls_on_them_and_the_types_must_stay():
    first, second = np.zeros(3), np.ones(3)
    pinned = Pinned(_add_and_total, first, 1.0, _sight(0))
    pinned.hold(second, 0.5, _sight(2))
    assert pinned.call() == 3 * 3.5
    assert np.array_equal(first, np.zeros(3)) and np.array_equal(second, np.full(3, 3.5))
    if not PLAIN_PYTHON:
        with pytest.raises(TypeError, match="keep their types"):
            pinned.hold(np.zeros(3, dtype=np.int64), 0.5, _sight(2))


def test_an_error_in_the_compiled_code_is_raised_by_the_pinned_call():
    pinned = Pinned(_add_and_total, np.zeros(2), -1.0, _sight(0))
    with pytest.raises(ValueError, match="a negative step"):
        pinned.call()
