"""Quadrotor dynamics: the 6-DOF model (paper eqs. 8-11), its hover linearisation and ZOH.

State order everywhere (design model and true plant): ``x, y, z, vx, vy, vz, phi, theta, psi,
p, q, r`` -- world-frame position [m] and velocity [m/s], ZYX Euler angles [rad], body rates
[rad/s]. Inputs: total thrust ``T`` [N] and body torques ``tau_phi, tau_theta, tau_psi`` [N m].
Wind enters through the drag on the air-relative velocity, ``-k/m (v - v_wind)``.

The scalar kernels (:func:`rhs`, :func:`rk4_substeps`) are
written for numba: no allocation, no Python objects, parameters packed in one float array
(:func:`pack_params`). They run as plain Python too (slowly, e.g. under ``NUMBA_DISABLE_JIT=1``),
which is how their tests can step through them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..conventions import OUTPUT_IDX
from .trig import sincos, sincos_lanes

#: Indices of the packed parameter vector used by the kernels.
P_M, P_G, P_KX, P_KY, P_KZ, P_IX, P_IY, P_IZ = range(8)


def pack_params(mass: float, g: float, inertia: tuple, drag: tuple) -> np.ndarray:
    """Pack vehicle parameters for the kernels.

    Parameters
    ----------
    mass : float
        m [kg].
    g : float
        Gravity [m/s^2].
    inertia : tuple of 3 float
        (Ix, Iy, Iz) [kg m^2].
    drag : tuple of 3 float
        (kx, ky, kz) [N s/m].
    """
    return np.array([mass, g, *drag, *inertia], dtype=np.float64)


def linearise_hover(mass: float, g: float, inertia: tuple, drag: tuple, psi0: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Jacobian linearisation at hover of eqs. 8-11, at the yaw ``psi0`` [rad] (default 0).

    At a yaw psi0 the tilt couples into the world-frame accelerations rotated by psi0:
    ``vx' = g (theta cos psi0 + phi sin psi0)``, ``vy' = g (theta sin psi0 - phi cos psi0)``.

    Returns
    -------
    Ac : (12, 12) ndarray
        State matrix [1/s].
    Bc : (12, 4) ndarray
        Input matrix for the thrust *deviation* from ``m g`` and the torques.
    Cc : (4, 12) ndarray
        Output matrix selecting x, y, z, psi.
    Ec : (12, 3) ndarray
        Wind-velocity input matrix (drag on the air-relative velocity).
    """
    kx, ky, kz = drag
    ix, iy, iz = inertia
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    E = np.zeros((12, 3))
    A[0, 3] = A[1, 4] = A[2, 5] = 1.0
    A[3, 3], A[4, 4], A[5, 5] = -kx / mass, -ky / mass, -kz / mass
    c, s = math.cos(psi0), math.sin(psi0)
    A[3, 7], A[3, 6] = g * c, g * s  # vx' = g theta at psi0 = 0
    A[4, 7], A[4, 6] = g * s, -g * c  # vy' = -g phi at psi0 = 0
    A[6, 9] = A[7, 10] = A[8, 11] = 1.0
    B[5, 0] = 1.0 / mass
    B[9, 1], B[10, 2], B[11, 3] = 1.0 / ix, 1.0 / iy, 1.0 / iz
    E[3, 0], E[4, 1], E[5, 2] = kx / mass, ky / mass, kz / mass
    C = np.zeros((4, 12))
    for row, col in enumerate(OUTPUT_IDX):
        C[row, col] = 1.0
    return A, B, C, E


def zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation via the matrix exponential of ``[[A, B], [0, 0]]``.

    Parameters
    ----------
    Ac : (n, n) ndarray
    Bc : (n, m) ndarray
    Ts : float
        Sampling period [s].
    """
    from scipy.linalg import expm

    n, m = Bc.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ac
    M[:n, n:] = Bc
    E = expm(M * Ts)
    return E[:n, :n], E[:n, n:]


@numba.njit(cache=True, inline="always")
def rhs(vx, vy, vz, phi, theta, psi, pr, qr, rr, thrust, tphi, ttheta, tpsi, wx, wy, wz,
        m, g, kx, ky, kz, ix, iy, iz, lanes=False):  # pragma: no cover - jitted
    """Eqs. 8-11 on scalars: returns the derivatives of (vx, vy, vz, phi, theta, psi, p, q, r).

    The derivative of the position is the velocity. This is the one place the equations are
    written; :func:`rk4_substeps` calls it (inlined into the caller by numba,
    so the state, parameters and stage values stay in registers).
    """
    # trig rather than math.sin/cos: its branch-free form vectorises over flights (``lanes``,
    # a constant where inlined, so the compiler keeps one branch); both give the same bits.
    if lanes:
        sphi, cphi = sincos_lanes(phi)
        sth, cth = sincos_lanes(theta)
        sps, cps = sincos_lanes(psi)
    else:
        sphi, cphi = sincos(phi)
        sth, cth = sincos(theta)
        sps, cps = sincos(psi)
    tm = thrust / m
    ax = -kx / m * (vx - wx) + tm * (sth * cps * cphi + sphi * sps)
    ay = -ky / m * (vy - wy) + tm * (sth * sps * cphi - sphi * cps)
    az = -kz / m * (vz - wz) + tm * cphi * cth - g
    # One division per call: 1/cos(theta) and the inertia ratios (loop-invariant, hoisted
    # by the compiler) multiply instead of dividing (a division costs several multiplies).
    sec = 1.0 / cth
    tth = sth * sec
    dphi = pr + qr * tth * sphi + rr * tth * cphi
    dtheta = qr * cphi - rr * sphi
    dpsi = (qr * sphi + rr * cphi) * sec
    dp = tphi / ix + rr * qr * ((iy - iz) / ix)
    dq = ttheta / iy + rr * pr * ((iz - ix) / iy)
    dr = tpsi / iz + qr * pr * ((ix - iy) / iz)
    return ax, ay, az, dphi, dtheta, dpsi, dp, dq, dr


@numba.njit(cache=True, inline="always")
def rk4_step(x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, T, t1, t2, t3, wx, wy, wz,
             m, g, kx, ky, kz, ix, iy, iz, h, lanes=False):  # pragma: no cover - jitted
    """One classical RK4 step of length ``h`` [s] of eqs. 8-11 on scalars (the state, the
    wrench, the wind and the packed parameters, as :func:`rk4_substeps`); returns the new
    state as 12 floats. The one place the step is written: :func:`rk4_substeps` and
    :func:`rk4_lanes` (``lanes=True``: the branch-free trigonometry) inline it.

    Legend of the scalars below (classical RK4, ``x' = f(x)``, state in
    :data:`~dobc_cli.conventions.STATE_NAMES` order)::

        x0..x11            the state x: position 0-2, velocity 3-5, angles 6-8, rates 9-11
        a3..a11            k1 = f(x)            rows 3-11 (rates of velocity, angles, body rates)
        v3, v4, v5         velocity at stage 2  (x + h/2 k1); k1's position rows are x3, x4, x5
        b3..b11            k2 = f(x + h/2 k1)   whose position rows are v3, v4, v5
        w3, w4, w5         velocity at stage 3  (x + h/2 k2)
        c3..c11            k3 = f(x + h/2 k2)   position rows w3, w4, w5
        z3, z4, z5         velocity at stage 4  (x + h k3)
        d3..d11            k4 = f(x + h k3)     position rows z3, z4, z5
        x <- x + h/6 (k1 + 2 k2 + 2 k3 + k4)
    """
    hh = 0.5 * h
    h6 = h / 6.0
    # k1 = f(x); the position rows of each k are the stage velocities (v_, w_, z_ below).
    a3, a4, a5, a6, a7, a8, a9, a10, a11 = rhs(
        x3, x4, x5, x6, x7, x8, x9, x10, x11, T, t1, t2, t3, wx, wy, wz,
        m, g, kx, ky, kz, ix, iy, iz, lanes)
    v3, v4, v5 = x3 + hh * a3, x4 + hh * a4, x5 + hh * a5
    b3, b4, b5, b6, b7, b8, b9, b10, b11 = rhs(
        v3, v4, v5, x6 + hh * a6, x7 + hh * a7, x8 + hh * a8,
        x9 + hh * a9, x10 + hh * a10, x11 + hh * a11, T, t1, t2, t3, wx, wy, wz,
        m, g, kx, ky, kz, ix, iy, iz, lanes)
    w3, w4, w5 = x3 + hh * b3, x4 + hh * b4, x5 + hh * b5
    c3, c4, c5, c6, c7, c8, c9, c10, c11 = rhs(
        w3, w4, w5, x6 + hh * b6, x7 + hh * b7, x8 + hh * b8,
        x9 + hh * b9, x10 + hh * b10, x11 + hh * b11, T, t1, t2, t3, wx, wy, wz,
        m, g, kx, ky, kz, ix, iy, iz, lanes)
    z3, z4, z5 = x3 + h * c3, x4 + h * c4, x5 + h * c5
    d3, d4, d5, d6, d7, d8, d9, d10, d11 = rhs(
        z3, z4, z5, x6 + h * c6, x7 + h * c7, x8 + h * c8,
        x9 + h * c9, x10 + h * c10, x11 + h * c11, T, t1, t2, t3, wx, wy, wz,
        m, g, kx, ky, kz, ix, iy, iz, lanes)
    x0 = x0 + h6 * (x3 + 2.0 * v3 + 2.0 * w3 + z3)
    x1 = x1 + h6 * (x4 + 2.0 * v4 + 2.0 * w4 + z4)
    x2 = x2 + h6 * (x5 + 2.0 * v5 + 2.0 * w5 + z5)
    x3 = x3 + h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
    x4 = x4 + h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
    x5 = x5 + h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
    x6 = x6 + h6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
    x7 = x7 + h6 * (a7 + 2.0 * b7 + 2.0 * c7 + d7)
    x8 = x8 + h6 * (a8 + 2.0 * b8 + 2.0 * c8 + d8)
    x9 = x9 + h6 * (a9 + 2.0 * b9 + 2.0 * c9 + d9)
    x10 = x10 + h6 * (a10 + 2.0 * b10 + 2.0 * c10 + d10)
    x11 = x11 + h6 * (a11 + 2.0 * b11 + 2.0 * c11 + d11)
    return x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11


@numba.njit(cache=True)
def rk4_substeps(s, wrench, wind, p, h, n):  # pragma: no cover - jitted
    """``n`` classical RK4 steps of length ``h`` [s] of eqs. 8-11, wrench and wind held.

    Parameters
    ----------
    s : tuple of 12 float
        State (module docstring order).
    wrench : tuple of 4 float
        (T [N], tau_phi, tau_theta, tau_psi [N m]).
    wind : tuple of 3 float
        Wind velocity, world frame [m/s].
    p : tuple of 8 float
        Packed parameters (:func:`pack_params` order).

    Returns
    -------
    tuple of 12 float
        The state after ``n h`` seconds.

    Scalars and tuples only: an array argument of a function called once per sample costs
    an atomic reference-count increment and decrement per call unless numba's pruning of them
    succeeds, which it does not reliably (they were a third of the kernel's time). Between the
    stages the state lives in scalars (no scratch arrays).
    """
    m, g, kx, ky, kz, ix, iy, iz = p
    T, t1, t2, t3 = wrench
    wx, wy, wz = wind
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = s
    for _ in range(n):
        x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = rk4_step(
            x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, T, t1, t2, t3, wx, wy, wz,
            m, g, kx, ky, kz, ix, iy, iz, h)
    return x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11


#: Lanes of :func:`rk4_lanes`' buffer: flights of one batch at most (a compile-time stride).
LANES = 64
#: Rows of that buffer: the state (0-11), the next state (12-23), the wrench (24-27), the wind
#: (28-30) and the packed parameters (31-38).
LANE_ROWS = 39


@numba.njit(cache=True, error_model="numpy")
def _rk4_lane_step(S, h, nb):  # pragma: no cover - jitted
    """One RK4 step of flights ``0..nb-1`` of the buffer ``S`` (:func:`rk4_lanes`): rows 0-11
    in, rows 12-23 out. One flat buffer with a constant row stride, so that LLVM proves the
    rows apart without run-time checks and vectorises the loop over the flights (with the
    ``numpy`` error model, as a division by zero raising would be an exit from the loop)."""
    L = LANES
    for b in range(nb):
        # Unpacked by name: a tuple indexed in a loop compiles to a switch (no vectorising).
        y0, y1, y2, y3, y4, y5, y6, y7, y8, y9, y10, y11 = rk4_step(
            S[b], S[L + b], S[2 * L + b], S[3 * L + b], S[4 * L + b], S[5 * L + b],
            S[6 * L + b], S[7 * L + b], S[8 * L + b], S[9 * L + b], S[10 * L + b],
            S[11 * L + b], S[24 * L + b], S[25 * L + b], S[26 * L + b], S[27 * L + b],
            S[28 * L + b], S[29 * L + b], S[30 * L + b], S[31 * L + b], S[32 * L + b],
            S[33 * L + b], S[34 * L + b], S[35 * L + b], S[36 * L + b], S[37 * L + b],
            S[38 * L + b], h, True)
        S[12 * L + b], S[13 * L + b], S[14 * L + b], S[15 * L + b] = y0, y1, y2, y3
        S[16 * L + b], S[17 * L + b], S[18 * L + b], S[19 * L + b] = y4, y5, y6, y7
        S[20 * L + b], S[21 * L + b], S[22 * L + b], S[23 * L + b] = y8, y9, y10, y11


@numba.njit(cache=True)
def rk4_lanes(S, h, n, nb):  # pragma: no cover - jitted
    """:func:`rk4_substeps` for ``nb <= LANES`` flights at once, bit for bit.

    ``S`` is a flat buffer of ``LANE_ROWS * LANES`` floats, row ``k`` of flight ``b`` at
    ``S[k * LANES + b]`` (rows: :data:`LANE_ROWS`); the caller fills the state, wrench, wind and
    parameters; on return rows 0-11 hold the state after ``n h`` seconds [s].
    """
    L = LANES
    for _ in range(n):
        _rk4_lane_step(S, h, nb)
        for j in range(12 * L):
            S[j] = S[12 * L + j]
