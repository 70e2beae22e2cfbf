"""Many flights per compiled call: the batched front of the one loop body (:mod:`.loop`).

A batch is a set of flights that share the design (K, the observer A, B, K_ob, Dfb), the
controller and its gains, the plant model and its substeps, Ts, N, the divergence limits, the
rotor and motor models, the sensor rate and delay and the frame (:func:`batch_key`): the seeds of
a grid point, the grid points of a sweep over the true plant, the seeds of a multi-seed run. What
may differ per flight: the true plant (parameters, its ZOH), the initial state, the reference,
the input disturbance, the wind and the measurement noise.

Every flight does exactly the arithmetic of the single flight (:func:`dobc_cli.core.simulation.
simulate`, a batch of one of the same body), so the batched results equal the single flights'
bit for bit (tested): batching changes where the time goes, not the numbers. A diverged flight
stops being integrated (its later rows are NaN, as the single flight's); the others go on.

:func:`fly_batch` is the front door: scenarios (or seeds of one scenario) in, arrays out; every
controller (DOBC, LQR, PID) and every plant, sensor, motor and frame option flies batched.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..scenario import Scenario
from .compiled import announce, njit
from .dynamics import LANES
from .kernel import LINEAR, OK
from .lanes import flight_lanes
from .loop import LANE_MIN, flights, plant_rows
from .memory import retain_freed_memory
from .simulation import LoopInputs, SimResult, mark_divergence, prepare, run_loop_full

#: Flights per compiled call at most (the outputs of 64 flights of 900 samples take ~25 MB; the
#: RK4 runs them in lanes of dynamics.LANES = 64).
MAX_BATCH = 64


@dataclass(frozen=True)
class BatchResult:
    """Flights of one batch, flight first (``[b]`` is flight ``b``; views of the kernel's
    sample-first arrays, so not contiguous).

    Attributes
    ----------
    t : (N+1,) ndarray
        Sample times [s] (common).
    r, y : (B, N+1, 4) ndarray
        Reference and output (x, y, z [m], psi [rad]); rows after a divergence NaN.
    x : (B, N+1, 12) ndarray
        True state.
    x_hat : (B, N+1, nx) ndarray or None
        Observer state (the PID: its three error integrals); None when not kept
        (:func:`run_batch`'s ``lean``).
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
    y_meas : (B, N+1, 4) ndarray or None
        What the controller measured (None when not kept).
    wrench : (B, N, 4) ndarray or None
        The wrench the plant received (None when not kept).
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    x: np.ndarray
    x_hat: np.ndarray | None
    u: np.ndarray
    v: np.ndarray
    v_hat: np.ndarray
    wind: np.ndarray
    saturated: np.ndarray
    status: np.ndarray
    diverged_at: np.ndarray
    reasons: tuple[str, ...]
    y_meas: np.ndarray | None = None
    wrench: np.ndarray | None = None

    def flight(self, b: int, controller: str = "dobc", rotors: bool = False) -> SimResult:
        """Flight ``b`` as the :class:`SimResult` :func:`~dobc_cli.core.simulation.simulate`
        gives for it (``rotors``: the scenario's rotor limits are on, so ``saturated`` is
        kept).

        Raises
        ------
        ValueError
            A lean batch (:func:`run_batch`): it kept no ``x_hat`` to give.
        """
        if self.x_hat is None:
            raise ValueError("a lean batch keeps no x_hat: fly it with lean=False for its "
                             "flights")
        common = dict(t=self.t, r=self.r[b], y=self.y[b], x=self.x[b], x_hat=self.x_hat[b],
                      u=self.u[b], v=self.v[b], v_hat=self.v_hat[b], wind=self.wind[b],
                      controller=controller,
                      y_meas=None if self.y_meas is None else self.y_meas[b],
                      wrench=None if self.wrench is None else self.wrench[b],
                      saturated=self.saturated[b] if rotors else None)
        if self.status[b]:
            return SimResult(**common, status="diverged",
                             diverged_at=float(self.diverged_at[b]),
                             diverged_reason=self.reasons[b])
        return SimResult(**common)


#: The :class:`LoopInputs` fields the flights of a batch share (the others are per flight).
SHARED = ("ctrl_kind", "plant_kind", "hover_thrust", "substeps", "Ts", "K", "A", "B", "Kob",
          "nv", "pid", "nominal", "limits", "rotor", "motor", "rate_divider", "delay", "frame",
          "Dfb", "use_dfb")


def batch_key(inp: LoopInputs) -> tuple:
    """What flights of one batch must share (the :data:`SHARED` fields and N): flights with
    equal keys may fly together (15 us a flight: the Python around some twenty fields; a
    memo of the design's arrays' bytes made it slower, not faster)."""
    key: list = [inp.v.shape[0]]
    for name in SHARED:
        val = getattr(inp, name)
        key.append((val.shape, val.tobytes()) if isinstance(val, np.ndarray) else val)
    return tuple(key)


def _stack_plant(inputs: Sequence[LoopInputs]) -> tuple[np.ndarray, np.ndarray]:
    """Per-flight nonzeros of ``[Ad | Bd | Ed]``, padded to a common width (``(nb, 12, w)``)."""
    if inputs[0].plant_kind != LINEAR:  # not read by the nonlinear plant
        return np.zeros((len(inputs), 12, 1), dtype=np.int64), np.zeros((len(inputs), 12, 1))
    rows = [plant_rows(i.Ad, i.Bd, i.Ed) for i in inputs]
    w = max(v.shape[1] for _, v in rows)
    col = np.zeros((len(rows), 12, w), dtype=np.int64)
    val = np.zeros((len(rows), 12, w))
    for b, (c, v) in enumerate(rows):
        col[b, :, : c.shape[1]] = c
        val[b, :, : v.shape[1]] = v
    return col, val


def run_batch(inputs: Sequence[LoopInputs], timings: dict[str, float] | None = None,
              *, grouped: bool = False, lean: bool = False) -> BatchResult:
    """Fly prepared flights (equal :func:`batch_key`) in one compiled call.

    ``timings``, if given, receives the wall time [s] of each stage: ``stack`` (the inputs
    stacked, the outputs allocated), ``kernel`` (the compiled loop), ``finish`` (divergences
    masked, the result assembled). ``grouped``: the caller has grouped the flights by
    :func:`batch_key` (:func:`run_batches`), so the keys are not compared again. ``lean``:
    a batch flown in lanes keeps no ``x_hat``, ``y_meas`` and ``wrench`` (None in the
    result; the metrics and the divergence checks do not read them): 60 % of a batch's
    output memory, written sample after sample (the other histories are the same bits).

    Raises
    ------
    ValueError
        Empty, or flights that do not share a batch key.
    """
    if not inputs:
        raise ValueError("run_batch: no flights")
    first = inputs[0]
    retain_freed_memory()  # batch after batch in the same pages (core.memory)
    if len(inputs) == 1:  # nothing to compare or stack
        return _run_one(first, timings)
    if not grouped:
        key = batch_key(first)
        if any(batch_key(i) != key for i in inputs[1:]):
            raise ValueError("run_batch: the flights do not share design, controller, plant "
                             "model, Ts, N, limits, rotor, motor and sensor models")
    nb, n, nx = len(inputs), first.v.shape[0], first.xhat0.shape[0]
    t0 = time.perf_counter()

    def stack(name: str) -> np.ndarray:
        return np.stack([getattr(i, name) for i in inputs])

    # Inputs flight first (contiguous copies; core.loop gathers them per flight).
    r, v, wind, rdot = stack("r"), stack("v"), stack("wind"), stack("rdot")
    du0, params = stack("du0"), stack("params")
    if len({i.meas_noise.shape[0] for i in inputs}) == 1:
        noise = stack("meas_noise")  # (nb, 1, 12) for perfect sensors: one row serves all
    else:  # perfect sensors beside noisy ones (a sweep over the noise): every row given
        noise = np.stack([np.broadcast_to(i.meas_noise, (n + 1, 12)) for i in inputs])
    pcol, pval = _stack_plant(inputs)
    # From LANE_MIN flights on, a stage at a time over the flights in lanes; below, one flight
    # after the other (the single flight's body, which reads its observer states back from
    # x_hat): the same bits (core.loop).
    body = flight_lanes if LANE_MIN <= nb <= LANES else flights
    keep = not lean or body is not flight_lanes
    # Uninitialised: the kernel writes every entry (one row: not kept, core.loop.kept_step).
    x = np.empty((n + 1, nb, 12))
    xh = np.empty((n + 1 if keep else 1, nb, nx))
    x[0] = stack("x0")
    xh[0] = stack("xhat0")
    y, ym = np.empty((n + 1, nb, 4)), np.empty((n + 1 if keep else 1, nb, 4))
    u, vh, wr = np.empty((n, nb, 4)), np.empty((n, nb, 4)), np.empty((n if keep else 1, nb, 4))
    sat = np.empty((n, nb), dtype=np.int64)
    code = np.zeros(nb, dtype=np.int64)
    step = np.zeros(nb, dtype=np.int64)
    f = first
    t1 = time.perf_counter()
    with announce("batch" if body is flight_lanes else "flight", (body,)):
        body(f.ctrl_kind, f.plant_kind, pcol, pval, du0, params, f.hover_thrust, f.substeps,
                f.Ts, f.K, f.A, f.B, f.Kob, f.nv, f.pid, f.nominal, rdot, r, v, wind, f.limits,
                f.rotor, f.motor, noise, f.rate_divider, f.delay, f.frame, f.Dfb, f.use_dfb, x,
                xh, y, u, vh, sat, ym, wr, code, step)
    t2 = time.perf_counter()
    # Flight first, as views (no copy: a batch's outputs are tens of MB).
    tr = (1, 0, 2)
    xb, xhb, yb, ymb = x.transpose(tr), xh.transpose(tr), y.transpose(tr), ym.transpose(tr)
    ub, vhb, wrb = u.transpose(tr), vh.transpose(tr), wr.transpose(tr)
    status = np.zeros(nb, dtype=np.int8)
    dat = np.full(nb, math.nan)
    reasons = []
    for b in range(nb):
        if code[b] != OK:
            s = int(step[b])
            status[b] = 1
            dat[b] = s * f.Ts
            reasons.append(mark_divergence(int(code[b]), s, xb[b], yb[b], inputs[b]))
        else:
            reasons.append("")
    out = BatchResult(t=np.arange(n + 1) * f.Ts, r=r, y=yb, x=xb,
                      x_hat=xhb if keep else None, u=ub, v=v, v_hat=vhb, wind=wind,
                      saturated=sat.T, status=status, diverged_at=dat,
                      reasons=tuple(reasons), y_meas=ymb if keep else None,
                      wrench=wrb if keep else None)
    if timings is not None:
        timings.update(stack=t1 - t0, kernel=t2 - t1, finish=time.perf_counter() - t2)
    return out


def _run_one(inp: LoopInputs, timings: dict[str, float] | None) -> BatchResult:
    """A batch of one: the single flight's own call (:func:`~dobc_cli.core.simulation.
    run_loop_full`, the same body and arguments as :func:`run_batch` would pass) and its
    arrays as the batch's, ``[None]`` views: no stacking, no transposes."""
    t0 = time.perf_counter()
    x, xh, y, u, vh, code, s, sat, ym, wr = run_loop_full(inp)
    t1 = time.perf_counter()
    reason = mark_divergence(code, s, x, y, inp) if code != OK else ""
    out = BatchResult(t=np.arange(x.shape[0]) * inp.Ts, r=inp.r[None], y=y[None],
                      x=x[None], x_hat=xh[None], u=u[None], v=inp.v[None], v_hat=vh[None],
                      wind=inp.wind[None], saturated=sat[None],
                      status=np.array([code != OK], dtype=np.int8),
                      diverged_at=np.array([s * inp.Ts if code != OK else math.nan]),
                      reasons=(reason,), y_meas=ym[None], wrench=wr[None])
    if timings is not None:
        timings.update(stack=0.0, kernel=t1 - t0, finish=time.perf_counter() - t1)
    return out


def run_batches(inputs: Sequence[LoopInputs], *, lean: bool = False
                ) -> list[tuple[list[int], BatchResult]]:
    """Fly any prepared flights: grouped by :func:`batch_key` (in order of first appearance),
    :data:`MAX_BATCH` at a time (``lean``: :func:`run_batch`'s). Returns ``(positions in
    inputs, result)`` per batch."""
    groups: dict[tuple, list[int]] = {}
    for k, inp in enumerate(inputs):
        groups.setdefault(batch_key(inp), []).append(k)
    out = []
    for idx in groups.values():
        for k in range(0, len(idx), MAX_BATCH):
            part = idx[k:k + MAX_BATCH]
            out.append((part, run_batch([inputs[j] for j in part], grouped=True, lean=lean)))
    return out


@njit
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


@njit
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


@njit
def _rms_max_of(vals, lo, sq):  # pragma: no cover - jitted
    """RMS and max |.| over the finite entries of ``vals`` and of ``vals[lo:]`` (the tail), as
    metrics._rms_max: ``(rms, max, tail rms, tail max)``. The tail's sum is the pairwise sum
    of the same squares from ``lo`` on (the same terms in the same order as its own pass)."""
    n = vals.shape[0]
    cnt = 0
    mx = 0.0
    cnt_t = 0
    mx_t = 0.0
    for i in range(n):
        z = vals[i]
        if math.isfinite(z):
            sq[i] = z * z
            a = abs(z)
            cnt += 1
            if a > mx:
                mx = a
            if i >= lo:
                cnt_t += 1
                if a > mx_t:
                    mx_t = a
        else:
            sq[i] = 0.0
    rms = math.nan if cnt == 0 else math.sqrt(pairwise_sum(sq, 0, n) / cnt)
    rms_t = math.nan if cnt_t == 0 else math.sqrt(pairwise_sum(sq, lo, n - lo) / cnt_t)
    return rms, (mx if cnt else math.nan), rms_t, (mx_t if cnt_t else math.nan)


@njit
def _max_abs(vals):  # pragma: no cover - jitted
    """max |.| of ``vals`` over its finite entries, NaN if none (:func:`_rms_max_of`'s)."""
    mx = 0.0
    seen = False
    for z in vals:
        if math.isfinite(z):
            seen = True
            if abs(z) > mx:
                mx = abs(z)
    return mx if seen else math.nan


@njit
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


@njit
def metrics_kernel(t, r, y, u, v, vh, x, tail0, band, out, exyz_out):  # pragma: no cover - jitted
    """Every metric of each flight into ``out (nb, 33)`` (metric_names order) and ``|e_xyz|``
    per sample into ``exyz_out (nb, N+1)``, from the batch's arrays as the kernel wrote them:
    ``r (nb, N+1, 4)`` and ``v (nb, N, 4)`` flight first (stacked inputs), ``y (N+1, nb, 4)``,
    ``u, vh (N, nb, 4)`` and ``x (N+1, nb, 12)`` sample first; ``tail0 (nb,)`` is each
    flight's first sample of the tail window, ``band (nb,)`` its convergence band [m]. The
    operations of metrics.compute_metrics with its sums replayed by :func:`pairwise_sum`: equal
    to it bit for bit (and ``exyz_out`` to ``montecarlo.error_norm``'s)."""
    nb, n1 = r.shape[0], r.shape[1]
    n = v.shape[1]
    # A flight's rows gathered once, channel by channel, contiguous: each channel is read
    # several times below. (Every argument is C-contiguous: indexing through arbitrary strides
    # cost a quarter of the kernel.)
    err = np.empty((5, n1))  # y - r per channel, then |e_xyz|
    ctl = np.empty((8, n))  # u per channel, then v - v_hat
    tilt = np.empty(2 * n1)
    col = np.empty(n1)
    sq = np.empty(n1)
    for b in range(nb):
        for i in range(n1):
            e0 = y[i, b, 0] - r[b, i, 0]
            e1 = y[i, b, 1] - r[b, i, 1]
            e2 = y[i, b, 2] - r[b, i, 2]
            err[0, i] = e0
            err[1, i] = e1
            err[2, i] = e2
            err[3, i] = y[i, b, 3] - r[b, i, 3]
            e = math.sqrt(((0.0 + e0 * e0) + e1 * e1) + e2 * e2)
            err[4, i] = e
            exyz_out[b, i] = e
            tilt[2 * i] = x[i, b, 6]
            tilt[2 * i + 1] = x[i, b, 7]
        for i in range(n):
            for c in range(4):
                ctl[c, i] = u[i, b, c]
                ctl[4 + c, i] = v[b, i, c] - vh[i, b, c]
        for c in range(5):
            out[b, c], out[b, 5 + c], out[b, 10 + c], out[b, 15 + c] = _rms_max_of(
                err[c], tail0[b], sq)
            if c < 3:
                for i in range(n1):
                    col[i] = abs(err[c, i])
                out[b, 21 + c] = _convergence(t, col, band[b])
        out[b, 20] = _convergence(t, err[4], band[b])
        for c in range(4):
            out[b, 24 + c] = _rms_max_of(ctl[c], n, sq)[0]  # (lo = n: no tail)
            out[b, 28 + c] = _rms_max_of(ctl[4 + c], n, sq)[0]
        out[b, 32] = _max_abs(tilt)


def batch_metrics(res: BatchResult, tail_start: float | Sequence[float],
                  convergence_band: float | Sequence[float],
                  controller: str | Sequence[str] = "dobc",
                  exyz: np.ndarray | None = None) -> np.ndarray:
    """Every metric of each flight, ``(B, len(metric_names()))`` in
    :func:`dobc_cli.scenario.metric_names` order, equal bit for bit to
    :func:`dobc_cli.metrics.compute_metrics` flight by flight (tested) at a fraction of its cost
    (one compiled pass instead of some thirty NumPy calls per flight).

    Parameters
    ----------
    res : BatchResult
    tail_start : float or (B,) sequence of float
        Start of the tail window [s]: one for every flight, or each flight's.
    convergence_band : float or (B,) sequence of float
        Band on ``|e_xyz|`` [m]: one for every flight, or each flight's.
    controller : str or (B,) sequence of str
        The controller flown, by every flight or by each (``rmse_vhat_<c>`` is NaN for one
        without a disturbance estimate).
    exyz : (B, N+1) ndarray, optional
        Receives ``|e_xyz|`` per sample [m] of each flight (C-contiguous float64; the bits of
        :func:`dobc_cli.montecarlo.error_norm`), which the metrics compute anyway.
    """
    return _not_applicable(_metrics(res.t, res.r, res.y, res.u, res.v, res.v_hat, res.x,
                                    tail_start, convergence_band, exyz), controller)


def _not_applicable(out: np.ndarray, controller: str | Sequence[str]) -> np.ndarray:
    """NaN in the ``rmse_vhat_<c>`` columns of the flights of a controller without a
    disturbance estimate (as :func:`dobc_cli.metrics.compute_metrics`): ``controller`` is
    every flight's, or each row's of ``out (B, M)``."""
    from ..metrics import VHAT_METRICS, estimates_disturbance
    from ..scenario import metric_names

    names = metric_names()
    cols = [names.index(k) for k in VHAT_METRICS]
    if isinstance(controller, str):
        if not estimates_disturbance(controller):
            out[..., cols] = np.nan
        return out
    if len(controller) != out.shape[0]:
        raise ValueError(f"controller: one name or one per flight ({out.shape[0]}), got "
                         f"{len(controller)}")
    rows = [b for b, c in enumerate(controller) if not estimates_disturbance(c)]
    out[np.ix_(rows, cols)] = np.nan
    return out


def _metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, u: np.ndarray, v: np.ndarray,
             vh: np.ndarray, x: np.ndarray, tail_start: float | Sequence[float],
             band: float | Sequence[float], exyz: np.ndarray | None = None) -> np.ndarray:
    """:func:`metrics_kernel` of flight-first arrays (``[b]`` is flight ``b``), each handed
    over in the layout the kernel reads: a batch's own arrays as they are (its stacked inputs
    flight first, the kernel's outputs sample first: no copy), anything else copied once."""
    from ..scenario import metric_names

    nb = y.shape[0]

    def per_flight(name: str, value: float | Sequence[float]) -> np.ndarray:
        if value is None:  # np.asarray would make it NaN, and every tail metric with it
            raise ValueError(f"{name}: a number or one per flight, got None")
        a = np.asarray(value, dtype=float)
        if a.shape not in ((), (nb,)):
            raise ValueError(f"{name}: one value or one per flight ({nb}), got shape {a.shape}")
        return np.ascontiguousarray(np.broadcast_to(a, (nb,)))

    # Each flight's first tail sample: the first t >= tail_start (to 1e-12 s), N+1 if none.
    starts = per_flight("tail_start", tail_start)
    tail0 = np.searchsorted(t, starts - 1e-12, side="left").astype(np.int64)
    bands = per_flight("convergence_band", band)
    if len(metric_names()) != 33:  # the kernel's columns; a new metric must be added to it
        raise RuntimeError("metrics_kernel computes 33 metrics; metric_names() has "
                           f"{len(metric_names())}")
    out = np.empty((y.shape[0], 33))
    if exyz is None:
        exyz = np.empty(y.shape[:2])
    elif (exyz.shape != y.shape[:2] or exyz.dtype != np.float64
          or not (exyz.flags.c_contiguous and exyz.flags.writeable)):
        raise ValueError("exyz must be a writable C-contiguous float64 array of shape "
                         f"{y.shape[:2]}")
    c = np.ascontiguousarray

    def sample_first(a: np.ndarray) -> np.ndarray:
        return c(a.transpose(1, 0, 2))

    with announce("metrics", (metrics_kernel,)):
        metrics_kernel(t, c(r), sample_first(y), sample_first(u), c(v), sample_first(vh),
                       sample_first(x), tail0, bands, out, exyz)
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
    from ..metrics import metric_window

    tail, band = metric_window(spec, duration)
    return _not_applicable(_metrics(res.t, res.r[None], res.y[None], res.u[None], res.v[None],
                                    res.v_hat[None], res.x[None], tail, band)[0],
                           res.controller)


def fly_batch(scenarios: Scenario | Sequence[Scenario], seeds: Sequence[int] | None = None, *,
              controller: str | None = None) -> BatchResult:
    """Fly several realisations in one compiled call (in batches of :data:`MAX_BATCH`).

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        One scenario (with ``seeds``: one flight per seed, each with ``disturbance.seed`` set to
        it) or several (one flight each; they must share the design, plant model, Ts, N, limits
        and the other :data:`SHARED` inputs).
    seeds : sequence of int, optional
        Disturbance seeds of the flights of a single scenario.
    controller : str, optional
        ``"dobc"``, ``"lqr"`` or ``"pid"`` (default: the scenario's primary controller).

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
    key = batch_key(inputs[0])
    if any(batch_key(i) != key for i in inputs[1:]):
        raise ValueError("fly_batch: the flights do not share design, controller, plant "
                         "model, Ts, N, limits, rotor, motor and sensor models")
    parts = [run_batch(inputs[k:k + MAX_BATCH]) for k in range(0, len(inputs), MAX_BATCH)]
    if len(parts) == 1:
        return parts[0]
    return BatchResult(t=parts[0].t, **{
        f: np.concatenate([getattr(p, f) for p in parts])
        for f in ("r", "y", "x", "x_hat", "u", "v", "v_hat", "wind", "saturated", "status",
                  "diverged_at", "y_meas", "wrench")},
        reasons=tuple(s for p in parts for s in p.reasons))
