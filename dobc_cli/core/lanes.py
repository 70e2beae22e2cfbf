"""The closed loop of many flights a stage at a time, their states in lanes (:func:`flight_lanes`).

The batched form of :func:`dobc_cli.core.loop.flights` (that module's docstring says why there
are two and how they agree bit for bit): from :data:`~dobc_cli.core.loop.LANE_MIN` flights of a
batch on (``core.batch.run_batch``). Only batches compile it.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import PSI, V_HAT, VX, VY, X, Y, Z
from .compiled import njit
from .dynamics import LANE_ROWS, LANES, rk4_lanes
from .kernel import (
    HEADING,
    LINEAR,
    OBSERVER,
    applied_wrench,
    lag,
    loop_models,
    measured_index,
    mix_speeds,
    pid_law,
    sparse_rows,
    speeds_wrench,
)
from .loop import _blank, _last_sample, kept_step, noise_steps


@njit(error_model="numpy")
def flight_lanes(ctrl_kind, plant_kind, pcol, pval, du0, params, hover_thrust, substeps, Ts, K,
                 A, B, Kob, nv, pid, nominal, rdot, r, v, wind, limits, rotor, motor,
                 meas_noise, rate_divider, delay, frame, Dfb, use_dfb, x, xh, y, u, vh, sat, ym,
                 wr, code, step):  # pragma: no cover - jitted
    """:func:`flights` for ``nb <= LANES`` flights a stage at a time, the flights in lanes.

    The arguments and outputs are :func:`flights`'. Between samples each live flight's state,
    observer state (or PID integrators) and rotor speeds live in lane buffers (row ``a`` of
    lane ``k`` at ``[a * LANES + k]``: one constant row stride, so LLVM proves the rows apart
    and vectorises every loop over the lanes). Per sample: the measurements (one lane at a
    time, gathered from the outputs), the observer law over all lanes at once, the plant
    (the RK4 of :func:`~dobc_cli.core.dynamics.rk4_lanes`; the linear plant one lane at a
    time: its rows differ per flight), the observer update over all lanes, then the checks.
    A flight that diverges is blanked in the outputs and its lane taken by the last live
    one (``fl[k]`` is the flight in lane ``k``), so only live flights cost work. Each flight
    does :func:`flights`' operations in the same order (no ``fastmath``; the numpy error
    model only removes the division-by-zero checks that would stop LLVM vectorising: it
    changes no result), so the two agree bit for bit (tests/test_batch.py, tests/golden).
    """
    n, nb = u.shape[0], u.shape[1]
    L = LANES
    nx = A.shape[0]
    nxh = xh.shape[2]
    nk = K.shape[1]
    pw = pval.shape[2]
    ocol, oval = sparse_rows(A, B, Kob)
    ow = oval.shape[1]
    nz = nx + 8
    S = np.zeros(LANE_ROWS * L)  # the RK4 lanes: state 0-11, wrench 24-27, wind 28-30, params
    XH = np.zeros(nxh * L)  # the observer state (the PID: its integrators) at sample i
    XN = np.zeros(nxh * L)  # ... at sample i + 1
    ZO = np.zeros(nz * L)  # [x_hat in the observer's frame; u; y_m - r - C x_hat]
    M = np.zeros(4 * L)  # measured x, y, z, psi
    E = np.zeros(6 * L)  # errors ex, ey (observer's frame), ez, epsi; cos, sin of psi_m
    U = np.zeros(4 * L)
    OM = np.zeros(4 * L)  # rotor speeds [rad/s]
    OC = np.zeros(4 * L)  # their commands
    MW = np.zeros(4 * L)  # the sample's mean wrench (motors)
    zp = np.empty(19)
    fl = np.empty(L, dtype=np.int64)
    FS = np.zeros(L)  # per lane: 0 if its state is finite, else NaN
    FX = np.zeros(L)  # ... its observer state
    CD = np.zeros(L, dtype=np.int64)  # ... its divergence code this sample
    h = Ts / substeps
    max_tilt, max_pos = limits[0], limits[1]
    rot, mot, gains, nom = loop_models(rotor, motor, pid, nominal)
    heading = frame == HEADING
    motors = mot[0] != 0.0
    observer = ctrl_kind == OBSERVER
    nonlinear = plant_kind != LINEAR
    if rot[0] != 0.0:
        lo, hi = rot[4], rot[5]
    else:
        lo, hi = 0.0, math.inf
    for k in range(nb):
        code[k] = 0
        step[k] = -1
        fl[k] = k
        for a in range(12):
            S[a * L + k] = x[0, k, a]
        for a in range(8):
            S[(31 + a) * L + k] = params[k, a]
        for a in range(nxh):
            XH[a * L + k] = xh[0, k, a]
        for c in range(4):
            OM[c * L + k] = mot[5]
    nl = nb
    nsb, nsj = noise_steps(meas_noise)
    # Histories of one row are not kept (run_batch(lean=True)): every sample writes row 0.
    xs, ys, wrs = kept_step(xh), kept_step(ym), kept_step(wr)
    for i in range(n):
        j = measured_index(i, delay, rate_divider)
        jn, ni = j * nsj, i * nsj
        # The measurements (gathered: the held sample j of each flight's history).
        for k in range(nl):
            b = fl[k]
            bn = b * nsb
            y[i, b, 0], y[i, b, 1] = S[X * L + k], S[Y * L + k]
            y[i, b, 2], y[i, b, 3] = S[Z * L + k], S[PSI * L + k]
            m0, m1 = x[j, b, X] + meas_noise[bn, jn, X], x[j, b, Y] + meas_noise[bn, jn, Y]
            m2, m3 = x[j, b, Z] + meas_noise[bn, jn, Z], x[j, b, PSI] + meas_noise[bn, jn, PSI]
            ym[i * ys, b, 0], ym[i * ys, b, 1] = m0, m1
            ym[i * ys, b, 2], ym[i * ys, b, 3] = m2, m3
            M[k], M[L + k], M[2 * L + k], M[3 * L + k] = m0, m1, m2, m3
            E[k], E[L + k] = m0 - r[b, i, 0], m1 - r[b, i, 1]
            E[2 * L + k], E[3 * L + k] = m2 - r[b, i, 2], m3 - r[b, i, 3]
        if observer:
            for a in range(nx):
                for k in range(nl):
                    ZO[a * L + k] = XH[a * L + k]
            if heading:
                for k in range(nl):
                    # World -> heading frame, Rz(-psi_m): estimates and the horizontal error.
                    cp, sp = math.cos(M[3 * L + k]), math.sin(M[3 * L + k])
                    E[4 * L + k], E[5 * L + k] = cp, sp
                    hx, hy = XH[X * L + k], XH[Y * L + k]
                    ZO[X * L + k], ZO[Y * L + k] = cp * hx + sp * hy, cp * hy - sp * hx
                    hx, hy = XH[VX * L + k], XH[VY * L + k]
                    ZO[VX * L + k], ZO[VY * L + k] = cp * hx + sp * hy, cp * hy - sp * hx
                    ex, ey = E[k], E[L + k]
                    E[k], E[L + k] = cp * ex + sp * ey, cp * ey - sp * ex
            # The law, eqs. 25-26, over the lanes: u = -v_hat - K x_hat [- Dfb e].
            for c in range(4):
                uc = c * L
                if nv > 0:
                    vc = (V_HAT + c) * L
                    for k in range(nl):
                        U[uc + k] = -XH[vc + k]
                else:
                    for k in range(nl):
                        U[uc + k] = -0.0
                for kk in range(nk):
                    g = K[c, kk]
                    zc = kk * L
                    for k in range(nl):
                        U[uc + k] = U[uc + k] - g * ZO[zc + k]
                if use_dfb != 0:
                    for e in range(4):
                        g = Dfb[c, e]
                        for k in range(nl):
                            U[uc + k] = U[uc + k] - g * E[e * L + k]
            for k in range(nl):
                b = fl[k]
                for c in range(4):
                    u[i, b, c] = U[c * L + k]
                    vh[i, b, c] = XH[(V_HAT + c) * L + k] if nv > 0 else 0.0
        else:
            for k in range(nl):
                b = fl[k]
                bn = b * nsb
                ms = (M[k], M[L + k], M[2 * L + k], S[3 * L + k] + meas_noise[bn, ni, 3],
                      S[4 * L + k] + meas_noise[bn, ni, 4], S[5 * L + k] + meas_noise[bn, ni, 5],
                      S[6 * L + k] + meas_noise[bn, ni, 6], S[7 * L + k] + meas_noise[bn, ni, 7],
                      M[3 * L + k], S[9 * L + k] + meas_noise[bn, ni, 9],
                      S[10 * L + k] + meas_noise[bn, ni, 10],
                      S[11 * L + k] + meas_noise[bn, ni, 11])
                U[k], U[L + k], U[2 * L + k], U[3 * L + k] = pid_law(
                    ms, (r[b, i, 0], r[b, i, 1], r[b, i, 2], r[b, i, 3]),
                    (rdot[b, i, 0], rdot[b, i, 1], rdot[b, i, 2], rdot[b, i, 3]),
                    (XH[k], XH[L + k], XH[2 * L + k]), gains, nom)
                for c in range(4):
                    u[i, b, c] = U[c * L + k]
                    vh[i, b, c] = 0.0
        # The plant over [i Ts, (i+1) Ts], input held: hover thrust + u(i) + v(i).
        for k in range(nl):
            b = fl[k]
            if motors:
                W0 = hover_thrust + U[k] + v[b, i, 0]
                W1, W2 = U[L + k] + v[b, i, 1], U[2 * L + k] + v[b, i, 2]
                W3 = U[3 * L + k] + v[b, i, 3]
                c1, c2, c3, c4, sat[i, b] = mix_speeds(W0, W1, W2, W3, rot[1], rot[2], rot[3],
                                                       lo, hi)
                OC[k], OC[L + k] = math.sqrt(c1), math.sqrt(c2)
                OC[2 * L + k], OC[3 * L + k] = math.sqrt(c3), math.sqrt(c4)
                for c in range(4):
                    MW[c * L + k] = 0.0
            else:
                du = (du0[b, 0], du0[b, 1], du0[b, 2], du0[b, 3])
                W0, W1, W2, W3, sat[i, b] = applied_wrench(
                    plant_kind, (U[k], U[L + k], U[2 * L + k], U[3 * L + k]),
                    (v[b, i, 0], v[b, i, 1], v[b, i, 2], v[b, i, 3]), du, hover_thrust, rot)
                if nonlinear:
                    wr[i * wrs, b, 0], wr[i * wrs, b, 1] = W0, W1
                    wr[i * wrs, b, 2], wr[i * wrs, b, 3] = W2, W3
                    S[24 * L + k], S[25 * L + k] = W0, W1
                    S[26 * L + k], S[27 * L + k] = W2, W3
                else:
                    wr[i * wrs, b, 0], wr[i * wrs, b, 1] = W0 - du[0] + hover_thrust, W1 - du[1]
                    wr[i * wrs, b, 2], wr[i * wrs, b, 3] = W2 - du[2], W3 - du[3]
                    S[24 * L + k], S[25 * L + k] = W0, W1
                    S[26 * L + k], S[27 * L + k] = W2, W3
            for a in range(3):
                S[(28 + a) * L + k] = wind[b, i, a]
        if motors:
            # As kernel.motor_sample, a substep at a time for every lane: the lagged speeds,
            # their wrench at the substep's midpoint, one RK4 step (the nonlinear plant).
            ah, af, dh, df = mot[1], mot[2], mot[3], mot[4]
            one = 1 if substeps > 0 else 0  # run-time, as in kernel.motor_sample
            for _ in range(substeps):
                for k in range(nl):
                    q1 = lag(OM[k], OC[k], ah, dh)
                    q2 = lag(OM[L + k], OC[L + k], ah, dh)
                    q3 = lag(OM[2 * L + k], OC[2 * L + k], ah, dh)
                    q4 = lag(OM[3 * L + k], OC[3 * L + k], ah, dh)
                    T, t1, t2, t3 = speeds_wrench(q1 * q1, q2 * q2, q3 * q3, q4 * q4, rot[1],
                                                  rot[2], rot[3])
                    S[24 * L + k], S[25 * L + k], S[26 * L + k], S[27 * L + k] = T, t1, t2, t3
                    MW[k], MW[L + k] = MW[k] + T, MW[L + k] + t1
                    MW[2 * L + k], MW[3 * L + k] = MW[2 * L + k] + t2, MW[3 * L + k] + t3
                    for c in range(4):
                        OM[c * L + k] = lag(OM[c * L + k], OC[c * L + k], af, df)
                if nonlinear:
                    rk4_lanes(S, h, one, nl)
            kk = 1.0 / substeps
            for k in range(nl):
                b = fl[k]
                for c in range(4):
                    wr[i * wrs, b, c] = MW[c * L + k] * kk
                if not nonlinear:
                    # The linear plant gets the sample's mean wrench (kernel.motor_sample).
                    S[24 * L + k] = wr[i * wrs, b, 0] - hover_thrust + du0[b, 0]
                    S[25 * L + k], S[26 * L + k] = wr[i * wrs, b, 1], wr[i * wrs, b, 2]
                    S[27 * L + k] = wr[i * wrs, b, 3]
        elif nonlinear:
            # Eqs. 8-11 integrated by RK4, ``substeps`` steps of h = Ts / substeps.
            rk4_lanes(S, h, substeps, nl)
        if not nonlinear:
            for k in range(nl):
                b = fl[k]
                # x(i+1) = Ad x(i) + Bd W + Ed wind, this flight's rows (nonzeros only).
                for a in range(12):
                    zp[a] = S[a * L + k]
                for a in range(7):
                    zp[12 + a] = S[(24 + a) * L + k]
                for a in range(12):
                    acc = 0.0
                    for q in range(pw):
                        acc += pval[b, a, q] * zp[pcol[b, a, q]]
                    S[a * L + k] = acc
        for k in range(nl):
            b = fl[k]
            for a in range(12):
                x[i + 1, b, a] = S[a * L + k]
        if observer:
            # Observer, eq. 19 with the reference, over the lanes: x_hat(i+1) = [A | B | K_ob]
            # [x_hat; u; y_m - r - C x_hat], nonzeros in column order.
            for c in range(4):
                for k in range(nl):
                    ZO[(nx + c) * L + k] = U[c * L + k]
            for k in range(nl):
                ZO[(nx + 4) * L + k] = E[k] - ZO[X * L + k]
                ZO[(nx + 5) * L + k] = E[L + k] - ZO[Y * L + k]
                ZO[(nx + 6) * L + k] = E[2 * L + k] - ZO[Z * L + k]
                ZO[(nx + 7) * L + k] = E[3 * L + k] - ZO[PSI * L + k]
            for a in range(nx):
                xa = a * L
                for k in range(nl):
                    XN[xa + k] = 0.0
                # Two terms a pass (one load and store of the row per two terms), summed in
                # column order as one at a time. The columns are known >= 0, so that
                # ZO[zc + k] needs no negative-index wraparound: the loops vectorise.
                q = 0
                while q + 1 < ow:
                    g0, g1 = oval[a, q], oval[a, q + 1]
                    z0, z1 = max(ocol[a, q], 0) * L, max(ocol[a, q + 1], 0) * L
                    for k in range(nl):
                        XN[xa + k] = (XN[xa + k] + g0 * ZO[z0 + k]) + g1 * ZO[z1 + k]
                    q += 2
                if q < ow:
                    g0, z0 = oval[a, q], max(ocol[a, q], 0) * L
                    for k in range(nl):
                        XN[xa + k] = XN[xa + k] + g0 * ZO[z0 + k]
            if heading:
                # Back to world axes, Rz(psi_m).
                for k in range(nl):
                    cp, sp = E[4 * L + k], E[5 * L + k]
                    px, py = XN[X * L + k], XN[Y * L + k]
                    XN[X * L + k], XN[Y * L + k] = cp * px - sp * py, sp * px + cp * py
                    px, py = XN[VX * L + k], XN[VY * L + k]
                    XN[VX * L + k], XN[VY * L + k] = cp * px - sp * py, sp * px + cp * py
        else:
            # The PID's integrators of the measured position errors (forward Euler).
            for k in range(nl):
                b = fl[k]
                for c in range(3):
                    XN[c * L + k] = XH[c * L + k] + Ts * (r[b, i, c] - M[c * L + k])
        XH, XN = XN, XH
        for k in range(nl):
            b = fl[k]
            for a in range(nxh):
                xh[(i + 1) * xs, b, a] = XH[a * L + k]
        # The checks, kernel.check_state's and the estimates', over the lanes at once: a sum
        # of v * 0 is NaN exactly where some v is not finite; then the tilt and the position.
        for k in range(nl):
            FS[k] = 0.0
            FX[k] = 0.0
        for a in range(12):
            for k in range(nl):
                FS[k] = FS[k] + S[a * L + k] * 0.0
        if observer:
            for a in range(nx):
                for k in range(nl):
                    FX[k] = FX[k] + XH[a * L + k] * 0.0
        alive = 0
        for k in range(nl):
            b = fl[k]
            dx = S[X * L + k] - r[b, i + 1, 0]
            dy = S[Y * L + k] - r[b, i + 1, 1]
            dz = S[Z * L + k] - r[b, i + 1, 2]
            tilt = abs(S[6 * L + k]) > max_tilt or abs(S[7 * L + k]) > max_tilt
            far = dx * dx + dy * dy + dz * dz > max_pos * max_pos
            cd = 1 if not math.isfinite(FS[k]) else (2 if tilt else (3 if far else 0))
            if cd == 0 and not math.isfinite(FX[k]):
                cd = 1
            CD[k] = cd
            alive += cd == 0
        # A diverged flight's lane goes to the last live flight.
        k = 0
        while alive < nl and k < nl:
            b = fl[k]
            cd = CD[k]
            if cd == 0:
                k += 1
                continue
            code[b], step[b] = cd, i + 1
            _blank(b, i + 1, x, xh, y, u, vh, sat, ym, wr)
            nl -= 1
            if k < nl:
                _move_lane(nl, k, S, XH, OM)
                fl[k] = fl[nl]
                CD[k] = CD[nl]
        if nl == 0:
            return
    for k in range(nl):
        b = fl[k]
        _last_sample(b, x, y, ym, meas_noise, delay, rate_divider)


@njit
def _move_lane(src, dst, S, XH, OM):  # pragma: no cover - jitted
    """Lane ``src``'s persistent rows (state, parameters, observer state, rotor speeds) into
    lane ``dst``."""
    L = LANES
    for a in range(12):
        S[a * L + dst] = S[a * L + src]
    for a in range(31, 39):
        S[a * L + dst] = S[a * L + src]
    for a in range(XH.shape[0] // L):
        XH[a * L + dst] = XH[a * L + src]
    for c in range(4):
        OM[c * L + dst] = OM[c * L + src]
