"""``dobc sweep``: parameter sweeps and Monte Carlo studies of one scenario, in parallel.

Modules (one job each)
    :mod:`~dobc_cli.sweep.plan` expansion and validation of the plan, each point's scenario;
    :mod:`~dobc_cli.sweep.worker` the chunk worker and its array results;
    :mod:`~dobc_cli.sweep.executors` the local pool and the Dask client;
    :mod:`~dobc_cli.sweep.journal` journal and series store;
    :mod:`~dobc_cli.sweep.lock` the directory lock;
    :mod:`~dobc_cli.sweep.stats` statistics over seeds;
    :mod:`~dobc_cli.sweep.tables` ``sweep.h5`` and ``summary.csv``;
    :mod:`~dobc_cli.sweep.driver` the run: resume, executor loop, retries; it reports
    through ``progress(done, total)`` and ``note(message)`` callbacks.
    The names below are re-exported here, so ``from dobc_cli.sweep import X`` keeps working.
    The progress bar, report tables and exit codes of ``dobc sweep`` are the command line's
    (:mod:`dobc_cli.cli.sweep_report`); nothing here imports :mod:`dobc_cli.cli`.

May import: everything below the orchestration (foundations, scenario, numerics, the core,
results and plots) and ``runner``; never the command line.

Expansion
    The scenario's ``sweep`` section names parameters by dotted path (``plant.mass``). ``mode:
    grid`` takes their cartesian product (the first parameter varies slowest, C order), ``mode:
    zip`` pairs the k-th values. Every grid point is repeated for each seed of
    ``sweep.seed_list(base=disturbance.seed)``; the seed is written to ``disturbance.seed`` (the
    Dryden gusts derive their seed from it unless ``wind.seed`` is set). Point ``p`` is grid point
    ``p // n_seeds`` with seed number ``p % n_seeds``. A point's scenario is the resolved base
    scenario (``model_dump(mode="json")``, ``sweep: null``, ``plant.model`` from ``sweep.plant``
    when given) with the values set at their paths, validated by ``Scenario.model_validate``.
    Every point is flown by each controller of the scenario's ``controllers``, in order, on the
    same scenario and realisation (the first is the primary one: the report's first table and
    the figures without a controller suffix).
    Validation (:func:`~dobc_cli.sweep.plan.expand`) runs before anything runs or is written and
    scales with the distinct values, not the points: each distinct value of each parameter is
    validated once in the base scenario; parameters joined by a cross-field check of the schema
    (the fields each check reads, read from its code by
    :mod:`dobc_cli.scenario.couplings`) or by the design are validated on every
    combination of their values, and each distinct design is computed once. A bad path or value
    is a :class:`~dobc_cli.errors.ConfigError` naming the swept values, the YAML path, the value
    and the reason (the seeds only change ``disturbance.seed``, an integer >= 0 already checked
    by ``Sweep``). Nothing is held per point (the plan is the value lists). The base is a
    full dump, so ``trajectory.type`` cannot be swept (the other type's keys are unknown to it);
    ``disturbance.seed`` is swept by ``sweep.seeds``.

Execution
    At most one sweep per directory (``sweep.lock`` below). One code path over
    :class:`concurrent.futures.Executor`: a local ``ProcessPoolExecutor``
    (``fork`` when the parent has no other thread, so the workers inherit the imported modules and
    the designs the parent computed; ``spawn`` otherwise) or a Dask cluster's
    ``Client.get_executor()`` (dask is imported only then; the connection is bounded in time,
    :func:`~dobc_cli.sweep.executors.dask_executor`). A task is a chunk of point indices
    plus the plan (base config and value lists, a few kB); the worker rebuilds each point's
    scenario (revalidating only the swept sections, :func:`point_scenario`), so designs are
    cached per worker process by value in
    :func:`dobc_cli.design.compute_design` (frozen pydantic sections hash by value, so a
    scenario rebuilt from JSON or sent through pickle hits the same cache entry). Automatic chunk
    size: ``n_pending / (16 workers)`` clamped to [1, 500] (at most ~8 MB of time series per chunk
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
        as the JSON extensions ``NaN``/``Infinity`` that Python reads back exactly). With C > 1
        controllers ``"s"`` is the point's status over them (failed if one failed, else
        diverged if one diverged), ``"c"`` each controller's, and ``"t"``, ``"r"``, ``"m"`` are
        lists of C in controller order; a failed point is flown again by every controller.
        Written per chunk with ``flush`` + ``fsync``. A SIGKILL (or power loss after the fsync)
        keeps every chunk written before it; a torn last line does not parse and is dropped
        (and truncated away) on the next run.
    ``series.bin`` (``--save-series``)
        Append-only binary records, one per point, written and fsync'd before the point's journal
        line: header ``<4sqqdI`` (magic ``DSR1``, flight ``p C + c``: point ``p`` flown by
        controller ``c`` of C, N, Ts [s], CRC-32 of the payload), then
        float64 ``r (N+1, 4)``, ``y (N+1, 4)``, ``x (N+1, 12)``, ``u (N, 4)``, ``v (N, 4)``,
        ``v_hat (N, 4)``. Everything from the first record that fails its checks on is dropped.
    ``sweep.h5``, ``summary.csv``
        Built from the journal (streamed in blocks, sorted by point index) atomically
        (temporary file + rename): at the end, on Ctrl-C, and every 30 s or more while running
        (without time series). ``complete`` is true only in a final build with every point
        recorded. A reader therefore always sees a whole file; the journal is what a killed
        sweep resumes from.
    ``heatmap_<metric>.png`` (2-D grids, more dimensions averaged) or ``line_<metric>.png``
        (1-D and zipped sweeps), for each of ``sweep.metrics``: the primary controller's; each
        further controller's as ``heatmap_<metric>_<controller>.png`` (``line_...``).

``sweep.lock``
        The exclusive lock of a running sweep (``flock``; the file holds its pid). A second
        sweep on the directory is refused at once (exit 2) and writes nothing.

``sweep.h5`` layout::

    /            attrs: config_yaml (resolved scenario incl. sweep), dobc_version, created_utc,
                 config_hash, name, mode, parameters (JSON), seeds (up to 4,096 of them; an
                 HDF5 attribute must fit 64 kB), grid_shape, n_points, n_grid, complete, n_ok,
                 n_diverged, n_failed, n_missing (points: a point's worst controller),
                 status_codes (JSON), controllers (JSON list, in flight order)
    /seeds                 the seeds of the repetitions (always)
    /grid/<path>           the values of each parameter (float, or JSON text if not numeric)
    /points/<column>       one row per finished point, sorted by point: point, grid, seed,
                           <parameter path> (value), and with one controller its status (0
                           ok, 1 diverged, 2 failed), diverged_at [s], reason, <metric> (every
                           metric_names() entry)
    /stats/{mean,std,p95,min,max}/<metric>   (n_grid,) over the ok seeds of each grid point
    /stats/{n_ok,n_diverged,n_failed}        (n_grid,); reshape to grid_shape (C order)
    /series/{r,y,x,u,v,v_hat}                (rows, N+1 or N, k) aligned with /points (NaN where
                           not saved), n_steps, Ts; only with --save-series
    /controllers/<c>/{points,stats,series}   with several controllers, each one's status,
                           diverged_at, reason and metrics (rows aligned with /points), its
                           statistics and series, laid out as /points, /stats, /series above
                           (which then hold only the shared columns);
                           :func:`dobc_cli.results.sweep_file.controller_groups` reads both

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

from typing import TYPE_CHECKING

from .. import _lazy_exports

#: Where each re-exported name lives: imported on first use (PEP 562), so a module that needs
#: one part (``montecarlo`` the local pool of :mod:`~dobc_cli.sweep.executors`) does not load
#: the driver, the plan, the journal and the tables (70 ms at a ``dobc run --seeds`` start).
_WHERE = {
    **dict.fromkeys(("MAX_AUTO_CHUNK", "REBUILD_INTERVAL", "NoteFn", "ProgressFn",
                     "SweepOutcome", "auto_chunk_size", "default_out_dir", "estimate_seconds",
                     "format_duration", "run_sweep"), ".driver"),
    **dict.fromkeys(("MAX_WORKERS_PER_CORE", "set_blas_threads", "worker_init"), ".executors"),
    **dict.fromkeys(("CSV_NAME", "H5_NAME", "JOURNAL_NAME", "SERIES_NAME", "Journal",
                     "SeriesStore"), ".journal"),
    **dict.fromkeys(("JOURNAL_FORMAT", "SweepPlan", "config_hash", "coupled_groups", "expand",
                     "point_scenario"), ".plan"),
    **dict.fromkeys(("STATS", "seed_stats"), ".stats"),
    "build_outputs": ".tables",
    **dict.fromkeys(("CRASH_ENV", "DIVERGED", "FAILED", "OK", "SERIES", "STATUS_NAMES",
                     "ChunkResult", "pack_series", "run_chunk"), ".worker"),
}


__getattr__, __dir__ = _lazy_exports(__name__, _WHERE, globals())


if TYPE_CHECKING:  # the names for type checkers and readers
    from .driver import (
        MAX_AUTO_CHUNK,
        REBUILD_INTERVAL,
        NoteFn,
        ProgressFn,
        SweepOutcome,
        auto_chunk_size,
        default_out_dir,
        estimate_seconds,
        format_duration,
        run_sweep,
    )
    from .executors import MAX_WORKERS_PER_CORE, set_blas_threads, worker_init
    from .journal import CSV_NAME, H5_NAME, JOURNAL_NAME, SERIES_NAME, Journal, SeriesStore
    from .plan import (
        JOURNAL_FORMAT,
        SweepPlan,
        config_hash,
        coupled_groups,
        expand,
        point_scenario,
    )
    from .stats import STATS, seed_stats
    from .tables import build_outputs
    from .worker import (
        CRASH_ENV,
        DIVERGED,
        FAILED,
        OK,
        SERIES,
        STATUS_NAMES,
        ChunkResult,
        pack_series,
        run_chunk,
    )


__all__ = [
    "auto_chunk_size", "build_outputs", "ChunkResult", "config_hash", "coupled_groups",
    "CRASH_ENV", "CSV_NAME", "default_out_dir", "DIVERGED", "estimate_seconds",
    "expand", "FAILED", "format_duration", "H5_NAME", "Journal", "JOURNAL_FORMAT",
    "JOURNAL_NAME", "MAX_AUTO_CHUNK", "MAX_WORKERS_PER_CORE", "OK", "pack_series",
    "NoteFn", "point_scenario", "ProgressFn", "REBUILD_INTERVAL", "run_chunk", "run_sweep",
    "seed_stats", "SERIES", "SERIES_NAME", "SeriesStore", "set_blas_threads", "STATS",
    "STATUS_NAMES", "SweepOutcome", "SweepPlan", "worker_init",
]
