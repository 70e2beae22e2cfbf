"""The compiled closed loop of every flight: one flight at a time, or many in lanes.

Two forms of one loop, for ``nb`` flights that share the design, the controller and the plant
model (every plant, controller (observer-based and PID), sensor, motor, frame and yaw option;
the per-sample equations are in :func:`closed_loop`'s docstring):

* :func:`flights` runs each flight through all its samples, a sample in one pass (measurement,
  law, plant by :func:`~dobc_cli.core.dynamics.rk4_substeps`, update, checks) with the state in
  registers: the single flight (a batch of one, ``x[:, None]`` views of its own arrays) and
  batches below :data:`LANE_MIN` flights. A single ``dobc run`` compiles only this one.
* :func:`flight_lanes` runs a sample a stage at a time over all live flights, their states in
  lane buffers: the observer's law and update vectorise over the flights (one design, so one
  coefficient per term for every lane), the nonlinear plant runs in the lanes of
  :func:`~dobc_cli.core.dynamics.rk4_lanes`; a diverged flight's lane is given to a live one.
  From :data:`LANE_MIN` flights on (``core.batch.run_batch``).

Both do the same operations in the same order for each flight (the same per-sample helpers of
:mod:`dobc_cli.core.kernel`, no ``fastmath``), so a flight's results do not depend on the batch
it flies in: equal bit for bit (tests/test_batch.py, and tests/golden for every shipped config,
alone and in batches of four). Why two forms rather than one: a lane buffer costs a store and a
load per term where one flight keeps it in a register, which made the one shared body 12-15 %
slower for a single flight; a stage-at-a-time body over lanes is what vectorises
(docs/performance.md).

Layout of the arrays: the outputs sample first, ``x[i, b, a]`` (sample, flight, state): a
sample's rows of every flight together; the inputs flight first, ``r[b, i, c]``. A flight that
diverges stops there: its later rows are NaN (``sat`` 0), and the others go on.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import PSI, V_HAT, VX, VY, X, Y, Z
from .compiled import announce, njit
from .dynamics import LANE_ROWS, LANES, rk4_lanes, rk4_substeps
from .kernel import (
    HEADING,
    LINEAR,
    OBSERVER,
    applied_wrench,
    check_state,
    lag,
    measured_index,
    mix_speeds,
    motor_sample,
    pid_law,
    sparse_rows,
    speeds_wrench,
)

#: Flights of a batch from which it flies in lanes (:func:`flight_lanes`; below, one at a time
#: by :func:`flights`, which keeps the state in registers; both give the same bits).
LANE_MIN = 4


@njit
def flights(ctrl_kind, plant_kind, pcol, pval, du0, params, hover_thrust, substeps, Ts, K, A, B,
            Kob, nv, pid, nominal, rdot, r, v, wind, limits, rotor, motor, meas_noise,
            rate_divider, delay, frame, Dfb, use_dfb, x, xh, y, u, vh, sat, ym, wr, code, step
            ):  # pragma: no cover - jitted
    """The closed loop of ``nb`` flights in place, one flight after the other (``x[:, 0]``,
    ``xh[:, 0]`` set by the caller): the single flight's body, and the scalar path of a batch.

    Shared by the flights: the scalars, ``K, A, B, Kob, pid, nominal, limits, rotor, motor,
    Dfb`` (as in :class:`~dobc_cli.core.simulation.LoopInputs`). Per flight ``b``:
    ``pcol, pval (nb, 12, w)`` (:func:`~dobc_cli.core.kernel.sparse_rows` of its true
    plant's ``[Ad | Bd | Ed]``, padded with zero entries to a common width), ``du0 (nb, 4)``,
    ``params (nb, 8)``, and flight first (each flight's own array, stacked by plain copies):
    ``rdot, r (nb, N+1, 4)`` (``rdot`` read by the PID only; one row when it is not), ``v (nb,
    N, 4)``, ``wind (nb, N+1, 3)``, ``meas_noise (nb, N+1, 12)``; outputs, sample first (a
    sample's rows of every flight together): ``x (N+1, nb, 12)``, ``xh (N+1, nb, nx)``, ``y, ym
    (N+1, nb, 4)``, ``u, vh, wr (N, nb, 4)``, ``sat (N, nb)``,
    every entry written (NaN, and 0 in ``sat``, from a flight's divergence on), so they may be
    allocated uninitialised; ``code[b]`` (0 ok, else the divergence reason) and ``step[b]``
    (the sample at which the state left the limits, -1 if none).

    Each sample of a flight runs in one pass (measurement, law, plant, update, checks), the
    state in registers between them; :func:`flight_lanes` runs the same arithmetic a stage at
    a time over many flights.
    """
    n, nb = u.shape[0], u.shape[1]
    nx = A.shape[0]
    nk = K.shape[1]
    pw = pval.shape[2]
    zo = np.empty(nx + 8)
    ocol, oval = sparse_rows(A, B, Kob)
    ow = oval.shape[1]
    zp = np.empty(19)
    h = Ts / substeps
    max_tilt, max_pos = limits[0], limits[1]
    rot = (rotor[0], rotor[1], rotor[2], rotor[3], rotor[4], rotor[5])
    mot = (motor[0], motor[1], motor[2], motor[3], motor[4], motor[5])
    gains = (pid[0], pid[1], pid[2], pid[3], pid[4], pid[5], pid[6], pid[7], pid[8], pid[9],
             pid[10])
    nom = (nominal[0], nominal[1], nominal[2], nominal[3], nominal[4], nominal[5],
           nominal[6], nominal[7])
    heading = frame == HEADING
    motors = mot[0] != 0.0
    for b in range(nb):
        code[b] = 0
        step[b] = -1
        om = (mot[5], mot[5], mot[5], mot[5])
        prm = (params[b, 0], params[b, 1], params[b, 2], params[b, 3], params[b, 4],
               params[b, 5], params[b, 6], params[b, 7])
        du = (du0[b, 0], du0[b, 1], du0[b, 2], du0[b, 3])
        cp, sp = 1.0, 0.0
        ex = ey = 0.0
        for i in range(n):
            y[i, b, 0], y[i, b, 1] = x[i, b, X], x[i, b, Y]
            y[i, b, 2], y[i, b, 3] = x[i, b, Z], x[i, b, PSI]
            # What the controller measured (sensors: the sample j it holds, plus noise).
            j = measured_index(i, delay, rate_divider)
            m0, m1 = x[j, b, X] + meas_noise[b, j, X], x[j, b, Y] + meas_noise[b, j, Y]
            m2, m3 = x[j, b, Z] + meas_noise[b, j, Z], x[j, b, PSI] + meas_noise[b, j, PSI]
            ym[i, b, 0], ym[i, b, 1], ym[i, b, 2], ym[i, b, 3] = m0, m1, m2, m3
            if ctrl_kind == OBSERVER:
                for a in range(nx):
                    zo[a] = xh[i, b, a]
                ex, ey = m0 - r[b, i, 0], m1 - r[b, i, 1]
                if heading:
                    # World -> heading frame, Rz(-psi_m): estimates and the horizontal error.
                    cp, sp = math.cos(m3), math.sin(m3)
                    zo[X] = cp * xh[i, b, X] + sp * xh[i, b, Y]
                    zo[Y] = cp * xh[i, b, Y] - sp * xh[i, b, X]
                    zo[VX] = cp * xh[i, b, VX] + sp * xh[i, b, VY]
                    zo[VY] = cp * xh[i, b, VY] - sp * xh[i, b, VX]
                    ex, ey = cp * ex + sp * ey, cp * ey - sp * ex
                # The law, eqs. 25-26: u = -v_hat - K x_hat (closed_loop's docstring).
                for c in range(4):
                    vhat = xh[i, b, V_HAT + c] if nv > 0 else 0.0
                    vh[i, b, c] = vhat
                    acc = -vhat
                    for k in range(12):  # a constant trip count: unrolled
                        acc -= K[c, k] * zo[k]
                    for k in range(12, nk):
                        acc -= K[c, k] * zo[k]
                    if use_dfb != 0:
                        acc -= Dfb[c, 0] * ex
                        acc -= Dfb[c, 1] * ey
                        acc -= Dfb[c, 2] * (m2 - r[b, i, 2])
                        acc -= Dfb[c, 3] * (m3 - r[b, i, 3])
                    u[i, b, c] = acc
            else:
                # The PID's further states: the onboard (IMU) estimate of this sample, noisy,
                # neither delayed nor held.
                ms = (m0, m1, m2, x[i, b, 3] + meas_noise[b, i, 3],
                      x[i, b, 4] + meas_noise[b, i, 4], x[i, b, 5] + meas_noise[b, i, 5],
                      x[i, b, 6] + meas_noise[b, i, 6], x[i, b, 7] + meas_noise[b, i, 7], m3,
                      x[i, b, 9] + meas_noise[b, i, 9], x[i, b, 10] + meas_noise[b, i, 10],
                      x[i, b, 11] + meas_noise[b, i, 11])
                u[i, b, 0], u[i, b, 1], u[i, b, 2], u[i, b, 3] = pid_law(
                    ms, (r[b, i, 0], r[b, i, 1], r[b, i, 2], r[b, i, 3]),
                    (rdot[b, i, 0], rdot[b, i, 1], rdot[b, i, 2], rdot[b, i, 3]),
                    (xh[i, b, 0], xh[i, b, 1], xh[i, b, 2]), gains, nom)
                for c in range(4):
                    vh[i, b, c] = 0.0
            # The plant over [i Ts, (i+1) Ts], input held: hover thrust + u(i) + v(i).
            xs = (x[i, b, 0], x[i, b, 1], x[i, b, 2], x[i, b, 3], x[i, b, 4], x[i, b, 5],
                  x[i, b, 6], x[i, b, 7], x[i, b, 8], x[i, b, 9], x[i, b, 10], x[i, b, 11])
            wi = (wind[b, i, 0], wind[b, i, 1], wind[b, i, 2])
            if motors:
                xs, om, Wm, sat[i, b] = motor_sample(
                    plant_kind, xs, om, (hover_thrust + u[i, b, 0] + v[b, i, 0],
                                         u[i, b, 1] + v[b, i, 1], u[i, b, 2] + v[b, i, 2],
                                         u[i, b, 3] + v[b, i, 3]),
                    wi, prm, h, substeps, mot, rot)
                wr[i, b, 0], wr[i, b, 1], wr[i, b, 2], wr[i, b, 3] = Wm
                W0, W1, W2, W3 = Wm[0] - hover_thrust + du[0], Wm[1], Wm[2], Wm[3]
            else:
                W0, W1, W2, W3, sat[i, b] = applied_wrench(
                    plant_kind, (u[i, b, 0], u[i, b, 1], u[i, b, 2], u[i, b, 3]),
                    (v[b, i, 0], v[b, i, 1], v[b, i, 2], v[b, i, 3]), du, hover_thrust, rot)
                if plant_kind == LINEAR:
                    wr[i, b, 0], wr[i, b, 1] = W0 - du[0] + hover_thrust, W1 - du[1]
                    wr[i, b, 2], wr[i, b, 3] = W2 - du[2], W3 - du[3]
                else:
                    wr[i, b, 0], wr[i, b, 1], wr[i, b, 2], wr[i, b, 3] = W0, W1, W2, W3
                    # Eqs. 8-11 integrated by RK4, ``substeps`` steps of h = Ts / substeps.
                    xs = rk4_substeps(xs, (W0, W1, W2, W3), wi, prm, h, substeps)
            if plant_kind == LINEAR:
                # x(i+1) = Ad x(i) + Bd W + Ed wind: the ZOH of the true plant's hover
                # linearisation (eq. 12 with the true parameters), nonzeros only.
                for a in range(12):
                    zp[a] = x[i, b, a]
                zp[12], zp[13], zp[14], zp[15] = W0, W1, W2, W3
                zp[16], zp[17], zp[18] = wi
                for a in range(12):
                    acc = 0.0
                    for k in range(pw):
                        acc += pval[b, a, k] * zp[pcol[b, a, k]]
                    x[i + 1, b, a] = acc
            else:
                for a in range(12):
                    x[i + 1, b, a] = xs[a]
            if ctrl_kind == OBSERVER:
                # Observer, eq. 19 with the reference: x_hat(i+1) = [A | B | K_ob] [x_hat; u;
                # y_m - r - C x_hat], nonzeros in column order.
                for c in range(4):
                    zo[nx + c] = u[i, b, c]
                zo[nx + 4] = ex - zo[X]
                zo[nx + 5] = ey - zo[Y]
                zo[nx + 6] = m2 - r[b, i, 2] - zo[Z]
                zo[nx + 7] = m3 - r[b, i, 3] - zo[PSI]
                for a in range(nx):
                    acc = 0.0
                    for k in range(ow):
                        acc += oval[a, k] * zo[ocol[a, k]]
                    xh[i + 1, b, a] = acc
                if heading:
                    # Back to world axes, Rz(psi_m).
                    px, py = xh[i + 1, b, X], xh[i + 1, b, Y]
                    xh[i + 1, b, X], xh[i + 1, b, Y] = cp * px - sp * py, sp * px + cp * py
                    px, py = xh[i + 1, b, VX], xh[i + 1, b, VY]
                    xh[i + 1, b, VX], xh[i + 1, b, VY] = cp * px - sp * py, sp * px + cp * py
            else:
                # The PID's integrators of the measured position errors (forward Euler).
                xh[i + 1, b, 0] = xh[i, b, 0] + Ts * (r[b, i, 0] - m0)
                xh[i + 1, b, 1] = xh[i, b, 1] + Ts * (r[b, i, 1] - m1)
                xh[i + 1, b, 2] = xh[i, b, 2] + Ts * (r[b, i, 2] - m2)
            cd = check_state(
                (x[i + 1, b, 0], x[i + 1, b, 1], x[i + 1, b, 2], x[i + 1, b, 3],
                 x[i + 1, b, 4], x[i + 1, b, 5], x[i + 1, b, 6], x[i + 1, b, 7],
                 x[i + 1, b, 8], x[i + 1, b, 9], x[i + 1, b, 10], x[i + 1, b, 11]),
                r[b, i + 1, 0], r[b, i + 1, 1], r[b, i + 1, 2], max_tilt, max_pos)
            if cd == 0 and ctrl_kind == OBSERVER:
                for a in range(nx):
                    if not math.isfinite(xh[i + 1, b, a]):
                        cd = 1
            if cd != 0:
                code[b], step[b] = cd, i + 1
                _blank(b, i + 1, x, xh, y, u, vh, sat, ym, wr)
                break
        if code[b] != 0:
            continue
        y[n, b, 0], y[n, b, 1], y[n, b, 2], y[n, b, 3] = (x[n, b, X], x[n, b, Y], x[n, b, Z],
                                                          x[n, b, PSI])
        j = measured_index(n, delay, rate_divider)
        ym[n, b, 0] = x[j, b, X] + meas_noise[b, j, X]
        ym[n, b, 1] = x[j, b, Y] + meas_noise[b, j, Y]
        ym[n, b, 2] = x[j, b, Z] + meas_noise[b, j, Z]
        ym[n, b, 3] = x[j, b, PSI] + meas_noise[b, j, PSI]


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
    rot = (rotor[0], rotor[1], rotor[2], rotor[3], rotor[4], rotor[5])
    mot = (motor[0], motor[1], motor[2], motor[3], motor[4], motor[5])
    gains = (pid[0], pid[1], pid[2], pid[3], pid[4], pid[5], pid[6], pid[7], pid[8], pid[9],
             pid[10])
    nom = (nominal[0], nominal[1], nominal[2], nominal[3], nominal[4], nominal[5],
           nominal[6], nominal[7])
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
    for i in range(n):
        j = measured_index(i, delay, rate_divider)
        # The measurements (gathered: the held sample j of each flight's history).
        for k in range(nl):
            b = fl[k]
            y[i, b, 0], y[i, b, 1] = S[X * L + k], S[Y * L + k]
            y[i, b, 2], y[i, b, 3] = S[Z * L + k], S[PSI * L + k]
            m0, m1 = x[j, b, X] + meas_noise[b, j, X], x[j, b, Y] + meas_noise[b, j, Y]
            m2, m3 = x[j, b, Z] + meas_noise[b, j, Z], x[j, b, PSI] + meas_noise[b, j, PSI]
            ym[i, b, 0], ym[i, b, 1], ym[i, b, 2], ym[i, b, 3] = m0, m1, m2, m3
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
                ms = (M[k], M[L + k], M[2 * L + k], S[3 * L + k] + meas_noise[b, i, 3],
                      S[4 * L + k] + meas_noise[b, i, 4], S[5 * L + k] + meas_noise[b, i, 5],
                      S[6 * L + k] + meas_noise[b, i, 6], S[7 * L + k] + meas_noise[b, i, 7],
                      M[3 * L + k], S[9 * L + k] + meas_noise[b, i, 9],
                      S[10 * L + k] + meas_noise[b, i, 10], S[11 * L + k] + meas_noise[b, i, 11])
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
                    wr[i, b, 0], wr[i, b, 1], wr[i, b, 2], wr[i, b, 3] = W0, W1, W2, W3
                    S[24 * L + k], S[25 * L + k] = W0, W1
                    S[26 * L + k], S[27 * L + k] = W2, W3
                else:
                    wr[i, b, 0], wr[i, b, 1] = W0 - du[0] + hover_thrust, W1 - du[1]
                    wr[i, b, 2], wr[i, b, 3] = W2 - du[2], W3 - du[3]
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
                    wr[i, b, c] = MW[c * L + k] * kk
                if not nonlinear:
                    # The linear plant gets the sample's mean wrench (kernel.motor_sample).
                    S[24 * L + k] = wr[i, b, 0] - hover_thrust + du0[b, 0]
                    S[25 * L + k], S[26 * L + k] = wr[i, b, 1], wr[i, b, 2]
                    S[27 * L + k] = wr[i, b, 3]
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
                for q in range(ow):
                    g = oval[a, q]
                    # Known >= 0 (the columns are), so that ZO[zc + k] needs no negative-index
                    # wraparound: the loop vectorises.
                    zc = max(ocol[a, q], 0) * L
                    for k in range(nl):
                        XN[xa + k] = XN[xa + k] + g * ZO[zc + k]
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
                xh[i + 1, b, a] = XH[a * L + k]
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
        y[n, b, 0], y[n, b, 1], y[n, b, 2], y[n, b, 3] = (x[n, b, X], x[n, b, Y], x[n, b, Z],
                                                          x[n, b, PSI])
        j = measured_index(n, delay, rate_divider)
        ym[n, b, 0] = x[j, b, X] + meas_noise[b, j, X]
        ym[n, b, 1] = x[j, b, Y] + meas_noise[b, j, Y]
        ym[n, b, 2] = x[j, b, Z] + meas_noise[b, j, Z]
        ym[n, b, 3] = x[j, b, PSI] + meas_noise[b, j, PSI]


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


@njit
def _blank(b, s, x, xh, y, u, vh, sat, ym, wr):  # pragma: no cover - jitted
    """Flight ``b`` diverged at sample ``s``: NaN from there on (``x, xh`` after it), as the
    single flight's NaN-filled outputs, and no saturation."""
    x[s + 1:, b] = np.nan
    xh[s + 1:, b] = np.nan
    y[s:, b] = np.nan
    ym[s:, b] = np.nan
    u[s:, b] = np.nan
    vh[s:, b] = np.nan
    wr[s:, b] = np.nan
    sat[s:, b] = 0


def plant_rows(M1: np.ndarray, M2: np.ndarray, M3: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~dobc_cli.core.kernel.sparse_rows` of the true plant's ``[Ad | Bd | Ed]``,
    called with read-only views: the argument types of the body's own call (the observer's
    matrices are read-only), so one compiled ``sparse_rows`` serves both."""
    views = []
    for m in (M1, M2, M3):
        w = np.ascontiguousarray(m).view()
        w.setflags(write=False)
        views.append(w)
    return sparse_rows(*views)


_NO_ROWS = (np.zeros((12, 1), dtype=np.int64), np.zeros((12, 1)))


def _one(a: np.ndarray) -> np.ndarray:
    """A flight's ``(samples, ...)`` array as the batch of one ``(samples, 1, ...)`` (a view:
    the body writes into the flight's own array)."""
    return a.reshape(a.shape[0], 1, *a.shape[1:])


def closed_loop(ctrl_kind, plant_kind, Ad, Bd, Ed, du0, params, hover_thrust, substeps, Ts, K, A,
                B, Kob, nv, pid, nominal, rdot, r, v, wind, limits, rotor, motor, meas_noise,
                rate_divider, delay, frame, Dfb, use_dfb, x, xh, y, u, vh, sat, ym, wr):
    """The closed loop of one flight in place on preallocated outputs (``x[0]``, ``xh[0]`` set
    by the caller): :func:`flights` with a batch of one. Returns ``(status, step)``: status 0
    ok, or the divergence reason code and the sample index at which the state left the limits.

    Per sample i (paper eqs. 19, 25-26; the observer runs on the tracking error)::

        y(i)       = C x(i) = (x, y, z, psi)                       measured outputs
        y_m(i)     = y(j) + bias + n(j)                             what the controller sees
        u(i)       = -K x_hat_n(i) - v_hat(i)                       control law, eqs. 25-26
        plant      : hover thrust m_n g + u(i) + v(i), held over Ts (eq. 12 linear, 8-11 RK4)
        x_hat(i+1) = A x_hat(i) + B u(i) + K_ob (y_m(i) - r(i) - C x_hat(i))     observer, eq. 19

    ``ctrl_kind`` :data:`~dobc_cli.core.kernel.OBSERVER`: observer-based state feedback (DOBC;
    the LQR baseline with ``nv = 0``), ``xh`` the observer state; ``PID``: the cascade PID
    (``pid`` gains, ``nominal``, ``rdot``), ``xh`` its integrator states (x, y, z) [m s].

    Measurement: at sample i the controller holds the output measurement of sample ``j =
    measured_index(i, delay, rate_divider)``, the true x, y, z, psi of x(j) plus
    ``meas_noise[j]``, recorded in ``ym[i]``; the PID's other states are x(i) +
    ``meas_noise[i]``. ``frame`` HEADING: the observer works in the frame turned by the
    measured yaw psi_m: its horizontal position and velocity estimates and the horizontal
    error are rotated by Rz(-psi_m) before the law and the update, and the updated estimates
    back, so ``xh`` is stored in world axes. ``motor[0] != 0``: lagged rotor speeds
    (:func:`~dobc_cli.core.kernel.motor_sample`). ``wr[i]`` is the wrench the plant received.

    Control law of the observer-based controllers (the contract for augmented designs)::

        u(i) = -v_hat(i) - K[:, :12] x_hat[:12] - K[:, 12:nk] x_hat[12:nk]  [- Dfb e(i)]

    ``K`` is ``(4, nk)`` with ``12 <= nk <= nx``: the columns past 12 multiply the later
    entries of x_hat (in the observer's frame; only x, y, vx, vy are turned by the heading
    frame), summed after the first 12 terms, so ``nk = 12`` is the plain law bit for bit.
    ``use_dfb != 0`` subtracts the feedthrough ``Dfb (4, 4)`` times the measured error ``e(i) =
    y_m(i) - r(i)`` in the observer's frame (ex, ey turned by Rz(-psi_m) in the heading frame;
    z, psi as they are), in the order ``e0, e1, e2, e3``; ``use_dfb = 0`` skips it. The u(i)
    so formed is what the plant receives and what the observer update uses.

    The matrix-vector products run over the nonzero entries only
    (:func:`~dobc_cli.core.kernel.sparse_rows`): each row sums ``A[a, j] x_hat[j]`` in column
    order, then the ``B u`` terms, then the ``K_ob e`` terms (the reference, core.oracle,
    sums the three products separately: they agree to rounding, tested).

    The inputs before ``x`` are the fields of :class:`~dobc_cli.core.simulation.LoopInputs`
    of the same names (``kernel_args`` passes them by these names); ``x, xh, y, u, vh, sat,
    ym, wr`` are the outputs (each flight's own arrays).
    """
    # The nonlinear plant does not read the linear plant's rows.
    pcol, pval = plant_rows(Ad, Bd, Ed) if plant_kind == LINEAR else _NO_ROWS
    code = np.zeros(1, dtype=np.int64)
    step = np.zeros(1, dtype=np.int64)
    with announce("flight", (flights,)):
        flights(ctrl_kind, plant_kind, pcol[None], pval[None], du0[None], params[None],
                hover_thrust, substeps, Ts, K, A, B, Kob, nv, pid, nominal, rdot[None],
                r[None], v[None], wind[None], limits, rotor, motor, meas_noise[None],
                rate_divider, delay, frame, Dfb, use_dfb, _one(x), _one(xh), _one(y), _one(u),
                _one(vh), _one(sat), _one(ym), _one(wr), code, step)
    return int(code[0]), int(step[0])
