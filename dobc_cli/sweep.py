"""``dobc sweep``: parameter sweeps and Monte Carlo studies of one scenario, in parallel.

Expansion
    The scenario's ``sweep`` section names parameters by dotted path (``plant.mass``). ``mode:
    grid`` takes their cartesian product (the first parameter varies slowest, C order), ``mode:
    zip`` pairs the k-th values. Every grid point is repeated for each seed of
    ``sweep.seed_list(base=disturbance.seed)``; the seed is written to ``disturbance.seed`` (the
    Dryden gusts derive their seed from it unless ``wind.seed`` is set). Point ``p`` is grid point
    ``p // n_seeds`` with seed number ``p % n_seeds``. A point's scenario is the resolved base
    scenario (``model_dump(mode="json")``, ``sweep: null``, ``plant.model`` from ``sweep.plant``
    when given) with the values set at their paths, validated by ``Scenario.model_validate``.
    Every grid point is validated, and its design computed, before anything runs or is written,
    so a bad path or value is a :class:`~dobc_cli.errors.ConfigError` naming the point, the YAML
    path, the value and the reason (the seeds only change ``disturbance.seed``, an integer >= 0
    already checked by ``Sweep``, so one seed per grid point validates them all). The base is a
    full dump, so ``trajectory.type`` cannot be swept (the other type's keys are unknown to it);
    ``disturbance.seed`` is swept by ``sweep.seeds``.

Execution
    One code path over :class:`concurrent.futures.Executor`: a local ``ProcessPoolExecutor``
    (``fork`` when the parent has no other thread, so the workers inherit the imported modules and
    the designs the parent computed; ``spawn`` otherwise) or a Dask cluster's
    ``Client.get_executor()`` (dask is imported only then). A task is a chunk of point indices
    plus the plan (base config and value lists, a few kB); the worker rebuilds each point's
    scenario (revalidating only the swept sections, :func:`point_scenario`), so designs are
    cached per worker process by value in
    :func:`dobc_cli.design.compute_design` (frozen pydantic sections hash by value, so a
    scenario rebuilt from JSON or sent through pickle hits the same cache entry). Automatic chunk
    size: ``n_pending / (8 workers)`` clamped to [1, 500] (at most ~8 MB of time series per chunk
    with ``--save-series``), or ``sweep.chunk_size``. At most two chunks per worker are in flight.
    Local workers ignore SIGINT (Ctrl-C stops the parent, which writes what it has, exit 130) and
    exit when their parent dies.

Failures
    A diverged flight is a result (status ``diverged``, its time and reason). A point whose
    evaluation raises is recorded ``failed`` with the exception. A chunk lost to a dying worker
    (``BrokenProcessPool``: every chunk in flight is lost with it, the pool is rebuilt; or a Dask
    error for that task) is retried once, alone (nothing else in flight, so a second loss is its
    own); lost again, its points are recorded ``failed`` with the reason. Failed points are
    retried by the next run of the same command.

Files (output directory, default ``results/<name>_sweep/``; the parent is the only writer)
    ``journal.jsonl``
        The authoritative record, append-only: a header line (format, config hash, number of
        points, metric names), then one JSON line per finished point ``{"i": point, "s": status
        code, "t": diverged_at [s], "r": reason, "m": [metrics in header order]}`` (NaN and inf
        as the JSON extensions ``NaN``/``Infinity`` that Python reads back exactly). Written per
        chunk with ``flush`` + ``fsync``. A SIGKILL (or power loss after the fsync) keeps every
        chunk written before it; a torn last line does not parse and is dropped (and truncated
        away) on the next run.
    ``series.bin`` (``--save-series``)
        Append-only binary records, one per point, written and fsync'd before the point's journal
        line: header ``<4sqqdI`` (magic ``DSR1``, point, N, Ts [s], CRC-32 of the payload), then
        float64 ``r (N+1, 4)``, ``y (N+1, 4)``, ``x (N+1, 12)``, ``u (N, 4)``, ``v (N, 4)``,
        ``v_hat (N, 4)``. Everything from the first record that fails its checks on is dropped.
    ``sweep.h5``, ``summary.csv``
        Built from the journal (streamed in blocks, sorted by point index) atomically
        (temporary file + rename): at the end, on Ctrl-C, and every 30 s or more while running
        (without time series). ``complete`` is true only in a final build with every point
        recorded. A reader therefore always sees a whole file; the journal is what a killed
        sweep resumes from.
    ``heatmap_<metric>.png`` (2-D grids, more dimensions averaged) or ``line_<metric>.png``
        (1-D and zipped sweeps), for each of ``sweep.metrics``.

``sweep.h5`` layout::

    /            attrs: config_yaml (resolved scenario incl. sweep), dobc_version, created_utc,
                 config_hash, name, mode, parameters (JSON), seeds, grid_shape, n_points, n_grid,
                 complete, n_ok, n_diverged, n_failed, n_missing, status_codes (JSON)
    /grid/<path>           the values of each parameter (float, or JSON text if not numeric)
    /points/<column>       one row per finished point, sorted by point: point, grid, seed,
                           status (0 ok, 1 diverged, 2 failed), diverged_at [s], reason,
                           <parameter path> (value), <metric> (every metric_names() entry)
    /stats/{mean,std,p95,min,max}/<metric>   (n_grid,) over the ok seeds of each grid point
    /stats/{n_ok,n_diverged,n_failed}        (n_grid,); reshape to grid_shape (C order)
    /series/{r,y,x,u,v,v_hat}                (rows, N+1 or N, k) aligned with /points (NaN where
                           not saved), n_steps, Ts; only with --save-series

Resumption
    The journal header holds a SHA-256 of everything that determines the numbers (the resolved
    scenario without ``name``, ``description``, ``output``, ``expect``, ``sweep.metrics`` and
    ``sweep.chunk_size``; the metric names; the journal format). Re-running the same command
    skips the points already in the journal (by point index); a different hash is refused
    (exit 2) unless ``--fresh`` discards the old sweep. No point is lost or computed twice.

Memory
    The parent keeps two small arrays per point (journal offset, status), never the metrics or
    time series of all points; builds stream the journal in blocks.

Test hook
    ``DOBC_SWEEP_TEST_CRASH="POINT"`` makes the worker process that evaluates point ``POINT``
    exit at once with ``os._exit(70)`` (a worker death); ``"POINT:MARKER"`` does so only if the
    file ``MARKER`` does not exist yet (it is created first), i.e. once. It is read only inside
    the worker function :func:`run_chunk` and does nothing when unset.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import struct
import time
import zlib
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, wait
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import ConfigError, DesignError
from .scenario import Scenario, lookup, metric_names, validate_data

OK, DIVERGED, FAILED = 0, 1, 2
#: Status names by code (the ``status`` column of the points table).
STATUS_NAMES = ("ok", "diverged", "failed")
JOURNAL_NAME, SERIES_NAME, H5_NAME, CSV_NAME = ("journal.jsonl", "series.bin", "sweep.h5",
                                                "summary.csv")
JOURNAL_FORMAT = 1
#: Environment variable of the worker-death test hook (see the module docstring).
CRASH_ENV = "DOBC_SWEEP_TEST_CRASH"
MAX_AUTO_CHUNK = 500
#: Local worker processes per core at most (``--workers`` above it is reduced, with a note).
MAX_WORKERS_PER_CORE = 4
SERIES_CHUNK_BYTES = 8_000_000
#: Time series stored with ``--save-series``: name, columns, rows N+1 (True) or N (False).
SERIES = (("r", 4, True), ("y", 4, True), ("x", 12, True), ("u", 4, False), ("v", 4, False),
          ("v_hat", 4, False))
STATS = ("mean", "std", "p95", "min", "max")
#: Rows per HDF5 chunk of the points and stats columns.
_CHUNK_POINTS = 4096
REBUILD_INTERVAL = 30.0  # [s] shortest time between periodic rebuilds of sweep.h5
_SERIES_HEAD = struct.Struct("<4sqqdI")
_SERIES_MAGIC = b"DSR1"


# --------------------------------------------------------------------------------------------
# Expansion
# --------------------------------------------------------------------------------------------


def _json_value(v: Any) -> Any:
    """A swept value as plain JSON data (tuples become lists)."""
    return json.loads(json.dumps(v))


def _set_path(data: dict, path: str, value: Any) -> None:
    keys = path.split(".")
    node = data
    for i, k in enumerate(keys[:-1]):
        nxt = node.get(k)
        if not isinstance(nxt, dict):
            raise ConfigError(f"sweep parameter '{path}': '{'.'.join(keys[: i + 1])}' is not a "
                              f"section (it is {nxt!r})")
        node = nxt
    node[keys[-1]] = copy.deepcopy(value)


def config_hash(scenario: Scenario) -> str:
    """SHA-256 (hex) of what determines a sweep's numbers (see the module docstring)."""
    data = scenario.model_dump(mode="json")
    for k in ("name", "description", "output", "expect"):
        data.pop(k, None)
    if data.get("sweep"):
        data["sweep"].pop("metrics", None)
        data["sweep"].pop("chunk_size", None)
    doc = {"format": JOURNAL_FORMAT, "scenario": data, "metrics": list(metric_names())}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class SweepPlan:
    """The expanded sweep: everything a worker needs to rebuild any point's scenario.

    Attributes
    ----------
    base_json : str
        The resolved base scenario as JSON (``sweep: null``, ``plant.model`` applied).
    paths : tuple of str
        Dotted paths of the swept parameters.
    values : tuple of tuple
        Values of each parameter (plain JSON data).
    mode : {"grid", "zip"}
    seeds : tuple of int
        Disturbance seeds of the repetitions.
    key : str
        :func:`config_hash` of the scenario.
    """

    base_json: str
    paths: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    mode: str
    seeds: tuple[int, ...]
    key: str

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Shape of the grid (C order; ``(n,)`` for zip)."""
        if self.mode == "zip":
            return (len(self.values[0]),)
        return tuple(len(v) for v in self.values)

    @property
    def n_grid(self) -> int:
        """Number of grid points."""
        return math.prod(self.grid_shape)

    @property
    def n_seeds(self) -> int:
        """Repetitions per grid point."""
        return len(self.seeds)

    @property
    def n_points(self) -> int:
        """Grid points times seeds."""
        return self.n_grid * self.n_seeds

    def coords(self, g: int) -> tuple[int, ...]:
        """Index into each parameter's value list of grid point ``g``."""
        if self.mode == "zip":
            return (g,) * len(self.paths)
        out = []
        for n in reversed(self.grid_shape):
            g, k = divmod(g, n)
            out.append(k)
        return tuple(reversed(out))

    def grid_values(self, g: int) -> tuple[Any, ...]:
        """Parameter values of grid point ``g``."""
        return tuple(v[k] for v, k in zip(self.values, self.coords(g), strict=True))

    def describe(self, g: int) -> str:
        """``path=value, ...`` of grid point ``g`` (for messages)."""
        return ", ".join(f"{p}={json.dumps(v)}" for p, v in zip(self.paths, self.grid_values(g),
                                                                strict=True))

    def point_data(self, p: int) -> dict:
        """The raw (unvalidated) scenario mapping of point ``p``."""
        g, k = divmod(p, self.n_seeds)
        data = json.loads(self.base_json)
        for path, v in zip(self.paths, self.grid_values(g), strict=True):
            _set_path(data, path, v)
        data["disturbance"]["seed"] = self.seeds[k]
        return data


def expand(scenario: Scenario, source: str = "<scenario>") -> tuple[SweepPlan, int]:
    """Expand and validate a scenario's sweep; compute each distinct design once.

    Parameters
    ----------
    scenario : Scenario
        Resolved scenario with a ``sweep`` section.
    source : str
        Name of the scenario file, for messages.

    Returns
    -------
    plan : SweepPlan
    n_steps_max : int
        Largest number of samples N of any point [-].

    Raises
    ------
    ConfigError
        No sweep section, a path that cannot be swept, or a point that does not validate or
        whose design fails (the message names the point's values, the path and the reason).
    """
    from .design import design_for

    sw = scenario.sweep
    if sw is None:
        raise ConfigError(f"{source}: no 'sweep' section; add e.g. sweep: {{parameters: "
                          "[{path: plant.mass, values: [0.4, 0.5]}]}")
    paths = tuple(p.path for p in sw.parameters)
    if len(set(paths)) != len(paths):
        dup = next(p for p in paths if paths.count(p) > 1)
        raise ConfigError(f"{source}: sweep.parameters: '{dup}' is swept twice")
    for i, p in enumerate(paths):
        where = f"{source}: sweep.parameters.{i}.path"
        if p == "disturbance.seed":
            raise ConfigError(f"{where}: 'disturbance.seed' is set by sweep.seeds (a count or an "
                              "explicit list of seeds); do not sweep it as a parameter")
        if p == "plant.model" and sw.plant is not None:
            raise ConfigError(f"{where}: 'plant.model' is swept and also fixed by sweep.plant "
                              f"({sw.plant!r}); give one of them")
    base = scenario.model_dump(mode="json")
    base["sweep"] = None
    if sw.plant is not None:
        base["plant"]["model"] = sw.plant
    plan = SweepPlan(base_json=json.dumps(base), paths=paths,
                     values=tuple(tuple(_json_value(v) for v in p.resolved())
                                  for p in sw.parameters),
                     mode=sw.mode, seeds=tuple(sw.seed_list(scenario.disturbance.seed)),
                     key=config_hash(scenario))
    n_max = 0
    for g in range(plan.n_grid):
        desc = plan.describe(g)
        try:
            sc = validate_data(plan.point_data(g * plan.n_seeds),
                               source=f"{source}: sweep point {desc}")
            design_for(sc)
        except DesignError as e:
            raise ConfigError(f"{source}: sweep point {desc}: design failed: {e}") from None
        n_max = max(n_max, sc.design.n_steps)
    return plan, n_max


# --------------------------------------------------------------------------------------------
# The worker
# --------------------------------------------------------------------------------------------

_GRID_MEMO: dict[str, tuple[int, Scenario]] = {}
_BASE_MEMO: dict[str, Scenario] = {}


def _grid_scenario(plan: SweepPlan, g: int) -> Scenario:
    """Grid point ``g`` (first seed): the base scenario with only the swept sections validated.

    :func:`expand` has validated the whole mapping of every grid point already, so the worker
    revalidates just the top-level sections the parameters touch and swaps them into the
    validated base scenario (the sections are the same objects full validation builds; the
    weight-matrix checks of an untouched ``design`` are not repeated). A swept trajectory type
    falls back to validating everything.
    """
    from pydantic import BaseModel

    base = _BASE_MEMO.get(plan.key)
    if base is None:
        _BASE_MEMO.clear()
        base = _BASE_MEMO[plan.key] = Scenario.model_validate(json.loads(plan.base_json))
    data = plan.point_data(g * plan.n_seeds)
    update = {}
    for head in dict.fromkeys(p.split(".")[0] for p in plan.paths):
        section = getattr(base, head)
        same_kind = isinstance(section, BaseModel) and (
            head != "trajectory" or data[head].get("type") == section.type)
        if not same_kind:
            return Scenario.model_validate(data)
        update[head] = type(section).model_validate(data[head])
    return base.model_copy(update=update)


def point_scenario(plan: SweepPlan, p: int) -> Scenario:
    """The validated scenario of point ``p`` (memoised per grid point within a process).

    The grid point is built with its first seed (:func:`_grid_scenario`); the other seeds
    replace ``disturbance.seed`` by ``model_copy``. Both give a scenario equal, and hash-equal
    section by section, to validating the point's full mapping (tested).
    """
    g, k = divmod(p, plan.n_seeds)
    memo = _GRID_MEMO.get(plan.key)
    if memo is None or memo[0] != g:
        _GRID_MEMO.clear()
        memo = (g, _grid_scenario(plan, g))
        _GRID_MEMO[plan.key] = memo
    sc = memo[1]
    seed = plan.seeds[k]
    if sc.disturbance.seed == seed:
        return sc
    return sc.model_copy(update={"disturbance": sc.disturbance.model_copy(update={"seed": seed})})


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


def pack_series(p: int, res: Any) -> bytes:
    """One ``series.bin`` record of point ``p`` from a ``SimResult`` (module docstring)."""
    n = res.u.shape[0]
    ts = float(res.t[1] - res.t[0]) if res.t.size > 1 else math.nan
    payload = b"".join(np.ascontiguousarray(getattr(res, name), dtype="<f8").tobytes()
                       for name, _, _ in SERIES)
    return _SERIES_HEAD.pack(_SERIES_MAGIC, p, n, ts, zlib.crc32(payload)) + payload


def _series_payload_len(n: int) -> int:
    return 8 * sum(k * (n + 1 if full else n) for _, k, full in SERIES)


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
    from .design import compute_design
    from .runner import simulate_scenario

    _limit_blas_once()
    hook = _crash_hook()
    names = metric_names()
    misses = compute_design.cache_info().misses
    n = len(indices)
    status = np.zeros(n, dtype=np.int8)
    dat = np.full(n, math.nan)
    mets = np.full((n, len(names)), math.nan)
    reasons: dict[int, str] = {}
    series: list[bytes] | None = [] if save_series else None
    for j, p in enumerate(indices):
        p = int(p)
        if hook is not None:
            hook(p)
        try:
            sc = point_scenario(plan, p)
            # The sweep maps the primary controller (the first of `controllers`) only.
            primary = sc.controllers[0]
            _, runs, metrics = simulate_scenario(sc.model_copy(update={"controllers": (primary,)}))
        except Exception as e:  # a point that cannot be evaluated is a result, not a crash
            status[j] = FAILED
            reasons[j] = f"{type(e).__name__}: {e}"
            if series is not None:
                series.append(b"")
            continue
        res, m = runs[primary], metrics[primary]
        status[j] = OK if res.status == "ok" else DIVERGED
        dat[j] = res.diverged_at
        if res.diverged_reason:
            reasons[j] = res.diverged_reason
        mets[j] = [m.get(k, math.nan) for k in names]
        if series is not None:
            series.append(pack_series(p, res))
    return ChunkResult(indices=np.asarray(indices, dtype=np.int64), status=status,
                       diverged_at=dat, reasons=reasons, metrics=mets, series=series,
                       designs_computed=compute_design.cache_info().misses - misses,
                       pid=os.getpid())


_BLAS_NAMES = ("openblas", "scipy_openblas")
_BLAS_SUFFIXES = ("", "64_")
_BLAS_LIMITED = False


def set_blas_threads(n: int) -> list[tuple[Callable[[int], Any], int]]:
    """Set the thread count of every OpenBLAS loaded in this process (numpy's and scipy's).

    A flight does thousands of tiny matrix operations; a threaded BLAS in each of several worker
    processes only spins on the cores the other workers need (measured: 4-8 ms per point instead
    of 0.8 ms with 2 workers on 2 cores). Linux only (libraries found in ``/proc/self/maps``);
    elsewhere nothing is done.

    Parameters
    ----------
    n : int
        Threads per OpenBLAS [-].

    Returns
    -------
    list of (setter, previous count)
        To restore the previous counts.
    """
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            libs = sorted({ln.split()[-1] for ln in f if "openblas" in ln.lower() and ".so" in ln})
    except OSError:
        return []
    out = []
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _BLAS_NAMES:
            for suffix in _BLAS_SUFFIXES:
                setter = getattr(lib, f"{name}_set_num_threads{suffix}", None)
                getter = getattr(lib, f"{name}_get_num_threads{suffix}", None)
                if setter is None or getter is None:
                    continue
                getter.restype = ctypes.c_int
                setter.argtypes = [ctypes.c_int]
                out.append((setter, int(getter())))
                setter(n)
                break
            else:
                continue
            break
    return out


def _limit_blas_once() -> None:
    """Single-threaded BLAS in this (worker) process, once."""
    global _BLAS_LIMITED
    if not _BLAS_LIMITED:
        import scipy.linalg  # noqa: F401 - load scipy's OpenBLAS before limiting it

        set_blas_threads(1)
        _BLAS_LIMITED = True


def _worker_init(parent: int) -> None:
    """Pool initializer: leave Ctrl-C to the parent; exit if the parent dies (a SIGKILLed sweep
    leaves no workers behind).

    ``parent`` is the sweep's pid, passed in rather than read here: a worker started after
    the parent died would otherwise take its new parent (init) for the sweep and never exit.
    """
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="dobc-orphan-watch", daemon=True).start()


# --------------------------------------------------------------------------------------------
# Journal and series store
# --------------------------------------------------------------------------------------------


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _header(plan: SweepPlan) -> dict:
    return {"dobc_sweep_journal": JOURNAL_FORMAT, "config_hash": plan.key,
            "n_points": plan.n_points, "metrics": list(metric_names()),
            "dobc_version": __version__,
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds")}


def _parse_record(line: bytes, n_points: int, n_metrics: int) -> dict | None:
    """A journal record, or None if the line is torn or not a valid record."""
    if not line.endswith(b"\n"):
        return None
    try:
        rec = json.loads(line)
    except ValueError:
        return None
    if not (isinstance(rec, dict) and isinstance(rec.get("i"), int) and 0 <= rec["i"] < n_points
            and rec.get("s") in (OK, DIVERGED, FAILED) and isinstance(rec.get("m"), list)
            and len(rec["m"]) == n_metrics):
        return None
    return rec


class Journal:
    """The append-only journal of finished points and its in-memory index.

    Attributes
    ----------
    offset : (n_points,) int64 ndarray
        Byte offset of each point's record (-1: none).
    state : (n_points,) int8 ndarray
        Status code of the recorded point (-1: none). A finished record (ok, diverged) is never
        replaced; a failed one is replaced by a later finished one.
    """

    def __init__(self, path: Path, plan: SweepPlan) -> None:
        self.path = Path(path)
        self.plan = plan
        self.offset = np.full(plan.n_points, -1, dtype=np.int64)
        self.state = np.full(plan.n_points, -1, dtype=np.int8)
        self.end = 0  # byte offset after the last valid line
        self.duplicates = 0
        self.skipped_lines = 0
        self._f = None

    def inspect(self) -> bool:
        """Read an existing journal (no writes); True if one exists.

        Raises
        ------
        ConfigError
            The file is not a dobc sweep journal, or it belongs to a different configuration.
        """
        if not self.path.exists():
            return False
        n, nm = self.plan.n_points, len(metric_names())
        with open(self.path, "rb") as f:
            first = f.readline()
            try:
                head = json.loads(first)
            except ValueError:
                head = None
            if not first.endswith(b"\n"):
                return False  # killed while writing the header: no record can follow it
            if not isinstance(head, dict) or head.get("dobc_sweep_journal") != JOURNAL_FORMAT:
                raise ConfigError(f"{self.path}: not a dobc sweep journal (format "
                                  f"{JOURNAL_FORMAT}); use --fresh to overwrite it or --out to "
                                  "choose another directory")
            if head.get("config_hash") != self.plan.key or head.get("n_points") != n:
                raise ConfigError(
                    f"{self.path.parent}: holds a sweep of a different configuration (config "
                    f"hash {str(head.get('config_hash'))[:12]}, {head.get('n_points')} points; "
                    f"this one {self.plan.key[:12]}, {n} points); use --fresh to discard it, or "
                    "--out to choose another directory")
            pos = self.end = len(first)
            for line in f:
                rec = _parse_record(line, n, nm)
                if rec is None:
                    self.skipped_lines += 1
                else:
                    self._index(rec["i"], rec["s"], pos)
                    self.end = pos + len(line)
                pos += len(line)
        return True

    def _index(self, i: int, s: int, off: int) -> None:
        st = self.state[i]
        if st in (OK, DIVERGED):
            self.duplicates += 1 if s != FAILED else 0
            return
        if s == FAILED and st == FAILED:
            return
        self.state[i] = s
        self.offset[i] = off

    def open_for_append(self, existing: bool) -> None:
        """Truncate a torn tail (existing journal) or create the file with its header."""
        if existing:
            self._f = open(self.path, "r+b")  # noqa: SIM115 - closed by close()
            self._f.truncate(self.end)
            self._f.seek(self.end)
        else:
            self._f = open(self.path, "wb")  # noqa: SIM115
            head = (json.dumps(_header(self.plan)) + "\n").encode()
            self._f.write(head)
            self.end = len(head)
            self._sync()
            _fsync_dir(self.path.parent)

    def _sync(self) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())

    def append(self, res: ChunkResult) -> None:
        """Append one line per point of a chunk result; flush and fsync."""
        lines = []
        for j, i in enumerate(res.indices.tolist()):
            rec = {"i": i, "s": int(res.status[j]), "t": float(res.diverged_at[j]),
                   "r": res.reasons.get(j, ""), "m": res.metrics[j].tolist()}
            lines.append((json.dumps(rec, separators=(",", ":")) + "\n").encode())
        self._f.write(b"".join(lines))
        self._sync()
        pos = self.end
        for j, (i, line) in enumerate(zip(res.indices.tolist(), lines, strict=True)):
            self._index(i, int(res.status[j]), pos)
            pos += len(line)
        self.end = pos

    def close(self) -> None:
        """Close the file (after a final fsync)."""
        if self._f is not None:
            self._sync()
            self._f.close()
            self._f = None

    def counts(self) -> dict[str, int]:
        """Number of recorded points per status, and missing."""
        st = self.state
        return {"ok": int(np.sum(st == OK)), "diverged": int(np.sum(st == DIVERGED)),
                "failed": int(np.sum(st == FAILED)), "missing": int(np.sum(st < 0))}


class SeriesStore:
    """The append-only ``series.bin`` and its index (offset of each point's last record)."""

    def __init__(self, path: Path, n_points: int) -> None:
        self.path = Path(path)
        self.offset = np.full(n_points, -1, dtype=np.int64)
        self.end = 0
        self._f = None

    def scan(self) -> None:
        """Index an existing file, stopping at the first record that fails its checks."""
        if not self.path.exists():
            return
        n_points = self.offset.size
        with open(self.path, "rb") as f:
            pos = 0
            while True:
                head = f.read(_SERIES_HEAD.size)
                if len(head) < _SERIES_HEAD.size:
                    break
                magic, p, n, _ts, crc = _SERIES_HEAD.unpack(head)
                if magic != _SERIES_MAGIC or not 0 <= p < n_points or not 0 < n <= 10_000_000:
                    break
                payload = f.read(_series_payload_len(n))
                if len(payload) < _series_payload_len(n) or zlib.crc32(payload) != crc:
                    break
                self.offset[p] = pos
                pos += _SERIES_HEAD.size + len(payload)
        self.end = pos

    def open_for_append(self) -> None:
        """Open for appending after the last valid record (truncating a torn tail)."""
        mode = "r+b" if self.path.exists() else "wb"
        self._f = open(self.path, mode)  # noqa: SIM115 - closed by close()
        self._f.truncate(self.end)
        self._f.seek(self.end)

    def append(self, res: ChunkResult) -> None:
        """Append the chunk's records; flush and fsync (before its journal lines)."""
        if self._f is None or not res.series:
            return
        pos = self.end
        for i, rec in zip(res.indices.tolist(), res.series, strict=True):
            if rec:
                self._f.write(rec)
                self.offset[i] = pos
                pos += len(rec)
        self._f.flush()
        os.fsync(self._f.fileno())
        self.end = pos

    def read(self, p: int, f: Any) -> tuple[int, float, dict[str, np.ndarray]] | None:
        """``(N, Ts, arrays)`` of point ``p`` read from the open file ``f``, or None."""
        off = int(self.offset[p])
        if off < 0:
            return None
        f.seek(off)
        _, _, n, ts, _ = _SERIES_HEAD.unpack(f.read(_SERIES_HEAD.size))
        flat = np.frombuffer(f.read(_series_payload_len(n)), dtype="<f8")
        out, k0 = {}, 0
        for name, k, full in SERIES:
            rows = n + 1 if full else n
            out[name] = flat[k0:k0 + rows * k].reshape(rows, k)
            k0 += rows * k
        return n, ts, out

    def close(self) -> None:
        """Close the file."""
        if self._f is not None:
            self._f.close()
            self._f = None


# --------------------------------------------------------------------------------------------
# Building sweep.h5 and summary.csv from the journal
# --------------------------------------------------------------------------------------------


def _is_numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


@dataclass(frozen=True)
class _Block:
    """Recorded points of the grid points ``g0 <= g < g1`` (rows ``r0 ...``)."""

    g0: int
    g1: int
    r0: int
    points: np.ndarray
    status: np.ndarray
    diverged_at: np.ndarray
    reasons: list[str]
    metrics: np.ndarray


def _blocks(journal: Journal, plan: SweepPlan, block_points: int = 2048) -> Iterator[_Block]:
    """Stream the recorded points in point order, in blocks of whole grid points."""
    present = np.flatnonzero(journal.state >= 0)
    s, nm = plan.n_seeds, len(metric_names())
    gstep = max(1, block_points // s)
    with open(journal.path, "rb") as f:
        for g0 in range(0, plan.n_grid, gstep):
            g1 = min(plan.n_grid, g0 + gstep)
            a, b = (int(x) for x in np.searchsorted(present, [g0 * s, g1 * s]))
            pts = present[a:b]
            status = np.empty(pts.size, dtype=np.int8)
            dat = np.empty(pts.size)
            mets = np.empty((pts.size, nm))
            reasons = []
            for j, p in enumerate(pts.tolist()):
                f.seek(int(journal.offset[p]))
                rec = json.loads(f.readline())
                status[j] = journal.state[p]
                dat[j] = rec["t"]
                reasons.append(rec["r"])
                mets[j] = rec["m"]
            yield _Block(g0=g0, g1=g1, r0=a, points=pts, status=status, diverged_at=dat,
                         reasons=reasons, metrics=mets)


def _nanpercentile_seeds(arr: np.ndarray, q: float) -> np.ndarray:
    """``numpy.nanpercentile(arr, q, axis=1)`` (linear method), vectorised over the slices."""
    srt = np.sort(arr, axis=1)  # NaN sort last
    k = np.sum(~np.isnan(arr), axis=1)
    pos = np.maximum(k - 1, 0) * (q / 100.0)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, np.maximum(k - 1, 0))
    vlo = np.take_along_axis(srt, lo[:, None, :], axis=1)[:, 0]
    vhi = np.take_along_axis(srt, hi[:, None, :], axis=1)[:, 0]
    frac = pos - lo
    with np.errstate(invalid="ignore"):
        out = np.where(frac > 0, vlo + (vhi - vlo) * frac, vlo)
    return np.where(k > 0, out, np.nan)


def _block_stats(blk: _Block, n_seeds: int
                 ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per-grid-point statistics over the ok seeds: ``{stat: (ng, M)}`` and counts."""
    import warnings

    ng, nm = blk.g1 - blk.g0, blk.metrics.shape[1]
    gi = blk.points // n_seeds - blk.g0
    ki = blk.points % n_seeds
    arr = np.full((ng, n_seeds, nm), np.nan)
    ok = blk.status == OK
    arr[gi[ok], ki[ok]] = blk.metrics[ok]
    with warnings.catch_warnings(), np.errstate(invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN grid points: NaN statistics
        stats = {"mean": np.nanmean(arr, axis=1), "std": np.nanstd(arr, axis=1),
                 "p95": _nanpercentile_seeds(arr, 95.0), "min": np.nanmin(arr, axis=1),
                 "max": np.nanmax(arr, axis=1)}
    counts = {f"n_{STATUS_NAMES[c]}": np.bincount(gi[blk.status == c], minlength=ng)
              for c in (OK, DIVERGED, FAILED)}
    return stats, counts


def _dataset(group: Any, name: str, shape: tuple[int, ...], dtype: Any, *, units: str = "",
             compress: bool = True, fill: Any = None) -> Any:
    chunks = (max(1, min(shape[0], _CHUNK_POINTS)),) + shape[1:] if len(shape) == 1 else \
        (1,) + shape[1:]
    kw: dict[str, Any] = {"compression": "gzip", "compression_opts": 4, "shuffle": True} \
        if compress else {}
    if fill is not None:
        kw["fillvalue"] = fill
    d = group.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:], dtype=dtype,
                             chunks=chunks, **kw)
    if units:
        d.attrs["units"] = units
    return d


def _write_tables(h5_path: Path, csv_path: Path, *, plan: SweepPlan, scenario: Scenario,
                  journal: Journal, series: SeriesStore | None, final: bool,
                  n_steps_max: int) -> None:
    import csv

    import h5py

    from .metrics import metric_label, metric_unit
    from .results import IN_UNITS, OUT_UNITS, STATE_UNITS
    from .scenario import INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES
    from .units import parameter_label, parameter_unit

    names = metric_names()
    n_rows = int(np.sum(journal.state >= 0))
    counts = journal.counts()
    numeric = [_is_numeric(v) for v in plan.values]
    shape = plan.grid_shape
    str_t = h5py.string_dtype()
    # A chunk cache of two chunks per dataset: the columns are written in order, so a chunk is
    # complete before it is evicted, and memory does not grow with the points (the default
    # 1 MB per dataset x ~200 datasets did).
    with h5py.File(h5_path, "w", rdcc_nbytes=2 * _CHUNK_POINTS * 8) as f, \
            open(csv_path, "w", newline="", encoding="utf-8") as fc:
        a = f.attrs
        a["config_yaml"] = scenario.to_yaml()
        a["dobc_version"] = __version__
        a["created_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        a["config_hash"] = plan.key
        a["name"] = scenario.name
        a["mode"] = plan.mode
        a["parameters"] = json.dumps(list(plan.paths))
        a["seeds"] = np.asarray(plan.seeds, dtype=np.int64)
        a["grid_shape"] = np.asarray(shape, dtype=np.int64)
        a["n_points"] = plan.n_points
        a["n_grid"] = plan.n_grid
        a["complete"] = bool(final and counts["missing"] == 0)
        for k, v in counts.items():
            a[f"n_{k}"] = v
        a["status_codes"] = json.dumps(dict(enumerate(STATUS_NAMES)))
        gg = f.create_group("grid")
        for path, vals, num in zip(plan.paths, plan.values, numeric, strict=True):
            gg.create_dataset(path, data=np.asarray(vals, dtype=float) if num else
                              np.asarray([json.dumps(v) for v in vals], dtype=object),
                              dtype=float if num else str_t).attrs["units"] = \
                parameter_unit(path)
        pg = f.create_group("points")
        cols = {"point": _dataset(pg, "point", (n_rows,), np.int64),
                "grid": _dataset(pg, "grid", (n_rows,), np.int64),
                "seed": _dataset(pg, "seed", (n_rows,), np.int64),
                "status": _dataset(pg, "status", (n_rows,), np.int8),
                "diverged_at": _dataset(pg, "diverged_at", (n_rows,), float, units="s"),
                "reason": _dataset(pg, "reason", (n_rows,), str_t, compress=False)}
        cols["status"].attrs["codes"] = json.dumps(dict(enumerate(STATUS_NAMES)))
        for path, num in zip(plan.paths, numeric, strict=True):
            cols[path] = _dataset(pg, path, (n_rows,), float if num else str_t, compress=num,
                                  units=parameter_unit(path))
        for m in names:
            cols[m] = _dataset(pg, m, (n_rows,), float, units=metric_unit(m))
        sg = f.create_group("stats")
        sg.attrs["grid_shape"] = np.asarray(shape, dtype=np.int64)
        sg.attrs["over"] = "seeds of each grid point whose flight is ok"
        stat_ds = {(s, m): _dataset(sg.require_group(s), m, (plan.n_grid,), float,
                                    units=metric_unit(m))
                   for s in STATS for m in names}
        count_ds = {c: _dataset(sg, f"n_{c}", (plan.n_grid,), np.int32) for c in STATUS_NAMES}
        w = csv.writer(fc)
        # Units in the header (one lookup each: dobc_cli.units, dobc_cli.metrics).
        w.writerow(["point", "grid", *(parameter_label(p) for p in plan.paths), "seed",
                    "status", "diverged_at [s]", "reason", *(metric_label(m) for m in names)])
        seeds = np.asarray(plan.seeds, dtype=np.int64)
        for blk in _blocks(journal, plan):
            g = blk.points // plan.n_seeds
            if blk.points.size:
                r0, r1 = blk.r0, blk.r0 + blk.points.size
                cols["point"][r0:r1] = blk.points
                cols["grid"][r0:r1] = g
                cols["seed"][r0:r1] = seeds[blk.points % plan.n_seeds]
                cols["status"][r0:r1] = blk.status
                cols["diverged_at"][r0:r1] = blk.diverged_at
                cols["reason"][r0:r1] = np.asarray(blk.reasons, dtype=object)
                coords = [g] * len(plan.paths) if plan.mode == "zip" else \
                    list(np.unravel_index(g, shape))
                pcols = []
                for path, vals, num, c in zip(plan.paths, plan.values, numeric, coords,
                                                  strict=True):
                    col = np.asarray(vals, dtype=float)[c] if num else \
                        np.asarray([json.dumps(v) for v in vals], dtype=object)[c]
                    cols[path][r0:r1] = col
                    pcols.append(col.tolist())
                for k, m in enumerate(names):
                    cols[m][r0:r1] = blk.metrics[:, k]
                for j, p in enumerate(blk.points.tolist()):
                    w.writerow([p, int(g[j]), *(pc[j] for pc in pcols),
                                int(seeds[p % plan.n_seeds]), STATUS_NAMES[blk.status[j]],
                                repr(float(blk.diverged_at[j])), blk.reasons[j],
                                *(repr(v) for v in blk.metrics[j].tolist())])
            stats, cnt = _block_stats(blk, plan.n_seeds)
            for s in STATS:
                for k, m in enumerate(names):
                    stat_ds[(s, m)][blk.g0:blk.g1] = stats[s][:, k]
            for c in STATUS_NAMES:
                count_ds[c][blk.g0:blk.g1] = cnt[f"n_{c}"]
        if series is not None and final and np.any(series.offset >= 0):
            units = {"r": OUT_UNITS, "y": OUT_UNITS, "x": STATE_UNITS, "u": IN_UNITS,
                     "v": IN_UNITS, "v_hat": IN_UNITS}
            columns = {"r": OUTPUT_NAMES, "y": OUTPUT_NAMES, "x": STATE_NAMES, "u": INPUT_NAMES,
                       "v": INPUT_NAMES, "v_hat": INPUT_NAMES}
            sr = f.create_group("series")
            sr.attrs["rows"] = "aligned with /points (NaN where no series was saved)"
            ds = {}
            for name, k, full in SERIES:
                ds[name] = _dataset(sr, name, (n_rows, n_steps_max + (1 if full else 0), k),
                                    float, units=units[name], fill=np.nan)
                ds[name].attrs["columns"] = ", ".join(columns[name])
            n_ds = _dataset(sr, "n_steps", (n_rows,), np.int64, fill=-1)
            ts_ds = _dataset(sr, "Ts", (n_rows,), float, units="s", fill=np.nan)
            saved = 0
            with open(series.path, "rb") as fs:
                for row, p in enumerate(np.flatnonzero(journal.state >= 0).tolist()):
                    rec = series.read(p, fs)
                    if rec is None:
                        continue
                    n, ts, arrays = rec
                    for name, arr in arrays.items():
                        ds[name][row, : arr.shape[0]] = arr
                    n_ds[row] = n
                    ts_ds[row] = ts
                    saved += 1
            sr.attrs["n_saved"] = saved


def build_outputs(out_dir: Path, *, plan: SweepPlan, scenario: Scenario, journal: Journal,
                  series: SeriesStore | None, final: bool, n_steps_max: int,
                  plots: bool) -> list[Path]:
    """Write ``sweep.h5`` and ``summary.csv`` (and the PNGs) atomically from the journal.

    Parameters
    ----------
    out_dir : Path
        Output directory.
    final : bool
        Final build (time series included; ``complete`` set when every point is recorded)
        rather than a periodic one.
    n_steps_max : int
        Largest N of any point [-] (rows of the time series).
    plots : bool
        Also draw the figures.

    Returns
    -------
    list of Path
        The files written.
    """
    from .results import atomic_write

    out_dir = Path(out_dir)
    h5_path, csv_path = out_dir / H5_NAME, out_dir / CSV_NAME
    atomic_write(csv_path, lambda c: atomic_write(h5_path, lambda h: _write_tables(
        h, c, plan=plan, scenario=scenario, journal=journal, series=series, final=final,
        n_steps_max=n_steps_max)))
    files = [h5_path, csv_path]
    if plots:
        files += plot_sweep(h5_path, out_dir, plan=plan, scenario=scenario)
    return files


def _nominal(plan: SweepPlan, path: str) -> float | None:
    """The base scenario's value at ``path`` (the unperturbed point), if numeric."""
    base = json.loads(plan.base_json)
    v = lookup(base, path.split("."))
    if v is None and path == "plant.mass":
        return base["design"]["model"]["mass"] * base["plant"]["mass_scale"]
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def plot_sweep(h5_path: Path, out_dir: Path, *, plan: SweepPlan, scenario: Scenario
               ) -> list[Path]:
    """Heatmaps (2-D or more: the first two parameters) or line plots (1-D, zip) per metric.

    Returns
    -------
    list of Path
        The PNG files written.
    """
    import h5py

    from . import sweep_plots

    metrics = scenario.sweep.metrics if scenario.sweep is not None else ()
    shape = plan.grid_shape
    out: list[Path] = []
    with h5py.File(h5_path, "r") as f:
        st = f["stats"]
        n_div = st["n_diverged"][()].reshape(shape)
        n_ok = st["n_ok"][()].reshape(shape)
        for m in metrics:
            mean = st["mean"][m][()].reshape(shape)
            if plan.mode == "grid" and len(shape) >= 2:
                extra = tuple(range(2, len(shape)))
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    z = np.nanmean(mean, axis=extra) if extra else mean
                div = np.any(n_div > 0, axis=extra) if extra else n_div > 0
                none_ok = np.all(n_ok == 0, axis=extra) if extra else n_ok == 0
                others = ", ".join(plan.paths[2:])
                path = out_dir / f"heatmap_{m}.png"
                sweep_plots.heatmap(
                    path, x_label=plan.paths[0], x_values=plan.values[0],
                    y_label=plan.paths[1], y_values=plan.values[1], z=z, diverged=div,
                    missing=none_ok, metric=m,
                    title=f"{scenario.name}: {m}, mean over {plan.n_seeds} seed(s)"
                    + (f" and {others}" if others else ""),
                    nominal=(_nominal(plan, plan.paths[0]), _nominal(plan, plan.paths[1])))
            else:
                path = out_dir / f"line_{m}.png"
                lo, hi = st["min"][m][()], st["max"][m][()]
                label = plan.paths[0] + (f" (zipped with {', '.join(plan.paths[1:])})"
                                         if len(plan.paths) > 1 else "")
                sweep_plots.line_plot(
                    path, x_label=label, x_values=plan.values[0], mean=mean.ravel(), lo=lo,
                    hi=hi, diverged=n_div.ravel() > 0, metric=m,
                    title=f"{scenario.name}: {m} over {plan.n_seeds} seed(s)")
            out.append(path)
    return out


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


@dataclass
class _Chunk:
    indices: list[int]
    attempts: int = 0


@dataclass
class SweepOutcome:
    """What a sweep did.

    Attributes
    ----------
    out_dir : Path
    files : list of Path
    counts : dict of str to int
        Recorded points by status (``ok``, ``diverged``, ``failed``) and ``missing``.
    n_points, n_resumed, n_computed : int
        Points in the sweep, already in the journal at the start, recorded by this run.
    compute_seconds : float
        Wall time of the parallel phase: pool start-up, every chunk, pool shut-down [s].
    total_seconds : float
        Wall time of the whole command [s].
    workers : int
        Worker processes (local) or threads (Dask cluster).
    executor : str
    chunk_size : int
    retried_chunks : int
        Chunks lost to a worker and resubmitted.
    designs_computed : int
        Designs computed in the workers (cache misses).
    interrupted : bool
        Stopped by Ctrl-C (re-run to resume).
    grid_rows : list of tuple
        Per-grid-point summary of :attr:`metric`: (description, n_ok, n_diverged, n_failed,
        mean, std, min, max).
    grid_rows_note : str
        Which grid points ``grid_rows`` holds.
    metric : str
        The first of ``sweep.metrics``.
    """

    out_dir: Path
    files: list[Path] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    n_points: int = 0
    n_resumed: int = 0
    n_computed: int = 0
    compute_seconds: float = 0.0
    total_seconds: float = 0.0
    workers: int = 0
    executor: str = ""
    chunk_size: int = 0
    retried_chunks: int = 0
    designs_computed: int = 0
    interrupted: bool = False
    grid_rows: list[tuple] = field(default_factory=list)
    grid_rows_note: str = ""
    metric: str = ""

    @property
    def points_per_second(self) -> float:
        """Points computed by this run per second of compute wall time [1/s]."""
        return self.n_computed / self.compute_seconds if self.compute_seconds > 0 else math.nan


def _start_method() -> str:
    """``fork`` where available and the process has no other thread, else ``spawn``.

    fork is fast (the workers inherit the imported modules, the compiled kernel and the designs
    the parent computed) but unsafe in a process with other threads.
    """
    import multiprocessing as mp
    import threading

    ok = "fork" in mp.get_all_start_methods() and threading.active_count() == 1
    return "fork" if ok else "spawn"


def _local_pool(workers: int) -> Executor:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(_start_method()),
                               initializer=_worker_init, initargs=(os.getpid(),))


def _warm_up(plan: SweepPlan, p: int) -> None:
    """Load (or compile) the simulation kernel once in the parent, before the pool forks."""
    from .runner import simulate_scenario

    try:
        simulate_scenario(point_scenario(plan, p))
    except Exception:  # the worker will record the point's error
        pass


def _dask_executor(address: str) -> tuple[Any, Executor, int]:
    try:
        from dask.distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'dobc[dask]'"
                          ) from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        raise ConfigError(f"--scheduler {address}: cannot connect ({e})") from None
    n = max(1, sum(client.nthreads().values()))
    return client, client.get_executor(pure=False), n


def auto_chunk_size(n_pending: int, workers: int, *, n_steps: int = 0, series: bool = False
                    ) -> int:
    """``n_pending / (8 workers)`` clamped to [1, 500]; with series at most ~8 MB per chunk."""
    c = min(MAX_AUTO_CHUNK, max(1, math.ceil(n_pending / (8 * max(1, workers)))))
    if series:
        c = min(c, max(1, SERIES_CHUNK_BYTES // (_series_payload_len(max(1, n_steps)) + 64)))
    return c


def _fresh(out: Path) -> None:
    for name in (JOURNAL_NAME, SERIES_NAME, H5_NAME, CSV_NAME):
        (out / name).unlink(missing_ok=True)
    for png in [*out.glob("heatmap_*.png"), *out.glob("line_*.png")]:
        png.unlink()


def default_out_dir(scenario: Scenario) -> Path:
    """``output.directory`` if set, else ``results/<name>_sweep``."""
    d = scenario.output.directory
    return Path(d) if d is not None else Path("results") / f"{scenario.name}_sweep"


def _progress(console: Any) -> Any:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task: Any) -> Text:
            s = task.finished_speed or task.speed
            return Text(f"{s:,.0f} pts/s" if s else "- pts/s", style="progress.data.speed")

    # No auto-refresh thread: the local pool may fork while this is live.
    return Progress(TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(),
                    TaskProgressColumn(), RateColumn(), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), console=console, auto_refresh=False)


def run_sweep(scenario: Scenario, *, source: str = "<scenario>", out_dir: Path | None = None,
              workers: int | None = None, scheduler: str | None = None,
              save_series: bool = False, plots: bool = True, fresh: bool = False,
              console: Any = None) -> SweepOutcome:
    """Run (or resume) a sweep and write its files.

    Parameters
    ----------
    scenario : Scenario
        Resolved scenario with a ``sweep`` section.
    source : str
        Scenario file name, for messages.
    out_dir : Path, optional
        Output directory (default :func:`default_out_dir`).
    workers : int, optional
        Local worker processes (default ``os.cpu_count()``); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``) to run on instead.
    save_series : bool
        Store every point's time series.
    plots : bool
        Draw the figures.
    fresh : bool
        Discard an existing sweep in ``out_dir`` instead of resuming it.
    console : rich.console.Console, optional
        Where the progress bar goes (default: stderr).

    Returns
    -------
    SweepOutcome

    Raises
    ------
    ConfigError
        Invalid sweep (nothing written), or ``out_dir`` holds a different sweep and not
        ``fresh``.
    """
    from rich.console import Console


    t_start = time.perf_counter()
    console = console if console is not None else Console(stderr=True)
    plan, n_steps_max = expand(scenario, source)
    blas = set_blas_threads(1)  # before the pool forks; restored at the end
    try:
        return _run(scenario, plan, n_steps_max, t_start, source=source, out_dir=out_dir,
                    workers=workers, scheduler=scheduler, save_series=save_series,
                    plots=plots, fresh=fresh, console=console)
    finally:
        for setter, n in blas:
            setter(n)


def _run(scenario: Scenario, plan: SweepPlan, n_steps_max: int, t_start: float, *,
         source: str, out_dir: Path | None, workers: int | None, scheduler: str | None,
         save_series: bool, plots: bool, fresh: bool, console: Any) -> SweepOutcome:
    from .runner import check_output_dir

    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario)
    check_output_dir(out)
    journal = Journal(out / JOURNAL_NAME, plan)
    existing = False if fresh else journal.inspect()
    pending = np.flatnonzero(~np.isin(journal.state, (OK, DIVERGED)))
    outcome = SweepOutcome(out_dir=out, n_points=plan.n_points,
                           n_resumed=plan.n_points - pending.size)
    client = executor = make = None
    if scheduler:
        outcome.executor = f"dask {scheduler}"
        n_workers = 0
        if pending.size:  # connect before writing anything: a bad address is invalid input
            client, executor, n_workers = _dask_executor(scheduler)
    else:
        outcome.executor = "local processes"
        cores = os.cpu_count() or 1
        n_workers = max(1, workers or cores)
        # More processes than cores only adds memory and start-up (the pool starts them all
        # at once: --workers 100000 would exhaust the machine); more than pending points
        # have nothing to do.
        cap = max(1, min(MAX_WORKERS_PER_CORE * cores, int(pending.size) or 1))
        if workers and n_workers > cap:
            console.print(f"--workers {n_workers}: using {cap} (at most "
                          f"{MAX_WORKERS_PER_CORE} per core, one per pending point)",
                          markup=False, highlight=False)
        n_workers = min(n_workers, cap)
    series = SeriesStore(out / SERIES_NAME, plan.n_points)
    try:
        # --- nothing has been written up to here ---
        out.mkdir(parents=True, exist_ok=True)
        if fresh:
            _fresh(out)
        if existing:
            series.scan()
            console.print(f"resumed {outcome.n_resumed} of {plan.n_points} points from "
                          f"{journal.path}; {pending.size} to run", markup=False,
                          highlight=False)
        journal.open_for_append(existing)
        if save_series or series.path.exists():
            series.open_for_append()
        if not scheduler and pending.size:
            make = lambda: _local_pool(n_workers)  # noqa: E731
            if _start_method() == "fork":
                _warm_up(plan, int(pending[0]))
            executor = make()
        outcome.workers = n_workers
        cs = scenario.sweep.chunk_size or auto_chunk_size(
            pending.size, n_workers, n_steps=n_steps_max, series=save_series)
        outcome.chunk_size = cs
        if pending.size:
            _drive(executor, make, plan, pending, cs, n_workers, save_series, journal,
                   series if save_series else None, outcome, console,
                   rebuild=lambda: build_outputs(out, plan=plan, scenario=scenario,
                                                 journal=journal, series=None, final=False,
                                                 n_steps_max=n_steps_max, plots=False))
    finally:
        if client is not None:
            client.close()
        journal.close()
        series.close()
    outcome.counts = journal.counts()
    outcome.files = build_outputs(out, plan=plan, scenario=scenario, journal=journal,
                                  series=series if series.path.exists() else None,
                                  final=True, n_steps_max=n_steps_max, plots=plots)
    outcome.files.append(journal.path)
    _grid_summary(outcome, plan, scenario)
    outcome.total_seconds = time.perf_counter() - t_start
    return outcome


def _drive(executor: Executor | None, make: Callable[[], Executor] | None, plan: SweepPlan,
           pending: np.ndarray, cs: int, n_workers: int, save_series: bool, journal: Journal,
           series: SeriesStore | None, outcome: SweepOutcome, console: Any,
           rebuild: Callable[[], Any]) -> None:
    """Submit chunks, collect results into the journal, retry lost chunks; see the module doc."""
    max_inflight = 2 * n_workers
    inflight: dict[Future, _Chunk] = {}
    retry: deque[_Chunk] = deque()  # lost once: rerun alone
    pos = 0
    names_n = len(metric_names())
    t0 = time.perf_counter()
    last_build, interval = time.perf_counter(), REBUILD_INTERVAL

    def record(res: ChunkResult) -> None:
        if series is not None:
            series.append(res)
        journal.append(res)
        outcome.n_computed += res.indices.size
        outcome.designs_computed += res.designs_computed
        progress.advance(task, res.indices.size)

    def lost(ch: _Chunk, err: BaseException) -> None:
        ch.attempts += 1
        if ch.attempts < 2:
            retry.append(ch)
            outcome.retried_chunks += 1
            return
        why = "worker process died" if isinstance(err, BrokenExecutor) else "task failed"
        n = len(ch.indices)
        record(ChunkResult(indices=np.asarray(ch.indices, dtype=np.int64),
                           status=np.full(n, FAILED, dtype=np.int8),
                           diverged_at=np.full(n, math.nan),
                           reasons=dict.fromkeys(range(n), f"{why} twice: "
                                                 f"{type(err).__name__}: {err}"),
                           metrics=np.full((n, names_n), math.nan),
                           series=None, designs_computed=0, pid=0))

    def submit(ch: _Chunk) -> bool:
        """Submit a chunk; False if the pool is already broken (nothing charged to the chunk)."""
        try:
            inflight[executor.submit(run_chunk, plan, ch.indices, save_series)] = ch
        except BrokenExecutor:
            return False
        return True

    def next_chunk() -> _Chunk | None:
        nonlocal pos
        if requeue:
            return requeue.popleft()
        if pos >= pending.size:
            return None
        pos += cs
        return _Chunk(pending[pos - cs:pos].tolist())

    requeue: deque[_Chunk] = deque()  # refused by a broken pool before they ran
    progress = _progress(console)
    task = progress.add_task("sweep", total=plan.n_points, completed=outcome.n_resumed)
    try:
        with progress:
            while True:
                broken = False
                # Fill: retried chunks run alone (so a second loss is their own).
                while True:
                    if retry:
                        if not inflight:
                            ch = retry.popleft()
                            if not submit(ch):
                                retry.appendleft(ch)
                                broken = True
                        break
                    if len(inflight) >= max_inflight:
                        break
                    ch = next_chunk()
                    if ch is None:
                        break
                    if not submit(ch):
                        requeue.appendleft(ch)
                        broken = True
                        break
                if not inflight and not broken:
                    break
                if inflight:
                    done, _ = wait(list(inflight), timeout=0.25, return_when=FIRST_COMPLETED)
                    for fut in done:
                        ch = inflight.pop(fut)
                        try:
                            res = fut.result()
                        except BrokenExecutor as e:
                            broken = True
                            lost(ch, e)
                        except Exception as e:  # a Dask worker loss, a pickling error, ...
                            lost(ch, e)
                        else:
                            record(res)
                if broken and make is not None:
                    # Every chunk in flight is lost with a broken pool; collect them, rebuild.
                    for fut in list(inflight):
                        ch = inflight.pop(fut)
                        try:
                            record(fut.result())
                        except Exception as e:
                            lost(ch, e)
                    _shutdown(executor, wait=True)
                    executor = make()
                progress.refresh()
                if time.perf_counter() - last_build > interval:
                    tb = time.perf_counter()
                    rebuild()
                    last_build = time.perf_counter()
                    interval = max(REBUILD_INTERVAL, 10 * (last_build - tb))
    except KeyboardInterrupt:
        outcome.interrupted = True
    finally:
        outcome.compute_seconds = time.perf_counter() - t0
        if executor is not None:
            _shutdown(executor, wait=not outcome.interrupted)


def _shutdown(executor: Executor, *, wait: bool) -> None:
    """Shut an executor down, cancelling queued tasks where it supports that."""
    try:
        executor.shutdown(wait=wait, cancel_futures=True)
    except TypeError:  # dask's ClientExecutor takes no cancel_futures
        executor.shutdown(wait=wait)


def _grid_summary(outcome: SweepOutcome, plan: SweepPlan, scenario: Scenario,
                  small: int = 30, extremes: int = 5) -> None:
    import h5py

    metric = scenario.sweep.metrics[0] if scenario.sweep and scenario.sweep.metrics \
        else "rmse_xyz"
    outcome.metric = metric
    with h5py.File(outcome.out_dir / H5_NAME, "r") as f:
        st = f["stats"]
        cols = {s: st[s][metric][()] for s in ("mean", "std", "min", "max")}
        cnt = {c: st[f"n_{c}"][()] for c in STATUS_NAMES}
    n = plan.n_grid
    if n <= small:
        sel = list(range(n))
        outcome.grid_rows_note = "every grid point"
    else:
        mean = np.where(np.isfinite(cols["mean"]), cols["mean"], np.inf)
        order = np.argsort(mean, kind="stable")
        finite = order[np.isfinite(mean[order])]
        sel = list(dict.fromkeys([*finite[:extremes].tolist(), *finite[-extremes:].tolist()]))
        outcome.grid_rows_note = f"the {extremes} best and worst of {n} grid points"
    outcome.grid_rows = [(plan.describe(g), int(cnt["ok"][g]), int(cnt["diverged"][g]),
                          int(cnt["failed"][g]), *(float(cols[s][g]) for s in
                                                   ("mean", "std", "min", "max")))
                         for g in sel]


def print_report(outcome: SweepOutcome, console: Any) -> None:
    """The final tables: counts, timing, and the first metric per grid point."""
    from rich.markup import escape
    from rich.table import Table

    c = outcome.counts
    t = Table(title=escape(f"dobc sweep: {outcome.out_dir}"))
    t.add_column("")
    t.add_column("value", justify="right")
    rows = [("points", outcome.n_points), ("ok", c.get("ok", 0)),
            ("diverged", c.get("diverged", 0)), ("failed", c.get("failed", 0)),
            ("missing", c.get("missing", 0)), ("resumed (already done)", outcome.n_resumed),
            ("computed by this run", outcome.n_computed),
            ("executor", f"{outcome.executor}, {outcome.workers} worker(s)"),
            ("chunk size", outcome.chunk_size), ("chunks retried", outcome.retried_chunks),
            ("designs computed in workers", outcome.designs_computed),
            ("compute wall time (s)", f"{outcome.compute_seconds:.2f}"),
            ("points/s", f"{outcome.points_per_second:,.0f}"
             if math.isfinite(outcome.points_per_second) else "-"),
            ("total wall time (s)", f"{outcome.total_seconds:.2f}")]
    for k, v in rows:
        t.add_row(k, escape(str(v)))
    console.print(t)
    if outcome.grid_rows:
        g = Table(title=f"{outcome.metric} over seeds ({outcome.grid_rows_note})")
        for col in ("grid point", "ok", "div", "fail", "mean", "std", "min", "max"):
            g.add_column(col, justify="left" if col == "grid point" else "right")
        for desc, nok, ndiv, nf, *vals in outcome.grid_rows:
            g.add_row(escape(desc), str(nok), str(ndiv), str(nf), *(f"{v:.4g}" for v in vals))
        console.print(g)


def sweep_command(config: Path, *, overrides: Sequence[str] = (), out: Path | None = None,
                  workers: int | None = None, scheduler: str | None = None,
                  save_series: bool = False, plots: bool = True, fresh: bool = False) -> int:
    """``dobc sweep``: load, run, report; returns the exit code.

    Exit codes: 0 every point finished (ok or diverged: a diverged point is a result); 3 some
    points failed (re-run to retry them); 130 interrupted (re-run to resume). Invalid input
    raises :class:`~dobc_cli.errors.DobcError` (exit 2) before anything is written.
    """
    from rich.console import Console

    from .scenario import load_scenario

    sc = load_scenario(config, overrides)
    outcome = run_sweep(sc, source=str(config), out_dir=out, workers=workers,
                        scheduler=scheduler, save_series=save_series, plots=plots, fresh=fresh,
                        console=Console(stderr=True))
    print_report(outcome, Console(width=110))
    if outcome.interrupted:
        Console(stderr=True).print("interrupted: re-run the same command to resume")
        return 130
    return 4 if outcome.counts.get("failed", 0) else 0
