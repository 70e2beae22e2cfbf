"""The result files: HDF5 layout (a contract, docs/results-layout.md), metrics.json, atomic writes.

Layout::

    /                  attrs: dobc_version, created_utc, config_yaml, seed, name,
                       provenance (see
                       dobc_cli.results.provenance: python/numpy/scipy/control/numba/h5py versions,
                       git_commit, host, tail_start [s], convergence_band [m])
    /design/           An Bn Cn A B C K Kob D   (+ eig_ctrl, eig_obs as |eigenvalue|)
    /runs/<ctrl>/      t r y y_meas x x_hat u wrench v v_hat wind   (+ saturated (N,) with
                       rotor limits on)
                       attrs: status, diverged_at, diverged_reason, controller
    /runs/<ctrl>/metrics   attrs: one float per metric, and ``units`` (JSON: metric -> unit)
    with ``seeds`` (N realisations), in addition:
    /                      attrs: n_seeds, representative_seed (every controller's series)
    /runs/<ctrl>/          attrs: seed (of the kept series: the representative realisation,
                           the same for every controller; output.representative), series
                           ("representative realisation, seed S: median rmse_xyz of dobc over
                           N seeds")
    /runs/<ctrl>/seeds/    seed status diverged_at reason (N,), one (N,) per metric (NaN where
                           the flight diverged), exyz_band (N_steps+1, 3), exyz_diverged
                           (K, N_steps+1; attrs seeds) of the first diverged realisations
    /runs/<ctrl>/statistics  attrs: mean_ std_ p50_ p95_ max_<metric> over the realisations
                           that did not diverge, divergence_rate (+ _low, _high: Wilson 95 %),
                           n_seeds
    /paired                attrs "<a> vs <b>": the paired per-seed comparison (JSON,
                           dobc_cli.results.paired), with two or more controllers

Every dataset carries a ``units`` attribute; ``x``, ``r``, ``y``, ``u``, ``v``, ``v_hat`` and
``wind`` carry ``columns``. Files are written to a temporary name in the target directory and
renamed into place, so a reader never sees a partial file and an interrupted run leaves the
previous result intact.
"""

from __future__ import annotations

import io
import json
import math
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import __version__
from ..conventions import IN_UNITS, INPUT_NAMES, OUT_UNITS, OUTPUT_NAMES, STATE_NAMES, STATE_UNITS
from ..errors import ResultError
from .h5low import dataset as _ds
from .h5low import float_attrs as _float_attrs

if TYPE_CHECKING:
    from ..robustness import RobustnessMap


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def _sigint_deferred() -> Iterator[list]:
    """Hold SIGINT while a file is written, then re-raise it as KeyboardInterrupt.

    A KeyboardInterrupt raised at an arbitrary point inside h5py can land in a callback where
    Python only prints "Exception ignored" -- the run would go on and the interrupt be lost.
    Deferring it to a known point makes the interrupted write clean up reliably.
    """
    got: list = []
    if threading.current_thread() is not threading.main_thread():
        yield got
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        yield got
        return
    signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield got
    finally:
        signal.signal(signal.SIGINT, previous)


def atomic_write(path: Path, write: Callable[[Path], None], *, exclusive: bool = False) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, fsync, then rename to ``path``.

    An interrupt (SIGINT) during the write removes the temporary file and raises
    KeyboardInterrupt; the previous file at ``path``, if any, is left untouched. After SIGKILL a
    stale ``.<name>.*.tmp`` may remain beside it; it is never read. ``exclusive``: never replace
    an existing ``path`` (FileExistsError); the file is hard-linked into place, which fails if
    ``path`` exists, so no concurrent writer is overwritten either.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        with _sigint_deferred() as interrupted:
            write(tmp_path)
        if interrupted:
            raise KeyboardInterrupt
        with open(tmp_path, "rb+") as f:
            os.fsync(f.fileno())
        # mkstemp creates 0600; results get the permissions any new file would get.
        os.chmod(tmp_path, 0o666 & ~_umask())
        if exclusive:
            os.link(tmp_path, path)
            tmp_path.unlink()
        else:
            os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextmanager
def h5_in_memory(path: Path) -> Iterator:
    """An ``h5py.File`` built in memory, written to ``path`` with plain file I/O on exit.

    A full disk is then one OSError from ``write``, not a failure inside HDF5 (which leaves
    h5py printing dealloc errors, or crashing); an exception in the body writes nothing.
    """
    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        yield f
    with open(path, "wb") as fh:
        fh.write(buf.getbuffer())


def atomic_write_text(path: Path, text: str, *, exclusive: bool = False) -> None:
    """Write text atomically (``exclusive``: never over an existing file, see
    :func:`atomic_write`)."""
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"), exclusive=exclusive)


class StagingDirectory:
    """Several files written all or nothing into a directory ``out`` (``dobc export``,
    ``dobc compare``).

    Use as a context manager: files are written into the yielded hidden staging directory
    (beside them, on the same file system); :meth:`commit` renames a new ``out`` into place in
    one step, or moves the files into an existing ``out`` by rename (its other files are left
    alone). Leaving without :meth:`commit` (an exception, Ctrl-C) removes the staging
    directory: the previous files are as they were and no partial directory is left.
    (:class:`dobc_cli.outpaths.StagedFiles` instead stages each file beside its target: for
    writers that name their files one by one, such as ``dobc robustness``.)
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.path: Path | None = None

    def __enter__(self) -> Path:
        exists = self.out.is_dir()
        parent = self.out if exists else self.out.parent
        parent.mkdir(parents=True, exist_ok=True)
        self.path = Path(tempfile.mkdtemp(prefix=".dobc-stage-", dir=parent))
        return self.path

    def commit(self) -> list[Path]:
        """Put the staged files in place; returns their final paths."""
        from ..outpaths import fsync_dir

        assert self.path is not None
        names = sorted(p.name for p in self.path.iterdir() if not p.name.startswith("."))
        fsync_dir(self.path)
        if not self.out.is_dir():
            os.chmod(self.path, 0o777 & ~_umask())
            os.rename(self.path, self.out)
            self.path = None
            fsync_dir(self.out.parent)
        else:
            for name in names:
                os.replace(self.path / name, self.out / name)
            fsync_dir(self.out)
        return [self.out / n for n in names]

    def __exit__(self, *exc: object) -> None:
        if self.path is not None:
            import shutil

            shutil.rmtree(self.path, ignore_errors=True)
            self.path = None


def _write_seeds(rg, table) -> None:
    """``/runs/<c>/seeds`` and ``/runs/<c>/statistics`` of a multi-seed run."""
    import h5py

    from ..metrics import PRIMARY_METRIC, metric_unit

    n = len(table.status)
    rg.attrs["seed"] = int(table.series_seed)
    rg.attrs["series"] = (f"representative realisation, seed {int(table.series_seed)}: "
                          + (getattr(table, "series_rule", "")
                             or f"median {PRIMARY_METRIC} over {n} seeds"))
    sg = rg.create_group("seeds")
    _ds(sg, "seed", table.seeds, "-")
    text = h5py.string_dtype()
    _ds(sg, "status", np.array(table.status, dtype=object).astype(text), "ok or diverged")
    _ds(sg, "diverged_at", table.diverged_at, "s")
    _ds(sg, "reason", np.array(table.reasons, dtype=object).astype(text), "-")
    for k, arr in table.metrics.items():
        _ds(sg, k, arr, metric_unit(k))
    sg.attrs["note"] = "metrics are NaN where the flight diverged"
    if getattr(table, "exyz_band", None) is not None:  # p5/p50/p95 of |e_xyz| per sample
        _ds(sg, "exyz_band", table.exyz_band, "m", ("p5", "p50", "p95"))
        sg["exyz_band"].attrs["realisations"] = int(table.band_realisations)
    if getattr(table, "diverged_exyz", None) is not None:  # a few diverged flights' |e_xyz|
        dseeds, dexyz = table.diverged_exyz
        _ds(sg, "exyz_diverged", dexyz, "m")
        sg["exyz_diverged"].attrs["seeds"] = np.asarray(dseeds, dtype=np.int64)
        sg["exyz_diverged"].attrs["description"] = (
            "|e_xyz| of the first diverged realisations (rows: attribute seeds), NaN after "
            "the divergence")
    st = rg.create_group("statistics")
    _float_attrs(st, table.statistics())  # over the realisations that did not diverge


def write_result(path: Path, *, config_yaml: str, seed: int, name: str, design,
                 runs: Mapping[str, object], metrics: Mapping[str, Mapping[str, float]],
                 attrs: Mapping[str, object] | None = None,
                 seed_tables: Mapping[str, object] | None = None,
                 advice: Sequence[Mapping] = ()) -> None:
    """Write one scenario's result file atomically.

    Parameters
    ----------
    path : Path
        Target ``.h5`` file.
    config_yaml : str
        The resolved scenario (``Scenario.to_yaml()``).
    seed : int
        Disturbance seed.
    name : str
        Scenario name.
    design : Design
        The DOBC design.
    runs : mapping of str to SimResult
        One entry per controller.
    metrics : mapping of str to dict
        Metrics per controller.
    attrs : mapping, optional
        More root attributes (the provenance).
    seed_tables : mapping of str to SeedTable, optional
        Per controller, the realisations of a multi-seed run (``runs`` then holds the kept one).
    advice : sequence of dict
        The advisor's findings (``Finding.as_dict()``): ``/advice`` gets one attribute per
        finding, named by its code, holding the finding as a JSON string.
    """

    from ..metrics import metric_unit

    def write(tmp: Path) -> None:
        with h5_in_memory(tmp) as f:
            f.attrs["dobc_version"] = __version__
            f.attrs["created_utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
            f.attrs["config_yaml"] = config_yaml
            f.attrs["seed"] = seed
            f.attrs["name"] = name
            for k, val in (attrs or {}).items():
                f.attrs[k] = val
            g = f.create_group("design")
            nx = design.A.shape[0]
            for key, units in (("An", "-"), ("Bn", "SI"), ("Cn", "-"), ("A", "-"), ("B", "SI"),
                               ("C", "-"), ("K", "SI"), ("Kob", "SI"), ("D", "-")):
                _ds(g, key, np.asarray(getattr(design, key)), units)
            _ds(g, "eig_ctrl_abs", np.abs(design.eig_ctrl), "-")
            _ds(g, "eig_obs_abs", np.abs(design.eig_obs), "-")
            g.attrs["Ts"] = design.Ts
            g.attrs["nx"] = nx
            g.attrs["ctrb_rank"] = design.ctrb_rank
            g.attrs["obsv_rank"] = design.obsv_rank
            ag = f.create_group("advice")
            for a in advice:
                ag.attrs[a["code"]] = json.dumps(a, allow_nan=False)
            runs_g = f.create_group("runs")
            for ctrl, res in runs.items():
                rg = runs_g.create_group(ctrl)
                _ds(rg, "t", res.t, "s")
                _ds(rg, "r", res.r, OUT_UNITS, OUTPUT_NAMES)
                _ds(rg, "y", res.y, OUT_UNITS, OUTPUT_NAMES)
                if res.y_meas is not None:
                    # What the controller saw (sensors: noise, bias, rate, delay).
                    _ds(rg, "y_meas", res.y_meas, OUT_UNITS, OUTPUT_NAMES)
                _ds(rg, "x", res.x, STATE_UNITS, STATE_NAMES)
                if ctrl == "pid":
                    # The PID has no observer: its internal state is the error integrals.
                    _ds(rg, "x_hat", res.x_hat, "m s", ("int_ex", "int_ey", "int_ez"))
                else:
                    nh = res.x_hat.shape[1] - 12
                    xh_cols = [*STATE_NAMES] + [f"h{k}_{c}" for k in range(nh // 4)
                                                for c in INPUT_NAMES]
                    _ds(rg, "x_hat", res.x_hat, "error coordinates: " + STATE_UNITS
                        + ("; h: N, N m" if nh else ""), xh_cols)
                _ds(rg, "u", res.u, IN_UNITS, INPUT_NAMES)
                if res.wrench is not None:
                    # Total wrench applied (hover + u + v after rotor limits and motor lag).
                    _ds(rg, "wrench", res.wrench, IN_UNITS, INPUT_NAMES)
                _ds(rg, "v", res.v, IN_UNITS, INPUT_NAMES)
                _ds(rg, "v_hat", res.v_hat, IN_UNITS, INPUT_NAMES)
                _ds(rg, "wind", res.wind, "m/s", ("wx", "wy", "wz"))
                if res.saturated is not None:
                    _ds(rg, "saturated", res.saturated.astype(np.int8), "-")
                    rg["saturated"].attrs["description"] = "number of rotors at a speed limit"
                rg.attrs["controller"] = ctrl
                rg.attrs["status"] = res.status
                rg.attrs["diverged_at"] = res.diverged_at
                rg.attrs["diverged_reason"] = res.diverged_reason
                mg = rg.create_group("metrics")
                _float_attrs(mg, {k: float(val) for k, val in metrics[ctrl].items()})
                mg.attrs["units"] = json.dumps({k: metric_unit(k) for k in metrics[ctrl]})
                if seed_tables is not None:
                    _write_seeds(rg, seed_tables[ctrl])
            if seed_tables is not None and len(seed_tables) > 1:
                from .paired import of_seed_tables

                pg = f.create_group("paired")  # one attribute per pair: the comparison, JSON
                for p in of_seed_tables(seed_tables):
                    pg.attrs[f"{p.a} vs {p.b}"] = json.dumps(p.as_dict(), allow_nan=False)
            if seed_tables is not None:
                first = next(iter(seed_tables.values()))
                f.attrs["n_seeds"] = len(first.status)
                # Every controller's series is this one realisation (one wind for all).
                f.attrs["representative_seed"] = int(first.series_seed)

    atomic_write(Path(path), write)


def _json_safe(v: float) -> float | None:
    return None if (isinstance(v, float) and (math.isnan(v) or math.isinf(v))) else v


def metrics_json(name: str, runs: Mapping[str, object],
                 metrics: Mapping[str, Mapping[str, float]],
                 provenance: Mapping[str, object] | None = None,
                 statistics: Mapping[str, Mapping[str, float]] | None = None,
                 advice: Sequence[Mapping] = (),
                 seed_tables: Mapping[str, object] | None = None) -> str:
    """``metrics.json`` text: per controller, status and metrics, a side-by-side table
    (``table.rows[name]`` in ``table.columns`` order), ``units`` (name -> unit),
    ``provenance`` and the advisor's findings (``advice``: a list of ``{code, severity,
    message, predicted}``); non-finite values are null. With ``seed_tables`` (a multi-seed
    run): ``representative_seed`` and ``paired`` (:mod:`dobc_cli.results.paired`, one entry
    per pair of controllers).

    A diverged flight is not a score: its column in the table is null (its own ``metrics``
    describe the flight up to the divergence). With ``statistics`` (a multi-seed run) the
    document has ``"statistics"`` per controller and the table is built from them.
    """
    from ..metrics import metric_unit

    ctrls = list(runs)
    names = list(dict.fromkeys(k for m in metrics.values() for k in m))
    if statistics is not None and len(ctrls) and statistics[ctrls[0]]["n_seeds"] > 1:
        rows = {k: [_json_safe(float(statistics[c][k])) for c in ctrls]
                for k in statistics[ctrls[0]]}
    else:
        rows = {k: [None if runs[c].status != "ok"
                    else _json_safe(float(metrics[c].get(k, math.nan))) for c in ctrls]
                for k in names}
    unit_names = list(dict.fromkeys([*names, *rows]))
    doc = {
        "scenario": name,
        "dobc_version": __version__,
        "provenance": dict(provenance or {}),
        "units": {k: metric_unit(k) for k in unit_names},
        "controllers": {
            c: {
                "status": runs[c].status,
                "diverged_at": _json_safe(runs[c].diverged_at),
                "diverged_reason": runs[c].diverged_reason,
                "metrics": {k: _json_safe(float(v)) for k, v in metrics[c].items()},
            }
            for c in runs
        },
        # The side-by-side table: one row per metric (or statistic), one column per controller.
        "table": {"columns": ctrls, "rows": rows},
        "advice": list(advice),
    }
    if statistics is not None:
        doc["statistics"] = {c: {k: _json_safe(float(v)) for k, v in statistics[c].items()}
                             for c in ctrls}
    if seed_tables is not None:
        first = next(iter(seed_tables.values()))
        doc["representative_seed"] = int(first.series_seed)
        if len(seed_tables) > 1:
            from .paired import of_seed_tables

            doc["paired"] = [p.as_dict() for p in of_seed_tables(seed_tables)]
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def controller_order(config_yaml: str, stored: list[str]) -> list[str]:
    """The scenario's ``controllers`` order (HDF5 lists groups alphabetically)."""
    import yaml

    try:
        listed = yaml.safe_load(config_yaml).get("controllers") or []
    except (yaml.YAMLError, AttributeError):
        listed = []
    return [c for c in listed if c in stored] + [c for c in stored if c not in listed]


def read_summary(path: Path) -> dict:
    """Read the summary of a result file: attrs, status and metrics per controller.

    Raises
    ------
    ResultError
        Missing file, not HDF5, or not dobc's layout.
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ResultError(f"{path}: no such result file")
    with result_errors(path), h5py.File(path, "r") as f:
        return summary_of(f, path)


@contextmanager
def result_errors(path: Path) -> Iterator[None]:
    """Reading ``path``: a missing key or bad value is "not in dobc's result layout", an
    unreadable file "not a readable HDF5 file" (one ResultError each)."""
    try:
        yield
    except ResultError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as e:
        raise ResultError(f"{path}: not in dobc's result layout ({type(e).__name__}: "
                          f"{str(e)[:200]})") from None
    except OSError as e:
        raise ResultError(f"{path}: not a readable HDF5 file ({e})") from None


def summary_of(f, path: Path) -> dict:
    """:func:`read_summary` of an open ``h5py.File`` ``f`` (``path`` for messages).

    Every attribute read is checked (:mod:`dobc_cli.results.checked`): text where text
    belongs, finite numbers, integer seeds, JSON of bounded depth; a forged file is one
    ResultError naming the item.
    """
    import h5py

    from .checked import attr_json, attr_number, attr_text, fail

    runs = f.get("runs")
    missing = [k for k in ("dobc_version", "created_utc", "config_yaml", "seed")
               if k not in f.attrs]
    if not isinstance(runs, h5py.Group) or missing or not len(runs):
        raise ResultError(f"{path}: not a dobc result file (needs /runs with at least "
                          "one controller and the root attributes dobc_version, "
                          "created_utc, config_yaml, seed)")
    out = {
        "name": attr_text(f.attrs, "name", path, default=""),
        "dobc_version": attr_text(f.attrs, "dobc_version", path),
        "created_utc": attr_text(f.attrs, "created_utc", path),
        "seed": attr_number(f.attrs, "seed", path, integer=True),
        "config_yaml": attr_text(f.attrs, "config_yaml", path),
        "runs": {},
    }
    for c in controller_order(out["config_yaml"], list(runs)):
        g = runs[c]
        where = f"/runs/{c} "
        if not isinstance(g, h5py.Group) or not isinstance(g.get("metrics"), h5py.Group):
            raise ResultError(f"{path}: /runs/{c} is not a dobc run (no metrics group)")
        mg = g["metrics"]
        status = attr_text(g.attrs, "status", path, where=where)
        if not status or len(status) > 40 or not status.isprintable():
            raise fail(path, f"{where}attribute status", f"is {status[:40]!r}; a status word "
                       "(ok, diverged, failed)")
        out["runs"][c] = {
            "status": status,
            "diverged_at": attr_number(g.attrs, "diverged_at", path, where=where,
                                       nan_ok=True),
            "diverged_reason": attr_text(g.attrs, "diverged_reason", path, where=where),
            "metrics": {k: attr_number(mg.attrs, k, path, where=f"{where}metrics ",
                                       finite=False)
                        for k in mg.attrs if k != "units"},
            "units": attr_json(mg.attrs, "units", path, where=f"{where}metrics ", default={}),
        }
        if not isinstance(out["runs"][c]["units"], dict):
            raise fail(path, f"{where}metrics attribute units", "is not a JSON object")
        if isinstance(g.get("statistics"), h5py.Group):
            sa = g["statistics"].attrs
            out["runs"][c]["statistics"] = {
                k: attr_number(sa, k, path, where=f"{where}statistics ", finite=False)
                for k in sa}
            out["runs"][c]["series_seed"] = (attr_number(g.attrs, "seed", path, where=where,
                                                         integer=True)
                                             if "seed" in g.attrs else None)
    return out


def read_run(path: Path, controller: str = "dobc") -> dict[str, np.ndarray]:
    """Read every dataset of ``/runs/<controller>`` into memory."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["runs"][controller]
        return {k: g[k][()] for k in g if isinstance(g[k], h5py.Dataset)}


# ------------------------------------------------------------------------------------------
# robustness.h5 (dobc robustness)
# ------------------------------------------------------------------------------------------


def write_map(path, rmap: RobustnessMap, config_yaml: str) -> None:
    """Write the map to HDF5 atomically: ``/rho`` and one ``/axes/<path>`` per axis."""
    from .units import parameter_unit

    def write(tmp) -> None:
        with h5_in_memory(tmp) as f:
            f.attrs["dobc_version"] = __version__
            f.attrs["config_yaml"] = config_yaml
            f.attrs["paths"] = ", ".join(rmap.paths)
            d = f.create_dataset("rho", data=rmap.rho)
            d.attrs["units"] = "-"
            d.attrs["description"] = "spectral radius of the full closed loop; stable iff < 1"
            g = f.create_group("axes")
            for p, v in zip(rmap.paths, rmap.axes, strict=True):
                g.create_dataset(p, data=v).attrs["units"] = parameter_unit(p)

    atomic_write(path, write)


def read_map(path) -> tuple[RobustnessMap, str]:
    """Read a map written by :func:`write_map`; returns it and the scenario YAML.

    Raises
    ------
    ResultError
        Not readable, or not the robustness layout (the message names the item).
    """
    import h5py

    from ..robustness import RobustnessMap
    from .checked import attr_text, dataset, fail

    path = Path(path)
    with result_errors(path), h5py.File(path, "r") as f:
        paths = tuple(p.strip() for p in attr_text(f.attrs, "paths", path).split(","))
        axes_g = f.get("axes")
        if not isinstance(axes_g, h5py.Group):
            raise fail(path, "/axes", "missing")
        if not 1 <= len(paths) <= 2 or len(set(paths)) != len(paths):
            raise fail(path, "attribute paths", f"names {len(paths)} axes; one or two")
        axes = tuple(np.asarray(dataset(axes_g, p, path, ndim=(1,), finite=True), dtype=float)
                     for p in paths)
        rho = np.asarray(dataset(f, "rho", path, ndim=(len(paths),)), dtype=float)
        if rho.shape != tuple(a.size for a in axes) or rho.size == 0:
            raise fail(path, "/rho", f"has shape {rho.shape}; the axes give "
                       f"{tuple(a.size for a in axes)}")
        if np.isinf(rho).any() or (rho < 0).any():
            raise fail(path, "/rho", "holds a negative or infinite spectral radius")
        return (RobustnessMap(paths=paths, axes=axes, rho=rho),
                attr_text(f.attrs, "config_yaml", path, default=""))
