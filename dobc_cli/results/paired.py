"""Paired per-seed comparisons of the controllers of a multi-seed run.

Every controller flies the same realisations, so two controllers are compared seed by seed
(a paired design: the wind of seed s is the same for both), not by their marginal statistics.
For a pair (a, b) and a metric (default :data:`~dobc_cli.metrics.PRIMARY_METRIC`, smaller is
better), a diverged realisation scores +inf:

* a **wins** seed s when ``a_s < b_s`` (so a survivor beats a diverged flight), **loses** when
  ``a_s > b_s``, **ties** when equal (both diverged: inf = inf);
* the **win rate** is wins / (wins + losses) with its Wilson 95 % interval
  (:func:`wilson_ci`: ``scipy.stats.binomtest(...).proportion_ci(method="wilson")``, bit for
  bit);
* the **sign test** p-value is the two-sided exact binomial test of wins out of
  wins + losses against 1/2 (:func:`sign_test_p`: ``scipy.stats.binomtest(...).pvalue``, bit
  for bit); ties are dropped, as the sign test does;
* **p50 of the difference** ``a_s - b_s`` is over the seeds where both survived (the median of
  a paired difference, not the difference of the medians).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: Confidence level of the win rate's interval.
CONFIDENCE = 0.95
#: ``scipy.special.ndtri(0.5 + 0.5 * CONFIDENCE)``, the two-sided standard-normal quantile of
#: the interval (tests/test_paired.py checks the literal).
Z_CONFIDENCE = 1.959963984540054


@lru_cache(maxsize=1)
def _kernels() -> tuple | None:
    """scipy.special's Boost binomial kernels ``(_binom_pmf, _binom_cdf, _binom_sf)`` (private
    names), or None for a SciPy without them; imported on first use (~0.15 s beyond numpy)."""
    try:
        from scipy.special._ufuncs import _binom_cdf, _binom_pmf, _binom_sf
    except ImportError:
        return None
    return _binom_pmf, _binom_cdf, _binom_sf


def preload() -> None:
    """Import what the comparisons compute with now (``dobc run`` calls it while the seeds
    fly, so that writing the paired tables does not wait for scipy.special)."""
    _kernels()


def _binomial(n: int) -> tuple:
    """``(pmf, cdf, sf)`` of Binomial(n, 1/2) at one point, as ``scipy.stats.binom``'s
    (the same Boost kernels, the same support and clipping), without importing scipy.stats
    (~1.7 s: a third of a 1000-seed ``dobc run``)."""
    kernels = _kernels()
    if kernels is None:  # a SciPy without these private kernels: scipy.stats itself (slow)
        from scipy.stats import binom

        return (lambda x: float(binom.pmf(x, n, 0.5)), lambda x: float(binom.cdf(x, n, 0.5)),
                lambda x: float(binom.sf(x, n, 0.5)))
    _binom_pmf, _binom_cdf, _binom_sf = kernels

    def pmf(x: float) -> float:
        if not 0 <= x <= n or math.floor(x) != x:
            return 0.0
        return min(max(float(_binom_pmf(x, n, 0.5)), 0.0), 1.0)

    def cdf(x: float) -> float:
        if x >= n:
            return 1.0
        if x < 0:
            return 0.0
        return min(max(float(_binom_cdf(math.floor(x), n, 0.5)), 0.0), 1.0)

    def sf(x: float) -> float:
        if x < 0:
            return 1.0
        if x >= n:
            return 0.0
        return min(max(float(_binom_sf(math.floor(x), n, 0.5)), 0.0), 1.0)

    return pmf, cdf, sf


def _search(a, d: float, lo: float, hi: float) -> float:
    """scipy.stats' binary search for the two-sided test: ``i`` in ``[lo, hi]`` with
    ``a(i) <= d < a(i + 1)`` (``a`` ascending there)."""
    while lo < hi:
        mid = lo + (hi - lo) // 2
        midval = a(mid)
        if midval < d:
            lo = mid + 1
        elif midval > d:
            hi = mid - 1
        else:
            return mid
    return lo if a(lo) <= d else lo - 1


def sign_test_p(k: int, n: int) -> float:
    """Two-sided exact binomial test of ``k`` successes in ``n >= 1`` trials against 1/2:
    ``scipy.stats.binomtest(k, n, 0.5).pvalue``, the same computation (outcomes at most as
    likely as ``k``, with scipy's relative tolerance 1e-7), bit for bit."""
    pmf, cdf, sf = _binomial(n)
    d = pmf(k)
    rerr = 1 + 1e-7
    half = 0.5 * n
    if k == half:
        return 1.0
    if k < half:
        ix = _search(lambda x1: -pmf(x1), -d * rerr, float(math.ceil(half)), n)
        y = n - ix + int(d * rerr == pmf(ix))
        pval = cdf(k) + sf(n - y)
    else:
        ix = _search(pmf, d * rerr, 0, float(math.floor(half)))
        y = ix + 1
        pval = cdf(y - 1) + sf(k - 1)
    return min(1.0, pval)


def wilson_ci(k: int, n: int) -> tuple[float, float]:
    """Wilson score interval (:data:`CONFIDENCE`, two-sided) of ``k / n``, ``n >= 1``:
    ``scipy.stats.binomtest(k, n).proportion_ci(CONFIDENCE, "wilson")``, the same formula
    (Newcombe 1998; exact ends at k = 0 and k = n), bit for bit. (dobc's
    :func:`~dobc_cli.montecarlo.wilson_interval` is the same interval written differently:
    equal to ~1e-16, not bit for bit.)"""
    z = Z_CONFIDENCE
    p = k / n
    denom = 2 * (n + z**2)
    center = (2 * n * p + z**2) / denom
    q = 1 - p
    delta = z / denom * math.sqrt(4 * n * p * q + z**2)
    return (0.0 if k == 0 else center - delta), (1.0 if k == n else center + delta)


@dataclass(frozen=True)
class Paired:
    """One pair (a, b) of controllers over the seeds they both flew.

    Attributes
    ----------
    a, b : str
        Controllers; "win" means a did better (a smaller metric) than b.
    metric : str
    n : int
        Realisations.
    wins, losses, ties : int
        Seeds where a < b, a > b, a = b (diverged = +inf, so both diverged is a tie).
    both_ok : int
        Seeds where neither diverged.
    win_rate, win_low, win_high : float
        wins / (wins + losses) and its Wilson 95 % interval (NaN when every seed ties).
    p50_difference : float
        Median of a_s - b_s over the ``both_ok`` seeds (NaN when there is none) [metric unit].
    sign_test_p : float
        Two-sided exact sign test of wins vs losses (1.0 when every seed ties).
    """

    a: str
    b: str
    metric: str
    n: int
    wins: int
    losses: int
    ties: int
    both_ok: int
    win_rate: float
    win_low: float
    win_high: float
    p50_difference: float
    sign_test_p: float

    def as_dict(self) -> dict:
        """Plain values (NaN as None, for JSON)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self.__dict__.items()}


def scored(status, values) -> np.ndarray:
    """Per seed, the metric with +inf where the flight diverged (or the metric is NaN)."""
    v = np.asarray(values, dtype=float).copy()
    bad = np.array([str(s) != "ok" for s in status]) | np.isnan(v)
    v[bad] = np.inf
    return v


def paired(a: str, b: str, sa, va, sb, vb, metric: str) -> Paired:
    """The comparison of ``a`` (status ``sa``, values ``va`` per seed) with ``b``."""
    xa, xb = scored(sa, va), scored(sb, vb)
    if xa.shape != xb.shape:
        raise ValueError(f"{a} and {b} flew different numbers of seeds")
    wins = int(np.sum(xa < xb))
    losses = int(np.sum(xa > xb))
    ties = int(xa.size - wins - losses)
    ok = np.isfinite(xa) & np.isfinite(xb)
    diff = float(np.median(xa[ok] - xb[ok])) if ok.any() else math.nan
    decided = wins + losses
    if decided:
        lo, hi = wilson_ci(wins, decided)
        rate, p = wins / decided, sign_test_p(wins, decided)
    else:
        rate = lo = hi = math.nan
        p = 1.0
    return Paired(a=a, b=b, metric=metric, n=int(xa.size), wins=wins, losses=losses, ties=ties,
                  both_ok=int(ok.sum()), win_rate=rate, win_low=lo, win_high=hi,
                  p50_difference=diff, sign_test_p=p)


def paired_comparisons(tables: Mapping[str, tuple], metric: str | None = None) -> list[Paired]:
    """Every pair of controllers, in order (the first against each other, then the rest).

    ``tables[c]`` is ``(status (N,), metrics)`` with ``metrics[metric]`` an (N,) array over
    the same seeds for every controller (a :class:`~dobc_cli.montecarlo.SeedTable`'s
    ``status`` and ``metrics``, or a stored run's ``seeds`` table).
    """
    from ..metrics import PRIMARY_METRIC

    m = metric or PRIMARY_METRIC
    names = list(tables)
    return [paired(a, b, tables[a][0], tables[a][1][m], tables[b][0], tables[b][1][m], m)
            for i, a in enumerate(names) for b in names[i + 1:]]


def of_seed_tables(seed_tables: Mapping[str, object], metric: str | None = None) -> list[Paired]:
    """:func:`paired_comparisons` of a run's :class:`~dobc_cli.montecarlo.SeedTable` s."""
    return paired_comparisons({c: (t.status, t.metrics) for c, t in seed_tables.items()},
                              metric)


def of_stored(runs: Mapping[str, object], metric: str | None = None) -> list[Paired]:
    """:func:`paired_comparisons` of a stored result's runs (their ``seeds`` tables); empty
    when the result is not a multi-seed run."""
    tabs = {c: (r.seeds["status"], r.seeds) for c, r in runs.items()
            if "status" in r.seeds}
    if len(tabs) < 2 or len(tabs) != len(runs):
        return []
    return paired_comparisons(tabs, metric)


def paired_text(p: Paired) -> tuple[str, str, str, str]:
    """Table cells: ``wins/decided = rate [low, high]``, ties, p50 difference, sign test p."""
    from .tables import percents

    if p.wins + p.losses:
        rate, lo, hi = percents(p.win_rate, p.win_low, p.win_high)
        win = f"{p.wins}/{p.wins + p.losses} = {rate} [{lo}, {hi}]"
    else:
        win = "every seed tied"
    diff = "-" if math.isnan(p.p50_difference) else f"{p.p50_difference:+.4g}"
    return win, f"{p.ties}", f"{diff} ({p.both_ok} seeds)", f"{p.sign_test_p:.3g}"


PAIRED_COLUMNS = ("pair (a vs b)", "a wins [95% CI]", "ties (both diverged)",
                  "p50 of a - b", "sign test p")


def paired_table(rows: list[Paired]):
    """The paired comparisons as a rich Table."""
    from rich.table import Table

    from ..metrics import metric_unit
    from .tables import _text

    m = rows[0].metric if rows else ""
    table = Table(title=f"paired per seed, {m} (diverged = +inf; a wins a seed when its "
                  f"{m} is smaller)")
    for k, col in enumerate(PAIRED_COLUMNS):
        table.add_column(col + (f" [{metric_unit(m)}]" if k == 3 else ""),
                         justify="left" if k == 0 else "right")
    for p in rows:
        table.add_row(_text(f"{p.a} vs {p.b}"), *paired_text(p))
    return table


def paired_csv(rows: list[Paired]) -> str:
    """The paired comparisons as CSV (numbers unrounded; NaN as empty)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = list(Paired.__dataclass_fields__)
    w.writerow(keys)
    for p in rows:
        w.writerow(["" if isinstance(v, float) and math.isnan(v) else
                    (repr(v) if isinstance(v, float) else v) for v in p.__dict__.values()])
    return buf.getvalue()
