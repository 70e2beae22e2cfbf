"""The compiled closed loop: one numba kernel per flight and its per-sample helpers.

Per sample i (paper eqs. 19, 25-26; the observer runs on the tracking error, as the paper's
simulation does)::

    y(i)       = C x(i) = (x, y, z, psi)                       measured outputs
    y_m(i)     = y(j) + bias + n(j)                             what the controller sees
    u(i)       = -K x_hat_n(i) - v_hat(i)                       control law, eqs. 25-26
    plant      : hover thrust m_n g + u(i) + v(i), held over Ts (eq. 12 linear, eqs. 8-11 RK4)
    x_hat(i+1) = A x_hat(i) + B u(i) + K_ob (y_m(i) - r(i) - C x_hat(i))     observer, eq. 19

:func:`closed_loop` runs a whole flight in place on preallocated arrays and allocates nothing
per step; its helpers take and return scalars and tuples only (see
:func:`dobc_cli.core.dynamics.rk4_substeps` on reference counting). Arrays come from
:func:`dobc_cli.core.simulation.prepare` (:class:`LoopInputs`), which is the
only caller besides the batched core and the benchmark. numba caches the compiled kernel beside
the package; it notices edits in this file only (README, Caches): the RK4 and its trigonometry
(:mod:`.dynamics`, :mod:`.trig`) are compiled into it, so after editing them
clear the cache.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..conventions import (
    N_INPUTS,
    N_STATES,
    PHI,
    PSI,
    THETA,
    V_HAT,
    VX,
    VY,
    X,
    Y,
    Z,
)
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


@numba.njit(cache=True)
def _clip(w, lo, hi):  # pragma: no cover - jitted
    if w < lo:
        return lo, 1
    if w > hi:
        return hi, 1
    return w, 0


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def speeds_wrench(w1, w2, w3, w4, b, kd, d):  # pragma: no cover - jitted
    """Eq. 1: the wrench (T [N], tau_phi, tau_theta, tau_psi [N m]) of squared speeds w_i."""
    return (b * (w1 + w2 + w3 + w4), d * b * (w4 - w2), d * b * (w3 - w1),
            kd * (w1 + w3 - w2 - w4))


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def lag(om, cmd, a, dmax):  # pragma: no cover - jitted
    """One exact step of ``om' = (cmd - om) / tau`` (``a = exp(-dt / tau)``), the change
    limited to ``dmax`` (rate limit times dt)."""
    dw = (cmd - om) * (1.0 - a)
    if dw > dmax:
        dw = dmax
    elif dw < -dmax:
        dw = -dmax
    return om + dw


@numba.njit(cache=True)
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
    for _ in range(substeps):
        q1, q2 = lag(o1, c1, ah, dh), lag(o2, c2, ah, dh)
        q3, q4 = lag(o3, c3, ah, dh), lag(o4, c4, ah, dh)
        T, t1, t2, t3 = speeds_wrench(q1 * q1, q2 * q2, q3 * q3, q4 * q4, rot[1], rot[2],
                                      rot[3])
        if plant_kind != LINEAR:
            s = rk4_substeps(s, (T, t1, t2, t3), wind, prm, h, 1)
        m0, m1, m2, m3 = m0 + T, m1 + t1, m2 + t2, m3 + t3
        o1, o2 = lag(o1, c1, af, df), lag(o2, c2, af, df)
        o3, o4 = lag(o3, c3, af, df), lag(o4, c4, af, df)
    k = 1.0 / substeps
    return s, (o1, o2, o3, o4), (m0 * k, m1 * k, m2 * k, m3 * k), nsat


@numba.njit(cache=True)
def measured_index(i, delay, k):  # pragma: no cover - jitted
    """The sample whose measurement the controller holds at sample ``i``: the latest
    multiple of the rate divider ``k`` at least ``delay`` samples old (0 before that)."""
    j = i - delay
    if j <= 0:
        return 0
    return (j // k) * k


@numba.njit(cache=True)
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


@numba.njit(cache=True)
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


@numba.njit(cache=True)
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


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def closed_loop(ctrl_kind, plant_kind, Ad, Bd, Ed, du0, params, hover_thrust, substeps, Ts, K, A,
                B, Kob, nv, pid, nominal, rdot, r, v, wind, limits, rotor, motor, meas_noise,
                rate_divider, delay, frame, Dfb, use_dfb, x, xh, y, u, vh, sat, ym, wr
                ):  # pragma: no cover - jitted
    """The closed loop in place on preallocated outputs (``x[0]``, ``xh[0]`` set by the caller).

    ``ctrl_kind`` :data:`OBSERVER`: observer-based state feedback (DOBC; the LQR baseline with
    ``nv = 0``), ``xh`` the observer state; :data:`PID`: the cascade PID (``pid`` gains,
    ``nominal``, ``rdot``), ``xh`` its integrator states (x, y, z) [m s]. The arrays of the
    other controller are not read. Returns ``(status, step)``: status 0 ok, or the divergence
    reason code and the sample index at which the state left the limits.

    Measurement: at sample i the controller holds the output measurement of sample
    ``j = measured_index(i, delay, rate_divider)``, the true x, y, z, psi of x(j) plus
    ``meas_noise[j]``, recorded in ``ym[i]``; the PID's other states are x(i) +
    ``meas_noise[i]`` (onboard sensors: not delayed, not held). ``frame`` :data:`HEADING`: the
    observer works in the frame turned by the measured yaw psi_m (the psi = 0 design holds
    there): its horizontal position and velocity estimates and the horizontal error are
    rotated by Rz(-psi_m) before the control law and the update, and the updated estimates
    back by Rz(psi_m), so ``xh`` is stored in world axes. ``motor[0] != 0``: lagged rotor
    speeds (:func:`motor_sample`). ``wr[i]`` is the wrench the plant received.

    The matrix-vector products run over the nonzero entries only (:func:`sparse_rows`, built
    once per call): each row sums ``A[a, j] x_hat[j]`` in column order, then the ``B u`` terms,
    then the ``K_ob e`` terms (the reference, dobc_cli.core.oracle, sums the three products
    separately: the results agree to rounding, 1e-12 relative over a flight, tested). Array
    access stays in this body: the per-sample helpers take and return tuples (see
    dynamics.rk4_substeps on reference counting).

    Control law of the observer-based controllers (the contract for augmented designs)::

        u(i) = -v_hat(i) - K[:, :12] x_hat[:12] - K[:, 12:nk] x_hat[12:nk]  [- Dfb e(i)]

    ``K`` is ``(4, nk)`` with ``12 <= nk <= nx``: the columns past 12 multiply the later
    entries of x_hat (in the observer's frame; only x, y, vx, vy are turned by the heading
    frame), summed after the first 12 terms, so ``nk = 12`` is today's law bit for bit.
    ``use_dfb != 0`` subtracts the feedthrough ``Dfb (4, 4)`` times the measured error ``e(i) =
    y_m(i) - r(i)`` in the observer's frame (ex, ey turned by Rz(-psi_m) in the heading frame;
    z, psi as they are), in the order ``e0, e1, e2, e3``; ``use_dfb = 0`` skips it. The u(i)
    so formed is what the plant receives and what the observer update uses.

    The inputs before ``x`` are the fields of :class:`LoopInputs` of the same names
    (:func:`kernel_args` passes them by these names); ``x, xh, y, u, vh, sat, ym, wr`` are
    the outputs.
    """
    n = u.shape[0]
    nx = A.shape[0]
    nk = K.shape[1]
    # Linear plant input vector [x (12); applied wrench W (4); wind (3)] for [Ad | Bd | Ed].
    zp = np.empty(N_STATES + N_INPUTS + 3)
    # Observer input vector [x_hat; u; e] and its matrix [A | B | K_ob], nonzeros only.
    zo = np.empty(nx + 8)
    ocol, oval = sparse_rows(A, B, Kob)
    ow = oval.shape[1]
    pcol, pval = sparse_rows(Ad, Bd, Ed)
    pw = pval.shape[1]
    h = Ts / substeps
    max_tilt, max_pos = limits[0], limits[1]
    du = (du0[0], du0[1], du0[2], du0[3])
    rot = (rotor[0], rotor[1], rotor[2], rotor[3], rotor[4], rotor[5])
    mot = (motor[0], motor[1], motor[2], motor[3], motor[4], motor[5])
    om = (mot[5], mot[5], mot[5], mot[5])
    prm = (params[0], params[1], params[2], params[3], params[4], params[5], params[6],
           params[7])
    gains = (pid[0], pid[1], pid[2], pid[3], pid[4], pid[5], pid[6], pid[7], pid[8], pid[9],
             pid[10])
    nom = (nominal[0], nominal[1], nominal[2], nominal[3], nominal[4], nominal[5],
           nominal[6], nominal[7])
    heading = frame == HEADING
    cp, sp = 1.0, 0.0
    for i in range(n):
        # y(i) = C x(i): the true outputs x, y, z, psi.
        y[i, 0], y[i, 1], y[i, 2], y[i, 3] = x[i, X], x[i, Y], x[i, Z], x[i, PSI]
        # What the controller measured (sensors: the sample j it holds, plus noise).
        j = measured_index(i, delay, rate_divider)
        m0, m1 = x[j, X] + meas_noise[j, X], x[j, Y] + meas_noise[j, Y]
        m2, m3 = x[j, Z] + meas_noise[j, Z], x[j, PSI] + meas_noise[j, PSI]
        ym[i, 0], ym[i, 1], ym[i, 2], ym[i, 3] = m0, m1, m2, m3
        if ctrl_kind == OBSERVER:
            for a in range(nx):
                zo[a] = xh[i, a]
            ex, ey = m0 - r[i, 0], m1 - r[i, 1]
            if heading:
                # World -> heading frame, Rz(-psi_m): estimates and the horizontal error.
                cp, sp = math.cos(m3), math.sin(m3)
                zo[X], zo[Y] = cp * xh[i, X] + sp * xh[i, Y], cp * xh[i, Y] - sp * xh[i, X]
                zo[VX], zo[VY] = (cp * xh[i, VX] + sp * xh[i, VY],
                                  cp * xh[i, VY] - sp * xh[i, VX])
                ex, ey = cp * ex + sp * ey, cp * ey - sp * ex
            # The control law, eqs. 25-26: u(i) = -K x_hat_n(i) - v_hat(i), v_hat = Ceps h_hat
            # (the first disturbance block of x_hat; the LQR baseline has none, nv = 0).
            for c in range(4):
                vhat = xh[i, V_HAT + c] if nv > 0 else 0.0
                vh[i, c] = vhat
                acc = -vhat
                for k in range(12):
                    acc -= K[c, k] * zo[k]
                for k in range(12, nk):
                    acc -= K[c, k] * zo[k]
                if use_dfb != 0:
                    acc -= Dfb[c, 0] * ex
                    acc -= Dfb[c, 1] * ey
                    acc -= Dfb[c, 2] * (m2 - r[i, 2])
                    acc -= Dfb[c, 3] * (m3 - r[i, 3])
                u[i, c] = acc
        else:
            # The PID's further states come from the onboard (IMU) estimate of this sample:
            # noisy, but neither delayed nor held (the delay and the rate are the position
            # and yaw sensor's).
            ms = (m0, m1, m2, x[i, 3] + meas_noise[i, 3], x[i, 4] + meas_noise[i, 4],
                  x[i, 5] + meas_noise[i, 5], x[i, 6] + meas_noise[i, 6],
                  x[i, 7] + meas_noise[i, 7], m3, x[i, 9] + meas_noise[i, 9],
                  x[i, 10] + meas_noise[i, 10], x[i, 11] + meas_noise[i, 11])
            u[i, 0], u[i, 1], u[i, 2], u[i, 3] = pid_law(
                ms, (r[i, 0], r[i, 1], r[i, 2], r[i, 3]),
                (rdot[i, 0], rdot[i, 1], rdot[i, 2], rdot[i, 3]), (xh[i, 0], xh[i, 1], xh[i, 2]),
                gains, nom)
            for c in range(4):
                vh[i, c] = 0.0
        # The plant over [i Ts, (i+1) Ts], input held (zero-order hold): the applied wrench is
        # the design model's hover thrust + u(i) + v(i) (eq. 15's input disturbance).
        xs = (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7], x[i, 8],
              x[i, 9], x[i, 10], x[i, 11])
        wi = (wind[i, 0], wind[i, 1], wind[i, 2])
        if mot[0] != 0.0:
            xs, om, Wm, sat[i] = motor_sample(
                plant_kind, xs, om, (hover_thrust + u[i, 0] + v[i, 0], u[i, 1] + v[i, 1],
                                     u[i, 2] + v[i, 2], u[i, 3] + v[i, 3]),
                wi, prm, h, substeps, mot, rot)
            wr[i, 0], wr[i, 1], wr[i, 2], wr[i, 3] = Wm
            W0, W1, W2, W3 = Wm[0] - hover_thrust + du[0], Wm[1], Wm[2], Wm[3]
        else:
            W0, W1, W2, W3, sat[i] = applied_wrench(
                plant_kind, (u[i, 0], u[i, 1], u[i, 2], u[i, 3]),
                (v[i, 0], v[i, 1], v[i, 2], v[i, 3]), du, hover_thrust, rot)
            if plant_kind == LINEAR:
                wr[i, 0], wr[i, 1] = W0 - du[0] + hover_thrust, W1 - du[1]
                wr[i, 2], wr[i, 3] = W2 - du[2], W3 - du[3]
            else:
                wr[i, 0], wr[i, 1], wr[i, 2], wr[i, 3] = W0, W1, W2, W3
                # Eqs. 8-11 integrated by RK4, ``substeps`` steps of h = Ts / substeps.
                xs = rk4_substeps(xs, (W0, W1, W2, W3), wi, prm, h, substeps)
        if plant_kind == LINEAR:
            # x(i+1) = Ad x(i) + Bd W + Ed wind: the ZOH of the true plant's hover
            # linearisation (eq. 12 with the true parameters).
            for a in range(12):
                zp[a] = x[i, a]
            zp[12], zp[13], zp[14], zp[15] = W0, W1, W2, W3
            zp[16], zp[17], zp[18] = wi
            for a in range(12):
                acc = 0.0
                for k in range(pw):
                    acc += pval[a, k] * zp[pcol[a, k]]
                x[i + 1, a] = acc
        else:
            for a in range(12):
                x[i + 1, a] = xs[a]
        xn = (x[i + 1, 0], x[i + 1, 1], x[i + 1, 2], x[i + 1, 3], x[i + 1, 4], x[i + 1, 5],
              x[i + 1, 6], x[i + 1, 7], x[i + 1, 8], x[i + 1, 9], x[i + 1, 10], x[i + 1, 11])
        # The controller's state.
        if ctrl_kind == OBSERVER:
            # Observer, eq. 19 with the reference (x_hat in error coordinates):
            # x_hat(i+1) = A x_hat(i) + B u(i) + K_ob (y_m(i) - r(i) - C x_hat(i)),
            # as one product of [A | B | K_ob] with zo = [x_hat; u; e].
            for c in range(4):
                zo[nx + c] = u[i, c]
            zo[nx + 4] = ex - zo[X]
            zo[nx + 5] = ey - zo[Y]
            zo[nx + 6] = m2 - r[i, 2] - zo[Z]
            zo[nx + 7] = m3 - r[i, 3] - zo[PSI]
            for a in range(nx):
                acc = 0.0
                for k in range(ow):
                    acc += oval[a, k] * zo[ocol[a, k]]
                xh[i + 1, a] = acc
            if heading:
                # Back to world axes, Rz(psi_m).
                px, py = xh[i + 1, X], xh[i + 1, Y]
                xh[i + 1, X], xh[i + 1, Y] = cp * px - sp * py, sp * px + cp * py
                px, py = xh[i + 1, VX], xh[i + 1, VY]
                xh[i + 1, VX], xh[i + 1, VY] = cp * px - sp * py, sp * px + cp * py
        else:
            # The PID's integrators of the measured x, y, z position errors (forward Euler).
            xh[i + 1, 0] = xh[i, 0] + Ts * (r[i, 0] - m0)
            xh[i + 1, 1] = xh[i, 1] + Ts * (r[i, 1] - m1)
            xh[i + 1, 2] = xh[i, 2] + Ts * (r[i, 2] - m2)
        # Divergence checks on the new state.
        code = check_state(xn, r[i + 1, 0], r[i + 1, 1], r[i + 1, 2], max_tilt, max_pos)
        if code == 0 and ctrl_kind == OBSERVER:
            for a in range(nx):
                if not math.isfinite(xh[i + 1, a]):
                    code = 1
        if code != 0:
            return code, i + 1
    y[n, 0], y[n, 1], y[n, 2], y[n, 3] = x[n, X], x[n, Y], x[n, Z], x[n, PSI]
    j = measured_index(n, delay, rate_divider)
    ym[n, 0], ym[n, 1] = x[j, X] + meas_noise[j, X], x[j, Y] + meas_noise[j, Y]
    ym[n, 2], ym[n, 3] = x[j, Z] + meas_noise[j, Z], x[j, PSI] + meas_noise[j, PSI]
    return 0, -1


