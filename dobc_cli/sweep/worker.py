"""The worker: evaluate a chunk of points, return their results as arrays."""

from __future__ import annotations

import math
import os
import struct
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.blas import limit_blas_once
from ..scenario import metric_names
from .plan import SweepPlan, point_scenario

OK, DIVERGED, FAILED = 0, 1, 2


#: Status names by code (the ``status`` column of the points table).
STATUS_NAMES = ("ok", "diverged", "failed")


#: Environment variable of the worker-death test hook (see the module docstring).
CRASH_ENV = "DOBC_SWEEP_TEST_CRASH"


@dataclass(frozen=True)
class ChunkResult:
    """What a worker returns for one chunk: every point flown by each of the plan's C
    controllers (``SweepPlan.controllers``, in order).

    Attributes
    ----------
    indices : (n,) int64 ndarray
        Point indices.
    status : (n, C) int8 ndarray
        0 ok, 1 diverged, 2 failed, per point and controller (an ``(n,)`` array is read as
        C = 1).
    diverged_at : (n, C) float64 ndarray
        Time of divergence [s] (NaN if none).
    reasons : dict of int or (int, int) to str
        Non-empty reasons by position in the chunk and controller (``j`` alone: controller 0).
    metrics : (n, C, len(metric_names())) float64 ndarray
        (an ``(n, M)`` array is read as C = 1).
    series : list of bytes or None
        Packed time-series records (``--save-series``), C per point in controller order
        (``b""`` if failed); record ``j C + c`` of point ``p`` is stored under ``p C + c``.
    designs_computed : int
        Designs this chunk computed (``compute_design`` cache misses) in its process.
    pid : int
        Worker process id.
    """

    indices: np.ndarray
    status: np.ndarray
    diverged_at: np.ndarray
    reasons: dict[int, str]
    metrics: np.ndarray
    series: list[bytes] | None
    designs_computed: int
    pid: int

    def __post_init__(self) -> None:
        if self.status.ndim == 1:
            object.__setattr__(self, "status", self.status[:, None])
        if self.diverged_at.ndim == 1:
            object.__setattr__(self, "diverged_at", self.diverged_at[:, None])
        if self.metrics.ndim == 2:
            object.__setattr__(self, "metrics", self.metrics[:, None, :])
        object.__setattr__(self, "reasons", {k if isinstance(k, tuple) else (k, 0): v
                                             for k, v in self.reasons.items()})

    @property
    def point_status(self) -> np.ndarray:
        """(n,) int8: a point's status over its controllers (failed if one failed, else
        diverged if one diverged, else ok): what the journal resumes by."""
        return self.status.max(axis=1)


def _crash_hook() -> Callable[[int], None] | None:
    """The worker-death test hook (``DOBC_SWEEP_TEST_CRASH``), or None when unset."""
    spec = os.environ.get(CRASH_ENV, "").strip()
    if not spec:
        return None
    point, _, marker = spec.partition(":")
    target = int(point)

    def hook(p: int) -> None:
        if p != target:
            return
        if marker:
            try:
                os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                return
        os._exit(70)

    return hook


def run_chunk(plan: SweepPlan, indices: Sequence[int], save_series: bool, *,
              crash_hook: bool = True) -> ChunkResult:
    """Evaluate a chunk of points (runs in a worker process).

    Parameters
    ----------
    plan : SweepPlan
    indices : sequence of int
        Point indices.
    save_series : bool
        Also return the packed time series.
    crash_hook : bool
        Honour the worker-death test hook (False: the parent's warm-up, which must not die).
    """
    from ..core.batch import batch_metrics, flight_metrics, run_batches
    from ..core.simulation import prepare_controllers
    from ..design import compute_design, design_for
    from ..metrics import metric_window
    from ..plugins import fly as simulate  # built-ins and plug-ins (docs/plugins.md)

    limit_blas_once()
    hook = _crash_hook() if crash_hook else None
    names = metric_names()
    misses = compute_design.cache_info().misses
    n, nc = len(indices), plan.n_controllers
    status = np.zeros((n, nc), dtype=np.int8)
    dat = np.full((n, nc), math.nan)
    mets = np.full((n, nc, len(names)), math.nan)
    reasons: dict[tuple[int, int], str] = {}
    packed: dict[tuple[int, int], bytes] = {}

    def failed(j: int, c: int, e: Exception) -> None:  # a point that cannot be evaluated
        status[j, c] = FAILED
        reasons[(j, c)] = f"{type(e).__name__}: {e}"

    def record(j: int, c: int, m: np.ndarray, code: int, at: float, reason: str,
               flight: object) -> None:
        """Point j, controller c: its metrics, status code, divergence time and reason; with
        --save-series also the series of ``flight`` (its SimResult)."""
        mets[j, c] = m
        status[j, c] = code
        dat[j, c] = at
        if reason:
            reasons[(j, c)] = reason
        if save_series:
            packed[(j, c)] = pack_series(int(indices[j]) * nc + c, flight)

    # Every listed controller flies each point (the same scenario and realisation): the
    # built-ins prepared here (the point's reference, disturbance, wind and noise once for all
    # of them) and flown below in batches of flights that share a design and models
    # (core.batch.batch_key), a plug-in at once by its harness.
    slots: list[tuple[int, int, object]] = []
    inputs = []
    for j, p in enumerate(indices):
        p = int(p)
        if hook is not None:
            hook(p)
        try:
            sc = point_scenario(plan, p)
            design = design_for(sc)
        except Exception as e:
            for c in range(nc):
                failed(j, c, e)
            continue
        built_in = []
        for c, controller in enumerate(plan.controllers):
            if controller not in sc.plugins:
                built_in.append(c)
                continue
            try:
                res = simulate(sc, design, controller)
                record(j, c, flight_metrics(res, sc.metrics, sc.duration),
                       {"ok": OK, "failed": FAILED}.get(res.status, DIVERGED),
                       res.diverged_at, res.diverged_reason, res)
            except Exception as e:
                failed(j, c, e)
        if not built_in:
            continue
        try:
            prepared = prepare_controllers(sc, design, [plan.controllers[c] for c in built_in])
        except Exception:  # one controller's inputs fail (e.g. a failed LQI design): each alone
            prepared = None
        for k, c in enumerate(built_in):
            if prepared is None:
                try:
                    inp = prepare_controllers(sc, design, [plan.controllers[c]])[0]
                except Exception as e:
                    failed(j, c, e)
                    continue
            else:
                inp = prepared[k]
            inputs.append(inp)
            slots.append((j, c, sc))
    # Lean unless the series are saved: the metrics read no x_hat, y_meas or wrench.
    for pos, res in run_batches(inputs, lean=not save_series):
        # Each flight's own tail window, band and controller, in one pass.
        flown = [slots[q] for q in pos]
        tails, bands = zip(*(metric_window(sc.metrics, sc.duration) for _, _, sc in flown),
                           strict=True)
        vals = batch_metrics(res, tails, bands, [plan.controllers[c] for _, c, _ in flown])
        for k, q in enumerate(pos):
            j, c, _ = slots[q]
            # The values res.flight(k) carries, read without building it but to save it.
            record(j, c, vals[k], DIVERGED if res.status[k] else OK, res.diverged_at[k],
                   res.reasons[k], res.flight(k, plan.controllers[c]) if save_series else None)
    series: list[bytes] | None = None
    if save_series:
        series = [packed.get((j, c), b"") for j in range(n) for c in range(nc)]
    return ChunkResult(indices=np.asarray(indices, dtype=np.int64), status=status,
                       diverged_at=dat, reasons=reasons, metrics=mets, series=series,
                       designs_computed=compute_design.cache_info().misses - misses,
                       pid=os.getpid())


#: Time series stored with ``--save-series``: name, columns, rows N+1 (True) or N (False).
SERIES = (("r", 4, True), ("y", 4, True), ("x", 12, True), ("u", 4, False), ("v", 4, False),
          ("v_hat", 4, False))


SERIES_HEAD = struct.Struct("<4sqqdI")


SERIES_MAGIC = b"DSR1"


def pack_series(p: int, res: Any) -> bytes:
    """One ``series.bin`` record of point ``p`` from a ``SimResult`` (module docstring)."""
    n = res.u.shape[0]
    ts = float(res.t[1] - res.t[0]) if res.t.size > 1 else math.nan
    payload = b"".join(np.ascontiguousarray(getattr(res, name), dtype="<f8").tobytes()
                       for name, _, _ in SERIES)
    return SERIES_HEAD.pack(SERIES_MAGIC, p, n, ts, zlib.crc32(payload)) + payload


def series_payload_len(n: int) -> int:
    return 8 * sum(k * (n + 1 if full else n) for _, k, full in SERIES)


