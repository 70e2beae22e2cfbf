"""The compiled closed loop of every flight: one flight at a time, or many in lanes.

Two forms of one loop, for ``nb`` flights that share the design, the controller and the plant
model (every plant, controller (observer-based and PID), sensor, motor, frame and yaw option;
the per-sample equations are in :func:`closed_loop`'s docstring):

* :func:`flights` runs each flight through all its samples, a sample in one pass (measurement,
  law, plant by :func:`~dobc_cli.core.dynamics.rk4_substeps`, update, checks) with the state in
  registers: the single flight (a batch of one, ``x[:, None]`` views of its own arrays) and
  batches below :data:`LANE_MIN` flights. A single ``dobc run`` compiles only this one.
* :func:`~dobc_cli.core.lanes.flight_lanes` runs a sample a stage at a time over all live
  flights, their states in lane buffers: the observer's law and update vectorise over the
  flights (one design, so one coefficient per term for every lane), the nonlinear plant runs
  in the lanes of :func:`~dobc_cli.core.dynamics.rk4_lanes`; a diverged flight's lane is given
  to a live one. From :data:`LANE_MIN` flights on (``core.batch.run_batch``).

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
from .dynamics import rk4_substeps
from .kernel import (
    HEADING,
    LINEAR,
    OBSERVER,
    applied_wrench,
    check_state,
    loop_models,
    measured_index,
    motor_sample,
    pid_law,
    sparse_rows,
)

#: Flights of a batch from which it flies in lanes (:func:`~dobc_cli.core.lanes.flight_lanes`;
#: below, one at a time by :func:`flights`, which keeps the state in registers; the same bits).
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
    N, 4)``, ``wind (nb, N+1, 3)``, ``meas_noise (nb, N+1, 12)`` (or one row per flight ``(nb, 1,
    12)``, one flight's ``(1, N+1, 12)`` or one row ``(1, 1, 12)`` for every flight and
    sample); outputs, sample first (a
    sample's rows of every flight together): ``x (N+1, nb, 12)``, ``xh (N+1, nb, nx)``, ``y, ym
    (N+1, nb, 4)``, ``u, vh, wr (N, nb, 4)``, ``sat (N, nb)``,
    every entry written (NaN, and 0 in ``sat``, from a flight's divergence on), so they may be
    allocated uninitialised; ``code[b]`` (0 ok, else the divergence reason) and ``step[b]``
    (the sample at which the state left the limits, -1 if none).

    Each sample of a flight runs in one pass (measurement, law, plant, update, checks), the
    state in registers between them; :func:`~dobc_cli.core.lanes.flight_lanes` runs the same
    arithmetic a stage at a time over many flights.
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
    rot, mot, gains, nom = loop_models(rotor, motor, pid, nominal)
    heading = frame == HEADING
    motors = mot[0] != 0.0
    nsb, nsj = noise_steps(meas_noise)
    for b in range(nb):
        code[b] = 0
        step[b] = -1
        bn = b * nsb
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
            jn = j * nsj
            m0, m1 = x[j, b, X] + meas_noise[bn, jn, X], x[j, b, Y] + meas_noise[bn, jn, Y]
            m2, m3 = x[j, b, Z] + meas_noise[bn, jn, Z], x[j, b, PSI] + meas_noise[bn, jn, PSI]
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
                ni = i * nsj
                ms = (m0, m1, m2, x[i, b, 3] + meas_noise[bn, ni, 3],
                      x[i, b, 4] + meas_noise[bn, ni, 4], x[i, b, 5] + meas_noise[bn, ni, 5],
                      x[i, b, 6] + meas_noise[bn, ni, 6], x[i, b, 7] + meas_noise[bn, ni, 7],
                      m3, x[i, b, 9] + meas_noise[bn, ni, 9],
                      x[i, b, 10] + meas_noise[bn, ni, 10], x[i, b, 11] + meas_noise[bn, ni, 11])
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
        _last_sample(b, x, y, ym, meas_noise, delay, rate_divider)


@njit
def _last_sample(b, x, y, ym, meas_noise, delay, rate_divider):  # pragma: no cover - jitted
    """The outputs and the measurement of flight ``b`` at the last sample ``N`` (it flew to
    the end)."""
    n = y.shape[0] - 1
    y[n, b, 0], y[n, b, 1], y[n, b, 2], y[n, b, 3] = (x[n, b, X], x[n, b, Y], x[n, b, Z],
                                                      x[n, b, PSI])
    j = measured_index(n, delay, rate_divider)
    nsb, nsj = noise_steps(meas_noise)
    bn, jn, m = b * nsb, j * nsj, n * kept_step(ym)
    ym[m, b, 0] = x[j, b, X] + meas_noise[bn, jn, X]
    ym[m, b, 1] = x[j, b, Y] + meas_noise[bn, jn, Y]
    ym[m, b, 2] = x[j, b, Z] + meas_noise[bn, jn, Z]
    ym[m, b, 3] = x[j, b, PSI] + meas_noise[bn, jn, PSI]


@njit(inline="always")
def noise_steps(meas_noise):  # pragma: no cover - jitted
    """Index steps ``(flight, sample)`` into ``meas_noise``: 0 along an axis of length one,
    whose single flight or sample then serves every flight or sample (perfect sensors give
    one row; LoopInputs' default is one row of zeros), else 1."""
    return (1 if meas_noise.shape[0] > 1 else 0), (1 if meas_noise.shape[1] > 1 else 0)


@njit(inline="always")
def kept_step(out):  # pragma: no cover - jitted
    """Row step into a history output: 0 for one of one row, which is not kept (every sample
    writes row 0: :func:`~dobc_cli.core.batch.run_batch`'s ``lean``, for the histories the
    metrics do not read), else 1."""
    return 1 if out.shape[0] > 1 else 0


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
    return a[:, None]  # C-contiguous still (a length-1 axis); 4x cheaper than a reshape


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
