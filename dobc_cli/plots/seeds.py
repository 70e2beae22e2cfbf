"""Figures of a multi-seed run over ALL its realisations (diverged ones included).

``seeds.png``
    Per headline metric, the empirical CDF of each controller over every realisation, a
    diverged one counted at +inf: the curve stops at the fraction that did not diverge and the
    gap to 1 is labelled "k/N diverged"; the last panel is the histogram of the divergence
    times.
``paired.png``
    Per pair of controllers (:mod:`dobc_cli.results.paired`), seed by seed: a's metric against
    b's, a diverged flight on a strip beyond the axis ("diverged"); below the diagonal b did
    better. The panel's title carries the win rate, its Wilson interval and the sign test.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .colours import controller_colour, diverged_fraction, diverged_label
from .factory import new_figure, save_figure

#: The metrics drawn in ``seeds.png`` (one ECDF panel each).
SEED_METRICS = ("rmse_xyz", "tail_rmse_xyz", "max_xyz", "tail_max_xyz", "max_tilt",
                "rms_u_T", "rms_u_tau_phi")


def _log_worthy(vals: np.ndarray) -> bool:
    v = vals[np.isfinite(vals) & (vals > 0)]
    return v.size > 1 and v.max() / v.min() > 30


def seeds_figure(tables: Mapping[str, object], path: Path, title: str) -> Path:
    """``seeds.png``: ECDFs of :data:`SEED_METRICS` over all realisations and the histogram
    of the divergence times; ``tables[c]`` has ``status``, ``metrics``, ``diverged_at``."""
    from ..metrics import metric_unit

    names = [m for m in SEED_METRICS if m in next(iter(tables.values())).metrics]
    n_panels = len(names) + 1
    cols = 2
    rows = (n_panels + 1) // cols
    fig = new_figure((9, 2.3 * rows + 0.9))
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    fig.subplots_adjust(left=0.08, right=0.98, top=1 - 0.9 / (2.3 * rows + 0.9), bottom=0.06,
                        hspace=0.55, wspace=0.18)
    for ax, m in zip(axes, names, strict=False):
        allv = []
        for i, (c, t) in enumerate(tables.items()):
            v = np.asarray(t.metrics[m], dtype=float)
            ok = np.array([str(s) == "ok" for s in t.status]) & np.isfinite(v)
            n = v.size
            x = np.sort(v[ok])
            allv.append(x)
            col = controller_colour(c, i)
            if x.size:
                y = np.arange(1, x.size + 1) / n
                ax.step(np.r_[x[0], x], np.r_[0.0, y], where="post", color=col, lw=1.3,
                        label=diverged_label(c, t.status))
            else:
                ax.plot([], [], color=col, lw=1.3, label=diverged_label(c, t.status))
        data = np.concatenate(allv) if allv else np.zeros(0)
        if _log_worthy(data):
            ax.set_xscale("log")
        for i, (c, t) in enumerate(tables.items()):
            k, n = diverged_fraction(t.status)
            if k:  # the ECDF stops at 1 - k/N: the rest is at +inf
                ax.axhline(1 - k / n, color=controller_colour(c, i), ls=":", lw=1.0)
                ax.annotate(f"{k}/{n} diverged (+inf)", (1.0, 1 - k / n),
                            xycoords=("axes fraction", "data"), xytext=(-2, 2),
                            textcoords="offset points", ha="right", va="bottom", fontsize=7,
                            color=controller_colour(c, i))
        ax.set_ylim(0, 1.05)
        ax.set_xlabel(f"{m} [{metric_unit(m)}]", fontsize=8)
        ax.set_ylabel("fraction of seeds", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    ax = axes[len(names)]
    times = [np.asarray(t.diverged_at, dtype=float) for t in tables.values()]
    finite = np.concatenate([x[np.isfinite(x)] for x in times]) if times else np.zeros(0)
    if finite.size:
        bins = np.linspace(0.0, float(finite.max()) * 1.02 + 1e-9, 21)
        for i, (c, x) in enumerate(zip(tables, times, strict=True)):
            x = x[np.isfinite(x)]
            if x.size:
                ax.hist(x, bins=bins, color=controller_colour(c, i), alpha=0.55,
                        label=diverged_label(c, tables[c].status))
        ax.set_xlabel("divergence time [s]", fontsize=8)
        ax.set_ylabel("realisations", fontsize=8)
        from matplotlib.ticker import MaxNLocator

        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    else:
        ax.text(0.5, 0.5, "no realisation diverged", transform=ax.transAxes, ha="center",
                va="center", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    ax.set_title("when the diverged realisations diverged", fontsize=8)
    ax.tick_params(labelsize=7)
    for extra in axes[len(names) + 1:]:
        extra.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center",
               bbox_to_anchor=(0.5, axes[0].get_position().y1 + 0.02), ncol=len(labels),
               fontsize=8, frameon=False)
    n = len(next(iter(tables.values())).status)
    fig.suptitle(f"{title}: every realisation ({n} seeds), ECDF per metric, diverged at +inf",
                 y=0.995, va="top", fontsize=10)
    return save_figure(fig, path)


def paired_figure(tables: Mapping[str, object], path: Path, title: str) -> Path:
    """``paired.png``: per pair of controllers, a's primary metric against b's seed by seed."""
    from ..metrics import PRIMARY_METRIC, metric_unit
    from ..results.paired import of_seed_tables, paired_text, scored

    pairs = of_seed_tables(tables)
    n_p = max(1, len(pairs))
    fig = new_figure((4.2 * n_p, 4.6))
    axes = fig.subplots(1, n_p, squeeze=False)[0]
    fig.subplots_adjust(left=0.1 / n_p * 1.6, right=0.98, top=0.78, bottom=0.13, wspace=0.35)
    unit = metric_unit(PRIMARY_METRIC)
    for ax, p in zip(axes, pairs, strict=False):
        xa = scored(tables[p.a].status, tables[p.a].metrics[p.metric])
        xb = scored(tables[p.b].status, tables[p.b].metrics[p.metric])
        fin = np.concatenate([xa[np.isfinite(xa)], xb[np.isfinite(xb)]])
        lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (1e-3, 1.0)
        lo = max(lo, 1e-12)
        log = hi / lo > 30
        strip = hi * (3.0 if log else 1.15) if hi > 0 else 1.0  # where +inf is drawn
        edge = hi * (1.7 if log else 1.07) if hi > 0 else 0.5
        pa = np.where(np.isfinite(xa), xa, strip)
        pb = np.where(np.isfinite(xb), xb, strip)
        win = xa < xb
        lose = xa > xb
        tie = ~(win | lose)
        for mask, col, lab in ((win, controller_colour(p.a, 0), f"{p.a} better"),
                               (lose, controller_colour(p.b, 1), f"{p.b} better"),
                               (tie, "#777777", "tie (both diverged)")):
            if mask.any():
                ax.scatter(pb[mask], pa[mask], s=18, color=col, alpha=0.8, label=lab,
                           edgecolors="none")
        if log:
            ax.set_xscale("log")
            ax.set_yscale("log")
        low = lo / (1.5 if log else 1.0) if log else 0.0
        ax.plot([low, strip * 1.2], [low, strip * 1.2], color="k", lw=0.8, ls="--")
        for setter in (ax.axvline, ax.axhline):
            setter(edge, color="#999999", lw=0.8)
        top = strip * (1.25 if log else 1.05)
        ax.set_xlim(low, top)
        ax.set_ylim(low, top)
        # Beyond the grey line is "diverged", not a value: shaded, without ticks.
        ax.axvspan(edge, top, color="#eeeeee", zorder=0)
        ax.axhspan(edge, top, color="#eeeeee", zorder=0)
        ax.set_xticks([v for v in ax.get_xticks() if low <= v <= edge])
        ax.set_yticks([v for v in ax.get_yticks() if low <= v <= edge])
        ax.set_xlim(low, top)
        ax.set_ylim(low, top)
        ax.text(strip, low, "diverged", rotation=90, ha="center", va="bottom", fontsize=7,
                color="#555555")
        ax.text(low, strip, " diverged", ha="left", va="center", fontsize=7, color="#555555")
        ax.set_xlabel(f"{p.b}: {p.metric} [{unit}]", fontsize=8)
        ax.set_ylabel(f"{p.a}: {p.metric} [{unit}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        wins, ties, diff, pval = paired_text(p)
        ax.set_title(f"{p.a} vs {p.b}: {p.a} wins {wins}\nties {ties}; p50 of {p.a} - {p.b} "
                     f"{diff}; sign test p = {pval}", fontsize=7.5)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 0.93), frameon=False)
    if not pairs:
        axes[0].text(0.5, 0.5, "one controller: nothing to pair", ha="center", va="center",
                     transform=axes[0].transAxes)
    n = len(next(iter(tables.values())).status)
    fig.suptitle(f"{title}: paired per seed over {n} seeds: each point one seed, the same "
                 "wind for both controllers; below the diagonal the y-axis controller did "
                 "better", y=0.985, va="top", fontsize=9)
    return save_figure(fig, path)
