"""The per-sample helpers of the compiled closed loop (the loop body is :mod:`.loop`).

Rotor mixing and limits (:func:`mix_clip`, :func:`mix_speeds`, :func:`speeds_wrench`), the motor
lag (:func:`lag`, :func:`motor_sample`), the sensor's held sample (:func:`measured_index`), the
applied wrench (:func:`applied_wrench`), the divergence checks (:func:`check_state`), the cascade
PID (:func:`pid_law`) and the sparse rows of the loop's matrices (:func:`sparse_rows`). They take
and return scalars and tuples only (see :func:`dobc_cli.core.dynamics.rk4_substeps` on
reference counting); their names and signatures are stable (a plug-in's Python harness calls
them). :func:`dobc_cli.core.loop.flights` is their one compiled caller.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import (
    PHI,
    THETA,
    X,
    Y,
    Z,
)
from .compiled import njit
from .dynamics import P_G, P_IX, P_IY, P_IZ, P_M, rk4_substeps

LINEAR, NONLINEAR = 0, 1
#: Controller kinds of the kernels: observer-based state feedback (DOBC, and LQR with nv = 0),
#: and the cascade PID.
OBSERVER, PID = 0, 1
PID_LEN = 11
OK, NONFINITE, TILT, POSITION = 0, 1, 2, 3
#: Frames of the observer-based controllers (``controller.frame``).
WORLD, HEADING = 0, 1
#: Entries of :attr:`LoopInputs.motor`.
MOTOR_LEN = 6


@njit
def _clip(w, lo, hi):  # pragma: no cover - jitted
    if w < lo:
        return lo, 1
    if w > hi:
        return hi, 1
    return w, 0


@njit
def mix_speeds(T, tphi, ttheta, tpsi, b, kd, d, lo, hi):  # pragma: no cover - jitted
    """Squared rotor speeds of the wrench (eq. 1 inverted), clipped to ``[lo, hi]``
    [rad^2/s^2]: ``(w1, w2, w3, w4, n_clipped)``."""
    S = T / b
    P = tphi / (d * b)
    Q = ttheta / (d * b)
    R = tpsi / kd
    w13 = 0.5 * (S + R)
    w24 = 0.5 * (S - R)
    w1, n1 = _clip(0.5 * (w13 - Q), lo, hi)
    w3, n3 = _clip(0.5 * (w13 + Q), lo, hi)
    w2, n2 = _clip(0.5 * (w24 - P), lo, hi)
    w4, n4 = _clip(0.5 * (w24 + P), lo, hi)
    return w1, w2, w3, w4, n1 + n2 + n3 + n4


@njit
def speeds_wrench(w1, w2, w3, w4, b, kd, d):  # pragma: no cover - jitted
    """Eq. 1: the wrench (T [N], tau_phi, tau_theta, tau_psi [N m]) of squared speeds w_i."""
    return (b * (w1 + w2 + w3 + w4), d * b * (w4 - w2), d * b * (w3 - w1),
            kd * (w1 + w3 - w2 - w4))


@njit
def mix_clip(T, tphi, ttheta, tpsi, b, kd, d, lo, hi):  # pragma: no cover - jitted
    """Rotor mixing of eq. 1 with speed limits: the applied wrench and the rotors at a limit.

    The total wrench (T [N], tau_phi, tau_theta, tau_psi [N m]) is inverted to squared rotor
    speeds w_i, clipped to ``[lo, hi]`` [rad^2/s^2], and mapped back with the thrust and drag
    coefficients ``b`` [N s^2], ``kd`` [N m s^2] and the arm ``d`` [m]. Returns
    ``(T, tau_phi, tau_theta, tau_psi, n_clipped)``.
    """
    w1, w2, w3, w4, nsat = mix_speeds(T, tphi, ttheta, tpsi, b, kd, d, lo, hi)
    T, t1, t2, t3 = speeds_wrench(w1, w2, w3, w4, b, kd, d)
    return T, t1, t2, t3, nsat


@njit
def lag(om, cmd, a, dmax):  # pragma: no cover - jitted
    """One exact step of ``om' = (cmd - om) / tau`` (``a = exp(-dt / tau)``), the change
    limited to ``dmax`` (rate limit times dt)."""
    dw = (cmd - om) * (1.0 - a)
    if dw > dmax:
        dw = dmax
    elif dw < -dmax:
        dw = -dmax
    return om + dw


@njit
def motor_sample(plant_kind, s, om, W, wind, prm, h, substeps, motor, rot
                 ):  # pragma: no cover - jitted
    """The plant over one sample with lagged rotor speeds (tuples in, tuples out).

    ``W``: commanded total wrench; ``om``: rotor speeds [rad/s] at the start. Per RK4 substep
    the speeds follow their commands exactly (:func:`lag`); the substep integrates the wrench
    of the speeds at its midpoint (second order, like RK4 with the input held). The linear
    plant gets the sample's mean wrench. Returns ``(state, speeds, mean wrench, n_clipped)``.
    """
    if rot[0] != 0.0:
        lo, hi = rot[4], rot[5]
    else:
        lo, hi = 0.0, math.inf
    c1, c2, c3, c4, nsat = mix_speeds(W[0], W[1], W[2], W[3], rot[1], rot[2], rot[3], lo, hi)
    c1, c2, c3, c4 = math.sqrt(c1), math.sqrt(c2), math.sqrt(c3), math.sqrt(c4)
    o1, o2, o3, o4 = om
    ah, af, dh, df = motor[1], motor[2], motor[3], motor[4]
    m0 = m1 = m2 = m3 = 0.0
    # One RK4 step per substep, the count a run-time int: a literal 1 would compile a second
    # rk4_substeps, specialised on it (docs/compile.md).
    one = 1 if substeps > 0 else 0
    for _ in range(substeps):
        q1, q2 = lag(o1, c1, ah, dh), lag(o2, c2, ah, dh)
        q3, q4 = lag(o3, c3, ah, dh), lag(o4, c4, ah, dh)
        T, t1, t2, t3 = speeds_wrench(q1 * q1, q2 * q2, q3 * q3, q4 * q4, rot[1], rot[2],
                                      rot[3])
        if plant_kind != LINEAR:
            s = rk4_substeps(s, (T, t1, t2, t3), wind, prm, h, one)
        m0, m1, m2, m3 = m0 + T, m1 + t1, m2 + t2, m3 + t3
        o1, o2 = lag(o1, c1, af, df), lag(o2, c2, af, df)
        o3, o4 = lag(o3, c3, af, df), lag(o4, c4, af, df)
    k = 1.0 / substeps
    return s, (o1, o2, o3, o4), (m0 * k, m1 * k, m2 * k, m3 * k), nsat


@njit
def measured_index(i, delay, k):  # pragma: no cover - jitted
    """The sample whose measurement the controller holds at sample ``i``: the latest
    multiple of the rate divider ``k`` at least ``delay`` samples old (0 before that)."""
    j = i - delay
    if j <= 0:
        return 0
    return (j // k) * k


@njit
def sparse_rows(M1, M2, M3):  # pragma: no cover - jitted
    """The nonzero entries of ``[M1 | M2 | M3]`` row by row, padded to a common width.

    Returns ``(col, val)``, both ``(rows, width)`` with ``width`` the most nonzeros in a row;
    row ``a`` holds its nonzeros in column order, then padding entries ``val = 0`` at column 0.

    The state-space matrices of the loop are mostly structural zeros (the hover linearisation
    couples each axis to a few states; the disturbance blocks are companion matrices), so the
    products run over the nonzeros only; the common width gives every row the same trip count,
    which the branch predictor learns (ragged rows cost a mispredicted loop exit per row).
    Dropping a zero entry drops a term ``0.0 * z`` that is exactly zero for finite ``z``, and the
    padding adds such terms after the row's own: each row is the dense row's sum of the same
    terms in the same order. (A non-finite ``z`` is a divergence, caught by the checks.)
    """
    rows = M1.shape[0]
    n1, n2, n3 = M1.shape[1], M2.shape[1], M3.shape[1]
    width = 1
    for a in range(rows):
        k = 0
        for j in range(n1):
            k += M1[a, j] != 0.0
        for j in range(n2):
            k += M2[a, j] != 0.0
        for j in range(n3):
            k += M3[a, j] != 0.0
        width = max(width, k)
    col = np.zeros((rows, width), dtype=np.int64)
    val = np.zeros((rows, width))
    for a in range(rows):
        k = 0
        for j in range(n1):
            if M1[a, j] != 0.0:
                col[a, k], val[a, k] = j, M1[a, j]
                k += 1
        for j in range(n2):
            if M2[a, j] != 0.0:
                col[a, k], val[a, k] = n1 + j, M2[a, j]
                k += 1
        for j in range(n3):
            if M3[a, j] != 0.0:
                col[a, k], val[a, k] = n1 + n2 + j, M3[a, j]
                k += 1
    return col, val


@njit
def applied_wrench(plant_kind, u, v, du0, hover_thrust, rotor):  # pragma: no cover - jitted
    """The wrench the plant integrates over a sample from the control ``u`` and the input
    disturbance ``v`` (tuples of 4, deviations from hover).

    Nonlinear plant: the total wrench ``(m_n g + u0 + v0, u1 + v1, ...)``; linear plant: the
    deviation from the true plant's hover, ``u + v + du0``. With the rotor model on, the rotors
    see the total wrench and the clipped thrust goes back to a deviation (``- m_n g + du0[0]``).
    ``rotor = (enabled, b_t, k_d, d_mm, omega_min^2, omega_max^2)``. Tuples only, so the
    per-sample call has no reference counting. Returns ``(W0, W1, W2, W3, n_saturated)``.
    """
    w1, w2, w3 = u[1] + v[1], u[2] + v[2], u[3] + v[3]
    if rotor[0] != 0.0:
        T, w1, w2, w3, nsat = mix_clip(hover_thrust + u[0] + v[0], w1, w2, w3, rotor[1],
                                       rotor[2], rotor[3], rotor[4], rotor[5])
        if plant_kind == LINEAR:
            return T - hover_thrust + du0[0], w1, w2, w3, nsat
        return T, w1, w2, w3, nsat
    if plant_kind == LINEAR:
        return u[0] + v[0] + du0[0], w1 + du0[1], w2 + du0[2], w3 + du0[3], 0
    return hover_thrust + u[0] + v[0], w1, w2, w3, 0


@njit
def check_state(s, rx, ry, rz, max_tilt, max_pos):  # pragma: no cover - jitted
    """Divergence code of the state ``s`` (tuple of 12) against the reference position
    ``(rx, ry, rz)`` [m]: 0 ok, 1 non-finite, 2 tilt, 3 position."""
    for v in s:
        if not math.isfinite(v):
            return 1
    # The tilt limit is inf on the linear plant unless the scenario sets one (Limits).
    if abs(s[PHI]) > max_tilt or abs(s[THETA]) > max_tilt:
        return 2
    dx, dy, dz = s[X] - rx, s[Y] - ry, s[Z] - rz
    if dx * dx + dy * dy + dz * dz > max_pos * max_pos:
        return 3
    return 0


@njit
def pid_law(x, r, rdot, integ, gains, nominal):  # pragma: no cover - jitted
    """Cascade PID (see :mod:`dobc_cli.baselines`): ``u`` (deviation from hover), a 4-tuple.

    ``x``: the measured state (12), ``r, rdot``: reference and its derivative (4), ``integ``:
    the integrals of the x, y, z position errors [m s] (3), ``gains`` (:data:`PID_LEN`),
    ``nominal``: the design model packed by :func:`~dobc_cli.core.dynamics.pack_params`. Tuples
    only (reference counting, see dynamics.rk4_substeps).
    """
    kp, ki, kd = gains[0], gains[1], gains[2]
    kpz, kiz, kdz = gains[3], gains[4], gains[5]
    kpa, kda, kpy, kdy, tilt = gains[6], gains[7], gains[8], gains[9], gains[10]
    m, g = nominal[P_M], nominal[P_G]
    ax = kp * (r[0] - x[0]) + ki * integ[0] + kd * (rdot[0] - x[3])
    ay = kp * (r[1] - x[1]) + ki * integ[1] + kd * (rdot[1] - x[4])
    az = kpz * (r[2] - x[2]) + kiz * integ[2] + kdz * (rdot[2] - x[5])
    psi = x[8]
    cps, sps = math.cos(psi), math.sin(psi)
    theta_d = min(max((ax * cps + ay * sps) / g, -tilt), tilt)
    phi_d = min(max((ax * sps - ay * cps) / g, -tilt), tilt)
    tilt_factor = math.cos(x[6]) * math.cos(x[7])
    thrust = m * (g + az) / max(tilt_factor, 0.1)
    return (max(thrust, 0.0) - m * g,
            nominal[P_IX] * (kpa * (phi_d - x[6]) - kda * x[9]),
            nominal[P_IY] * (kpa * (theta_d - x[7]) - kda * x[10]),
            nominal[P_IZ] * (kpy * (r[3] - x[8]) - kdy * x[11]))


@njit
def loop_models(rotor, motor, pid, nominal):  # pragma: no cover - jitted
    """The models a loop body shares between its flights as tuples (what the per-sample helpers
    take: no reference counting): ``(rotor (6), motor (6), PID gains (11), nominal (8))``."""
    return ((rotor[0], rotor[1], rotor[2], rotor[3], rotor[4], rotor[5]),
            (motor[0], motor[1], motor[2], motor[3], motor[4], motor[5]),
            (pid[0], pid[1], pid[2], pid[3], pid[4], pid[5], pid[6], pid[7], pid[8], pid[9],
             pid[10]),
            (nominal[0], nominal[1], nominal[2], nominal[3], nominal[4], nominal[5],
             nominal[6], nominal[7]))
