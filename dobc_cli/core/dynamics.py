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

import numpy as np

from ..conventions import OUTPUT_IDX
from .compiled import njit
from .trig import sincos, sincos_lanes, sincos_small, unreduced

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


@njit(inline="always")
def rhs(vx, vy, vz, phi, theta, psi, pr, qr, rr, thrust, tphi, ttheta, tpsi, wx, wy, wz,
        m, g, kx, ky, kz, ix, iy, iz):  # pragma: no cover - jitted
    """Eqs. 8-11 on scalars: returns the derivatives of (vx, vy, vz, phi, theta, psi, p, q, r).

    The derivative of the position is the velocity. The equations are written once, in
    :func:`rhs_of`; this takes the sines and cosines of the angles (:func:`~dobc_cli.core.
    trig.sincos`) and forms the coefficients (the quotients by the mass and the inertias,
    loop-invariant: the compiler hoists them out of :func:`rk4_substeps`' loop).
    :func:`rk4_substeps` calls it (inlined into the caller by numba, so the state, parameters
    and stage values stay in registers).
    """
    sphi, cphi = sincos(phi)
    sth, cth = sincos(theta)
    sps, cps = sincos(psi)
    return rhs_of(vx, vy, vz, sphi, cphi, sth, cth, sps, cps, pr, qr, rr, thrust / m,
                  tphi / ix, ttheta / iy, tpsi / iz, wx, wy, wz, g, -kx / m, -ky / m, -kz / m,
                  (iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz)


@njit(inline="always")
def rhs_of(vx, vy, vz, sphi, cphi, sth, cth, sps, cps, pr, qr, rr, tm, ap, aq, ar, wx, wy, wz,
           g, nkx, nky, nkz, cx, cy, cz):  # pragma: no cover - jitted
    """Eqs. 8-11 with the trigonometry and the quotients formed: ``sphi, cphi`` ... the sine
    and cosine of phi, theta, psi, ``tm = T / m``, ``(ap, aq, ar) = (tau_phi / Ix,
    tau_theta / Iy, tau_psi / Iz)``, ``nk* = -k* / m``, ``cx = (Iy - Iz) / Ix``, ``cy = (Iz -
    Ix) / Iy``, ``cz = (Ix - Iy) / Iz``; returns what :func:`rhs` returns, bit for bit (the
    same operations). :func:`rk4_lanes` forms the quotients once per call and flight (they
    differ between flights, so no compiler hoists them out of a loop over the flights: ten
    divisions a stage otherwise) and takes the trigonometry that vectorises
    (:func:`~dobc_cli.core.trig.sincos_lanes`, or :func:`~dobc_cli.core.trig.sincos_small`
    where no angle needs a reduction): all three give the same bits.

    No trigonometry in here, and no switch between its forms: numba inlines a function's
    callees before it prunes the branches a constant argument rules out, so a switch here
    inlined every form at every call (three quarters of the lane body's compile time).
    """
    ax = nkx * (vx - wx) + tm * (sth * cps * cphi + sphi * sps)
    ay = nky * (vy - wy) + tm * (sth * sps * cphi - sphi * cps)
    az = nkz * (vz - wz) + tm * cphi * cth - g
    # One division per call: 1/cos(theta) multiplies instead of dividing twice.
    sec = 1.0 / cth
    tth = sth * sec
    dphi = pr + qr * tth * sphi + rr * tth * cphi
    dtheta = qr * cphi - rr * sphi
    dpsi = (qr * sphi + rr * cphi) * sec
    dp = ap + rr * qr * cx
    dq = aq + rr * pr * cy
    dr = ar + qr * pr * cz
    return ax, ay, az, dphi, dtheta, dpsi, dp, dq, dr


@njit(inline="always")
def rk4_step(x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, T, t1, t2, t3, wx, wy, wz,
             m, g, kx, ky, kz, ix, iy, iz, h):  # pragma: no cover - jitted
    """One classical RK4 step of length ``h`` [s] of eqs. 8-11 on scalars (the state, the
    wrench, the wind and the packed parameters, as :func:`rk4_substeps`); returns the new
    state as 12 floats. The one place the scalar step is written (:func:`rk4_substeps` inlines
    it; :func:`_rk4_lane_step` is its form over flights, the same operations).

    The four stages run in a loop around one :func:`rhs` (so that the compiler inlines it once,
    not four times: the inlining was 95 % of the compile time, docs/compile.md). Legend
    (classical RK4, ``x' = f(x)``, state in :data:`~dobc_cli.conventions.STATE_NAMES` order)::

        x0..x11            the state x: position 0-2, velocity 3-5, angles 6-8, rates 9-11
        s3..s11            the stage's input: x (stage 1), x + h/2 k1, x + h/2 k2, x + h k3
        k3..k11            the stage's k = f(s) rows 3-11; its position rows are s3, s4, s5
        p0..p2, q3..q11    the weighted sums k1 + 2 k2 + 2 k3 + k4 (positions, the rest)
        x <- x + h/6 (k1 + 2 k2 + 2 k3 + k4)

    Each sum is formed left to right, ``((k1 + 2 k2) + 2 k3) + k4``, and the first stage
    takes x and k1 as they are, so the results are those of the four stages written out.
    """
    hh = 0.5 * h
    h6 = h / 6.0
    s3, s4, s5, s6, s7, s8, s9, s10, s11 = x3, x4, x5, x6, x7, x8, x9, x10, x11
    k3 = k4 = k5 = k6 = k7 = k8 = k9 = k10 = k11 = 0.0
    p0 = p1 = p2 = q3 = q4 = q5 = q6 = q7 = q8 = q9 = q10 = q11 = 0.0
    for st in range(4):
        if st > 0:
            c = hh if st < 3 else h
            s3, s4, s5 = x3 + c * k3, x4 + c * k4, x5 + c * k5
            s6, s7, s8 = x6 + c * k6, x7 + c * k7, x8 + c * k8
            s9, s10, s11 = x9 + c * k9, x10 + c * k10, x11 + c * k11
        k3, k4, k5, k6, k7, k8, k9, k10, k11 = rhs(
            s3, s4, s5, s6, s7, s8, s9, s10, s11, T, t1, t2, t3, wx, wy, wz,
            m, g, kx, ky, kz, ix, iy, iz)
        if st == 0:
            p0, p1, p2 = s3, s4, s5
            q3, q4, q5, q6, q7, q8, q9, q10, q11 = k3, k4, k5, k6, k7, k8, k9, k10, k11
        else:
            # Weight 2 for stages 2 and 3, 1 for stage 4 (1.0 * v is v exactly).
            w = 2.0 if st < 3 else 1.0
            p0, p1, p2 = p0 + w * s3, p1 + w * s4, p2 + w * s5
            q3, q4, q5 = q3 + w * k3, q4 + w * k4, q5 + w * k5
            q6, q7, q8 = q6 + w * k6, q7 + w * k7, q8 + w * k8
            q9, q10, q11 = q9 + w * k9, q10 + w * k10, q11 + w * k11
    return (x0 + h6 * p0, x1 + h6 * p1, x2 + h6 * p2, x3 + h6 * q3, x4 + h6 * q4,
            x5 + h6 * q5, x6 + h6 * q6, x7 + h6 * q7, x8 + h6 * q8, x9 + h6 * q9,
            x10 + h6 * q10, x11 + h6 * q11)


@njit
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
#: Rows of that buffer: the state (0-11), the stage's k rows 3-11 (12-20), the weighted sums of
#: the position rows (21-23), the wrench (24-27), the wind (28-30), the packed parameters
#: (31-38), the weighted sums of k rows 3-11 (39-47), and the quotients of :func:`rhs_of`
#: (48-57: tm, ap, aq, ar, nkx, nky, nkz, cx, cy, cz), formed by :func:`rk4_lanes`.
LANE_ROWS = 58


@njit(error_model="numpy")
def _lane_stage(S, nb, c, w, first, trig):  # pragma: no cover - jitted
    """One RK4 stage of flights ``0..nb-1`` of ``S`` (:func:`_rk4_lane_step`): its input
    ``x + c k`` (``x`` itself for the ``first``), its ``k`` and the weighted sums (started by the
    first stage, ``w`` after). ``trig``: the trigonometry (1 any angle, 2 all of this stage's
    angles unreduced).

    Called with constant ``first`` and ``trig``, which numba types as literals: one compiled
    specialisation per combination, the other branches pruned before anything is inlined
    (as one function inlined four times into its caller, the inlining took 47 of the lane
    body's 65 s of compiling, docs/compile.md)."""
    L = LANES
    for b in range(nb):
        # Unpacked by name: a tuple indexed in a loop compiles to a switch (no vectorising).
        if first:
            s3, s4, s5 = S[3 * L + b], S[4 * L + b], S[5 * L + b]
            s6, s7, s8 = S[6 * L + b], S[7 * L + b], S[8 * L + b]
            s9, s10, s11 = S[9 * L + b], S[10 * L + b], S[11 * L + b]
        else:
            s3 = S[3 * L + b] + c * S[12 * L + b]
            s4 = S[4 * L + b] + c * S[13 * L + b]
            s5 = S[5 * L + b] + c * S[14 * L + b]
            s6 = S[6 * L + b] + c * S[15 * L + b]
            s7 = S[7 * L + b] + c * S[16 * L + b]
            s8 = S[8 * L + b] + c * S[17 * L + b]
            s9 = S[9 * L + b] + c * S[18 * L + b]
            s10 = S[10 * L + b] + c * S[19 * L + b]
            s11 = S[11 * L + b] + c * S[20 * L + b]
        if trig == 2:
            sphi, cphi = sincos_small(s6)
            sth, cth = sincos_small(s7)
            sps, cps = sincos_small(s8)
        else:
            sphi, cphi = sincos_lanes(s6)
            sth, cth = sincos_lanes(s7)
            sps, cps = sincos_lanes(s8)
        k3, k4, k5, k6, k7, k8, k9, k10, k11 = rhs_of(
            s3, s4, s5, sphi, cphi, sth, cth, sps, cps, s9, s10, s11, S[48 * L + b],
            S[49 * L + b], S[50 * L + b], S[51 * L + b], S[28 * L + b], S[29 * L + b],
            S[30 * L + b], S[32 * L + b], S[52 * L + b], S[53 * L + b], S[54 * L + b],
            S[55 * L + b], S[56 * L + b], S[57 * L + b])
        S[12 * L + b], S[13 * L + b], S[14 * L + b] = k3, k4, k5
        S[15 * L + b], S[16 * L + b], S[17 * L + b] = k6, k7, k8
        S[18 * L + b], S[19 * L + b], S[20 * L + b] = k9, k10, k11
        if first:
            S[21 * L + b], S[22 * L + b], S[23 * L + b] = s3, s4, s5
            S[39 * L + b], S[40 * L + b], S[41 * L + b] = k3, k4, k5
            S[42 * L + b], S[43 * L + b], S[44 * L + b] = k6, k7, k8
            S[45 * L + b], S[46 * L + b], S[47 * L + b] = k9, k10, k11
        else:
            S[21 * L + b] = S[21 * L + b] + w * s3
            S[22 * L + b] = S[22 * L + b] + w * s4
            S[23 * L + b] = S[23 * L + b] + w * s5
            S[39 * L + b] = S[39 * L + b] + w * k3
            S[40 * L + b] = S[40 * L + b] + w * k4
            S[41 * L + b] = S[41 * L + b] + w * k5
            S[42 * L + b] = S[42 * L + b] + w * k6
            S[43 * L + b] = S[43 * L + b] + w * k7
            S[44 * L + b] = S[44 * L + b] + w * k8
            S[45 * L + b] = S[45 * L + b] + w * k9
            S[46 * L + b] = S[46 * L + b] + w * k10
            S[47 * L + b] = S[47 * L + b] + w * k11


@njit(inline="always")
def _stage_unreduced(S, nb, c, first):  # pragma: no cover - jitted
    """Whether every angle of the stage's input (:func:`_lane_stage`) of flights ``0..nb-1``
    is unreduced (:func:`~dobc_cli.core.trig.unreduced`): counted without an early exit, so
    that the loop vectorises."""
    L = LANES
    out = 0
    for b in range(nb):
        for a in range(6, 9):
            ang = S[a * L + b] if first else S[a * L + b] + c * S[(9 + a) * L + b]
            if not unreduced(ang):
                out += 1
    return out == 0


@njit(error_model="numpy")
def _rk4_lane_step(S, h, nb):  # pragma: no cover - jitted
    """One RK4 step of flights ``0..nb-1`` of the buffer ``S`` (:func:`rk4_lanes`), in place:
    :func:`rk4_step`'s operations, a stage at a time for every flight. One flat buffer with a
    constant row stride, so that LLVM proves the rows apart without run-time checks and
    vectorises each loop over the flights (with the ``numpy`` error model, as a division by
    zero raising would be an exit from the loop). A stage whose angles are all below pi/4 (a
    flight near hover) runs the trigonometry without its reduction: the same bits, about a
    quarter fewer operations."""
    L = LANES
    hh = 0.5 * h
    h6 = h / 6.0
    if _stage_unreduced(S, nb, 0.0, True):
        _lane_stage(S, nb, 0.0, 1.0, True, 2)
    else:
        _lane_stage(S, nb, 0.0, 1.0, True, 1)
    for st in range(1, 4):
        c = hh if st < 3 else h
        w = 2.0 if st < 3 else 1.0
        if _stage_unreduced(S, nb, c, False):
            _lane_stage(S, nb, c, w, False, 2)
        else:
            _lane_stage(S, nb, c, w, False, 1)
    for b in range(nb):
        for a in range(3):
            S[a * L + b] = S[a * L + b] + h6 * S[(21 + a) * L + b]
        for a in range(3, 12):
            S[a * L + b] = S[a * L + b] + h6 * S[(36 + a) * L + b]


@njit(error_model="numpy")
def rk4_lanes(S, h, n, nb):  # pragma: no cover - jitted
    """:func:`rk4_substeps` for ``nb <= LANES`` flights at once, bit for bit.

    ``S`` is a flat buffer of ``LANE_ROWS * LANES`` floats, row ``k`` of flight ``b`` at
    ``S[k * LANES + b]`` (rows: :data:`LANE_ROWS`); the caller fills the state, wrench, wind and
    parameters; on return rows 0-11 hold the state after ``n h`` seconds [s].
    """
    L = LANES
    for b in range(nb):
        # rhs' quotients, as rhs forms them (params 31-38: m, g, kx, ky, kz, ix, iy, iz).
        m, kx, ky, kz = S[31 * L + b], S[33 * L + b], S[34 * L + b], S[35 * L + b]
        ix, iy, iz = S[36 * L + b], S[37 * L + b], S[38 * L + b]
        S[48 * L + b] = S[24 * L + b] / m
        S[49 * L + b] = S[25 * L + b] / ix
        S[50 * L + b] = S[26 * L + b] / iy
        S[51 * L + b] = S[27 * L + b] / iz
        S[52 * L + b], S[53 * L + b], S[54 * L + b] = -kx / m, -ky / m, -kz / m
        S[55 * L + b] = (iy - iz) / ix
        S[56 * L + b] = (iz - ix) / iy
        S[57 * L + b] = (ix - iy) / iz
    for _ in range(n):
        _rk4_lane_step(S, h, nb)
