"""The batched Monte Carlo core: many flights of one design in one compiled call.

A batch is a set of flights that share the design (K, the observer A, B, K_ob), the controller,
the plant model and its substeps, Ts, N, the divergence limits and the rotor model: the seeds of
a grid point, the grid points of a sweep over the true plant, the seeds of a multi-seed run. What
may differ per flight: the true plant (parameters, its ZOH), the initial state, the reference,
the input disturbance and the wind.

Layout: structure of arrays with the batch innermost, ``x[i, a, b]`` (sample, state, flight), so
that each step's loops over the flights run over contiguous memory. Every flight does exactly the
arithmetic of :func:`dobc_cli.core.simulation.closed_loop`, in the same order (the same helpers, no
``fastmath``), so the batched results equal the single-flight kernel's bit for bit (tested to
1e-12): batching changes where the time goes, not the numbers. A diverged flight stops being
integrated (its later rows are NaN, as in the single-flight kernel); the others go on.

:func:`fly_batch` is the front door: scenarios (or seeds of one scenario) in, arrays out.
Observer-based controllers only (DOBC, the LQR baseline); the PID flies with the single-flight
kernel (:func:`dobc_cli.core.simulation.simulate`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from ..scenario import Scenario
from .dynamics import LANE_ROWS, LANES, rk4_lanes
from .kernel import LINEAR, OBSERVER, OK, WORLD, applied_wrench, check_state, sparse_rows
from .simulation import LoopInputs, _divergence_detail, prepare

#: Flights per compiled call at most (the outputs of 64 flights of 900 samples take ~20 MB; the
#: RK4 runs them in lanes of dynamics.LANES = 64).
MAX_BATCH = 64


@numba.njit(cache=True)
def closed_loop_batch(plant_kind, pcol, pval, du0, params, hover_thrust, substeps, Ts, K, A, B,
                      Kob, nv, Dfb, use_dfb, r, v, wind, limits, rotor, x, xh, y, u, vh, sat,
                      code, step):  # pragma: no cover - jitted
    """The closed loop of :func:`dobc_cli.core.simulation.closed_loop` for ``nb`` flights at once.

    The per-flight inputs read a few values per sample are flight first, as stacked: ``r (nb,
    N+1, 4)``, ``v (nb, N, 4)``, ``wind (nb, N+1, 3)``; the others have the flight last:
    ``du0 (4, nb)``, ``params (8, nb)``, the plant's nonzeros ``pcol, pval (12, w,
    nb)`` (:func:`~dobc_cli.core.kernel.sparse_rows` of its ``[Ad | Bd | Ed]``, padded to a common
    width with zero entries, which add exact zeros); outputs ``x (N+1, 12, nb)``, ``xh (N+1, nx,
    nb)``, ``y (N+1, 4, nb)``, ``u, vh (N, 4, nb)``, ``sat (N, nb)``, with ``x[0]`` and ``xh[0]``
    set; every other entry is written (``y[N]`` of a diverged flight excepted: the caller
    masks it), so the caller may allocate them uninitialised. Writes ``code[b]`` (0 ok, else
    the divergence reason) and ``step[b]`` (the sample at which the state left the limits, -1
    if none).

    Each stage loops over the flights innermost (contiguous), with the per-flight sums in the
    single-flight kernel's order (the law with the kernel's ``K (4, nk)`` and ``Dfb``
    contract, :func:`dobc_cli.core.kernel.closed_loop`). A diverged flight is carried on (its
    values are discarded by the caller from its divergence on), so that the loops keep their
    shape.
    """
    n = u.shape[0]
    nx = A.shape[0]
    nk = K.shape[1]
    nb = x.shape[2]
    ocol, oval = sparse_rows(A, B, Kob)
    ow = oval.shape[1]
    pw = pval.shape[1]
    zo = np.empty((nx + 8, nb))
    zp = np.empty((19, nb))
    acc = np.empty(nb)
    h = Ts / substeps
    max_tilt, max_pos = limits[0], limits[1]
    rot = (rotor[0], rotor[1], rotor[2], rotor[3], rotor[4], rotor[5])
    live = np.ones(nb, dtype=np.bool_)
    lanes = np.zeros(((nb + LANES - 1) // LANES, LANE_ROWS * LANES))
    for b in range(nb):
        for a in range(8):
            lanes[b // LANES, (31 + a) * LANES + b % LANES] = params[a, b]
    for b in range(nb):
        code[b] = 0
        step[b] = -1
    for i in range(n):
        for c, a in ((0, 0), (1, 1), (2, 2), (3, 8)):
            for b in range(nb):
                y[i, c, b] = x[i, a, b]
        # The control law: u = -v_hat - K x_hat, summed over j in order.
        for c in range(4):
            for b in range(nb):
                vhat = xh[i, 12 + c, b] if nv > 0 else 0.0
                vh[i, c, b] = vhat
                acc[b] = -vhat
            for j in range(12):
                kc = K[c, j]
                for b in range(nb):
                    acc[b] -= kc * xh[i, j, b]
            for j in range(12, nk):
                kc = K[c, j]
                for b in range(nb):
                    acc[b] -= kc * xh[i, j, b]
            if use_dfb != 0:
                for j, a in ((0, 0), (1, 1), (2, 2), (3, 8)):
                    dc = Dfb[c, j]
                    for b in range(nb):
                        acc[b] -= dc * (x[i, a, b] - r[b, i, j])
            for b in range(nb):
                u[i, c, b] = acc[b]
        # The plant.
        for b in range(nb):
            W0, W1, W2, W3, sat[i, b] = applied_wrench(
                plant_kind, (u[i, 0, b], u[i, 1, b], u[i, 2, b], u[i, 3, b]),
                (v[b, i, 0], v[b, i, 1], v[b, i, 2], v[b, i, 3]),
                (du0[0, b], du0[1, b], du0[2, b], du0[3, b]), hover_thrust, rot)
            zp[12, b], zp[13, b], zp[14, b], zp[15, b] = W0, W1, W2, W3
        if plant_kind == LINEAR:
            for a in range(12):
                for b in range(nb):
                    zp[a, b] = x[i, a, b]
            for a in range(3):
                for b in range(nb):
                    zp[16 + a, b] = wind[b, i, a]
            for a in range(12):
                for b in range(nb):
                    acc[b] = 0.0
                for k in range(pw):
                    for b in range(nb):
                        acc[b] += pval[a, k, b] * zp[pcol[a, k, b], b]
                for b in range(nb):
                    x[i + 1, a, b] = acc[b]
        else:
            # The RK4 in lanes (dynamics.rk4_lanes: vectorised over the flights), LANES at a
            # time; the parameters are held in the buffer from the start.
            for b0 in range(0, nb, LANES):
                S = lanes[b0 // LANES]
                nl = min(LANES, nb - b0)
                for k in range(nl):
                    b = b0 + k
                    for a in range(12):
                        S[a * LANES + k] = x[i, a, b]
                    for a in range(4):
                        S[(24 + a) * LANES + k] = zp[12 + a, b]
                    for a in range(3):
                        S[(28 + a) * LANES + k] = wind[b, i, a]
                rk4_lanes(S, h, substeps, nl)
                for a in range(12):
                    for k in range(nl):
                        x[i + 1, a, b0 + k] = S[a * LANES + k]
        # The observer: [A | B | K_ob] [x_hat; u; e], nonzeros in column order.
        for j in range(nx):
            for b in range(nb):
                zo[j, b] = xh[i, j, b]
        for c in range(4):
            for b in range(nb):
                zo[nx + c, b] = u[i, c, b]
        for c, a in ((0, 0), (1, 1), (2, 2), (3, 8)):
            for b in range(nb):
                zo[nx + 4 + c, b] = y[i, c, b] - r[b, i, c] - xh[i, a, b]
        for a in range(nx):
            for b in range(nb):
                acc[b] = 0.0
            for k in range(ow):
                col = ocol[a, k]
                ov = oval[a, k]
                for b in range(nb):
                    acc[b] += ov * zo[col, b]
            for b in range(nb):
                xh[i + 1, a, b] = acc[b]
        # Divergence checks on the new state.
        for b in range(nb):
            if not live[b]:
                continue
            cd = check_state(
                (x[i + 1, 0, b], x[i + 1, 1, b], x[i + 1, 2, b], x[i + 1, 3, b], x[i + 1, 4, b],
                 x[i + 1, 5, b], x[i + 1, 6, b], x[i + 1, 7, b], x[i + 1, 8, b], x[i + 1, 9, b],
                 x[i + 1, 10, b], x[i + 1, 11, b]),
                r[b, i + 1, 0], r[b, i + 1, 1], r[b, i + 1, 2], max_tilt, max_pos)
            if cd == 0:
                for j in range(nx):
                    if not math.isfinite(xh[i + 1, j, b]):
                        cd = 1
            if cd != 0:
                code[b] = cd
                step[b] = i + 1
                live[b] = False
    for b in range(nb):
        if live[b]:
            y[n, 0, b], y[n, 1, b], y[n, 2, b], y[n, 3, b] = (x[n, 0, b], x[n, 1, b],
                                                              x[n, 2, b], x[n, 8, b])


@dataclass(frozen=True)
class BatchResult:
    """Flights of one batch, flight first (``[b]`` is flight ``b``; ``r, v, wind`` contiguous,
    the outputs views of the kernel's flight-last arrays, so not contiguous).

    Attributes
    ----------
    t : (N+1,) ndarray
        Sample times [s] (common).
    r, y : (B, N+1, 4) ndarray
        Reference and output (x, y, z [m], psi [rad]); rows after a divergence NaN.
    x : (B, N+1, 12) ndarray
        True state.
    x_hat : (B, N+1, nx) ndarray
        Observer state.
    u, v, v_hat : (B, N, 4) ndarray
        Control, true and estimated input disturbance.
    wind : (B, N+1, 3) ndarray
        Wind velocity [m/s].
    saturated : (B, N) ndarray
        Rotors at a speed limit per sample.
    status : (B,) int8 ndarray
        0 ok, 1 diverged.
    diverged_at : (B,) ndarray
        Time of divergence [s], NaN when ok.
    reasons : tuple of str
        Divergence detail per flight (empty when ok).
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    x: np.ndarray
    x_hat: np.ndarray
    u: np.ndarray
    v: np.ndarray
    v_hat: np.ndarray
    wind: np.ndarray
    saturated: np.ndarray
    status: np.ndarray
    diverged_at: np.ndarray
    reasons: tuple[str, ...]


def batch_key(inp: LoopInputs) -> tuple:
    """What flights of one batch must share (their :class:`LoopInputs` besides the per-flight
    arrays): flights with equal keys may fly together."""
    return (inp.ctrl_kind, inp.plant_kind, inp.substeps, float(inp.Ts), inp.v.shape[0],
            inp.nv, float(inp.hover_thrust), tuple(inp.limits.tolist()),
            tuple(inp.rotor.tolist()), inp.K.tobytes(), inp.A.tobytes(), inp.B.tobytes(),
            inp.Kob.tobytes(), inp.A.shape, inp.K.shape, inp.use_dfb, inp.Dfb.tobytes())


def _stack_plant(inputs: Sequence[LoopInputs]) -> tuple[np.ndarray, np.ndarray]:
    """Per-flight nonzeros of ``[Ad | Bd | Ed]``, padded to a common width (``(12, w, nb)``)."""
    rows = [sparse_rows(i.Ad, i.Bd, i.Ed) for i in inputs]
    w = max(v.shape[1] for _, v in rows)
    col = np.zeros((12, w, len(rows)), dtype=np.int64)
    val = np.zeros((12, w, len(rows)))
    for b, (c, v) in enumerate(rows):
        col[:, : c.shape[1], b] = c
        val[:, : v.shape[1], b] = v
    return col, val


def run_batch(inputs: Sequence[LoopInputs], timings: dict[str, float] | None = None
              ) -> BatchResult:
    """Fly prepared flights (equal :func:`batch_key`) in one compiled call.

    ``timings``, if given, receives the wall time [s] of each stage: ``stack`` (the inputs
    stacked, the outputs allocated), ``kernel`` (the compiled loop), ``finish`` (divergences
    masked, the result assembled).

    Raises
    ------
    ValueError
        Empty, a PID controller, or flights that do not share a batch key.
    """
    if not inputs:
        raise ValueError("run_batch: no flights")
    first = inputs[0]
    if first.ctrl_kind != OBSERVER:
        raise ValueError("run_batch: observer-based controllers only (dobc, lqr)")
    for i in inputs:
        # The batched loop has the single-flight kernel's arithmetic from before the sensor,
        # motor and heading models: refuse, rather than fly a different model silently.
        if i.motor[0] != 0.0 or i.meas_noise.any() or i.rate_divider != 1 or i.delay != 0 \
                or i.frame != WORLD:
            raise ValueError("run_batch: sensors (noise, rate_divider, delay), motors and "
                             "controller.frame: heading are modelled by the single-flight "
                             "kernel only (dobc_cli.simulate)")
    key = batch_key(first)
    if any(batch_key(i) != key for i in inputs[1:]):
        raise ValueError("run_batch: the flights do not share design, plant model, Ts, N, "
                         "limits and rotor model")
    nb, n, nx = len(inputs), first.v.shape[0], first.A.shape[0]
    t0 = time.perf_counter()

    def stack(name: str, last: bool = True) -> np.ndarray:
        if not last:  # flight first: one contiguous copy per flight
            return np.stack([getattr(i, name) for i in inputs])
        return np.ascontiguousarray(np.stack([getattr(i, name) for i in inputs], axis=-1))

    r, v, wind = stack("r", False), stack("v", False), stack("wind", False)
    du0, params = stack("du0"), stack("params")
    pcol, pval = _stack_plant(inputs)
    # Uninitialised: the kernel writes every entry (np.full cost 0.06 ms per flight).
    x = np.empty((n + 1, 12, nb))
    xh = np.empty((n + 1, nx, nb))
    x[0] = stack("x0")
    xh[0] = stack("xhat0")
    y = np.empty((n + 1, 4, nb))
    u = np.empty((n, 4, nb))
    vh = np.empty((n, 4, nb))
    sat = np.empty((n, nb), dtype=np.int64)
    code = np.zeros(nb, dtype=np.int64)
    step = np.zeros(nb, dtype=np.int64)
    t1 = time.perf_counter()
    closed_loop_batch(first.plant_kind, pcol, pval, du0, params, first.hover_thrust,
                      first.substeps, first.Ts, first.K, first.A, first.B, first.Kob, first.nv,
                      first.Dfb, first.use_dfb, r, v, wind, first.limits, first.rotor, x, xh, y,
                      u, vh, sat, code, step)
    t2 = time.perf_counter()
    # Flight first, as views (no copy: a batch's outputs are tens of MB).
    xb, xhb, yb = x.transpose(2, 0, 1), xh.transpose(2, 0, 1), y.transpose(2, 0, 1)
    ub, vhb = u.transpose(2, 0, 1), vh.transpose(2, 0, 1)
    status = np.zeros(nb, dtype=np.int8)
    dat = np.full(nb, math.nan)
    reasons = []
    for b in range(nb):
        if code[b] != OK:
            s = int(step[b])
            # As the single-flight kernel, which stops there, and simulate(): nothing from the
            # divergent sample on is kept.
            xhb[b, s + 1:] = np.nan
            ub[b, s:] = np.nan
            vhb[b, s:] = np.nan
            sat[s:, b] = 0
            xb[b, s + 1:] = np.nan
            yb[b, s:] = np.nan
            yb[b, s, :] = xb[b, s, [0, 1, 2, 8]]
            status[b] = 1
            dat[b] = s * first.Ts
            reasons.append(_divergence_detail(int(code[b]), s, xb[b], inputs[b].r, first.Ts,
                                              first.limits))
        else:
            reasons.append("")
    out = BatchResult(t=np.arange(n + 1) * first.Ts, r=r, y=yb, x=xb,
                      x_hat=xhb, u=ub, v=v, v_hat=vhb, wind=wind, saturated=sat.T, status=status,
                      diverged_at=dat, reasons=tuple(reasons))
    if timings is not None:
        timings.update(stack=t1 - t0, kernel=t2 - t1, finish=time.perf_counter() - t2)
    return out


@numba.njit(cache=True)
def _block_sum(a, lo, n):  # pragma: no cover - jitted
    """NumPy's pairwise summation of ``a[lo:lo + n]`` for ``n <= 128`` (its leaf)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit(cache=True)
def pairwise_sum(a, lo, n):  # pragma: no cover - jitted
    """``numpy.sum(a[lo:lo + n])`` of a float64 array, bit for bit: NumPy's pairwise summation
    (sequential below 8 terms, eight partial sums up to 128, halves rounded down to a multiple
    of 8 above) replayed. Its recursion runs on an explicit stack (numba does not cache
    recursive functions reliably)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    seg_lo = np.empty(64, dtype=np.int64)
    seg_n = np.empty(64, dtype=np.int64)
    phase = np.zeros(64, dtype=np.int64)  # 0 new, 1 left pending, 2 right pending
    left = np.empty(64)
    seg_lo[0], seg_n[0], sp = lo, n, 1
    while True:
        k = sp - 1
        if phase[k] == 0 and seg_n[k] > 128:
            half = seg_n[k] // 2
            half -= half % 8
            phase[k] = 1
            seg_lo[sp], seg_n[sp], phase[sp] = seg_lo[k], half, 0
            sp += 1
            continue
        val = _block_sum(a, seg_lo[k], seg_n[k]) if phase[k] == 0 else left[k]
        sp -= 1
        # Hand the finished segment's sum to its parent.
        while True:
            if sp == 0:
                return val
            par = sp - 1
            if phase[par] == 1:
                half = seg_n[par] // 2
                half -= half % 8
                left[par] = val
                phase[par] = 2
                seg_lo[sp], seg_n[sp], phase[sp] = seg_lo[par] + half, seg_n[par] - half, 0
                sp += 1
                break
            val = left[par] + val
            sp -= 1


@numba.njit(cache=True)
def _rms_max_of(vals, lo, sq):  # pragma: no cover - jitted
    """RMS and max |.| of ``vals[lo:]`` over its finite entries, as metrics._rms_max."""
    n = vals.shape[0] - lo
    cnt = 0
    mx = 0.0
    for i in range(n):
        z = vals[lo + i]
        if math.isfinite(z):
            cnt += 1
            sq[i] = z * z
            if abs(z) > mx:
                mx = abs(z)
        else:
            sq[i] = 0.0
    if cnt == 0:
        return math.nan, math.nan
    return math.sqrt(pairwise_sum(sq, 0, n) / cnt), mx


@numba.njit(cache=True)
def _convergence(t, err, band):  # pragma: no cover - jitted
    """metrics.convergence_time: first time after which ``err <= band`` to the end."""
    n = err.shape[0]
    last = -1
    for i in range(n):
        if not err[i] <= band:
            last = i
    if last < 0:
        return t[0]
    if last == n - 1:
        return math.inf
    return t[last + 1]


@numba.njit(cache=True)
def metrics_kernel(t, r, y, u, v, vh, x, tail0, band, out):  # pragma: no cover - jitted
    """Every metric of each flight into ``out (nb, 33)`` (metric_names order) from flight-first
    arrays ``r, y (nb, N+1, 4)``, ``u, v, vh (nb, N, 4)``, ``x (nb, N+1, 2)`` (phi, theta);
    ``tail0`` is
    the first sample of the tail window. The operations of metrics.compute_metrics with its
    sums replayed by :func:`pairwise_sum`: equal to it bit for bit."""
    nb, n1 = y.shape[0], y.shape[1]
    n = u.shape[1]
    col = np.empty(n1)
    sq = np.empty(n1)
    exyz = np.empty(n1)
    tilt = np.empty(2 * n1)
    for b in range(nb):
        for i in range(n1):
            e0 = y[b, i, 0] - r[b, i, 0]
            e1 = y[b, i, 1] - r[b, i, 1]
            e2 = y[b, i, 2] - r[b, i, 2]
            exyz[i] = math.sqrt(((0.0 + e0 * e0) + e1 * e1) + e2 * e2)
        for c in range(5):
            if c < 4:
                for i in range(n1):
                    col[i] = y[b, i, c] - r[b, i, c]
            else:
                for i in range(n1):
                    col[i] = exyz[i]
            out[b, c], out[b, 5 + c] = _rms_max_of(col, 0, sq)
            out[b, 10 + c], out[b, 15 + c] = _rms_max_of(col, tail0, sq)
            if c < 3:
                for i in range(n1):
                    col[i] = abs(col[i])
                out[b, 21 + c] = _convergence(t, col, band)
        out[b, 20] = _convergence(t, exyz, band)
        ucol = col[:n]
        for c in range(4):
            for i in range(n):
                ucol[i] = u[b, i, c]
            out[b, 24 + c] = _rms_max_of(ucol, 0, sq)[0]
            for i in range(n):
                ucol[i] = v[b, i, c] - vh[b, i, c]
            out[b, 28 + c] = _rms_max_of(ucol, 0, sq)[0]
        for i in range(n1):
            tilt[2 * i] = x[b, i, 0]
            tilt[2 * i + 1] = x[b, i, 1]
        out[b, 32] = _rms_max_of(tilt, 0, np.empty(2 * n1))[1]


def batch_metrics(res: BatchResult, tail_start: float, convergence_band: float,
                  controller: str = "dobc") -> np.ndarray:
    """Every metric of each flight, ``(B, len(metric_names()))`` in
    :func:`dobc_cli.scenario.metric_names` order, equal bit for bit to
    :func:`dobc_cli.metrics.compute_metrics` flight by flight (tested) at a fraction of its cost
    (one compiled pass instead of some thirty NumPy calls per flight).

    Parameters
    ----------
    res : BatchResult
    tail_start : float
        Start of the tail window [s].
    convergence_band : float
        Band on ``|e_xyz|`` [m].
    controller : str
        The controller flown (``rmse_vhat_<c>`` is NaN for one without a disturbance estimate).
    """
    c = np.ascontiguousarray  # the kernel reads each flight's rows in order
    return _not_applicable(_metrics(res.t, c(res.r), c(res.y), c(res.u), c(res.v),
                                    c(res.v_hat), c(res.x[:, :, 6:8]), tail_start,
                                    convergence_band), controller)


def _not_applicable(out: np.ndarray, controller: str) -> np.ndarray:
    """NaN in the ``rmse_vhat_<c>`` columns of a controller without a disturbance estimate
    (as :func:`dobc_cli.metrics.compute_metrics`)."""
    from ..metrics import VHAT_METRICS, estimates_disturbance
    from ..scenario import metric_names

    if not estimates_disturbance(controller):
        names = metric_names()
        out[..., [names.index(k) for k in VHAT_METRICS]] = np.nan
    return out


def _metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, u: np.ndarray, v: np.ndarray,
             vh: np.ndarray, x: np.ndarray, tail_start: float, band: float) -> np.ndarray:
    from ..scenario import metric_names

    tail = np.flatnonzero(t >= tail_start - 1e-12)
    tail0 = int(tail[0]) if tail.size else t.size
    if len(metric_names()) != 33:  # the kernel's columns; a new metric must be added to it
        raise RuntimeError("metrics_kernel computes 33 metrics; metric_names() has "
                           f"{len(metric_names())}")
    out = np.empty((y.shape[0], 33))
    metrics_kernel(t, r, y, u, v, vh, x, tail0, float(band), out)
    return out


def flight_metrics(res: object, spec: object, duration: float) -> np.ndarray:
    """Every metric of one :class:`~dobc_cli.core.simulation.SimResult` as a ``(M,)`` array in
    :func:`dobc_cli.scenario.metric_names` order: :func:`dobc_cli.metrics.metrics_of`'s values,
    bit for bit, in one compiled pass (a sweep point's metrics cost 0.03 ms instead of 0.16).

    Parameters
    ----------
    res : SimResult
    spec : MetricsSpec
    duration : float
        Flight duration [s] (the default tail starts at half of it).
    """
    tail = spec.tail_start if spec.tail_start is not None else 0.5 * duration
    return _not_applicable(_metrics(res.t, res.r[None], res.y[None], res.u[None], res.v[None],
                                    res.v_hat[None], res.x[None, :, 6:8], tail,
                                    spec.convergence_band)[0], res.controller)


def fly_batch(scenarios: Scenario | Sequence[Scenario], seeds: Sequence[int] | None = None, *,
              controller: str | None = None) -> BatchResult:
    """Fly several realisations in one compiled call (in batches of :data:`MAX_BATCH`).

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        One scenario (with ``seeds``: one flight per seed, each with ``disturbance.seed`` set to
        it) or several (one flight each; they must share the design, plant model, Ts, N, limits
        and rotor model).
    seeds : sequence of int, optional
        Disturbance seeds of the flights of a single scenario.
    controller : str, optional
        ``"dobc"`` or ``"lqr"`` (default: the scenario's primary controller).

    Returns
    -------
    BatchResult
        Flight ``b`` is the flight of ``scenarios[b]`` (or of ``seeds[b]``); its arrays equal
        :func:`dobc_cli.core.simulation.simulate`'s for that scenario.
    """
    from ..design import design_for

    if isinstance(scenarios, Scenario):
        sc = scenarios
        scs = [sc] if seeds is None else [
            sc.model_copy(update={"disturbance": sc.disturbance.model_copy(
                update={"seed": int(s)})}) for s in seeds]
    else:
        scs = list(scenarios)
    ctrl = controller or scs[0].controllers[0]
    inputs = [prepare(s, design_for(s), ctrl) for s in scs]
    parts = [run_batch(inputs[k:k + MAX_BATCH]) for k in range(0, len(inputs), MAX_BATCH)]
    if len(parts) == 1:
        return parts[0]
    return BatchResult(t=parts[0].t, **{
        f: np.concatenate([getattr(p, f) for p in parts])
        for f in ("r", "y", "x", "x_hat", "u", "v", "v_hat", "wind", "saturated", "status",
                  "diverged_at")}, reasons=tuple(s for p in parts for s in p.reasons))
