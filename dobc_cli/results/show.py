"""``dobc show``: the summary of any file dobc writes (result.h5, sweep.h5, robustness.h5,
tune.h5: :func:`dobc_cli.results.tune_file.show_tune`).

The kind is recognised from the layout, not the file name. Each reader returns a heading line
and rows for one table (headers carry units); the CLI prints them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ResultError

#: Rows of a sweep or robustness table printed at most (the file holds them all).
MAX_ROWS = 40


@dataclass(frozen=True)
class Shown:
    """What ``dobc show`` prints: a heading, one table, and notes after it."""

    kind: str
    heading: str
    columns: list[str]
    rows: list[list[str]]
    notes: list[str] = field(default_factory=list)


def file_kind(path: Path) -> str:
    """``"result"``, ``"sweep"``, ``"robustness"`` or ``"tune"``.

    Raises
    ------
    ResultError
        Missing, not HDF5, or none of dobc's layouts.
    """
    import h5py

    path = Path(path)
    try:
        regular = path.is_file()
    except (OSError, ValueError) as e:
        raise ResultError(f"{path}: cannot read ({getattr(e, 'strerror', None) or e})"
                          ) from None
    if not regular:
        raise ResultError(f"{path}: no such file")
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("kind") == "tune":  # dobc tune (results.tune_file.show_tune)
                return "tune"
            if isinstance(f.get("runs"), h5py.Group):
                return "result"
            if isinstance(f.get("points"), h5py.Group) and (
                    isinstance(f.get("stats"), h5py.Group)
                    or isinstance(f.get("controllers"), h5py.Group)):
                return "sweep"
            if isinstance(f.get("rho"), h5py.Dataset) and isinstance(f.get("axes"), h5py.Group):
                return "robustness"
    except OSError as e:
        raise ResultError(f"{path}: not a readable HDF5 file ({e})") from None
    raise ResultError(f"{path}: not a dobc result file (neither the result.h5, sweep.h5, "
                      "robustness.h5 nor tune.h5 layout)")


def _g(v: float) -> str:
    return f"{v:.4g}"


def _controller_stats(f, path: Path) -> list[tuple[str, object]]:
    """``(controller, its /stats group)`` of a sweep file: ``/stats`` with one controller,
    ``/controllers/<c>/stats`` in the order ``/controllers`` lists with several."""
    import h5py

    from .checked import attr_json, fail

    cg = f.get("controllers")
    if isinstance(cg, h5py.Group):
        order = attr_json(cg.attrs, "order", path, where="/controllers ")
        if not isinstance(order, list) or not order or not all(
                isinstance(c, str) and isinstance(cg.get(c), h5py.Group) for c in order):
            raise fail(path, "/controllers attribute order", "does not list its groups")
        out = [(c, cg[c].get("stats")) for c in order]
    else:
        names = attr_json(f.attrs, "controllers", path, default=["dobc"])
        name = names[0] if isinstance(names, list) and names and isinstance(names[0], str) \
            else "dobc"
        out = [(name, f.get("stats"))]
    for c, st in out:
        if not isinstance(st, h5py.Group) or not isinstance(st.get("mean"), h5py.Group):
            raise fail(path, f"stats of {c}", "missing (/stats/mean)")
    return out


def show_sweep(path: Path) -> Shown:
    """Per grid point: the parameters, seeds ok/diverged and the mean of the sweep's metrics;
    with several controllers, one row per grid point and controller.

    Raises
    ------
    ResultError
        Not readable, or not the sweep.h5 layout (the message names the item).
    """
    import h5py
    import yaml

    from ..metrics import metric_label
    from .checked import attr_json, attr_number, attr_text, dataset, fail
    from .layout import result_errors
    from .units import parameter_label

    path = Path(path)
    with result_errors(path), h5py.File(path, "r") as f:
        a = f.attrs
        params = attr_json(a, "parameters", path)
        if not isinstance(params, list) or not all(isinstance(p, str) for p in params):
            raise fail(path, "attribute parameters", "is not a JSON list of parameter paths")
        gs = a.get("grid_shape")
        gs = np.atleast_1d(np.asarray(gs)) if gs is not None else np.zeros(0)
        if gs.dtype.kind not in "iu" or gs.ndim != 1 or (gs < 0).any():
            raise fail(path, "attribute grid_shape", "is not a list of sizes")
        shape = tuple(int(s) for s in gs)
        mode = attr_text(a, "mode", path)
        try:
            cfg = yaml.safe_load(attr_text(a, "config_yaml", path, default="")) or {}
        except yaml.YAMLError:
            cfg = {}
        sw = (cfg.get("sweep") if isinstance(cfg, dict) else None) or {}
        metrics = sw.get("metrics") if isinstance(sw, dict) else None
        metrics = [m for m in (metrics if isinstance(metrics, list) else
                               ("rmse_xyz", "tail_max_xyz")) if isinstance(m, str)]
        grid_g = f.get("grid")
        if not isinstance(grid_g, h5py.Group):
            raise fail(path, "/grid", "missing")
        groups = _controller_stats(f, path)
        metrics = [m for m in metrics if m in groups[0][1]["mean"]]
        grid = [dataset(grid_g, p, path, text=None, ndim=(1,)) for p in params]
        per = []
        for c, st in groups:
            n_ok = dataset(st, "n_ok", path, ndim=(1,), finite=True)
            n_div = dataset(st, "n_diverged", path, ndim=(1,), finite=True)
            means = [dataset(st["mean"], m, path, ndim=(1,)) for m in metrics]
            per.append((c, n_ok, n_div, means))
        n_grid = int(per[0][1].size)
        if any(n_div.size != n_grid or n_ok.size != n_grid or
               any(m.size != n_grid for m in means) for _, n_ok, n_div, means in per):
            raise fail(path, "/stats", "tables of different lengths")
        if mode == "zip":
            if any(v.size < n_grid for v in grid):
                raise fail(path, "/grid", "fewer values than grid points")
        elif mode == "grid":
            if len(shape) != len(params) or int(np.prod(shape)) != n_grid or any(
                    v.size < k for v, k in zip(grid, shape, strict=True)):
                raise fail(path, "attribute grid_shape", f"{shape} does not match the "
                           f"{n_grid} grid points and /grid")
        else:
            raise fail(path, "attribute mode", f"is {mode[:20]!r}; grid or zip")
        counts = {k: attr_number(a, k, path, integer=True)
                  for k in ("n_points", "n_grid", "n_ok", "n_diverged", "n_failed",
                            "n_missing")}
        seeds = f.get("seeds")
        n_seeds = int(seeds.shape[0]) if isinstance(seeds, h5py.Dataset) and seeds.shape \
            else int(np.asarray(a.get("seeds", ())).size)
        complete = attr_number(a, "complete", path, integer=True, default=0) \
            if not isinstance(a.get("complete"), (bool, np.bool_)) else int(a["complete"])
        several = len(per) > 1
        heading = (f"{path}: sweep {attr_text(a, 'name', path, default='')!r} ({mode}), "
                   f"{counts['n_points']} points = {counts['n_grid']} grid points x "
                   f"{n_seeds} seed(s)"
                   + (f", each flown by {', '.join(c for c, *_ in per)}" if several else "")
                   + f"; ok {counts['n_ok']}, diverged {counts['n_diverged']}, failed "
                   f"{counts['n_failed']}, missing {counts['n_missing']}"
                   + (" (a point: its worst controller)" if several else "")
                   + f"; complete: {bool(complete)}")
    rows = []
    for g in range(min(n_grid, MAX_ROWS)):
        idx = [g] * len(params) if mode == "zip" else list(np.unravel_index(g, shape))
        vals = []
        for vs, i in zip(grid, idx, strict=True):
            v = vs[i]
            vals.append(_g(float(v)) if isinstance(v, (float, np.floating)) else
                        (v.decode() if isinstance(v, bytes) else str(v)))
        for c, n_ok, n_div, means in per:
            rows.append([str(g), *vals, *([c] if several else []), _count(n_ok[g]),
                         _count(n_div[g]), *(_g(float(m[g])) for m in means)])
    notes = [f"... {n_grid - MAX_ROWS} more grid points in {path}"] if n_grid > MAX_ROWS else []
    return Shown("sweep", heading, ["grid", *(parameter_label(p) for p in params),
                                    *(["controller"] if several else []), "n_ok",
                                    "n_diverged", *(f"mean {metric_label(m)}" for m in metrics)],
                 rows, notes)


def _count(v) -> str:
    return str(int(v)) if np.isfinite(v) else str(v)


def show_map(rmap, heading: str) -> Shown:
    """The spectral radius over a robustness grid (rows: first axis; columns: up to 7 values
    of the second), the table ``dobc robustness`` and ``dobc show`` print."""
    from .units import parameter_label

    rows_v = rmap.axes[0]
    if rmap.rho.ndim == 1:
        cols = [parameter_label(rmap.paths[0]), "rho [-]"]
        rows = [[_g(v), f"{r:.5f}"] for v, r in zip(rows_v, rmap.rho, strict=True)]
    else:
        second = rmap.axes[1]
        pick = np.unique(np.linspace(0, second.size - 1, min(second.size, 7)).round()
                         .astype(int))
        cols = [f"{parameter_label(rmap.paths[0])} \\ {parameter_label(rmap.paths[1])}",
                *(_g(second[j]) for j in pick)]
        rows = [[_g(v), *(f"{rmap.rho[i, j]:.4f}" for j in pick)]
                for i, v in enumerate(rows_v)]
    notes = [f"stable (rho < 1) at {rmap.stable_fraction:.1%} of {rmap.rho.size} points; "
             f"max rho {rmap.rho.max():.5f}"]
    if len(rows) > MAX_ROWS:
        notes.insert(0, f"... {len(rows) - MAX_ROWS} more rows")
        rows = rows[:MAX_ROWS]
    return Shown("robustness", heading, cols, rows, notes)


def show_robustness(path: Path) -> Shown:
    """:func:`show_map` of a ``robustness.h5``."""
    from .layout import read_map
    from .units import parameter_label

    rmap, _ = read_map(path)
    return show_map(rmap, f"{path}: spectral radius of the closed loop over "
                          f"{' x '.join(parameter_label(p) for p in rmap.paths)}")
