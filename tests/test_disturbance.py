"""D(z^-1) polynomials and the input disturbance of eq. 15 against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dobc_cli.disturbance import _recursion, d_coefficients, input_disturbance


def test_named_polynomials():
    w = 0.05
    np.testing.assert_allclose(d_coefficients("integrator", w), [1, -1])
    np.testing.assert_allclose(d_coefficients("sinusoidal", w), [1, -2 * math.cos(w), 1])
    np.testing.assert_allclose(d_coefficients("double_integrator", w), [1, -2, 1])
    np.testing.assert_allclose(d_coefficients("integrator_sinusoidal", w),
                               np.convolve([1, -1], [1, -2 * math.cos(w), 1]))
    np.testing.assert_allclose(d_coefficients((1.0, 0.5), w), [1, 0.5])
    with pytest.raises(ValueError, match="unknown D kind"):
        d_coefficients("sinus", w)


def test_sinusoidal_impulse_response_closed_form():
    # v = z^-1 eps / (1 - 2 cos w z^-1 + z^-2): an impulse at i = 0 gives v(i) = sin(i w)/sin w.
    w = 0.05
    eps = np.zeros((400, 1))
    eps[0, 0] = 1.0
    v = _recursion(d_coefficients("sinusoidal", w), eps)[:, 0]
    i = np.arange(400)
    np.testing.assert_allclose(v, np.sin(i * w) / math.sin(w), atol=1e-10)


def test_integrator_of_constant_is_a_ramp():
    eps = np.full((50, 4), 0.2)
    v = _recursion(d_coefficients("integrator", 0.05), eps)
    np.testing.assert_allclose(v[:, 2], 0.2 * np.arange(50), atol=1e-14)


def test_matches_lfilter():
    from scipy.signal import lfilter

    rng = np.random.default_rng(1)
    eps = rng.standard_normal((900, 4))
    for kind in ("integrator", "sinusoidal", "integrator_sinusoidal", "double_integrator"):
        d = d_coefficients(kind, 0.05)
        ref = lfilter([0.0, 1.0], d, eps, axis=0)
        np.testing.assert_allclose(_recursion(d, eps), ref, rtol=0,
                                   atol=1e-10 * np.abs(ref).max())


def test_input_disturbance_components_and_seed():
    d = d_coefficients("integrator", 0.05)
    v = input_disturbance(d, np.zeros(4), np.array([1.0, 0, 0, 0]), 100, 0.02,
                          np.random.default_rng(0), step_time=1.0,
                          step_value=np.array([0, 2.0, 0, 0]))
    assert (v[:, 0] == 1.0).all()
    assert (v[:50, 1] == 0).all() and (v[50:, 1] == 2.0).all()
    a = input_disturbance(d, np.ones(4), np.zeros(4), 100, 0.02, np.random.default_rng(5))
    b = input_disturbance(d, np.ones(4), np.zeros(4), 100, 0.02, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
