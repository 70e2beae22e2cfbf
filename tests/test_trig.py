"""dobc_cli.trig.sincos against the C library (glibc rounds sin and cos correctly): within the
ulp bounds its docstring states, exact at the quadrant points, NaN for NaN and infinities."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dobc_cli.trig import sincos


@numba.njit(cache=True)
def _many(xs, s, c):  # pragma: no cover - jitted
    for i in range(xs.size):
        s[i], c[i] = sincos(xs[i])


def _ulps(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(got - ref) / np.spacing(np.abs(ref))))


@pytest.mark.parametrize("bound, ulps", [(0.8, 1), (4.0, 1), (100.0, 1), (1e6, 2)])
def test_within_the_stated_ulps_of_the_c_library(bound, ulps):
    xs = np.random.default_rng(7).uniform(-bound, bound, 200_000)
    s, c = np.empty_like(xs), np.empty_like(xs)
    _many(xs, s, c)
    assert _ulps(s, np.sin(xs)) <= ulps
    assert _ulps(c, np.cos(xs)) <= ulps
    assert np.max(np.abs(s - np.sin(xs))) <= 1.2e-16
    assert np.max(np.abs(c - np.cos(xs))) <= 1.2e-16


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-100.0, max_value=100.0, allow_nan=False))
def test_any_angle_within_one_ulp(x):
    s, c = sincos(x)
    assert abs(s - math.sin(x)) <= math.ulp(math.sin(x))
    assert abs(c - math.cos(x)) <= math.ulp(math.cos(x))


def test_exact_points_and_non_finite_input():
    assert sincos(0.0) == (0.0, 1.0)
    assert sincos(-0.0)[0] == 0.0
    for k in range(-8, 9):  # quadrant selection: the signs at multiples of pi/2
        s, c = sincos(k * math.pi / 2)
        assert (round(s), round(c)) == (round(math.sin(k * math.pi / 2)),
                                        round(math.cos(k * math.pi / 2)))
    for x in (math.nan, math.inf, -math.inf):
        assert all(math.isnan(v) for v in sincos(x))
