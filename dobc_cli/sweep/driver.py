"""Running a sweep: resume bookkeeping, the executor loop, retries of lost chunks."""

from __future__ import annotations

import math
import os
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, ResultError
from ..scenario import Scenario, metric_names
from .executors import (
    MAX_WORKERS_PER_CORE,
    dask_executor,
    local_pool,
    set_blas_threads,
    shutdown,
    start_method,
)
from .journal import (
    CSV_NAME,
    H5_NAME,
    JOURNAL_NAME,
    SERIES_NAME,
    Journal,
    SeriesStore,
)
from .lock import LOCK_NAME, SweepLock
from .plan import SweepPlan, expand, point_scenario
from .tables import build_outputs
from .worker import DIVERGED, FAILED, OK, STATUS_NAMES, ChunkResult, run_chunk, series_payload_len

MAX_AUTO_CHUNK = 500


SERIES_CHUNK_BYTES = 8_000_000


REBUILD_INTERVAL = 30.0  # [s] shortest time between periodic rebuilds of sweep.h5


#: ``progress(done, total)``: points recorded so far (resumed ones included) of the sweep's
#: ``total``; called before the first chunk, after every chunk and about every 0.25 s while
#: chunks run (a front end redraws its bar and rate). The convention of
#: :func:`dobc_cli.montecarlo.run_seeds`.
ProgressFn = Callable[[int, int], None]


#: ``note(message)``: one line for the user (a resumed sweep, a capped ``--workers``).
NoteFn = Callable[[str], None]


def _stderr_note(message: str) -> None:
    import sys

    print(message, file=sys.stderr)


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
        Per-grid-point summary of :attr:`metric` for the primary controller (the first):
        (description, n_ok, n_diverged, n_failed, mean, std, min, max).
    controller_rows : dict of str to list of tuple
        The same for every controller flown, in the scenario's order.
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
    controller_rows: dict[str, list[tuple]] = field(default_factory=dict)
    grid_rows_note: str = ""
    metric: str = ""

    @property
    def points_per_second(self) -> float:
        """Points computed by this run per second of compute wall time [1/s]."""
        return self.n_computed / self.compute_seconds if self.compute_seconds > 0 else math.nan


def warm_up(plan: SweepPlan, points: Sequence[int]) -> None:
    """Load (or compile) the kernels once in the parent, before the pool forks: a chunk of
    LANE_MIN pending ``points`` (so the lane body the workers fly is loaded), results dropped."""
    from ..core.loop import LANE_MIN
    try:
        run_chunk(plan, [int(p) for p in points[:LANE_MIN]], False, crash_hook=False)
    except Exception:  # the workers will record the points' errors
        pass


def auto_chunk_size(n_pending: int, workers: int, *, n_steps: int = 0, series: bool = False
                    ) -> int:
    """``n_pending / (16 workers)`` clamped to [1, 500], from 32 on a multiple of 8 (a
    batch's lane loops run 8 flights an iteration: 50 flights cost 0.343 ms a flight, 56 0.309);
    with series at most ~8 MB per chunk. Sixteen chunks per worker keep the tail short; a chunk
    costs the parent a journal write and an fsync."""
    c = min(MAX_AUTO_CHUNK, max(1, math.ceil(n_pending / (16 * max(1, workers)))))
    c = min(MAX_AUTO_CHUNK, -(-c // 8) * 8) if 32 <= c < MAX_AUTO_CHUNK else c
    if series:
        c = min(c, max(1, SERIES_CHUNK_BYTES // (series_payload_len(max(1, n_steps)) + 64)))
    return c


def _size(path: Path) -> int:
    """Size of a file [bytes], -1 if absent."""
    try:
        return path.stat().st_size
    except OSError:
        return -1


def _fresh(out: Path) -> None:
    for name in (JOURNAL_NAME, SERIES_NAME, H5_NAME, CSV_NAME):
        (out / name).unlink(missing_ok=True)
    for png in [*out.glob("heatmap_*.png"), *out.glob("line_*.png")]:
        png.unlink()


def default_out_dir(scenario: Scenario) -> Path:
    """``output.directory`` if set, else ``results/<name>_sweep``."""
    d = scenario.output.directory
    return Path(d) if d is not None else Path("results") / f"{scenario.name}_sweep"


def run_sweep(scenario: Scenario, *, source: str = "<scenario>", out_dir: Path | None = None,
              workers: int | None = None, scheduler: str | None = None,
              save_series: bool = False, plots: bool = True, fresh: bool = False,
              progress: ProgressFn | None = None, note: NoteFn | None = None) -> SweepOutcome:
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
    progress : callable, optional
        ``progress(done, total)`` (:data:`ProgressFn`); default: none.
    note : callable, optional
        ``note(message)`` for the user's information (:data:`NoteFn`); default: a line on
        stderr.

    Returns
    -------
    SweepOutcome

    Raises
    ------
    ConfigError
        Invalid sweep (nothing written), or ``out_dir`` holds a different sweep and not
        ``fresh``.
    """
    from ..argcheck import need_bool, need_path
    from ..scenario.door import need_scenario

    need_scenario("run_sweep", scenario)
    if out_dir is not None:
        need_path("run_sweep", "out_dir", out_dir)
    for arg, v in (("save_series", save_series), ("plots", plots), ("fresh", fresh)):
        need_bool("run_sweep", arg, v)
    if workers is not None and (type(workers) is not int or workers < 1):
        raise ConfigError(f"run_sweep: workers must be a positive int, got {workers!r}")
    t_start = time.perf_counter()
    note = note if note is not None else _stderr_note
    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario)
    lock = SweepLock(out)
    # A sweep already running here is refused at once, before the plan is expanded (the lock
    # file is only opened, nothing is written); a new directory is locked once created.
    lock.acquire(create=False)
    before = set(os.listdir(out)) if out.is_dir() else None
    refused = False
    try:
        plan, n_steps_max = expand(scenario, source)
        blas = set_blas_threads(1)  # before the pool forks; restored at the end
        try:
            return _run(scenario, plan, n_steps_max, t_start, out=out, lock=lock,
                        workers=workers, scheduler=scheduler, save_series=save_series,
                        plots=plots, fresh=fresh, progress=progress, note=note)
        except OSError as e:  # a full disk, an I/O error: one line; the journal is whole
            raise ResultError(f"sweep in {out}: {e.strerror or e}"
                              + (f" ({e.filename})" if e.filename else "")
                              + "; every point recorded before it is kept in the journal: "
                              "fix the cause and re-run the same command to resume") from None
        except ConfigError:
            refused = True
            raise
        finally:
            for setter, n in blas:
                setter(n)
    finally:
        lock.release(remove=refused and lock.created)
        if refused:
            _undo_refused(out, before)


def _undo_refused(out: Path, before: set[str] | None) -> None:
    """A refused sweep leaves the directory as it found it: a journal it created holding no
    point (only its header) goes, and so does the directory if it made it and it is empty."""
    j = out / JOURNAL_NAME
    if before is not None and JOURNAL_NAME in before:
        return
    try:
        with open(j, "rb") as f:
            lines = sum(1 for _ in f)
        if lines <= 1:
            j.unlink()
    except OSError:
        pass
    if before is None:
        try:
            out.rmdir()
        except OSError:
            pass


def _run(scenario: Scenario, plan: SweepPlan, n_steps_max: int, t_start: float, *,
         out: Path, lock: SweepLock, workers: int | None, scheduler: str | None,
         save_series: bool, plots: bool, fresh: bool, progress: ProgressFn | None,
         note: NoteFn) -> SweepOutcome:
    from ..outpaths import target_problem
    from ..runner import check_output_dir

    check_output_dir(out)
    # Every file the sweep writes, checked before any point is computed: a directory or a
    # special file where sweep.h5 goes is refused now, not after the compute.
    for name in (JOURNAL_NAME, SERIES_NAME, H5_NAME, CSV_NAME, LOCK_NAME):
        problem = target_problem(out / name)
        if problem:
            raise ConfigError(f"{out / name}: {problem}; nothing was run (remove it, or give "
                              "--out another directory)")
    journal = Journal(out / JOURNAL_NAME, plan)
    existing = False if fresh else journal.inspect()
    size_seen = _size(journal.path)
    pending = np.flatnonzero(~np.isin(journal.state, (OK, DIVERGED)))
    outcome = SweepOutcome(out_dir=out, n_points=plan.n_points,
                           n_resumed=plan.n_points - pending.size)
    client = executor = make = None
    if scheduler:
        outcome.executor = f"dask {scheduler}"
        n_workers = 0
        if pending.size:  # connect before writing anything: a bad address is invalid input
            client, executor, n_workers = dask_executor(scheduler)
    else:
        outcome.executor = "local processes"
        cores = os.cpu_count() or 1
        n_workers = max(1, workers or cores)
        # More processes than cores only adds memory and start-up (the pool starts them all
        # at once: --workers 100000 would exhaust the machine); more than pending points
        # have nothing to do.
        cap = max(1, min(MAX_WORKERS_PER_CORE * cores, int(pending.size) or 1))
        if workers and n_workers > cap:
            note(f"--workers {n_workers}: using {cap} (at most {MAX_WORKERS_PER_CORE} per "
                 "core, one per pending point)")
        n_workers = min(n_workers, cap)
    series = SeriesStore(out / SERIES_NAME, plan.n_points * plan.n_controllers)
    try:
        # --- nothing has been written up to here ---
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"output directory {out}: cannot create "
                              f"({e.strerror or e})") from None
        lock.acquire(create=True)
        if not fresh and _size(journal.path) != size_seen:
            # Another sweep wrote here between the first look and the lock: read it again.
            journal = Journal(out / JOURNAL_NAME, plan)
            existing = journal.inspect()
            pending = np.flatnonzero(~np.isin(journal.state, (OK, DIVERGED)))
            outcome.n_resumed = plan.n_points - pending.size
        if fresh:
            _fresh(out)
        if existing:
            series.scan()
            note(f"resumed {outcome.n_resumed} of {plan.n_points} points from "
                 f"{journal.path}; {pending.size} to run")
        journal.open_for_append(existing)
        if save_series or series.path.exists():
            series.open_for_append()
        if not scheduler and pending.size:
            make = lambda: local_pool(n_workers)  # noqa: E731
            if start_method() == "fork":
                warm_up(plan, pending)
            executor = make()
        outcome.workers = n_workers
        cs = scenario.sweep.chunk_size or auto_chunk_size(
            pending.size, n_workers, n_steps=n_steps_max, series=save_series)
        outcome.chunk_size = cs
        if pending.size:
            _drive(executor, make, plan, pending, cs, n_workers, save_series, journal,
                   series if save_series else None, outcome, progress,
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


class _Loop:
    """The executor loop of one run (see the package docstring, Execution and Failures): keep
    up to two chunks per worker in flight, record finished ones in the journal, retry a lost
    chunk once and alone, rebuild a broken local pool, rebuild the tables now and then."""

    def __init__(self, executor: Executor | None, make: Callable[[], Executor] | None,
                 plan: SweepPlan, pending: np.ndarray, cs: int, n_workers: int,
                 save_series: bool, journal: Journal, series: SeriesStore | None,
                 outcome: SweepOutcome, rebuild: Callable[[], Any]) -> None:
        self.executor, self.make, self.plan = executor, make, plan
        self.pending, self.cs, self.save_series = pending, cs, save_series
        self.journal, self.series, self.outcome, self.rebuild = journal, series, outcome, rebuild
        self.max_inflight = 2 * n_workers
        self.inflight: dict[Future, _Chunk] = {}
        self.retry: deque[_Chunk] = deque()  # lost once: rerun alone
        self.requeue: deque[_Chunk] = deque()  # refused by a broken pool before they ran
        self.pos = 0
        self.last_build, self.interval = time.perf_counter(), REBUILD_INTERVAL
        self.progress: ProgressFn = lambda done, total: None
        self.done = outcome.n_resumed

    def record(self, res: ChunkResult) -> None:
        if self.series is not None:
            self.series.append(res)
        self.journal.append(res)
        self.outcome.n_computed += res.indices.size
        self.outcome.designs_computed += res.designs_computed
        self.done += res.indices.size
        self.progress(self.done, self.plan.n_points)

    def lost(self, ch: _Chunk, err: BaseException) -> None:
        ch.attempts += 1
        if ch.attempts < 2:
            self.retry.append(ch)
            self.outcome.retried_chunks += 1
            return
        why = "worker process died" if isinstance(err, BrokenExecutor) else "task failed"
        n, nc = len(ch.indices), self.plan.n_controllers
        self.record(ChunkResult(indices=np.asarray(ch.indices, dtype=np.int64),
                                status=np.full((n, nc), FAILED, dtype=np.int8),
                                diverged_at=np.full((n, nc), math.nan),
                                reasons=dict.fromkeys(
                                    ((j, c) for j in range(n) for c in range(nc)),
                                    f"{why} twice: {type(err).__name__}: {err}"),
                                metrics=np.full((n, nc, len(metric_names())), math.nan),
                                series=None, designs_computed=0, pid=0))

    def submit(self, ch: _Chunk) -> bool:
        """Submit a chunk; False if the pool is already broken (nothing charged to the chunk)."""
        try:
            fut = self.executor.submit(run_chunk, self.plan, ch.indices, self.save_series)
        except BrokenExecutor:
            return False
        self.inflight[fut] = ch
        return True

    def next_chunk(self) -> _Chunk | None:
        if self.requeue:
            return self.requeue.popleft()
        if self.pos >= self.pending.size:
            return None
        self.pos += self.cs
        return _Chunk(self.pending[self.pos - self.cs:self.pos].tolist())

    def fill(self) -> bool:
        """Submit what may run now; True if the pool turned out broken."""
        while True:
            if self.retry:  # retried chunks run alone (so a second loss is their own)
                if not self.inflight:
                    ch = self.retry.popleft()
                    if not self.submit(ch):
                        self.retry.appendleft(ch)
                        return True
                return False
            if len(self.inflight) >= self.max_inflight:
                return False
            ch = self.next_chunk()
            if ch is None:
                return False
            if not self.submit(ch):
                self.requeue.appendleft(ch)
                return True

    def collect(self) -> bool:
        """Record the chunks that finished within a short wait; True if the pool broke."""
        broken = False
        done, _ = wait(list(self.inflight), timeout=0.25, return_when=FIRST_COMPLETED)
        for fut in done:
            ch = self.inflight.pop(fut)
            try:
                res = fut.result()
            except BrokenExecutor as e:
                broken = True
                self.lost(ch, e)
            except Exception as e:  # a Dask worker loss, a pickling error, ...
                self.lost(ch, e)
            else:
                self.record(res)
        return broken

    def renew_pool(self) -> None:
        """Every chunk in flight is lost with a broken pool: collect them, start a new pool."""
        for fut in list(self.inflight):
            ch = self.inflight.pop(fut)
            try:
                self.record(fut.result())
            except Exception as e:
                self.lost(ch, e)
        shutdown(self.executor, wait=True)
        self.executor = self.make()

    def maybe_rebuild(self) -> None:
        if time.perf_counter() - self.last_build > self.interval:
            tb = time.perf_counter()
            self.rebuild()
            self.last_build = time.perf_counter()
            # A build slower than a tenth of the interval stretches it (big sweeps).
            self.interval = max(REBUILD_INTERVAL, 10 * (self.last_build - tb))

    def run(self, progress: ProgressFn | None) -> None:
        if progress is not None:
            self.progress = progress
        self.progress(self.done, self.plan.n_points)
        t0 = time.perf_counter()
        try:
            while True:
                broken = self.fill()
                if not self.inflight and not broken:
                    break
                if self.inflight:
                    broken = self.collect() or broken
                if broken and self.make is not None:
                    self.renew_pool()
                self.progress(self.done, self.plan.n_points)
                self.maybe_rebuild()
        except KeyboardInterrupt:
            self.outcome.interrupted = True
        finally:
            self.outcome.compute_seconds = time.perf_counter() - t0
            if self.executor is not None:
                shutdown(self.executor, wait=not self.outcome.interrupted)


def _drive(executor: Executor | None, make: Callable[[], Executor] | None, plan: SweepPlan,
           pending: np.ndarray, cs: int, n_workers: int, save_series: bool, journal: Journal,
           series: SeriesStore | None, outcome: SweepOutcome, progress: ProgressFn | None,
           rebuild: Callable[[], Any]) -> None:
    """Submit chunks, collect results into the journal, retry lost chunks (:class:`_Loop`)."""
    _Loop(executor, make, plan, pending, cs, n_workers, save_series, journal, series, outcome,
          rebuild).run(progress)


def _grid_summary(outcome: SweepOutcome, plan: SweepPlan, scenario: Scenario,
                  small: int = 30, extremes: int = 5) -> None:
    import h5py

    from ..results.sweep_file import controller_groups

    metric = scenario.sweep.metrics[0] if scenario.sweep and scenario.sweep.metrics \
        else "rmse_xyz"
    outcome.metric = metric
    with h5py.File(outcome.out_dir / H5_NAME, "r") as f:
        per = {}
        for name, _, st in controller_groups(f):
            per[name] = ({s: st[s][metric][()] for s in ("mean", "std", "min", "max")},
                         {c: st[f"n_{c}"][()] for c in STATUS_NAMES})
    n = plan.n_grid
    # The grid points shown are chosen by the primary controller's mean (the first).
    cols, _ = next(iter(per.values()))
    if n <= small:
        sel = list(range(n))
        outcome.grid_rows_note = "every grid point"
    else:
        mean = np.where(np.isfinite(cols["mean"]), cols["mean"], np.inf)
        order = np.argsort(mean, kind="stable")
        finite = order[np.isfinite(mean[order])]
        sel = list(dict.fromkeys([*finite[:extremes].tolist(), *finite[-extremes:].tolist()]))
        outcome.grid_rows_note = f"the {extremes} best and worst of {n} grid points"
    outcome.controller_rows = {
        name: [(plan.describe(g), int(cnt["ok"][g]), int(cnt["diverged"][g]),
                int(cnt["failed"][g]), *(float(cols[s][g]) for s in
                                         ("mean", "std", "min", "max"))) for g in sel]
        for name, (cols, cnt) in per.items()}
    outcome.grid_rows = next(iter(outcome.controller_rows.values()))


def estimate_seconds(plan: SweepPlan, workers: int | None = None) -> tuple[float, float, int]:
    """Estimated wall time of a sweep on local workers, from one flight of its first point.

    The first point is flown once untimed (the first call loads the compiled kernel), then
    timed three times (the least counts); its cost times the points and the controllers
    flown at each over the workers (a point's overhead beyond its flights is small).
    Different points may fly longer or shorter (their N, plant model), so this is an order of
    magnitude, not a promise.

    Returns
    -------
    seconds : float
        Estimated compute wall time [s].
    flight_s : float
        The measured flight [s].
    workers : int
        Local workers assumed (default: the cores).
    """
    from ..runner import simulate_scenario

    n_workers = max(1, workers or os.cpu_count() or 1)
    sc = point_scenario(plan, 0)
    one = sc.model_copy(update={"controllers": sc.controllers[:1]})
    simulate_scenario(one)
    flight = math.inf
    for _ in range(3):  # the least of a few: a shared machine inflates single calls
        t = time.perf_counter()
        simulate_scenario(one)
        flight = min(flight, time.perf_counter() - t)
    return plan.n_points * plan.n_controllers * flight / n_workers, flight, n_workers


def format_duration(seconds: float) -> str:
    """``42 s``, ``12 min``, ``3.5 h``, ``2.1 days``."""
    if seconds < 120:
        return f"{seconds:.0f} s" if seconds >= 1 else f"{seconds:.2g} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"
