"""``dobc export``: a result file's flights and its Monte Carlo as CSV, MATLAB ``.mat`` or NetCDF.

Every format holds the same numbers as ``result.h5`` (float64, unrounded):

``csv``
    One file per controller, ``<stem>_<controller>.csv``: one row per sample time, one column per
    signal component, headed ``<dataset>_<column> [unit]`` (``t [s]``, ``r_x [m]``,
    ``u_T [N]``, ...). ``u``, ``v``, ``v_hat`` and ``saturated`` are held over a sample
    ``[t_i, t_i+1)``, so they have one sample fewer than ``t``: their cells in the last row are
    empty. Values are written with ``repr`` (they read back exactly); NaN after a divergence is
    ``nan``. A multi-seed run adds ``seeds_<controller>.csv`` (one row per realisation: seed,
    status, diverged_at [s], reason, every metric with its unit, NaN where it diverged, and
    ``representative`` = 1 on the seed whose flight ``<stem>_<controller>.csv`` holds),
    ``statistics.csv`` (statistic, unit, one column per controller; its first row the
    representative seed) and, with two or more controllers, ``paired.csv``.
``mat``
    ``<stem>.mat`` (scipy.io.savemat, MATLAB 5 format): one struct per controller with a field per
    dataset (1-D as columns), plus ``units`` and ``columns`` structs (dataset -> text),
    ``metrics`` (metric -> value), ``metric_units``, ``status``, ``diverged_at``; a multi-seed
    run adds ``seed`` (the representative flight's), ``seeds`` (a struct of (N,) columns:
    ``seed``, ``status``, ``diverged_at``, ``reason``, one per metric) and ``statistics``; and the
    top-level ``scenario`` (name), ``config_yaml``, ``dobc_version``, ``controllers``.
``netcdf``
    ``<stem>.nc`` through xarray (the optional extra ``dobc[netcdf]``): one group per controller,
    dimensions ``time`` (N+1), ``step`` (N) and one per column set, each variable with ``units``;
    a multi-seed run adds the dimension ``seed`` (``seed``, ``status``, ``diverged_at``,
    ``reason`` and ``seed_<metric>`` on it), the statistics as ``statistic_<name>`` attributes and
    ``representative_seed``.

Where: by default beside the run directory, never inside it (``dobc run`` replaces a run
directory as a whole): ``results/conic/result.h5`` exports to ``results/conic-export/<format>/``
(a result file outside a run directory: ``<its directory>/<stem>-export/<format>/``). All or
nothing: every file is built in memory (a forged or foreign file is refused there, in one line,
before anything is written), written into a staging directory, then swapped in; a failure leaves
the previous export as it was and no partial directory.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import ResultError, one_line

FORMATS = ("csv", "mat", "netcdf")


def column_units(name: str, units: str, columns: list[str]) -> list[str]:
    """The unit of each column of a dataset from its ``units`` attribute.

    ``"m, m, m, rad"`` with four columns gives one unit each; a single unit applies to every
    column; the observer state's ``"error coordinates: <12 units>; h: N, N m"`` gives the state
    units, then N for the thrust channels of h and N m for the torques.
    """
    if not columns:
        return [units]
    text = units.split(":", 1)[1] if units.startswith("error coordinates:") else units
    main, _, h = text.partition("; h:")
    parts = [p.strip() for p in main.split(",")]
    if len(parts) == 1:
        parts = parts * len(columns)
    out = []
    for k, col in enumerate(columns):
        if k < len(parts):
            out.append(parts[k])
        elif h:
            out.append("N" if col.endswith("_T") else "N m")
        else:
            out.append("")
    return out


def csv_header(name: str, units: str, columns: list[str]) -> list[str]:
    """Column headers of one dataset: ``name_column [unit]`` (``name [unit]`` when 1-D)."""
    if not columns:
        return [f"{name} [{units}]"]
    return [f"{name}_{c} [{u}]" if u else f"{name}_{c}"
            for c, u in zip(columns, column_units(name, units, columns), strict=True)]


def _csv_text(data: dict[str, tuple[np.ndarray, str, list]]) -> str:
    import csv
    import io

    n = data["t"][0].shape[0]
    header: list[str] = []
    blocks: list[np.ndarray] = []
    held: list[bool] = []
    for name, (arr, units, cols) in data.items():
        a = np.asarray(arr, dtype=float)
        if a.ndim == 0 or a.shape[0] not in (n, n - 1):
            continue  # not a time series
        a2 = a.reshape(a.shape[0], -1)
        header += csv_header(name, units, cols if a.ndim > 1 else [])
        held += [a2.shape[0] == n - 1] * a2.shape[1]
        if a2.shape[0] == n - 1:
            a2 = np.vstack([a2, np.full((1, a2.shape[1]), np.nan)])
        blocks.append(a2)
    table = np.hstack(blocks)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    rows = table.tolist()
    for row in rows[:-1]:
        w.writerow([repr(v) for v in row])
    w.writerow(["" if h else repr(v) for v, h in zip(rows[-1], held, strict=True)])
    return buf.getvalue()


#: Column order of the exported datasets (others follow in the file's order).
ORDER = ("t", "r", "y", "x", "x_hat", "wind", "u", "v", "v_hat", "saturated")


def _datasets(run) -> dict[str, tuple[np.ndarray, str, list]]:
    """``name -> (array, units, columns)`` of a :class:`~dobc_cli.results.stored.StoredRun`,
    in :data:`ORDER`."""
    names = [k for k in ORDER if k in run.arrays] + [k for k in run.arrays if k not in ORDER]
    return {k: (run.arrays[k], run.units.get(k, ""), list(run.columns.get(k, ())))
            for k in names}


def _seed_columns(run) -> list[tuple[str, str, np.ndarray]]:
    """``(header, unit, (N,) array)`` of a run's per-seed table, seed/status/diverged_at/reason
    first, then the metrics in the documented order."""
    from ..scenario import metric_names
    from .tables import _unit

    s = run.seeds
    n = len(s["seed"])
    fixed = [("seed", ""), ("status", ""), ("diverged_at", "s"), ("reason", "")]
    order = [k for k in metric_names() if k in s] + sorted(
        k for k in s if k not in metric_names() and k not in dict(fixed)
        and np.asarray(s[k]).shape == (n,))
    out = []
    for k, unit in fixed + [(k, _unit(k)) for k in order]:
        a = np.asarray(s[k])
        if a.shape != (n,):
            raise ValueError(f"/runs/{run.controller}/seeds/{k} has shape {a.shape}, "
                             f"the table has {n} seeds")
        out.append((k, unit, a))
    return out


def _is_multi(run) -> bool:
    return "seed" in run.seeds and "status" in run.seeds


def _seeds_csv(run) -> str:
    import csv
    import io

    cols = _seed_columns(run)
    rep = run.attrs.get("seed")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f"{k} [{u}]" if u else k for k, u, _ in cols] + ["representative"])
    for i in range(cols[0][2].shape[0]):
        row = []
        for k, _, a in cols:
            v = a[i]
            row.append(str(v) if k in ("status", "reason") else
                       (str(int(v)) if k == "seed" else repr(float(v))))
        row.append("1" if rep is not None and int(cols[0][2][i]) == int(rep) else "0")
        w.writerow(row)
    return buf.getvalue()


def _statistics_csv(stored) -> str:
    import csv
    import io

    from .tables import _unit

    ctrls = list(stored.runs)
    keys = list(dict.fromkeys(k for r in stored.runs.values() for k in r.statistics))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["statistic", "unit", *ctrls])
    w.writerow(["representative_seed", "-",
                *(str(int(stored.runs[c].attrs["seed"])) for c in ctrls)])
    for k in keys:
        unit = "-" if k.startswith(("divergence_rate", "n_seeds")) else \
            _unit(k.partition("_")[2])
        w.writerow([k, unit, *(repr(float(stored.runs[c].statistics.get(k, math.nan)))
                               for c in ctrls)])
    return buf.getvalue()


def build_csv(stored, stem: str) -> dict[str, str]:
    """File name -> text of the CSV export."""
    out = {f"{stem}_{c}.csv": _csv_text(_datasets(run)) for c, run in stored.runs.items()}
    if all(_is_multi(r) for r in stored.runs.values()):
        for c, run in stored.runs.items():
            out[f"seeds_{c}.csv"] = _seeds_csv(run)
        out["statistics.csv"] = _statistics_csv(stored)
        if len(stored.runs) > 1:
            from .paired import of_stored, paired_csv

            out["paired.csv"] = paired_csv(of_stored(stored.runs))
    return out


def _mat_safe(v: float) -> float:
    return float(v) if v is not None else math.nan


def build_mat(stored) -> dict[str, object]:
    """The ``savemat`` document."""
    from .tables import _unit

    doc: dict[str, object] = {
        "scenario": stored.name,
        "config_yaml": stored.config_yaml,
        "dobc_version": str(stored.attrs.get("dobc_version", "")),
        "controllers": np.array(list(stored.runs), dtype=object),
    }
    for c, run in stored.runs.items():
        data = _datasets(run)
        st: dict[str, object] = {k: np.asarray(a) for k, (a, _, _) in data.items()}
        st["units"] = {k: u for k, (_, u, _) in data.items()}
        st["columns"] = {k: ", ".join(cols) for k, (_, _, cols) in data.items()}
        st["metrics"] = {k: _mat_safe(v) for k, v in run.metrics.items()}
        st["metric_units"] = {k: _unit(k) for k in run.metrics}
        st["status"] = run.status
        st["diverged_at"] = run.diverged_at
        st["diverged_reason"] = run.diverged_reason
        if _is_multi(run):
            st["seed"] = int(run.attrs["seed"])
            st["seeds"] = {k: (np.array([str(x) for x in a], dtype=object)
                               if k in ("status", "reason") else np.asarray(a))
                           for k, _, a in _seed_columns(run)}
            st["statistics"] = {k: float(v) for k, v in run.statistics.items()}
        doc[c] = st
    return doc


def build_netcdf(stored) -> list:
    """One ``xarray.Dataset`` per controller (the groups of the file)."""
    try:
        import xarray as xr
    except ImportError:
        raise ResultError("--format netcdf needs xarray and netCDF4: pip install "
                          "'dobc[netcdf]'") from None
    out = []
    for c, run in stored.runs.items():
        data = _datasets(run)
        n = data["t"][0].shape[0]
        ds = xr.Dataset(attrs={"scenario": stored.name, "controller": c,
                               "status": run.status,
                               "dobc_version": str(stored.attrs.get("dobc_version", ""))})
        for name, (arr, units, cols) in data.items():
            a = np.asarray(arr)
            if a.ndim == 0 or a.shape[0] not in (n, n - 1):
                continue
            dims = ["time" if a.shape[0] == n else "step"]
            if a.ndim == 2:
                dims.append(f"{name}_column")
            ds[name] = xr.Variable(dims, a, attrs={"units": units, "columns": ", ".join(cols)})
            if a.ndim == 2:
                ds = ds.assign_coords({f"{name}_column": list(cols)})
        for k, v in run.metrics.items():
            ds.attrs[f"metric_{k}"] = v
        if _is_multi(run):
            for k, unit, a in _seed_columns(run):
                name = k if k in ("seed", "status", "diverged_at", "reason") else f"seed_{k}"
                vals = np.array([str(x) for x in a], dtype=object) \
                    if k in ("status", "reason") else np.asarray(a)
                ds[name] = xr.Variable(("seed",), vals, attrs={"units": unit})
            ds = ds.set_coords("seed")
            ds.attrs["representative_seed"] = int(run.attrs["seed"])
            for k, v in run.statistics.items():
                ds.attrs[f"statistic_{k}"] = float(v)
        out.append((c, ds))
    return out


#: Series of a run: one row per sample time (N+1) or per held input interval (N).
SERIES = ("r", "y", "y_meas", "x", "x_hat", "wind", "u", "wrench", "v", "v_hat", "saturated")


def check_layout(stored, path: Path) -> None:
    """Refuse a forged or foreign result before anything is written: every run has a 1-D
    time axis ``t`` and every series as many rows as ``t`` (or one fewer, held inputs), a
    per-seed table has one row per seed, status is ``ok`` or ``diverged``.

    Raises
    ------
    ResultError
        One line naming the file, the dataset and what is wrong.
    """
    for c, run in stored.runs.items():
        where = f"{path}: /runs/{c}"
        t = run.arrays.get("t")
        if t is None or np.asarray(t).ndim != 1 or np.asarray(t).size < 2:
            raise ResultError(f"{where}/t: missing or not a 1-D time axis (not in dobc's "
                              "result layout)")
        n = np.asarray(t).size
        for k in SERIES:
            if k in run.arrays:
                a = np.asarray(run.arrays[k])
                if a.ndim == 0 or a.shape[0] not in (n, n - 1):
                    raise ResultError(f"{where}/{k}: {a.shape[0] if a.ndim else 0} rows, t has "
                                      f"{n} (not in dobc's result layout)")
        if run.status not in ("ok", "diverged"):
            raise ResultError(f"{where}: status {run.status!r} (allowed: ok, diverged)")
        if run.seeds:
            try:
                _seed_columns(run)
            except (KeyError, ValueError, TypeError) as e:
                raise ResultError(f"{where}/seeds: {one_line(str(e))} (not in dobc's result "
                                  "layout)") from None
            if "seed" not in run.attrs:
                raise ResultError(f"{where}: a per-seed table but no attribute seed (of the "
                                  "representative flight)")


def default_out(path: Path, fmt: str) -> Path:
    """Where ``dobc export`` writes by default: never inside a run directory (``dobc run``
    replaces it as a whole) -- ``results/conic/result.h5`` to ``results/conic-export/<fmt>``;
    a result file outside a run directory to ``<its directory>/<stem>-export/<fmt>``."""
    d = Path(path).resolve().parent
    run_dir = (d / "metrics.json").is_file() or (d / "config.yaml").is_file()
    base = d.parent / f"{d.name}-export" if run_dir and d.parent != d else d / f"{path.stem}-export"
    return base / fmt


def _write_files(files: dict[str, object], out: Path) -> list[Path]:
    """Write ``name -> writer(tmp_path)`` into ``out`` all or nothing
    (:class:`~dobc_cli.results.layout.StagingDirectory`)."""
    from .layout import StagingDirectory, atomic_write

    staged = StagingDirectory(out)
    with staged as stage:
        for name, write in files.items():
            atomic_write(stage / name, write)
        return staged.commit()


def export_result(path: Path, fmt: str, out_dir: Path | None = None) -> list[Path]:
    """Export ``path`` (a ``result.h5``) as ``fmt``; returns the files written.

    Parameters
    ----------
    path : Path
        A result file written by ``dobc run``.
    fmt : str
        One of :data:`FORMATS`.
    out_dir : Path, optional
        Output directory (default :func:`default_out`).

    Raises
    ------
    ResultError
        Unreadable, forged or foreign result (nothing written), unknown format, missing
        optional dependency.
    """
    from ..outpaths import check_output_dir
    from .layout import result_errors
    from .stored import open_result

    if fmt not in FORMATS:
        raise ResultError(f"--format {fmt!r}: one of {', '.join(FORMATS)}")
    path = Path(path)
    stored = open_result(path)
    check_layout(stored, path)
    out = Path(out_dir) if out_dir is not None else default_out(path, fmt)
    check_output_dir(out)
    files: dict[str, object]
    with result_errors(path):  # a forged file: one line, before anything is written
        try:
            if fmt == "csv":
                files = {k: (lambda p, t=t: p.write_text(t, encoding="utf-8"))
                         for k, t in build_csv(stored, path.stem).items()}
            elif fmt == "mat":
                from scipy.io import savemat

                doc = build_mat(stored)
                files = {f"{path.stem}.mat": lambda p: savemat(
                    str(p), doc, oned_as="column", format="5", long_field_names=True)}
            else:
                groups = build_netcdf(stored)

                def write_nc(p: Path) -> None:
                    for k, (c, ds) in enumerate(groups):
                        ds.to_netcdf(p, mode="w" if k == 0 else "a", group=c,
                                     format="NETCDF4")

                files = {f"{path.stem}.nc": write_nc}
        except IndexError as e:
            raise ValueError(str(e)) from None
    try:
        return _write_files(files, out)
    except ImportError as e:
        raise ResultError(f"--format {fmt}: {e} (pip install 'dobc[netcdf]')") from None
    except (ValueError, TypeError, KeyError) as e:  # a value the format cannot hold
        raise ResultError(f"{path}: cannot export as {fmt} ({one_line(str(e))}); nothing "
                          "was written") from None
