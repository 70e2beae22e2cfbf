"""sin and cos of one angle in plain arithmetic, so that compiled loops over flights
vectorise.

``math.sin`` and ``math.cos`` compile to calls into the C library, which LLVM cannot vectorise
without a vector math library (numba's SVML needs an llvmlite built with Intel's patch; the
PyPI wheels are not: ``llvmlite.binding.targets.has_svml()`` is False even with Intel's
runtime installed). The RK4 evaluates six of them per stage, 86,400 per flight, most of a
flight's time. :func:`sincos_lanes` is fdlibm's kernels (``__kernel_sin``, ``__kernel_cos``, as
in FreeBSD's msun; the polynomials in Estrin's form) after a Cody-Waite reduction by pi/2 in
three parts, the quadrant chosen by selects instead of branches: pure arithmetic, which LLVM
vectorises across the flights of a batch. :func:`sincos`, for the scalar kernels, skips the
reduction where it is exact (``|x| < pi/4``): the same bits by a shorter chain.

Accuracy (measured against glibc 2.36, which rounds correctly, over 2 million uniform samples
per range; ``tests/test_trig.py`` checks 200,000): within 1 ulp for ``|x| <= 100`` rad, 2 ulp
up to ``1e6`` rad, at most 1.1e-16 absolute; 3 to 20 % of results (by range) differ from
glibc's in the last bit. The reduction is exact while ``|x| * 2/pi < 2^20`` (about 1.6e6 rad);
beyond it both functions return NaN rather than a wrong value, so a flight whose attitude got
there (it has diverged long before) is reported as a non-finite state. NaN and infinities give
NaN, as the C library.

Both flight kernels (single and batched) take their trigonometry from here through
:func:`dobc_cli.core.dynamics.rhs`, so they agree bit for bit.
"""

from __future__ import annotations

import numpy as np

from .compiled import njit

_INVPIO2 = 6.36619772367581382433e-01  # 2/pi
#: Quadrant count from which the reduction is inexact (|x| >= 2^20 pi/2 ~ 1.6e6 rad).
_N_EXACT = 1048576.0
# pi/2 in three parts of 33 bits: n * _PIO2_1 and n * _PIO2_2 are exact for |n| < 2^20.
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
# fdlibm k_sin.c: sin(y) ~ y + y^3 (S1 + y^2 S2 + ...) on [-pi/4, pi/4].
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
# fdlibm k_cos.c (FreeBSD's branch-free form).
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit(inline="always")
def _kernels(y):  # pragma: no cover - jitted
    """fdlibm's sin and cos polynomials of a reduced angle ``|y| <= pi/4`` [rad]."""
    z = y * y
    z2 = z * z
    # Estrin's form (pairs, then powers of z^2): a shorter chain of dependent operations
    # than Horner's, which bounds the scalar kernel's latency.
    s = y + (z * y) * ((_S1 + z * _S2) + z2 * ((_S3 + z * _S4) + z2 * (_S5 + z * _S6)))
    r = z * ((_C1 + z * _C2) + z2 * ((_C3 + z * _C4) + z2 * (_C5 + z * _C6)))
    hz = 0.5 * z
    w = 1.0 - hz
    return s, w + (((1.0 - w) - hz) + z * r)


@njit(inline="always")
def sincos_lanes(x):  # pragma: no cover - jitted
    """:func:`sincos` without its branch: pure arithmetic, which vectorises over the flights
    of a batch (:func:`dobc_cli.core.dynamics.rk4_lanes`); equal to it bit for bit."""
    # n = round(x 2/pi) (floor of x + 1/2: ties do not matter, either quadrant is exact).
    n = np.floor(x * _INVPIO2 + 0.5)  # a float: no int conversion to overflow
    s, c = _kernels(((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3)
    q = n - 4.0 * np.floor(0.25 * n)  # the quadrant, 0..3 (exact: n is an integer)
    sn = s if q == 0.0 else (c if q == 1.0 else (-s if q == 2.0 else -c))
    cs = c if q == 0.0 else (-s if q == 1.0 else (-c if q == 2.0 else s))
    # Past 2^20 quadrants the three-part reduction is no longer exact and its result can leave
    # [-1, 1]: NaN there, never a wrong finite value (the flight is reported non-finite).
    big = abs(n) >= _N_EXACT
    return (np.nan if big else sn), (np.nan if big else cs)


@njit(inline="always")
def unreduced(x):  # pragma: no cover - jitted
    """Whether :func:`sincos` of ``x`` [rad] takes no reduction (quadrant 0, ``|x| < pi/4``
    as rounded): there :func:`sincos_lanes` and :func:`sincos_small` give its bits too."""
    t = x * _INVPIO2 + 0.5
    return 0.0 <= t < 1.0


@njit(inline="always")
def sincos(x):  # pragma: no cover - jitted
    """``(sin(x), cos(x))`` of an angle ``x`` [rad], within 1 ulp of the C library's for
    ``|x| <= 100`` (module docstring).

    Parameters
    ----------
    x : float
        Angle [rad].

    Returns
    -------
    tuple of 2 float
        sin(x), cos(x).
    """
    if unreduced(x):
        # n = 0, where :func:`sincos_lanes` reduces exactly (x - 0 = x, quadrant 0): the
        # same bits by a shorter chain, for the common small angle of the scalar kernel.
        return _kernels(x)
    return sincos_lanes(x)


@njit(inline="always")
def sincos_small(x):  # pragma: no cover - jitted
    """:func:`sincos` of an ``x`` for which :func:`unreduced` holds: the polynomials alone,
    branch-free (a loop over flights whose angles are all unreduced vectorises it)."""
    return _kernels(x)
