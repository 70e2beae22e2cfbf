"""``dobc export``: a result file's flights as CSV, MATLAB ``.mat`` or NetCDF.

Every format holds the same numbers as ``result.h5`` (float64, unrounded):

``csv``
    One file per controller, ``<stem>_<controller>.csv``: one row per sample time, one column per
    signal component, headed ``<dataset>_<column> [unit]`` (``t [s]``, ``r_x [m]``,
    ``u_T [N]``, ...). ``u``, ``v``, ``v_hat`` and ``saturated`` are held over a sample
    ``[t_i, t_i+1)``, so they have one sample fewer than ``t``: their cells in the last row are
    empty. Values are written with ``repr`` (they read back exactly); NaN after a divergence is
    ``nan``.
``mat``
    ``<stem>.mat`` (scipy.io.savemat, MATLAB 5 format): one struct per controller with a field per
    dataset (1-D as columns), plus ``units`` and ``columns`` structs (dataset -> text),
    ``metrics`` (metric -> value), ``metric_units``, ``status``, ``diverged_at``; and the
    top-level ``scenario`` (name), ``config_yaml``, ``dobc_version``, ``controllers``.
``netcdf``
    ``<stem>.nc`` through xarray (the optional extra ``dobc[netcdf]``): one group per controller,
    dimensions ``time`` (N+1), ``step`` (N) and one per column set, each variable with ``units``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import ResultError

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


def export_csv(stored, out_dir: Path, stem: str) -> list[Path]:
    from .layout import atomic_write_text

    paths = []
    for c, run in stored.runs.items():
        p = out_dir / f"{stem}_{c}.csv"
        atomic_write_text(p, _csv_text(_datasets(run)))
        paths.append(p)
    return paths


def _mat_safe(v: float) -> float:
    return float(v) if v is not None else math.nan


def export_mat(stored, out_dir: Path, stem: str) -> list[Path]:
    from scipy.io import savemat

    from ..metrics import metric_unit
    from .layout import atomic_write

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
        st["metric_units"] = {k: metric_unit(k) for k in run.metrics}
        st["status"] = run.status
        st["diverged_at"] = run.diverged_at
        st["diverged_reason"] = run.diverged_reason
        doc[c] = st
    p = out_dir / f"{stem}.mat"
    atomic_write(p, lambda tmp: savemat(str(tmp), doc, oned_as="column", format="5",
                                        long_field_names=True))
    return [p]


def export_netcdf(stored, out_dir: Path, stem: str) -> list[Path]:
    try:
        import xarray as xr
    except ImportError:
        raise ResultError("--format netcdf needs xarray and netCDF4: pip install "
                          "'dobc[netcdf]'") from None
    from .layout import atomic_write

    def write(tmp: Path) -> None:
        mode = "w"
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
                ds[name] = xr.Variable(dims, a, attrs={"units": units,
                                                       "columns": ", ".join(cols)})
                if a.ndim == 2:
                    ds = ds.assign_coords({f"{name}_column": cols})
            for k, v in run.metrics.items():
                ds.attrs[f"metric_{k}"] = v
            ds.to_netcdf(tmp, mode=mode, group=c, format="NETCDF4")
            mode = "a"

    p = out_dir / f"{stem}.nc"
    try:
        atomic_write(p, write)
    except (ImportError, ValueError) as e:
        raise ResultError(f"--format netcdf: {e} (pip install 'dobc[netcdf]')") from None
    return [p]


def export_result(path: Path, fmt: str, out_dir: Path | None = None) -> list[Path]:
    """Export ``path`` (a ``result.h5``) as ``fmt``; returns the files written.

    Parameters
    ----------
    path : Path
        A result file written by ``dobc run``.
    fmt : str
        One of :data:`FORMATS`.
    out_dir : Path, optional
        Output directory (default: the result file's directory).

    Raises
    ------
    ResultError
        Unreadable result, unknown format, missing optional dependency.
    """
    from ..outpaths import check_output_dir
    from .stored import open_result

    if fmt not in FORMATS:
        raise ResultError(f"--format {fmt!r}: one of {', '.join(FORMATS)}")
    path = Path(path)
    stored = open_result(path)
    out = Path(out_dir) if out_dir is not None else path.parent
    check_output_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    writer = {"csv": export_csv, "mat": export_mat, "netcdf": export_netcdf}[fmt]
    return writer(stored, out, path.stem)
