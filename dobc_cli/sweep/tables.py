"""``sweep.h5`` and ``summary.csv``, built from the journal in blocks, atomically."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..scenario import Scenario, metric_names
from .journal import CSV_NAME, H5_NAME, Journal, SeriesStore, record_arrays
from .plan import SweepPlan
from .stats import STATS, seed_stats
from .worker import SERIES, STATUS_NAMES

#: Rows per HDF5 chunk of the points and stats columns.
_CHUNK_POINTS = 4096


#: Seeds stored in the root attribute ``seeds`` at most (beyond, only the dataset ``/seeds``).
MAX_SEED_ATTR = 4096


def _is_numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


@dataclass(frozen=True)
class _Block:
    """Recorded points of the grid points ``g0 <= g < g1`` (rows ``r0 ...``), per controller:
    ``status``, ``diverged_at`` (n, C), ``reasons`` n lists of C, ``metrics`` (n, C, M)."""

    g0: int
    g1: int
    r0: int
    points: np.ndarray
    status: np.ndarray
    diverged_at: np.ndarray
    reasons: list[list[str]]
    metrics: np.ndarray


#: Points per block when the tables are built from the journal: the build's memory is bounded
#: by a block, whatever the number of points.
BLOCK_POINTS = 2048


def _blocks(journal: Journal, plan: SweepPlan, block_points: int | None = None
            ) -> Iterator[_Block]:
    """Stream the recorded points in point order, in blocks of whole grid points."""
    present = np.flatnonzero(journal.state >= 0)
    s, nm, nc = plan.n_seeds, len(metric_names()), plan.n_controllers
    gstep = max(1, (block_points or BLOCK_POINTS) // s)
    with open(journal.path, "rb") as f:
        for g0 in range(0, plan.n_grid, gstep):
            g1 = min(plan.n_grid, g0 + gstep)
            a, b = (int(x) for x in np.searchsorted(present, [g0 * s, g1 * s]))
            pts = present[a:b]
            status = np.empty((pts.size, nc), dtype=np.int8)
            dat = np.empty((pts.size, nc))
            mets = np.empty((pts.size, nc, nm))
            reasons = []
            for j, p in enumerate(pts.tolist()):
                f.seek(int(journal.offset[p]))
                st, dat[j], why, mets[j] = record_arrays(json.loads(f.readline()))
                status[j] = st
                reasons.append(why)
            yield _Block(g0=g0, g1=g1, r0=a, points=pts, status=status, diverged_at=dat,
                         reasons=reasons, metrics=mets)


def _dataset(group: Any, name: str, shape: tuple[int, ...], dtype: Any, *, units: str = "",
             compress: bool = True, fill: Any = None) -> Any:
    chunks = (max(1, min(shape[0], _CHUNK_POINTS)),) + shape[1:] if len(shape) == 1 else \
        (1,) + shape[1:]
    kw: dict[str, Any] = {"compression": "gzip", "compression_opts": 4, "shuffle": True} \
        if compress else {}
    if fill is not None:
        kw["fillvalue"] = fill
    d = group.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:], dtype=dtype,
                             chunks=chunks, **kw)
    if units:
        d.attrs["units"] = units
    return d


def _bytes_needed(n_rows: int, n_metrics: int, series: SeriesStore | None) -> int:
    """A generous estimate of the bytes sweep.h5 and summary.csv take (both are written
    before the previous ones are removed)."""
    need = 2_000_000 + 3 * 8 * n_rows * (n_metrics + 16)
    if series is not None:
        try:
            need += 2 * series.path.stat().st_size
        except OSError:
            pass
    return need


def _check_free(directory: Path, need: int) -> None:
    """OSError (ENOSPC) when the file system of ``directory`` has less than ``need`` bytes."""
    import errno
    import os

    try:
        st = os.statvfs(directory)
    except (OSError, AttributeError):
        return
    free = st.f_bavail * st.f_frsize
    if free < need:
        raise OSError(errno.ENOSPC, f"No space left on device: the tables need about "
                      f"{need / 1e6:.1f} MB, {free / 1e6:.1f} MB free", str(directory))


def _write_tables(h5_path: Path, csv_path: Path, *, plan: SweepPlan, scenario: Scenario,
                  journal: Journal, series: SeriesStore | None, final: bool,
                  n_steps_max: int) -> None:
    import csv

    import h5py

    from ..metrics import metric_label, metric_unit
    from ..results.units import parameter_label, parameter_unit

    names = metric_names()
    n_rows = int(np.sum(journal.state >= 0))
    counts = journal.counts()
    numeric = [_is_numeric(v) for v in plan.values]
    shape = plan.grid_shape
    str_t = h5py.string_dtype()
    # A chunk cache of two chunks per dataset: the columns are written in order, so a chunk is
    # complete before it is evicted, and memory does not grow with the points (the default
    # 1 MB per dataset x ~200 datasets did).
    # HDF5 that meets a full disk can crash the process (exit 139): the bytes needed (a
    # generous estimate) are checked first, so a full disk is one OSError (the journal is
    # whole). The file is streamed to disk in blocks: memory stays flat in the points.
    need = _bytes_needed(n_rows * max(1, len(plan.controllers)), len(names),
                         series if final else None)
    _check_free(h5_path.parent, need)
    with h5py.File(h5_path, "w", rdcc_nbytes=2 * _CHUNK_POINTS * 8) as f, \
            open(csv_path, "w", newline="", encoding="utf-8") as fc:
        a = f.attrs
        a["config_yaml"] = scenario.to_yaml()
        a["dobc_version"] = __version__
        a["created_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        a["config_hash"] = plan.key
        a["name"] = scenario.name
        a["mode"] = plan.mode
        a["parameters"] = json.dumps(list(plan.paths))
        seeds_arr = np.asarray(plan.seeds, dtype=np.int64)
        # An attribute must fit an HDF5 object header (64 kB): a long seed list is a dataset
        # /seeds only (always written), the attribute holds it when it is short.
        f.create_dataset("seeds", data=seeds_arr)
        if seeds_arr.size <= MAX_SEED_ATTR:
            a["seeds"] = seeds_arr
        a["grid_shape"] = np.asarray(shape, dtype=np.int64)
        a["n_points"] = plan.n_points
        a["n_grid"] = plan.n_grid
        a["complete"] = bool(final and counts["missing"] == 0)
        for k, v in counts.items():
            a[f"n_{k}"] = v
        a["status_codes"] = json.dumps(dict(enumerate(STATUS_NAMES)))
        gg = f.create_group("grid")
        for path, vals, num in zip(plan.paths, plan.values, numeric, strict=True):
            gg.create_dataset(path, data=np.asarray(vals, dtype=float) if num else
                              np.asarray([json.dumps(v) for v in vals], dtype=object),
                              dtype=float if num else str_t).attrs["units"] = \
                parameter_unit(path)
        a["controllers"] = json.dumps(list(plan.controllers))
        nc = plan.n_controllers
        pg = f.create_group("points")
        cols = {"point": _dataset(pg, "point", (n_rows,), np.int64),
                "grid": _dataset(pg, "grid", (n_rows,), np.int64),
                "seed": _dataset(pg, "seed", (n_rows,), np.int64)}
        for path, num in zip(plan.paths, numeric, strict=True):
            cols[path] = _dataset(pg, path, (n_rows,), float if num else str_t, compress=num,
                                  units=parameter_unit(path))
        # One controller: its columns and statistics at /points and /stats (the layout of
        # every single-controller sweep); several: under /controllers/<name>/ each.
        if nc > 1:
            cg = f.create_group("controllers")
            cg.attrs["order"] = json.dumps(list(plan.controllers))
            homes = [cg.create_group(c) for c in plan.controllers]
        else:
            homes = [f]
        per = []
        for home in homes:
            hp = home.require_group("points")
            ccols = {"status": _dataset(hp, "status", (n_rows,), np.int8),
                     "diverged_at": _dataset(hp, "diverged_at", (n_rows,), float, units="s"),
                     "reason": _dataset(hp, "reason", (n_rows,), str_t, compress=False)}
            ccols["status"].attrs["codes"] = json.dumps(dict(enumerate(STATUS_NAMES)))
            for m in names:
                ccols[m] = _dataset(hp, m, (n_rows,), float, units=metric_unit(m))
            sg = home.create_group("stats")
            sg.attrs["grid_shape"] = np.asarray(shape, dtype=np.int64)
            sg.attrs["over"] = "seeds of each grid point whose flight is ok"
            stat_ds = {(s, m): _dataset(sg.require_group(s), m, (plan.n_grid,), float,
                                        units=metric_unit(m))
                       for s in STATS for m in names}
            count_ds = {c: _dataset(sg, f"n_{c}", (plan.n_grid,), np.int32)
                        for c in STATUS_NAMES}
            per.append((ccols, stat_ds, count_ds))
        w = csv.writer(fc)
        # Units in the header (one lookup each: dobc_cli.results.units, dobc_cli.metrics).
        # Several controllers: one row per point and controller, a controller column.
        w.writerow(["point", "grid", *(parameter_label(p) for p in plan.paths), "seed",
                    *(["controller"] if nc > 1 else []), "status", "diverged_at [s]",
                    "reason", *(metric_label(m) for m in names)])
        seeds = np.asarray(plan.seeds, dtype=np.int64)
        for blk in _blocks(journal, plan):
            g = blk.points // plan.n_seeds
            if blk.points.size:
                r0, r1 = blk.r0, blk.r0 + blk.points.size
                cols["point"][r0:r1] = blk.points
                cols["grid"][r0:r1] = g
                cols["seed"][r0:r1] = seeds[blk.points % plan.n_seeds]
                coords = [g] * len(plan.paths) if plan.mode == "zip" else \
                    list(np.unravel_index(g, shape))
                pcols = []
                for path, vals, num, c in zip(plan.paths, plan.values, numeric, coords,
                                                  strict=True):
                    col = np.asarray(vals, dtype=float)[c] if num else \
                        np.asarray([json.dumps(v) for v in vals], dtype=object)[c]
                    cols[path][r0:r1] = col
                    pcols.append(col.tolist())
                for c, (ccols, _, _) in enumerate(per):
                    ccols["status"][r0:r1] = blk.status[:, c]
                    ccols["diverged_at"][r0:r1] = blk.diverged_at[:, c]
                    ccols["reason"][r0:r1] = np.asarray([r[c] for r in blk.reasons],
                                                        dtype=object)
                    for k, m in enumerate(names):
                        ccols[m][r0:r1] = blk.metrics[:, c, k]
                for j, p in enumerate(blk.points.tolist()):
                    for c in range(nc):
                        w.writerow([p, int(g[j]), *(pc[j] for pc in pcols),
                                    int(seeds[p % plan.n_seeds]),
                                    *([plan.controllers[c]] if nc > 1 else []),
                                    STATUS_NAMES[blk.status[j, c]],
                                    repr(float(blk.diverged_at[j, c])), blk.reasons[j][c],
                                    *(repr(v) for v in blk.metrics[j, c].tolist())])
            for c, (_, stat_ds, count_ds) in enumerate(per):
                stats, cnt = seed_stats(blk.points, blk.status[:, c], blk.metrics[:, c],
                                        blk.g0, blk.g1, plan.n_seeds)
                for s in STATS:
                    for k, m in enumerate(names):
                        stat_ds[(s, m)][blk.g0:blk.g1] = stats[s][:, k]
                for st in STATUS_NAMES:
                    count_ds[st][blk.g0:blk.g1] = cnt[f"n_{st}"]
        if series is not None and final and np.any(series.offset >= 0):
            for c, home in enumerate(homes):
                _write_series(home, series, journal, n_rows, n_steps_max, c, nc)


def _write_series(home: Any, series: SeriesStore, journal: Journal, n_rows: int,
                  n_steps_max: int, c: int, nc: int) -> None:
    """``<home>/series/...`` of controller ``c`` of ``nc`` (rows aligned with /points)."""
    from ..results.layout import IN_UNITS, OUT_UNITS, STATE_UNITS
    from ..scenario import INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES

    units = {"r": OUT_UNITS, "y": OUT_UNITS, "x": STATE_UNITS, "u": IN_UNITS,
             "v": IN_UNITS, "v_hat": IN_UNITS}
    columns = {"r": OUTPUT_NAMES, "y": OUTPUT_NAMES, "x": STATE_NAMES, "u": INPUT_NAMES,
               "v": INPUT_NAMES, "v_hat": INPUT_NAMES}
    sr = home.create_group("series")
    sr.attrs["rows"] = "aligned with /points (NaN where no series was saved)"
    ds = {}
    for name, k, full in SERIES:
        ds[name] = _dataset(sr, name, (n_rows, n_steps_max + (1 if full else 0), k),
                            float, units=units[name], fill=np.nan)
        ds[name].attrs["columns"] = ", ".join(columns[name])
    n_ds = _dataset(sr, "n_steps", (n_rows,), np.int64, fill=-1)
    ts_ds = _dataset(sr, "Ts", (n_rows,), float, units="s", fill=np.nan)
    saved = 0
    with open(series.path, "rb") as fs:
        for row, p in enumerate(np.flatnonzero(journal.state >= 0).tolist()):
            rec = series.read(p * nc + c, fs)
            if rec is None:
                continue
            n, ts, arrays = rec
            for name, arr in arrays.items():
                ds[name][row, : arr.shape[0]] = arr
            n_ds[row] = n
            ts_ds[row] = ts
            saved += 1
    sr.attrs["n_saved"] = saved


def build_outputs(out_dir: Path, *, plan: SweepPlan, scenario: Scenario, journal: Journal,
                  series: SeriesStore | None, final: bool, n_steps_max: int,
                  plots: bool) -> list[Path]:
    """Write ``sweep.h5`` and ``summary.csv`` (and the PNGs) atomically from the journal.

    Parameters
    ----------
    out_dir : Path
        Output directory.
    final : bool
        Final build (time series included; ``complete`` set when every point is recorded)
        rather than a periodic one.
    n_steps_max : int
        Largest N of any point [-] (rows of the time series).
    plots : bool
        Also draw the figures.

    Returns
    -------
    list of Path
        The files written.
    """
    from ..results.layout import atomic_write

    out_dir = Path(out_dir)
    h5_path, csv_path = out_dir / H5_NAME, out_dir / CSV_NAME
    atomic_write(csv_path, lambda c: atomic_write(h5_path, lambda h: _write_tables(
        h, c, plan=plan, scenario=scenario, journal=journal, series=series, final=final,
        n_steps_max=n_steps_max)))
    files = [h5_path, csv_path]
    if plots:
        from ..plots.sweep import plot_sweep

        files += plot_sweep(h5_path, out_dir, plan=plan, scenario=scenario)
    return files
