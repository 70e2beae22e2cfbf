"""Statistics over the seeds of each grid point."""

from __future__ import annotations

import numpy as np

from .worker import DIVERGED, FAILED, OK, STATUS_NAMES

STATS = ("mean", "std", "p95", "min", "max")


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


def seed_stats(points: np.ndarray, status: np.ndarray, metrics: np.ndarray, g0: int, g1: int,
               n_seeds: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Statistics over the ok seeds of the grid points ``g0 <= g < g1``.

    Parameters
    ----------
    points : (n,) int ndarray
        Point indices (point ``p`` is grid point ``p // n_seeds``, seed ``p % n_seeds``), all
        in ``[g0 n_seeds, g1 n_seeds)``.
    status : (n,) int8 ndarray
        Status codes of the points.
    metrics : (n, M) ndarray
        Metrics of the points.
    g0, g1 : int
        The grid points covered.
    n_seeds : int
        Seeds per grid point.

    Returns
    -------
    stats : dict of str to (g1 - g0, M) ndarray
        ``mean``, ``std``, ``p95``, ``min``, ``max`` (NaN where no seed is ok).
    counts : dict of str to (g1 - g0,) ndarray
        ``n_ok``, ``n_diverged``, ``n_failed``.
    """
    import warnings

    ng, nm = g1 - g0, metrics.shape[1]
    gi = points // n_seeds - g0
    ki = points % n_seeds
    arr = np.full((ng, n_seeds, nm), np.nan)
    ok = status == OK
    arr[gi[ok], ki[ok]] = metrics[ok]
    with warnings.catch_warnings(), np.errstate(invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN grid points: NaN statistics
        stats = {"mean": np.nanmean(arr, axis=1), "std": np.nanstd(arr, axis=1),
                 "p95": _nanpercentile_seeds(arr, 95.0), "min": np.nanmin(arr, axis=1),
                 "max": np.nanmax(arr, axis=1)}
    counts = {f"n_{STATUS_NAMES[c]}": np.bincount(gi[status == c], minlength=ng)
              for c in (OK, DIVERGED, FAILED)}
    return stats, counts
