"""Figures of a sweep (matplotlib, Agg backend, PNG written atomically).

:func:`heatmap` maps a metric over two parameters (cells centred on the swept values, so unevenly
spaced values are drawn to scale), :func:`line_plot` over one. Both take plain arrays and a path
and compute nothing but what they draw; :func:`plot_sweep` reads the statistics
from ``sweep.h5`` and calls them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..metrics import metric_label
from .factory import colormap, new_figure, save_figure

if TYPE_CHECKING:
    from ..scenario import Scenario
    from ..sweep.plan import SweepPlan

#: Cells annotated with their value up to this many cells.
ANNOTATE_MAX_CELLS = 200
#: Font size [pt] of the cell labels (never smaller: above ANNOTATE_MAX_CELLS none is drawn).
LABEL_FONTSIZE = 8


def _to_scale(values: Sequence[Any]) -> bool:
    """Numeric, increasing and about evenly spaced (largest step <= 2 x smallest)."""
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return False
    c = np.asarray(values, dtype=float)
    d = np.diff(c)
    return bool(np.all(d > 0) and (d.size == 0 or d.max() <= 2.0 * d.min()))


def _axis(values: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, list[str] | None]:
    """Cell centres, cell edges and tick labels of one axis.

    Evenly spaced numeric values are drawn to scale; others (uneven, decades, text) as equal
    cells labelled with their values.
    """
    if _to_scale(values):
        c = np.asarray(values, dtype=float)
        if c.size == 1:
            half = 0.5 * abs(c[0]) if c[0] != 0 else 0.5
            return c, np.array([c[0] - half, c[0] + half]), None
        mid = 0.5 * (c[1:] + c[:-1])
        edges = np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])
        return c, edges, None
    c = np.arange(len(values), dtype=float)
    return c, np.arange(len(values) + 1) - 0.5, [str(v) for v in values]


def _position(value: float | None, values: Sequence[Any], centres: np.ndarray,
              labels: list[str] | None) -> float | None:
    """Where ``value`` sits on an axis: itself (to scale) or the index of an equal value."""
    if value is None:
        return None
    if labels is None:
        return float(value)
    hits = [k for k, v in enumerate(values) if isinstance(v, (int, float)) and v == value]
    return float(centres[hits[0]]) if hits else None


def _axis_label(label: str) -> str:
    """A parameter path with its unit; a trailing note (``"p (zipped with q)"``) is kept."""
    from ..results.units import parameter_label

    path, sep, rest = label.partition(" (")
    return parameter_label(path) + (sep + rest if sep else "")


def heatmap(path: Path, *, x_label: str, x_values: Sequence[Any], y_label: str,
            y_values: Sequence[Any], z: np.ndarray, diverged: np.ndarray, missing: np.ndarray,
            metric: str, title: str, nominal: tuple[float | None, float | None] = (None, None)
            ) -> Path:
    """Heatmap of a metric over two swept parameters.

    Parameters
    ----------
    path : Path
        PNG file.
    x_label, y_label : str
        Parameter paths.
    x_values, y_values : sequence
        Swept values (numeric values are placed to scale, others as categories).
    z : (nx, ny) ndarray
        Value per grid point (first index: x); NaN is drawn grey.
    diverged : (nx, ny) bool ndarray
        Grid points where at least one seed diverged: hatched with a red x.
    missing : (nx, ny) bool ndarray
        Grid points without any ok flight (grey).
    metric : str
        Metric name (colour-bar label, with its unit from :data:`dobc_cli.metrics.METRIC_UNITS`).
    title : str
    nominal : (float or None, float or None)
        The base scenario's values (unswept; for plant parameters: the design model), circled
        in white when both are known and on the axes.

    Returns
    -------
    Path
    """
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.patches import Rectangle

    xc, xe, xt = _axis(x_values)
    yc, ye, yt = _axis(y_values)
    zz = np.where(missing | ~np.isfinite(z), np.nan, z).T  # rows: y
    finite = zz[np.isfinite(zz)]
    if finite.size and finite.min() > 0 and finite.max() / finite.min() > 20:
        norm: Any = LogNorm(vmin=finite.min(), vmax=finite.max())
    elif finite.size:
        norm = Normalize(vmin=finite.min(), vmax=finite.max())
    else:
        norm = Normalize(0, 1)
    cmap = colormap("viridis").with_extremes(bad="#bbbbbb")
    nx, ny = len(xc), len(yc)
    # Cells wide enough for an 8 pt label ("1.2e-05") when labelled; none above the count.
    labelled = nx * ny <= ANNOTATE_MAX_CELLS
    cell = 0.62 if labelled else 0.42
    fig = new_figure((min(18, max(6.0, cell * nx + 2.5)), min(13, max(3.8, 0.42 * ny + 2.0))))
    ax = fig.subplots()
    mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(zz), cmap=cmap, norm=norm,
                         shading="flat")
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label(metric_label(metric))
    for i in range(nx):
        for j in range(ny):
            if diverged[i, j]:
                ax.add_patch(Rectangle((xe[i], ye[j]), xe[i + 1] - xe[i], ye[j + 1] - ye[j],
                                       fill=False, hatch="xx", edgecolor="red", lw=0.0))
    if labelled:
        for i in range(nx):
            for j in range(ny):
                v = zz[j, i]
                if np.isfinite(v):
                    rgba = cmap(norm(v))
                    dark = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] < 0.5
                    ax.text(xc[i], yc[j], f"{v:.2g}", ha="center", va="center",
                            fontsize=LABEL_FONTSIZE,
                            color="white" if dark else "black")
    note = "red x: a seed diverged; grey: no ok flight"
    star = (_position(nominal[0], x_values, xc, xt), _position(nominal[1], y_values, yc, yt))
    if star[0] is not None and star[1] is not None:
        ax.plot([star[0]], [star[1]], marker="o", ms=18, mfc="none", mec="white", mew=1.6,
                ls="none")
        note += "; white circle: base scenario"
    ax.set_xlabel(_axis_label(x_label))
    ax.set_ylabel(_axis_label(y_label))
    if xt is not None:
        ax.set_xticks(xc, xt, rotation=45, ha="right")
    if yt is not None:
        ax.set_yticks(yc, yt)
    ax.set_title(f"{title}\n{note}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    return Path(path)


def line_plot(path: Path, *, x_label: str, x_values: Sequence[Any], mean: np.ndarray,
              lo: np.ndarray, hi: np.ndarray, diverged: np.ndarray, metric: str, title: str
              ) -> Path:
    """A metric over one swept parameter: mean over seeds and the min-max band.

    Parameters
    ----------
    path : Path
        PNG file.
    x_label : str
    x_values : sequence
        Swept values (numeric to scale, others as categories).
    mean, lo, hi : (n,) ndarray
        Mean, minimum and maximum over the ok seeds.
    diverged : (n,) bool ndarray
        Points where at least one seed diverged (red x on the axis).
    metric, title : str

    Returns
    -------
    Path
    """
    xc, _, xt = _axis(x_values)
    fig = new_figure((7, 4))
    ax = fig.subplots()
    ax.fill_between(xc, lo, hi, color="#1f4fd8", alpha=0.2, lw=0, label="min-max over seeds")
    ax.plot(xc, mean, color="#1f4fd8", marker="o", ms=3, lw=1.2, label="mean")
    finite = mean[np.isfinite(mean) & (mean > 0)]
    if finite.size and finite.max() / finite.min() > 20:
        ax.set_yscale("log")
    if np.any(diverged):
        ax.plot(xc[diverged], np.full(int(np.sum(diverged)), 0.0), "x", color="red", ms=8,
                transform=ax.get_xaxis_transform(), clip_on=False, label="diverged")
    if xt is not None:
        ax.set_xticks(xc, xt, rotation=45, ha="right")
    ax.set_xlabel(_axis_label(x_label))
    ax.set_ylabel(metric_label(metric))
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    # Outside the data, right of the axes.
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    save_figure(fig, path)
    return Path(path)


def _nominal(plan: SweepPlan, path: str) -> float | None:
    """The base scenario's value at ``path`` (the unperturbed point), if numeric."""
    base = json.loads(plan.base_json)
    from ..scenario import lookup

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

    from ..results.sweep_file import controller_groups

    metrics = scenario.sweep.metrics if scenario.sweep is not None else ()
    shape = plan.grid_shape
    out: list[Path] = []
    with h5py.File(h5_path, "r") as f:
        groups = controller_groups(f)
        for k, (controller, _, st) in enumerate(groups):
            # The primary controller's figures keep their names; each other controller's
            # carry its name (heatmap_<metric>_<controller>.png).
            suffix = f"_{controller}" if k else ""
            who = f" ({controller})" if len(groups) > 1 else ""
            out += _plot_controller(st, out_dir, suffix, who, metrics, shape, plan, scenario)
    return out


def _plot_controller(st: Any, out_dir: Path, suffix: str, who: str, metrics: Sequence[str],
                     shape: tuple[int, ...], plan: SweepPlan, scenario: Scenario) -> list[Path]:
    """The figures of one controller's statistics group ``st``."""
    out: list[Path] = []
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
            path = out_dir / f"heatmap_{m}{suffix}.png"
            heatmap(
                path, x_label=plan.paths[0], x_values=plan.values[0],
                y_label=plan.paths[1], y_values=plan.values[1], z=z, diverged=div,
                missing=none_ok, metric=m,
                title=f"{scenario.name}{who}: {m}, mean over {plan.n_seeds} seed(s)"
                + (f" and {others}" if others else ""),
                nominal=(_nominal(plan, plan.paths[0]), _nominal(plan, plan.paths[1])))
        else:
            path = out_dir / f"line_{m}{suffix}.png"
            lo, hi = st["min"][m][()], st["max"][m][()]
            label = plan.paths[0] + (f" (zipped with {', '.join(plan.paths[1:])})"
                                     if len(plan.paths) > 1 else "")
            line_plot(
                path, x_label=label, x_values=plan.values[0], mean=mean.ravel(), lo=lo,
                hi=hi, diverged=n_div.ravel() > 0, metric=m,
                title=f"{scenario.name}{who}: {m} over {plan.n_seeds} seed(s)")
        out.append(path)
    return out
