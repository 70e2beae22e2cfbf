"""Monte Carlo over seeds: every controller flies the same N realisations of a scenario.

Realisation k is the scenario with ``disturbance.seed = s_k`` (``Scenario.seed_list``) and
``seeds`` unset, i.e. exactly the single run ``dobc run ... --set disturbance.seed=<s_k>``: the
seed drives the input disturbance and, unless ``wind.seed`` pins them, the gusts. The design does
not depend on the seed, so it is computed once.

A diverged realisation is not a score: its metrics are NaN in the per-seed table and every
statistic is over the realisations that did not diverge; the fraction that diverged is reported
with its Wilson 95 % interval. The full time series of ONE realisation is kept, the same seed
for every controller (so the overlaid flights share one wind): by default the realisation whose
:data:`PRIMARY_METRIC` is the median for the first controller over all realisations, diverged
ones ranked worst (``output.representative``: ``median | worst | seed N``,
:func:`representative_seed`). The |e_xyz| of up to :data:`DIVERGED_MAX_DRAWN` diverged
realisations per controller is kept too (up to its divergence), for the figures.

Small studies run in this process (a flight is ~1 ms of compiled code; a process pool costs more
to start than it saves); large ones run on a local process pool, with a progress bar.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .metrics import PRIMARY_METRIC, best_controller, metric_window
from .scenario import DIVERGENCE_RATE, STATISTICS, Scenario, metric_names

__all__ = ["PRIMARY_METRIC", "best_controller", "run_seeds", "wilson_interval"]

#: From this many simulated samples (flights x steps) on, a local process pool is used. On 2
#: cores the pool and the one process take the same time at about 270,000 samples (100 seeds
#: of configs/wind.yaml: 1.41-1.47 s either way); the pool is 0.06-0.14 s faster at 200 seeds
#: and 0.25-0.3 s at 370, 0.05-0.1 s slower at 60 (2026-12-18; it was 1e6 before the flights
#: flew in batches).
POOL_MIN_SAMPLES = 300_000
#: Above this many samples a progress bar is shown (on a terminal).
PROGRESS_MIN_SAMPLES = 500_000
#: The |e_xyz| band (:data:`BAND_PERCENTILES` per sample) is taken over at most this many
#: realisations, the first in seed order (memory: one series of N+1 samples each).
BAND_MAX_REALISATIONS = 1000
#: Percentiles [%] of the |e_xyz| band: its lower edge, middle and upper edge.
BAND_PERCENTILES = (5.0, 50.0, 95.0)
#: At most this many diverged realisations per controller keep their |e_xyz| (the first in seed
#: order; drawn faintly up to their divergence in ``error.png``).
DIVERGED_MAX_DRAWN = 20
#: Two-sided 95 % standard-normal quantile of the Wilson interval.
Z95 = 1.959963984540054


def realisation(scenario: Scenario, seed: int) -> Scenario:
    """Realisation ``seed`` of a scenario: ``disturbance.seed = seed`` and ``seeds`` unset, with
    the ``uncertainty`` draws of that seed applied (:meth:`Scenario.drawn`)."""
    return scenario.model_copy(update={
        "seeds": None, "disturbance": scenario.disturbance.model_copy(update={"seed": seed})}
    ).drawn()


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (95 % by default) [-]."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # Exact ends at k = 0 and k = n (the formula gives them up to rounding).
    low = 0.0 if k == 0 else max(0.0, centre - half)
    return low, (1.0 if k == n else min(1.0, centre + half))


@dataclass(frozen=True)
class SeedTable:
    """One controller over the realisations.

    Attributes
    ----------
    seeds : (N,) ndarray of int64
    status : tuple of str
        ``ok`` or ``diverged`` per realisation.
    diverged_at : (N,) ndarray
        Divergence time [s], NaN where the flight is ok.
    reasons : tuple of str
        Divergence reason ("" where ok).
    metrics : dict of str to (N,) ndarray
        Every metric, NaN where the flight diverged.
    series_seed : int
        Seed of the representative realisation whose series is kept (the same for every
        controller, :func:`representative_seed`).
    exyz_band : (N_steps+1, 3) ndarray or None
        Per sample, the :data:`BAND_PERCENTILES` (p5, p50, p95) of the position error norm
        |e_xyz| [m] over the realisations that did not diverge (among the first
        :data:`BAND_MAX_REALISATIONS`); NaN where none survived.
    band_realisations : int
        How many realisations the band is over (the survivors among the first
        :data:`BAND_MAX_REALISATIONS`).
    """

    seeds: np.ndarray
    status: tuple[str, ...]
    diverged_at: np.ndarray
    reasons: tuple[str, ...]
    metrics: dict[str, np.ndarray]
    series_seed: int
    exyz_band: np.ndarray | None = None
    band_realisations: int = 0
    #: ``(seeds (K,), |e_xyz| (K, N_steps+1) [m])`` of the first :data:`DIVERGED_MAX_DRAWN`
    #: diverged realisations (NaN after each one's divergence), or None.
    diverged_exyz: tuple | None = None
    #: How the representative realisation was chosen (``output.representative`` in words).
    series_rule: str = ""

    @property
    def n_diverged(self) -> int:
        """Realisations that diverged."""
        return sum(s != "ok" for s in self.status)

    def statistics(self) -> dict[str, float]:
        """``mean_/std_/p50_/p95_/max_<metric>`` over the realisations that did not diverge
        (NaN when none survived), ``divergence_rate`` with its Wilson 95 % interval
        (``divergence_rate_low``, ``divergence_rate_high``) and ``n_seeds``. (Computed once
        per table -- the writers, the checks and the CLI each ask -- and handed out as a new
        dict each time.)"""
        return dict(self._statistics)

    @cached_property
    def _statistics(self) -> dict[str, float]:
        return seed_statistics(self.metrics, self.n_diverged, len(self.status))


def seed_statistics(metrics: dict[str, np.ndarray], n_diverged: int, n: int) -> dict[str, float]:
    """Statistics of per-seed metric arrays (NaN = diverged): see :meth:`SeedTable.statistics`.

    ``std`` is the population standard deviation (ddof = 0, as in the sweep's tables);
    percentiles interpolate linearly (``numpy.percentile``'s default).
    """
    import warnings

    names = list(metrics)
    arr = np.column_stack([metrics[m] for m in names]) if names else np.zeros((n, 0))
    with warnings.catch_warnings(), np.errstate(invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # no survivor: NaN statistics
        p50, p95 = nanpercentiles(arr, (50.0, 95.0))
        stat = {"mean": np.nanmean(arr, axis=0), "std": np.nanstd(arr, axis=0),
                "p50": p50, "p95": p95, "max": np.nanmax(arr, axis=0)}
    out: dict[str, float] = {}
    for s in STATISTICS:
        for j, m in enumerate(names):
            out[f"{s}_{m}"] = float(stat[s][j])
    lo, hi = wilson_interval(n_diverged, n)
    out[DIVERGENCE_RATE] = n_diverged / n if n else math.nan
    out[f"{DIVERGENCE_RATE}_low"] = lo
    out[f"{DIVERGENCE_RATE}_high"] = hi
    out["n_seeds"] = float(n)
    return out


def nanpercentile(arr: np.ndarray, q: float) -> np.ndarray:
    """Percentile ``q`` [%] of each column over its non-NaN entries, linear interpolation.

    ``numpy.nanpercentile`` but with ``inf`` kept (between two equal values, inf included, the
    value itself; numpy gives NaN from ``inf - inf``) and NaN for an all-NaN column, silently.
    """
    return nanpercentiles(arr, (q,))[0]


def nanpercentiles(arr: np.ndarray, qs: Sequence[float]) -> list[np.ndarray]:
    """:func:`nanpercentile` for each of ``qs``, the columns sorted once."""
    srt = np.sort(arr, axis=0)  # NaN sort last
    k = np.sum(~np.isnan(arr), axis=0)
    last = np.maximum(k - 1, 0)
    out = []
    for q in qs:
        pos = last * (q / 100.0)
        lo = np.floor(pos).astype(np.int64)
        hi = np.minimum(lo + 1, last)
        vlo = np.take_along_axis(srt, lo[None], axis=0)[0]
        vhi = np.take_along_axis(srt, hi[None], axis=0)[0]
        with np.errstate(invalid="ignore"):
            val = np.where(vlo == vhi, vlo, vlo + (vhi - vlo) * (pos - lo))
        out.append(np.where(k > 0, val, np.nan))
    return out


@dataclass(frozen=True)
class MonteCarlo:
    """Every controller over the same realisations.

    ``runs`` and ``metrics`` hold, per controller, the kept realisation (its series and
    metrics; ``tables[c].series_seed`` says which); ``tables`` the per-seed outcome.
    """

    scenario: Scenario
    design: object
    seeds: tuple[int, ...]
    tables: dict[str, SeedTable]
    runs: dict
    metrics: dict

    @property
    def n_seeds(self) -> int:
        """Number of realisations."""
        return len(self.seeds)

    def statistics(self) -> dict[str, dict[str, float]]:
        """:meth:`SeedTable.statistics` per controller."""
        return {c: t.statistics() for c, t in self.tables.items()}


@dataclass(frozen=True)
class _Part:
    """One controller's flights over consecutive seeds (what a worker sends back).

    ``status`` per seed ("ok", "diverged", or a plug-in's "failed"), ``diverged_at (n,)`` [s]
    (NaN where ok), ``reasons`` ("" where ok), ``metrics (n, M)`` in
    :func:`~dobc_cli.scenario.metric_names` order (as flown: not yet NaN where diverged),
    ``exyz (k, N+1)`` the |e_xyz| [m] of the first ``k`` seeds (the band's, diverged ones
    included).
    """

    status: tuple[str, ...]
    diverged_at: np.ndarray
    reasons: tuple[str, ...]
    metrics: np.ndarray
    exyz: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """``(n,)`` bool: the seed flew to the end."""
        return np.array([s == "ok" for s in self.status], dtype=bool)


def error_norm(res) -> np.ndarray:
    """|e_xyz| = ||y_xyz - r_xyz|| per sample [m], (N_steps+1,)."""
    return np.sqrt(np.sum((res.y[:, :3] - res.r[:, :3]) ** 2, axis=1))


def _fly(scenario: Scenario, design: object, seeds: Sequence[int],
         n_series: int = 0) -> dict[str, _Part]:
    """Simulate every controller on each seed: metrics, and the |e_xyz| series of the first
    ``n_series`` seeds (for the band).

    One seed flies alone (:func:`dobc_cli.plugins.fly`: the built-ins by
    :func:`~dobc_cli.core.simulation.simulate`, metrics by :func:`~dobc_cli.metrics.metrics_of`);
    several fly in batches of the same loop body (:func:`~dobc_cli.core.batch.run_batches`,
    metrics by its compiled :func:`~dobc_cli.core.batch.batch_metrics`): the same flights and
    metrics, bit for bit. A seed's reference, disturbance, wind and noise are prepared once for
    every batched controller (:func:`~dobc_cli.core.simulation.prepare_controllers`). A
    plug-in controller flies one seed at a time (its harness).
    """
    from .metrics import metrics_of
    from .plugins import fly as simulate  # built-ins and plug-ins (docs/plugins.md)

    names = metric_names()
    n, k = len(seeds), min(max(0, n_series), len(seeds))
    n1 = scenario.design.n_steps + 1
    scs = [realisation(scenario, s) for s in seeds]
    batched = [c for c in scenario.controllers if c not in scenario.plugins] if n > 1 else []
    out: dict[str, _Part] = {}
    for c in scenario.controllers:
        if c in batched:
            continue
        rows = []
        exyz = np.empty((k, n1))
        for i, sc in enumerate(scs):
            res = simulate(sc, design, c)
            m = metrics_of(res, sc.metrics, sc.duration)
            rows.append((res.status, float(res.diverged_at), res.diverged_reason,
                         [m[key] for key in names]))
            if i < k:
                exyz[i] = error_norm(res)
        out[c] = _Part(status=tuple(r[0] for r in rows),
                       diverged_at=np.array([r[1] for r in rows]),
                       reasons=tuple(r[2] for r in rows),
                       metrics=np.array([r[3] for r in rows], dtype=float).reshape(n, -1),
                       exyz=exyz)
    if batched:
        out.update(_fly_batched(scs, design, batched, k))
    return {c: out[c] for c in scenario.controllers}


def _fly_batched(scs: Sequence[Scenario], design: object, controllers: Sequence[str],
                 k: int) -> dict[str, _Part]:
    """:func:`_fly` of the built-in controllers, in batches (each seed prepared once)."""
    from .core.batch import batch_metrics, run_batches
    from .core.simulation import prepare_controllers

    sc0 = scs[0]
    tail, band = metric_window(sc0.metrics, sc0.duration)
    n, n1 = len(scs), sc0.design.n_steps + 1
    inputs = [prepare_controllers(sc, design, controllers) for sc in scs]
    out = {}
    for j, c in enumerate(controllers):
        ok = np.zeros(n, dtype=bool)
        dat = np.full(n, math.nan)
        reasons = [""] * n
        mets = np.empty((n, len(metric_names())))
        exyz = np.empty((k, n1))
        # Lean: the metrics and |e_xyz| read no x_hat, y_meas or wrench (core.batch).
        for idx, res in run_batches([inp[j] for inp in inputs], lean=True):
            pos = np.asarray(idx)
            ok[pos] = res.status == 0
            dat[pos] = res.diverged_at
            for b, i in enumerate(idx):
                reasons[i] = res.reasons[b]
            e = np.empty((pos.size, n1))  # |e_xyz| per sample: error_norm's bits
            mets[pos] = batch_metrics(res, tail, band, c, exyz=e)
            keep = pos < k
            if keep.any():
                exyz[pos[keep]] = e[keep]
        out[c] = _Part(status=tuple("ok" if o else "diverged" for o in ok.tolist()),
                       diverged_at=dat, reasons=tuple(reasons), metrics=mets, exyz=exyz)
    return out


def _joined(parts: Sequence[dict[str, _Part]], controllers: Sequence[str]
            ) -> dict[str, _Part]:
    """The parts of consecutive seed ranges, in order, as one per controller."""
    if len(parts) == 1:
        return dict(parts[0])
    return {c: _Part(status=tuple(st for p in parts for st in p[c].status),
                     diverged_at=np.concatenate([p[c].diverged_at for p in parts]),
                     reasons=tuple(r for p in parts for r in p[c].reasons),
                     metrics=np.vstack([p[c].metrics for p in parts]),
                     exyz=np.vstack([p[c].exyz for p in parts]))
            for c in controllers}


def exyz_band(series: Sequence[np.ndarray], n_samples: int) -> np.ndarray:
    """Per sample, the :data:`BAND_PERCENTILES` of |e_xyz| over ``series`` (each (n_samples,),
    of a realisation that did not diverge) [m], (n_samples, 3); NaN when there is none."""
    if not len(series):
        return np.full((n_samples, len(BAND_PERCENTILES)), np.nan)
    arr = series if isinstance(series, np.ndarray) else np.vstack(series)
    return np.column_stack(nanpercentiles(arr, BAND_PERCENTILES))


#: The (scenario, design) a pool worker flies, set once per worker (:func:`_pool_setup`): a
#: task carries only its seed range.
_JOB: list = []


def _pool_setup(scenario: Scenario, design: object) -> None:
    from .core.blas import limit_blas_once

    limit_blas_once()
    # The seeds once per worker (a task slices them: the list is n long, a task 64).
    _JOB[:] = [scenario, design, scenario.seed_list()]


def _pool_fly(args: tuple[int, int, int]) -> dict[str, _Part]:
    lo, hi, n_series = args
    scenario, design, seeds = _JOB
    return _fly(scenario, design, seeds[lo:hi], n_series)


def ranked(primary: np.ndarray, diverged_at: np.ndarray) -> np.ndarray:
    """Indices of the realisations from best to worst: the survivors by ``primary`` (smaller
    is better; NaN last among them), then the diverged ones, the earliest divergence worst;
    ties keep seed order."""
    div = ~np.isnan(diverged_at)
    key2 = np.where(div, -np.nan_to_num(diverged_at, nan=0.0),
                    np.where(np.isnan(primary), np.inf, primary))
    return np.lexsort((np.arange(primary.size), key2, div.astype(np.int8)))


def representative_seed(rule: str, seeds: np.ndarray, primary: np.ndarray,
                        diverged_at: np.ndarray, first: str = "") -> tuple[int, str]:
    """The seed whose series every controller keeps, and the rule in words.

    ``rule`` is ``output.representative``: ``median`` -- the lower median of the first
    controller's realisations over ALL of them ranked by :func:`ranked` (diverged worst), so a
    run that diverged in most realisations shows a diverged flight; ``worst`` -- the last of
    that ranking; ``seed N`` -- that realisation.

    Raises
    ------
    ConfigError
        ``seed N`` is not one of the run's seeds.
    """
    from .errors import ConfigError

    n = int(seeds.size)
    of = f" of {first}" if first else ""
    if rule.startswith("seed "):
        s = int(rule.split()[1])
        if s not in set(seeds.tolist()):
            raise ConfigError(f"output.representative: seed {s} is not one of the run's "
                              f"{n} seeds (got {rule!r}; allowed: median, worst, or seed N "
                              f"with N in {int(seeds.min())}..{int(seeds.max())})")
        return s, f"seed {s} (output.representative)"
    order = ranked(primary, diverged_at)
    if rule == "worst":
        return int(seeds[order[-1]]), f"worst {PRIMARY_METRIC}{of} over {n} seeds"
    return int(seeds[order[(n - 1) // 2]]), f"median {PRIMARY_METRIC}{of} over {n} seeds"


def _diverged_exyz(scenario: Scenario, design: object, c: str, seeds: np.ndarray,
                   part: _Part) -> tuple | None:
    """|e_xyz| of the first :data:`DIVERGED_MAX_DRAWN` diverged realisations of ``c``: kept
    from the flights where the band's series were (the first :data:`BAND_MAX_REALISATIONS`),
    the others flown again (deterministic); None when none diverged."""
    from .plugins import fly as simulate  # built-ins and plug-ins (docs/plugins.md)

    idx = np.flatnonzero(~part.ok)[:DIVERGED_MAX_DRAWN]
    if not idx.size or len(seeds) < 2:
        return None
    k = part.exyz.shape[0]
    series = [part.exyz[i] if i < k else
              error_norm(simulate(realisation(scenario, int(seeds[i])), design, c))
              for i in idx]
    return seeds[idx].copy(), np.vstack(series)


def _plan(scenario: Scenario, workers: int | None) -> tuple[bool, int]:
    """How :func:`run_seeds` flies: ``(on a pool of workers, seeds per call otherwise)``."""
    import os

    n = len(scenario.seed_list())
    samples = n * len(scenario.controllers) * scenario.design.n_steps
    workers = workers if workers is not None else (os.cpu_count() or 1)
    pooled = n > 1 and workers > 1 and samples >= POOL_MIN_SAMPLES
    return pooled, max(1, math.ceil(n / 50))


def kernel_kinds(scenario: Scenario, workers: int | None = None) -> tuple[str, ...]:
    """The compiled kernels :func:`run_seeds` flies (:data:`dobc_cli.core.compiled.KERNELS`
    kinds), for the compile notice: one flight always; the batch metrics when seeds fly
    together; the lane body when four or more do (:data:`dobc_cli.core.loop.LANE_MIN`: the
    pool's first batch, or the calls of ``step`` seeds without a pool)."""
    from .core.loop import LANE_MIN

    n = len(scenario.seed_list())
    pooled, step = _plan(scenario, workers)
    together = min(n, LANE_MIN) if pooled else (step if n > 1 else 1)
    return ("flight",) + (("metrics",) if together > 1 else ()) + (
        ("batch",) if together >= LANE_MIN else ())


def run_seeds(scenario: Scenario, *, workers: int | None = None,
              progress: Callable[[int, int], None] | None = None,
              while_flying: Callable[[], object] | None = None) -> MonteCarlo:
    """Fly every controller of ``scenario`` over its seeds (``Scenario.seed_list``).

    Parameters
    ----------
    scenario : Scenario
        The validated scenario; ``seeds`` unset means one realisation.
    workers : int, optional
        Local worker processes for a large study (default: all cores); 1 runs in-process.
    progress : callable, optional
        ``progress(done, total)`` after each batch of realisations.
    while_flying : callable, optional
        Called once with no argument: while the pool's workers fly (a large study), else
        after flying; what the caller does next anyway (``run_scenario`` prepares writing)
        then costs a core the parent would leave idle.

    Returns
    -------
    MonteCarlo
    """
    from .core.blas import single_threaded_blas

    with single_threaded_blas():  # tiny matrices here: one thread each (core.blas)
        return _run_seeds(scenario, workers, progress, while_flying)


def _run_seeds(scenario: Scenario, workers: int | None,
               progress: Callable[[int, int], None] | None,
               while_flying: Callable[[], object] | None) -> MonteCarlo:
    from .design import design_for
    from .metrics import metrics_of
    from .plugins import fly as simulate  # built-ins and plug-ins (docs/plugins.md)

    seeds = scenario.seed_list()
    n = len(seeds)
    if n > 1 and scenario.output.representative.startswith("seed "):  # refused before flying
        representative_seed(scenario.output.representative, np.asarray(seeds, dtype=np.int64),
                            np.zeros(n), np.full(n, math.nan))
    design = design_for(scenario)
    pooled, step = _plan(scenario, workers)
    n_band = min(n, BAND_MAX_REALISATIONS)
    parts: list[dict[str, _Part]] = []
    if not pooled:
        for i in range(0, n, step):
            parts.append(_fly(scenario, design, seeds[i:i + step], n_band - i))
            if progress is not None:
                progress(min(n, i + step), n)
        if while_flying is not None:
            while_flying()
    else:
        import gc

        from .core.batch import MAX_BATCH
        from .core.loop import LANE_MIN
        from .sweep.executors import local_pool

        # The first seeds here load the compiled kernels before the pool forks (the workers
        # inherit them: a batch of LANE_MIN flies the lane body the workers' batches fly); then
        # full batches, sent as seed ranges (the job is the workers').
        head = min(n, max(2, LANE_MIN))
        parts.append(_fly(scenario, design, seeds[:head], n_band))
        if progress is not None:
            progress(head, n)
        tasks = [(i, min(n, i + MAX_BATCH), max(0, n_band - i))
                 for i in range(head, n, MAX_BATCH)]
        with local_pool(workers, _pool_setup, (scenario, design)) as ex:
            # The workers fork at the first task with the parent's objects frozen: their
            # collections then skip the inherited objects (instead of touching, and so
            # copying, the pages that hold them). A caller that froze objects itself (the
            # command line, after its start-up) keeps them frozen, with these.
            kept = gc.get_freeze_count()
            gc.freeze()
            try:
                flying = ex.map(_pool_fly, tasks)
            finally:
                if not kept:
                    gc.unfreeze()
            # While they fly: the caller's next work, and the one-at-a-time body the kept
            # series fly by below loaded now (a flight of the first seed each, discarded).
            if while_flying is not None:
                while_flying()
            sc0 = realisation(scenario, seeds[0])
            for c in scenario.controllers:
                if c not in scenario.plugins:
                    simulate(sc0, design, c)
            for (_, hi, _), part in zip(tasks, flying, strict=True):
                parts.append(part)
                if progress is not None:
                    progress(hi, n)
    flown = _joined(parts, scenario.controllers)
    names = metric_names()
    seed_arr = np.asarray(seeds, dtype=np.int64)
    tables, runs, metrics = {}, {}, {}
    stat = {}
    for c in scenario.controllers:
        p = flown[c]
        status, ok = p.status, p.ok
        vals = p.metrics.copy()
        vals[~ok] = np.nan
        dat = np.where(ok, math.nan, p.diverged_at)
        stat[c] = (status, dat, {k: vals[:, j].copy() for j, k in enumerate(names)})
    first = scenario.controllers[0]
    keep, rule = representative_seed(scenario.output.representative, seed_arr,
                                     stat[first][2][PRIMARY_METRIC], stat[first][1], first)
    sc = realisation(scenario, keep)
    for c in scenario.controllers:
        status, dat, m = stat[c]
        p = flown[c]
        kept = p.exyz[p.ok[:n_band]]
        tables[c] = SeedTable(seeds=seed_arr, status=status, diverged_at=dat,
                              reasons=p.reasons, metrics=m, series_seed=keep,
                              exyz_band=exyz_band(kept, scenario.design.n_steps + 1),
                              band_realisations=len(kept),
                              diverged_exyz=_diverged_exyz(scenario, design, c, seed_arr, p),
                              series_rule=rule)
        # The kept series is flown again (deterministic, ~1 ms) rather than held for every seed.
        runs[c] = simulate(sc, design, c)
        metrics[c] = metrics_of(runs[c], sc.metrics, sc.duration)
    return MonteCarlo(scenario=scenario, design=design, seeds=tuple(seeds), tables=tables,
                      runs=runs, metrics=metrics)
