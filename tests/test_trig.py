"""dobc_cli.core.trig.sincos against the C library (glibc rounds sin and cos correctly): within the
ulp bounds its docstring states, exact at the quadrant points, NaN for NaN and infinities."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dobc_cli.core.trig import sincos, sincos_lanes


@numba.njit(cache=True)
def _many(xs, s, c):  # pragma: no cover - jitted
    for i in range(xs.size):
        s[i], c[i] = sincos(xs[i])


@numba.njit(cache=True)
def _many_lanes(xs, s, c):  # pragma: no cover - jitted
    for i in range(xs.size):
        s[i], c[i] = sincos_lanes(xs[i])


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


def test_the_branch_free_form_gives_the_same_bits():
    # sincos skips the reduction where it is exact (n = 0); the boundary x 2/pi + 1/2 = 1 too.
    q = np.pi / 4
    edge = np.concatenate([np.nextafter(q, 0) - np.arange(50) * 1e-17,
                           q + np.arange(-50, 50) * 2e-17])
    rng = np.random.default_rng(3)
    xs = np.concatenate([rng.normal(0, 0.5, 100_000), rng.uniform(-50, 50, 100_000), edge,
                         -edge, [0.0, -0.0]])
    a, b = (np.empty_like(xs) for _ in range(2))
    c, d = (np.empty_like(xs) for _ in range(2))
    _many(xs, a, b)
    _many_lanes(xs, c, d)
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(b, d)
    assert np.array_equal(np.signbit(a), np.signbit(c))


def test_beyond_the_exact_reduction_is_nan_not_a_wrong_value():
    # The Cody-Waite reduction is exact below 2^20 quadrants; past it the result is NaN (a
    # diverged attitude), never a finite value outside [-1, 1].
    from dobc_cli.core.trig import sincos, sincos_lanes

    for x in (1.7e6, -2e6, 1e22, 1e300, float("inf"), float("nan")):
        for f in (sincos, sincos_lanes):
            s, c = f(x)
            assert math.isnan(s) and math.isnan(c), (f, x)
    s, c = sincos(1.6e6)
    assert abs(s - math.sin(1.6e6)) < 1e-9 and abs(c - math.cos(1.6e6)) < 1e-9
