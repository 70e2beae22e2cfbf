"""Reading a ``result.h5`` back into typed, read-only objects (the Python side of the contract).

:func:`open_result` loads everything a result file holds -- root attributes, the resolved
scenario, the design, every controller's series, metrics and (when present) Monte Carlo
statistics, per-seed tables and advisor findings -- into memory and closes the file. It reads
groups generically, so datasets added to the layout later are returned without a change here.
:meth:`StoredResult.to_xarray` gives the series as an ``xarray.Dataset`` (optional extra
``xarray``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ResultError

if TYPE_CHECKING:
    from ..scenario import Scenario

#: Datasets of a run that share the time axis ``t`` (N+1 rows) or the input axis (N rows).
_SAMPLE_AXES = {"r": "output", "y": "output", "y_meas": "output", "x": "state",
                "u": "input", "wrench": "input",
                "v": "input", "v_hat": "input", "wind": "wind_axis"}


def _attr(v: Any) -> Any:
    """An HDF5 attribute as a plain Python value."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class StoredRun:
    """One controller's stored flight.

    Attributes
    ----------
    controller : str
        ``"dobc"``, ``"pid"`` or ``"lqr"``.
    status : str
        ``"ok"`` or ``"diverged"``.
    diverged_at : float
        Time of divergence [s] (NaN if ok).
    diverged_reason : str
        Empty if ok.
    arrays : mapping of str to ndarray
        Every dataset of ``/runs/<controller>``: ``t (N+1,)``, ``r, y (N+1, 4)``,
        ``x (N+1, 12)``, ``x_hat``, ``u, v, v_hat (N, 4)``, ``wind (N+1, 3)``, ...
    units, columns : mapping of str to str / tuple of str
        The ``units`` and ``columns`` attributes of each dataset.
    metrics : mapping of str to float
        The run's metrics (SI units; non-finite where the flight diverged).
    statistics : mapping of str to float
        Statistics over the Monte Carlo realisations (empty for a single-seed run).
    seeds : mapping of str to ndarray
        The per-realisation table ``/runs/<controller>/seeds`` (empty if absent).
    attrs : mapping of str to Any
        All attributes of the run group.
    """

    controller: str
    status: str
    diverged_at: float
    diverged_reason: str
    arrays: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    columns: Mapping[str, tuple[str, ...]]
    metrics: Mapping[str, float]
    statistics: Mapping[str, float] = field(default_factory=dict)
    seeds: Mapping[str, np.ndarray] = field(default_factory=dict)
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        """A dataset by name (``run["y"]``)."""
        return self.arrays[name]


@dataclass(frozen=True)
class StoredResult:
    """Everything one ``result.h5`` holds.

    Attributes
    ----------
    path : Path
        The file read.
    name : str
        Scenario name.
    config_yaml : str
        The resolved scenario as stored (re-running it reproduces the arrays).
    attrs : mapping of str to Any
        Root attributes (version, creation time, seed, provenance, ...).
    design : mapping of str to ndarray
        ``/design`` datasets (``K (4, 12)``, ``Kob (nx, 4)``, ``A``, ...).
    design_attrs : mapping of str to Any
        ``/design`` attributes (``Ts`` [s], ``nx``, ranks).
    runs : mapping of str to StoredRun
        Per controller, in the scenario's ``controllers`` order.
    advice : tuple of dict
        Advisor findings stored with the run (empty if none).
    """

    path: Path
    name: str
    config_yaml: str
    attrs: Mapping[str, Any]
    design: Mapping[str, np.ndarray]
    design_attrs: Mapping[str, Any]
    runs: Mapping[str, StoredRun]
    advice: tuple[dict, ...] = ()

    @property
    def metrics(self) -> dict[str, dict[str, float]]:
        """Metrics per controller (as in ``metrics.json``)."""
        return {c: dict(r.metrics) for c, r in self.runs.items()}

    @property
    def statistics(self) -> dict[str, dict[str, float]]:
        """Monte Carlo statistics per controller (empty mappings for single-seed runs)."""
        return {c: dict(r.statistics) for c, r in self.runs.items()}

    def scenario(self) -> Scenario:
        """The stored, resolved scenario, validated again."""
        import yaml

        from ..scenario import validate_data

        return validate_data(yaml.safe_load(self.config_yaml), source=f"{self.path}:config_yaml")

    def to_xarray(self) -> Any:
        """The series as an ``xarray.Dataset`` (needs the optional ``xarray`` package).

        Variables ``r, y, x, u, v, v_hat, wind`` (and ``y_meas`` where stored) with a leading
        ``controller`` dimension, on the coordinates ``time`` [s] (N+1 samples; the inputs,
        held over each sample, on ``time_u``: the first N), ``output``, ``state``, ``input``;
        each variable's ``units`` attribute as stored; a ``metrics`` variable
        (controller x metric); the root attributes and the resolved scenario as attributes.
        """
        try:
            import xarray as xr
        except ImportError:  # pragma: no cover - depends on the installation
            raise ResultError("to_xarray needs the optional package xarray "
                              "(pip install 'dobc[xarray]')") from None
        ctrls = list(self.runs)
        first = self.runs[ctrls[0]]
        t = first["t"]
        coords: dict[str, Any] = {"controller": ctrls, "time": t, "time_u": t[:-1]}
        data: dict[str, Any] = {}
        for name, axis in _SAMPLE_AXES.items():
            if not all(name in r.arrays for r in self.runs.values()):
                continue
            arr = np.stack([r[name] for r in self.runs.values()])
            tdim = "time" if arr.shape[1] == t.size else "time_u"
            cols = first.columns.get(name)
            if cols and axis not in coords:
                coords[axis] = list(cols)
            data[name] = xr.Variable(("controller", tdim, axis), arr,
                                     {"units": first.units.get(name, "")})
        names = list(first.metrics)
        data["metrics"] = xr.Variable(
            ("controller", "metric"),
            np.array([[r.metrics.get(m, np.nan) for m in names] for r in self.runs.values()]))
        coords["metric"] = names
        attrs = {k: v for k, v in self.attrs.items() if isinstance(v, (str, int, float))}
        attrs["status"] = json.dumps({c: r.status for c, r in self.runs.items()})
        return xr.Dataset(data, coords=coords, attrs=attrs)


def _read_group(g: Any, path: Path) -> tuple[dict, dict, dict]:
    import h5py

    from .checked import read

    arrays, units, columns = {}, {}, {}
    for k, d in g.items():
        if isinstance(d, h5py.Dataset):
            # Text datasets (a multi-seed run's status and reasons) come back as str, not bytes.
            arrays[k] = _readonly(read(d, path, f"{g.name}/{k}", text=None))
            units[k] = str(_attr(d.attrs.get("units", "")))
            if "columns" in d.attrs:
                columns[k] = tuple(c.strip() for c in str(_attr(d.attrs["columns"])).split(","))
    return arrays, units, columns


def _check_series(arrays: Mapping[str, np.ndarray], path: Path, where: str) -> None:
    """The series every run stores, with the shapes dobc writes: ``t`` (N+1,) finite and
    increasing, ``r`` and ``y`` (N+1, 4) with a finite reference, inputs N or N+1 rows."""
    from .checked import fail

    for k in ("t", "r", "y"):
        if k not in arrays:
            raise fail(path, f"{where}/{k}", "missing")
    for k in _SAMPLE_AXES.keys() | {"t"}:
        if k in arrays and arrays[k].dtype == object:
            raise fail(path, f"{where}/{k}", "holds text where numbers belong")
    t = arrays["t"]
    if t.ndim != 1 or t.size < 2:
        raise fail(path, f"{where}/t", f"has shape {t.shape}; at least 2 sample times")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise fail(path, f"{where}/t", "is not finite and strictly increasing")
    for k in _SAMPLE_AXES:
        a = arrays.get(k)
        if a is None:
            continue
        if a.dtype == object or a.ndim != 2 or a.shape[0] not in (t.size, t.size - 1):
            raise fail(path, f"{where}/{k}", f"has shape {a.shape}; {t.size} (or {t.size - 1})"
                       " rows of samples, as t")
    if arrays["r"].shape[0] != t.size or not np.all(np.isfinite(arrays["r"])):
        raise fail(path, f"{where}/r", "the reference must be finite at every sample time")


def open_result(path: str | Path) -> StoredResult:
    """Read a ``result.h5`` written by ``dobc run`` (or :func:`dobc_cli.run_scenario`).

    Parameters
    ----------
    path : str or Path
        The result file.

    Returns
    -------
    StoredResult
        Read-only arrays in memory; the file is closed again.

    Raises
    ------
    ResultError
        Not a path, missing file, not HDF5, or not in dobc's layout (the message names the
        item: a dataset's size, dtype or shape, a non-finite time or reference, an attribute).
    """
    import h5py

    from .checked import attr_json, fail
    from .layout import result_errors, summary_of

    if not isinstance(path, (str, Path)) or isinstance(path, bool):
        raise ResultError(f"open_result: path must be a str or Path, got "
                          f"{type(path).__name__}")
    if isinstance(path, str) and "\x00" in path:
        raise ResultError(f"open_result: {path!r}: the path contains a NUL byte")
    path = Path(path)
    try:
        regular = path.is_file()
    except OSError as e:
        raise ResultError(f"{path}: cannot read ({e.strerror or e})") from None
    if not regular:
        raise ResultError(f"{path}: no such result file")
    with result_errors(path), h5py.File(path, "r") as f:  # one open, one clear ResultError
        summary = summary_of(f, path)  # the layout check; controllers in the scenario's order
        attrs = {k: _attr(v) for k, v in f.attrs.items()}
        design, design_attrs = {}, {}
        if isinstance(f.get("design"), h5py.Group):
            design = _read_group(f["design"], path)[0]
            design_attrs = {k: _attr(v) for k, v in f["design"].attrs.items()}
        runs = {}
        for c, s in summary["runs"].items():
            g = f["runs"][c]
            arrays, units, columns = _read_group(g, path)
            _check_series(arrays, path, f"/runs/{c}")
            seeds = g.get("seeds")
            runs[c] = StoredRun(
                controller=c, status=s["status"], diverged_at=s["diverged_at"],
                diverged_reason=s["diverged_reason"], arrays=arrays, units=units,
                columns=columns, metrics=s["metrics"], statistics=s.get("statistics", {}),
                seeds=_read_group(seeds, path)[0] if isinstance(seeds, h5py.Group) else {},
                attrs={k: _attr(v) for k, v in g.attrs.items()},
            )
            sd = runs[c].seeds.get("seed")
            if sd is not None and (sd.dtype.kind not in "iu" or sd.ndim != 1):
                raise fail(path, f"/runs/{c}/seeds/seed", "seeds must be integers")
        advice: list[dict] = []
        adv = f.get("advice")
        if adv is not None:
            for k in sorted(adv.attrs):
                try:
                    item = attr_json(adv.attrs, k, path, where="/advice ")
                except ResultError:
                    continue  # a finding that cannot be read is only advice: skipped
                items = item if isinstance(item, list) else [item]
                advice.extend(a for a in items if isinstance(a, dict))
    return StoredResult(path=path, name=summary["name"], config_yaml=summary["config_yaml"],
                        attrs=attrs, design=design, design_attrs=design_attrs, runs=runs,
                        advice=tuple(advice))
