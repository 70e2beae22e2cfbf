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

from ..scenario import metric_names
from .executors import limit_blas_once
from .plan import SweepPlan, point_scenario

OK, DIVERGED, FAILED = 0, 1, 2


#: Status names by code (the ``status`` column of the points table).
STATUS_NAMES = ("ok", "diverged", "failed")


#: Environment variable of the worker-death test hook (see the module docstring).
CRASH_ENV = "DOBC_SWEEP_TEST_CRASH"


@dataclass(frozen=True)
class ChunkResult:
    """What a worker returns for one chunk.

    Attributes
    ----------
    indices : (n,) int64 ndarray
        Point indices.
    status : (n,) int8 ndarray
        0 ok, 1 diverged, 2 failed.
    diverged_at : (n,) float64 ndarray
        Time of divergence [s] (NaN if none).
    reasons : dict of int to str
        Non-empty reasons by position in the chunk.
    metrics : (n, len(metric_names())) float64 ndarray
    series : list of bytes or None
        Packed time-series records (``--save-series``), one per point (``b""`` if failed).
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


def run_chunk(plan: SweepPlan, indices: Sequence[int], save_series: bool) -> ChunkResult:
    """Evaluate a chunk of points (runs in a worker process).

    Parameters
    ----------
    plan : SweepPlan
    indices : sequence of int
        Point indices.
    save_series : bool
        Also return the packed time series.
    """
    from ..core.batch import batch_metrics, run_batches
    from ..core.simulation import prepare
    from ..design import compute_design, design_for

    limit_blas_once()
    hook = _crash_hook()
    names = metric_names()
    misses = compute_design.cache_info().misses
    n = len(indices)
    status = np.zeros(n, dtype=np.int8)
    dat = np.full(n, math.nan)
    mets = np.full((n, len(names)), math.nan)
    reasons: dict[int, str] = {}
    packed: list[bytes] = [b""] * n
    # Prepare every point (a point that cannot be evaluated is a result, not a crash), then
    # fly them in batches of points that share a design and models (core.batch.batch_key).
    ready: list[int] = []
    inputs = []
    scs = []
    for j, p in enumerate(indices):
        p = int(p)
        if hook is not None:
            hook(p)
        try:
            sc = point_scenario(plan, p)
            # The sweep maps the primary controller (the first of `controllers`) only.
            inputs.append(prepare(sc, design_for(sc), sc.controllers[0]))
        except Exception as e:
            status[j] = FAILED
            reasons[j] = f"{type(e).__name__}: {e}"
            continue
        ready.append(j)
        scs.append(sc)
    for pos, res in run_batches(inputs):
        groups: dict[tuple, list[int]] = {}
        for k, q in enumerate(pos):  # metrics per tail window, band and controller
            m = scs[q].metrics
            tail = m.tail_start if m.tail_start is not None else 0.5 * scs[q].duration
            groups.setdefault((tail, m.convergence_band, scs[q].controllers[0]), []).append(k)
        vals = np.empty((len(pos), len(names)))
        for (tail, band, ctrl), ks in groups.items():
            vals[ks] = batch_metrics(res, tail, band, ctrl)[ks]
        for k, q in enumerate(pos):
            j = ready[q]
            mets[j] = vals[k]
            status[j] = OK if res.status[k] == 0 else DIVERGED
            dat[j] = res.diverged_at[k]
            if res.reasons[k]:
                reasons[j] = res.reasons[k]
            if save_series:
                packed[j] = pack_series(int(indices[j]), res.flight(k))
    series: list[bytes] | None = packed if save_series else None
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


