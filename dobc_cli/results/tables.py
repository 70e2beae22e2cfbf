"""The side-by-side controller tables of ``dobc run`` and ``dobc show``, and their summary line.

A diverged flight is not a score: its column reads "diverged at t = ... s (reason)" instead of
the metrics of the flight up to the divergence; with seeds, cells are statistics over the
realisations that did not diverge and the divergence rate comes with its Wilson 95 % interval.
The best controller is named only among those with the lowest divergence rate.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from rich.markup import escape

from ..conventions import CONTROLLER_LABELS
from ..errors import one_line
from ..metrics import PRIMARY_METRIC, best_controller, metric_unit
from ..scenario import DIVERGENCE_RATE, metric_names


def _text(name: str) -> str:
    """A name read from a file, shown as text: never rich markup, never two lines."""
    return escape(one_line(str(name)))


def _unit(name: str) -> str:
    """The unit of a metric; '?' for a name dobc does not compute (from a foreign file)."""
    try:
        return metric_unit(name)
    except KeyError:
        return "?"


#: A metric cell of a controller it does not apply to (NaN in an ok flight: ``rmse_vhat_*`` of a
#: controller without a disturbance estimate).
NOT_APPLICABLE = "n/a"
#: A metric cell of a diverged flight (not a score).
NOT_SCORED = "-"


def metric_cell(v: float, scored: bool = True, fmt: str = ".6g") -> str:
    """One metric value as a table cell: "-" when the flight is not scored (it diverged),
    "n/a" for NaN (the metric does not apply), else ``v`` in ``fmt``."""
    if not scored:
        return NOT_SCORED
    return NOT_APPLICABLE if math.isnan(v) else format(v, fmt)


def diverged_text(t: float, reason: str) -> str:
    """``diverged at t = 6.100 s (reason)``."""
    return f"diverged at t = {t:.3f} s ({reason})" if reason else f"diverged at t = {t:.3f} s"


def percent_decimals(*fractions: float) -> int:
    """Decimals of the percentages of :func:`percents`: the largest shows >= 2 significant
    digits, every non-zero one >= 1 (so a non-zero fraction never prints 0 %), and one below 1
    never prints 100 %; at most 6."""
    pct = [100.0 * f for f in fractions if math.isfinite(f) and f > 0]
    if not pct:
        return 0
    d = max(0, 2 - math.ceil(math.log10(max(pct))),
            *(-math.floor(math.log10(p)) for p in pct))
    while d < 6 and any(f < 1 and round(100.0 * f, d) >= 100.0 for f in fractions
                        if math.isfinite(f)):
        d += 1
    return min(d, 6)


def percents(*fractions: float) -> list[str]:
    """Fractions [-] as percentages with shared decimals (:func:`percent_decimals`); exactly 0
    and 1 print as ``0 %`` and ``100 %``."""
    d = percent_decimals(*fractions)

    def one(f: float) -> str:
        if not math.isfinite(f):
            return "n/a"
        if f == 0.0 or f == 1.0:
            return f"{100 * f:.0f} %"
        return f"{100 * f:.{d}f} %"

    return [one(f) for f in fractions]


def rate_text(stats: Mapping[str, float]) -> str:
    """``2/5000 = 0.04 % [0.01 %, 0.15 %]``: diverged realisations k/N, the rate and its Wilson
    95 % interval, with enough digits that a non-zero count never prints 0 % (``0/1000 = 0 %
    [0 %, 0.38 %]``: no divergence seen, but up to 0.38 % is not excluded)."""
    n = int(stats["n_seeds"])
    k = round(stats[DIVERGENCE_RATE] * n)
    rate, lo, hi = percents(stats[DIVERGENCE_RATE], stats[DIVERGENCE_RATE + "_low"],
                            stats[DIVERGENCE_RATE + "_high"])
    return f"{k}/{n} = {rate} [{lo}, {hi}]"


def _ordered(present: set[str]) -> list[str]:
    # Documented order first (HDF5 attributes come back sorted), then anything else.
    keys = [k for k in metric_names() if k in present]
    return keys + sorted(present - set(keys))


def metrics_table(metrics: Mapping[str, Mapping[str, float]],
                  status: Mapping[str, tuple[str, float, str]]):
    """One flight per controller: a rich Table of every metric; ``status[c]`` is
    ``(status, diverged_at [s], reason)``."""
    from rich.table import Table

    ctrls = list(metrics)
    table = Table(title="metrics", show_lines=False)
    table.add_column("metric")
    table.add_column("unit")
    for c in ctrls:
        table.add_column(_text(CONTROLLER_LABELS.get(c, c)), justify="right")
    ok = {c: status[c][0] == "ok" for c in ctrls}
    present = set().union(*(m.keys() for m in metrics.values())) if metrics else set()
    for k in _ordered(present):
        table.add_row(_text(k), _unit(k),
                      *[metric_cell(metrics[c].get(k, math.nan), ok[c]) for c in ctrls])
    table.add_row("status", "",
                  *["ok" if ok[c] else _text(diverged_text(*status[c][1:])) for c in ctrls])
    return table


def statistics_table(stats: Mapping[str, Mapping[str, float]],
                     series_seeds: Mapping[str, int] | None = None):
    """Many realisations per controller: p50 / p95 of every metric over the realisations that
    did not diverge, and the divergence rate with its interval."""
    from rich.table import Table

    ctrls = list(stats)
    n = int(next(iter(stats.values()))["n_seeds"]) if stats else 0
    table = Table(title=f"metrics over {n} seeds: p50 / p95 of the flights that did not diverge")
    table.add_column("metric")
    table.add_column("unit")
    for c in ctrls:
        table.add_column(_text(CONTROLLER_LABELS.get(c, c)), justify="right")
    table.add_row("diverged [95% CI]", "-", *[rate_text(stats[c]) for c in ctrls])
    names = {k.partition("_")[2] for s in stats.values() for k in s if k.startswith("p50_")}
    for k in _ordered(names):
        cells = []
        for c in ctrls:
            cells.append(stat_cell(stats[c], k))
        table.add_row(_text(k), _unit(k), *cells)
    if series_seeds:
        table.add_row("series (representative)", "",
                      *[f"seed {series_seeds[c]}" for c in ctrls])
    return table


def stat_cell(stats: Mapping[str, float], metric: str) -> str:
    """``p50 / p95`` of ``metric`` over the realisations that did not diverge; "-" when every
    realisation diverged, "n/a" when the metric does not apply."""
    p50, p95 = stats.get(f"p50_{metric}", math.nan), stats.get(f"p95_{metric}", math.nan)
    if math.isnan(p50):
        return NOT_SCORED if stats.get(DIVERGENCE_RATE, 0.0) >= 1.0 else NOT_APPLICABLE
    return f"{p50:.4g} / {p95:.4g}"


def summary_line(metrics: Mapping[str, Mapping[str, float]] | None = None,
                 status: Mapping[str, tuple[str, float, str]] | None = None,
                 stats: Mapping[str, Mapping[str, float]] | None = None) -> str:
    """Which controller tracks best by :data:`PRIMARY_METRIC`, among the lowest divergence rate
    (with ``stats``: by its median over the seeds) or among the flights that did not diverge."""
    m = PRIMARY_METRIC
    if stats is not None:
        best = best_controller(dict(stats), m, "p50")
        if best is None:
            return "best: none (every realisation of the least-diverging controllers diverged)"
        rate = stats[best][DIVERGENCE_RATE]
        peers = [c for c, s in stats.items() if s[DIVERGENCE_RATE] == rate]
        return (f"best by p50 {m} among the lowest divergence rate ({percents(rate)[0]}: "
                f"{', '.join(peers)}): {best} ({stats[best]['p50_' + m]:.4g} m)")
    ok = {c: v[m] for c, v in metrics.items() if status[c][0] == "ok" and not math.isnan(v[m])}
    if not ok:
        return "best: none (every controller diverged)"
    best = min(ok, key=ok.__getitem__)
    return f"best by {m} among the controllers that did not diverge: {best} ({ok[best]:.4g} m)"
