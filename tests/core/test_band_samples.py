"""The banded patterns' integer division of lane numbers (a double-precision quotient, corrected)
against numpy's integer division."""

from __future__ import annotations

import mitsuba as mi
import numpy as np
import pytest

import whitted_plugin  # noqa: F401  (sets the variant)
from whitted_plugin.sampling.banded import _divmod


@pytest.mark.parametrize("b", [1, 3, 4, 7, 512, 513, 1920 * 16, 2**20 + 1, 2**31 - 1])
def test_divmod_equals_integer_division(b):
    rng = np.random.default_rng(b)
    near = np.arange(-2, 3) + b * np.array([1, 2, (2**31 - 1) // b])[:, None]
    a = np.concatenate([np.arange(20000), rng.integers(0, 2**31 - 1, 20000), near.ravel()])
    a = a[(a >= 0) & (a < 2**31)].astype(np.int32)
    q, r = _divmod(mi.Int32(a), b)
    assert np.array_equal(np.array(q), a // b)
    assert np.array_equal(np.array(r), a % b)
