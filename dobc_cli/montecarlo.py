"""Monte Carlo over seeds: every controller flies the same N realisations of a scenario.

Realisation k is the scenario with ``disturbance.seed = s_k`` (``Scenario.seed_list``) and
``seeds`` unset, i.e. exactly the single run ``dobc run ... --set disturbance.seed=<s_k>``: the
seed drives the input disturbance and, unless ``wind.seed`` pins them, the gusts. The design does
not depend on the seed, so it is computed once.

A diverged realisation is not a score: its metrics are NaN in the per-seed table and every
statistic is over the realisations that did not diverge; the fraction that diverged is reported
with its Wilson 95 % interval. The full time series of one realisation per controller is kept,
the median of :data:`PRIMARY_METRIC` (of the divergence time when every realisation diverged).

Small studies run in this process (a flight is ~1 ms of compiled code; a process pool costs more
to start than it saves); large ones run on a local process pool, with a progress bar.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .metrics import PRIMARY_METRIC, best_controller
from .scenario import DIVERGENCE_RATE, STATISTICS, Scenario, metric_names

__all__ = ["PRIMARY_METRIC", "best_controller", "run_seeds", "wilson_interval"]

#: The metric whose median realisation keeps its time series in ``/runs/<c>/``.
#: Above this many simulated samples (flights x steps) a local process pool is used.
POOL_MIN_SAMPLES = 1_000_000
#: Above this many samples a progress bar is shown (on a terminal).
PROGRESS_MIN_SAMPLES = 500_000
#: The |e_xyz| band (:data:`BAND_PERCENTILES` per sample) is taken over at most this many
#: realisations, the first in seed order (memory: one series of N+1 samples each).
BAND_MAX_REALISATIONS = 1000
#: Percentiles [%] of the |e_xyz| band: its lower edge, middle and upper edge.
BAND_PERCENTILES = (5.0, 50.0, 95.0)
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
        Seed of the realisation whose series is kept (the median of :data:`PRIMARY_METRIC`).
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

    @property
    def n_diverged(self) -> int:
        """Realisations that diverged."""
        return sum(s != "ok" for s in self.status)

    def statistics(self) -> dict[str, float]:
        """``mean_/std_/p50_/p95_/max_<metric>`` over the realisations that did not diverge
        (NaN when none survived), ``divergence_rate`` with its Wilson 95 % interval
        (``divergence_rate_low``, ``divergence_rate_high``) and ``n_seeds``."""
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
        stat = {"mean": np.nanmean(arr, axis=0), "std": np.nanstd(arr, axis=0),
                "p50": nanpercentile(arr, 50.0), "p95": nanpercentile(arr, 95.0),
                "max": np.nanmax(arr, axis=0)}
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
    srt = np.sort(arr, axis=0)  # NaN sort last
    k = np.sum(~np.isnan(arr), axis=0)
    pos = np.maximum(k - 1, 0) * (q / 100.0)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, np.maximum(k - 1, 0))
    vlo = np.take_along_axis(srt, lo[None], axis=0)[0]
    vhi = np.take_along_axis(srt, hi[None], axis=0)[0]
    with np.errstate(invalid="ignore"):
        out = np.where(vlo == vhi, vlo, vlo + (vhi - vlo) * (pos - lo))
    return np.where(k > 0, out, np.nan)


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


# One flight's outcome: status, diverged_at [s], reason, metric vector in metric_names() order,
# and its |e_xyz| series [m] (None beyond the band's first realisations).
_Flight = tuple[str, float, str, np.ndarray, "np.ndarray | None"]


def error_norm(res) -> np.ndarray:
    """|e_xyz| = ||y_xyz - r_xyz|| per sample [m], (N_steps+1,)."""
    return np.sqrt(np.sum((res.y[:, :3] - res.r[:, :3]) ** 2, axis=1))


def _fly(scenario: Scenario, design: object, seeds: Sequence[int],
         n_series: int = 0) -> list[dict[str, _Flight]]:
    """Simulate every controller on each seed: metrics, and the |e_xyz| series of the first
    ``n_series`` seeds (for the band)."""
    from .metrics import metrics_of
    from .plugins import fly as simulate  # built-ins and plug-ins (docs/plugins.md)

    names = metric_names()
    out = []
    for i, s in enumerate(seeds):
        sc = realisation(scenario, s)
        row = {}
        for c in sc.controllers:
            res = simulate(sc, design, c)
            m = metrics_of(res, sc.metrics, sc.duration)
            row[c] = (res.status, float(res.diverged_at), res.diverged_reason,
                      np.array([m[k] for k in names]), error_norm(res) if i < n_series else None)
        out.append(row)
    return out


def exyz_band(series: Sequence[np.ndarray], n_samples: int) -> np.ndarray:
    """Per sample, the :data:`BAND_PERCENTILES` of |e_xyz| over ``series`` (each (n_samples,),
    of a realisation that did not diverge) [m], (n_samples, 3); NaN when there is none."""
    if not series:
        return np.full((n_samples, len(BAND_PERCENTILES)), np.nan)
    arr = np.vstack(series)
    return np.column_stack([nanpercentile(arr, q) for q in BAND_PERCENTILES])


def _pool_fly(args: tuple) -> list[dict[str, _Flight]]:
    from .sweep.executors import limit_blas_once

    limit_blas_once()
    return _fly(*args)


def _median_seed(seeds: np.ndarray, primary: np.ndarray, diverged_at: np.ndarray) -> int:
    """Seed of the lower median of ``primary`` over the survivors (of the divergence time when
    none survived); a realisation, not an interpolation."""
    key = primary if (~np.isnan(primary)).any() else diverged_at
    idx = np.flatnonzero(~np.isnan(key))
    if idx.size == 0:
        return int(seeds[0])
    order = idx[np.argsort(key[idx], kind="stable")]
    return int(seeds[order[(order.size - 1) // 2]])


def run_seeds(scenario: Scenario, *, workers: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> MonteCarlo:
    """Fly every controller of ``scenario`` over its seeds (``Scenario.seed_list``).

    Parameters
    ----------
    scenario : Scenario
        The validated scenario; ``seeds`` unset means one realisation.
    workers : int, optional
        Local worker processes for a large study (default: all cores); 1 runs in-process.
    progress : callable, optional
        ``progress(done, total)`` after each batch of realisations.

    Returns
    -------
    MonteCarlo
    """
    import os

    from .design import design_for
    from .metrics import metrics_of
    from .plugins import fly as simulate  # built-ins and plug-ins (docs/plugins.md)

    design = design_for(scenario)
    seeds = scenario.seed_list()
    n = len(seeds)
    samples = n * len(scenario.controllers) * scenario.design.n_steps
    workers = workers if workers is not None else (os.cpu_count() or 1)
    rows: list[dict[str, _Flight]] = []
    n_band = min(n, BAND_MAX_REALISATIONS)
    if n == 1 or workers <= 1 or samples < POOL_MIN_SAMPLES:
        step = max(1, math.ceil(n / 50))
        for i in range(0, n, step):
            rows += _fly(scenario, design, seeds[i:i + step], max(0, n_band - i))
            if progress is not None:
                progress(len(rows), n)
    else:
        from .sweep.executors import local_pool

        _fly(scenario, design, seeds[:1])  # compile/load the kernel before the pool forks
        size = max(1, math.ceil(n / (8 * workers)))
        starts = range(0, n, size)
        with local_pool(workers) as ex:
            for part in ex.map(_pool_fly, [(scenario, design, seeds[i:i + size],
                                            max(0, n_band - i)) for i in starts]):
                rows += part
                if progress is not None:
                    progress(len(rows), n)
    names = metric_names()
    seed_arr = np.asarray(seeds, dtype=np.int64)
    tables, runs, metrics = {}, {}, {}
    for c in scenario.controllers:
        status = tuple(r[c][0] for r in rows)
        vals = np.vstack([r[c][3] for r in rows])
        vals[np.array([s != "ok" for s in status])] = np.nan
        dat = np.array([r[c][1] if r[c][0] != "ok" else math.nan for r in rows])
        m = {k: vals[:, j].copy() for j, k in enumerate(names)}
        keep = _median_seed(seed_arr, m[PRIMARY_METRIC], dat)
        kept = [r[c][4] for r in rows[:n_band] if r[c][0] == "ok"]
        tables[c] = SeedTable(seeds=seed_arr, status=status, diverged_at=dat,
                              reasons=tuple(r[c][2] for r in rows), metrics=m, series_seed=keep,
                              exyz_band=exyz_band(kept, scenario.design.n_steps + 1),
                              band_realisations=len(kept))
        # The kept series is flown again (deterministic, ~1 ms) rather than held for every seed.
        sc = realisation(scenario, keep)
        runs[c] = simulate(sc, design, c)
        metrics[c] = metrics_of(runs[c], sc.metrics, sc.duration)
    return MonteCarlo(scenario=scenario, design=design, seeds=tuple(seeds), tables=tables,
                      runs=runs, metrics=metrics)
