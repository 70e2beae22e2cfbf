"""``dobc show``: the summary of any file dobc writes (result.h5, sweep.h5, robustness.h5,
tune.h5: :func:`dobc_cli.results.tune_file.show_tune`).

The kind is recognised from the layout, not the file name. Each reader returns a heading line
and rows for one table (headers carry units); the CLI prints them.
"""

from __future__ import annotations

import json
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
    if not path.is_file():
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


def show_sweep(path: Path) -> Shown:
    """Per grid point: the parameters, seeds ok/diverged and the mean of the sweep's metrics;
    with several controllers, one row per grid point and controller."""
    import h5py
    import yaml

    from ..metrics import metric_label
    from .sweep_file import controller_groups
    from .units import parameter_label

    with h5py.File(path, "r") as f:
        a = f.attrs
        params = json.loads(str(a["parameters"]))
        shape = tuple(int(s) for s in a["grid_shape"])
        cfg = yaml.safe_load(str(a.get("config_yaml", ""))) or {}
        metrics = list((cfg.get("sweep") or {}).get("metrics") or ("rmse_xyz", "tail_max_xyz"))
        groups = controller_groups(f)
        metrics = [m for m in metrics if m in groups[0][2]["mean"]]
        grid = [f["grid"][p][()] for p in params]
        per = [(c, st["n_ok"][()], st["n_diverged"][()], [st["mean"][m][()] for m in metrics])
               for c, _, st in groups]
        n_seeds = int(f["seeds"].shape[0]) if "seeds" in f else len(a["seeds"])
        several = len(per) > 1
        heading = (f"{path}: sweep {str(a.get('name', ''))!r} ({a['mode']}), "
                   f"{int(a['n_points'])} points = {int(a['n_grid'])} grid points x "
                   f"{n_seeds} seed(s)"
                   + (f", each flown by {', '.join(c for c, *_ in per)}" if several else "")
                   + f"; ok {int(a['n_ok'])}, diverged "
                   f"{int(a['n_diverged'])}, failed {int(a['n_failed'])}, missing "
                   f"{int(a['n_missing'])}" + (" (a point: its worst controller)"
                                               if several else "")
                   + f"; complete: {bool(a['complete'])}")
        mode = str(a["mode"])
    n_grid = int(per[0][1].size)
    rows = []
    for g in range(min(n_grid, MAX_ROWS)):
        idx = [g] * len(params) if mode == "zip" else list(np.unravel_index(g, shape))
        vals = []
        for vs, i in zip(grid, idx, strict=True):
            v = vs[i]
            vals.append(_g(float(v)) if isinstance(v, (float, np.floating)) else
                        (v.decode() if isinstance(v, bytes) else str(v)))
        for c, n_ok, n_div, means in per:
            rows.append([str(g), *vals, *([c] if several else []), str(int(n_ok[g])),
                         str(int(n_div[g])), *(_g(float(m[g])) for m in means)])
    notes = [f"... {n_grid - MAX_ROWS} more grid points in {path}"] if n_grid > MAX_ROWS else []
    return Shown("sweep", heading, ["grid", *(parameter_label(p) for p in params),
                                    *(["controller"] if several else []), "n_ok",
                                    "n_diverged", *(f"mean {metric_label(m)}" for m in metrics)],
                 rows, notes)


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
