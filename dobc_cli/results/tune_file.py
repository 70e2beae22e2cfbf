"""``tune.h5``: every trial of a ``dobc tune`` study and the validation, written atomically,
read back (:func:`open_tune`) and summarised for ``dobc show``.

Layout::

    /            attrs: kind = "tune", config_yaml, name, controller, sampler, objectives
                 (JSON: the "<statistic>_<metric>" names), directions (JSON), paths (JSON: the
                 tuned dotted paths), n_trials, n_complete, n_pruned, n_failed, best (JSON: the
                 best trial numbers; the Pareto front with two objectives), dobc_version,
                 created_utc
    /trials/<column>       one row per trial, by trial number: number, state (complete,
                           pruned, failed, interrupted), reason, n_flown, n_diverged,
                           divergence_rate, divergence_high, disk_margin, predicted_tilt,
                           duration_s, objective_0 (, objective_1), and param:<path> (the
                           sampled value: the scenario value, the factor on it with scale
                           -- units "factor" --, JSON text for a choice); each with a units
                           attribute
    /seeds/tuning, /seeds/validation
    /validation            attrs: labels (JSON: the labels in their order)
    /validation/<label>    attrs: stats (JSON: the statistics of ``dobc run`` on the
                           validation seeds: divergence_rate with its interval, <stat>_<metric>)

Plain data in, plain data out: this module knows the file, not optuna.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ResultError

__all__ = ["StoredTune", "open_tune", "show_tune", "write_tune"]

#: Units of the fixed trial columns.
COLUMN_UNITS = {"number": "-", "state": "", "reason": "", "n_flown": "-", "n_diverged": "-",
                "divergence_rate": "-", "divergence_high": "-", "disk_margin": "-",
                "predicted_tilt": "rad", "duration_s": "s"}


def write_tune(path: Path, *, attrs: Mapping[str, Any], columns: Mapping[str, Sequence],
               units: Mapping[str, str], seeds: Mapping[str, Sequence[int]],
               validation: Mapping[str, Mapping[str, float]]) -> None:
    """Write ``tune.h5`` atomically (temporary file, then one rename)."""
    import h5py

    from .layout import atomic_write

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as f:
            for k, v in attrs.items():
                f.attrs[k] = v
            g = f.create_group("trials")
            for name, col in columns.items():
                arr = np.asarray(col)
                if arr.dtype.kind in "OUS":
                    arr = np.asarray([str(x) for x in col], dtype=h5py.string_dtype())
                ds = g.create_dataset(name, data=arr)
                ds.attrs["units"] = units.get(name, "")
            s = f.create_group("seeds")
            for name, v in seeds.items():
                s.create_dataset(name, data=np.asarray(v, dtype=np.int64))
            val = f.create_group("validation")
            val.attrs["labels"] = json.dumps(list(validation))  # HDF5 lists groups sorted
            for label, st in validation.items():
                val.create_group(label).attrs["stats"] = json.dumps(
                    {k: (v if math.isfinite(v) else None) for k, v in st.items()})

    atomic_write(Path(path), write)


@dataclass(frozen=True)
class StoredTune:
    """A ``tune.h5`` read back.

    Attributes
    ----------
    attrs : dict
        The root attributes (JSON ones decoded).
    trials : dict of str to ndarray
        The trial columns (see the module docstring), by trial number.
    units : dict of str to str
    seeds : dict of str to ndarray
        ``tuning`` and ``validation``.
    validation : dict of str to dict of str to float
        Statistics per label (NaN where stored as null).
    """

    attrs: dict
    trials: dict[str, np.ndarray]
    units: dict[str, str]
    seeds: dict[str, np.ndarray]
    validation: dict[str, dict[str, float]]

    @property
    def paths(self) -> list[str]:
        """The tuned dotted paths."""
        return list(self.attrs["paths"])

    @property
    def objectives(self) -> list[str]:
        """The objective names (``p95_tail_max_xyz``, ...)."""
        return list(self.attrs["objectives"])

    def best(self) -> list[dict]:
        """The best trials: ``number``, ``values`` and ``params`` (by path) of each."""
        nums = list(self.trials["number"])
        out = []
        for b in self.attrs["best"]:
            i = nums.index(b)
            out.append({"number": int(b),
                        "values": [float(self.trials[f"objective_{k}"][i])
                                   for k in range(len(self.objectives))],
                        "params": {p: _value(self.trials[f"param:{p}"][i]) for p in self.paths}})
        return out


def _value(v: Any) -> Any:
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, str):
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v.item() if hasattr(v, "item") else v


def open_tune(path: str | Path) -> StoredTune:
    """Read a ``tune.h5``.

    Raises
    ------
    ResultError
        Missing, unreadable or not the tune layout.
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ResultError(f"{path}: no such file")
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("kind") != "tune" or not isinstance(f.get("trials"), h5py.Group):
                raise ResultError(f"{path}: not a dobc tune.h5 file")
            attrs = {}
            for k, v in f.attrs.items():
                v = v.decode() if isinstance(v, bytes) else v
                if k in ("objectives", "directions", "paths", "best"):
                    v = json.loads(str(v))
                attrs[k] = v.item() if hasattr(v, "item") else v
            trials, units = {}, {}
            for k, ds in f["trials"].items():
                a = ds[()]
                if a.dtype.kind == "O":
                    a = np.asarray([x.decode() if isinstance(x, bytes) else x for x in a],
                                   dtype=object)
                trials[k] = a
                units[k] = str(ds.attrs.get("units", ""))
            seeds = {k: ds[()] for k, ds in f["seeds"].items()}
            val = f["validation"]
            validation = {
                label: {k: (math.nan if v is None else float(v))
                        for k, v in json.loads(str(val[label].attrs["stats"])).items()}
                for label in json.loads(str(val.attrs.get("labels", "[]")))}
    except OSError as e:
        raise ResultError(f"{path}: not a readable HDF5 file ({e})") from None
    except (KeyError, ValueError) as e:
        raise ResultError(f"{path}: incomplete tune.h5 ({e})") from None
    return StoredTune(attrs=attrs, trials=trials, units=units, seeds=seeds,
                      validation=validation)


def _label(path: str, unit: str) -> str:
    """``path [unit]`` (``factor``: the value multiplies the scenario's)."""
    return f"{path} [{unit}]" if unit else path


def _g(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.4g}"


def show_tune(path: Path):
    """The validation table of a ``tune.h5`` (one row per design: the tuned one and each
    controller's untuned baseline), the best parameters and the trial counts in the notes."""
    from ..metrics import metric_label
    from .show import Shown

    st = open_tune(path)
    a = st.attrs
    objs = st.objectives
    heading = (f"{path}: tune {a.get('name', '')!r}, controller {a['controller']}, "
               f"{int(a['n_trials'])} trials ({int(a['n_complete'])} complete, "
               f"{int(a['n_pruned'])} pruned, {int(a['n_failed'])} failed), sampler "
               f"{a['sampler']}, {st.seeds['tuning'].size} seeds per trial; validation on "
               f"{st.seeds['validation'].size} unseen seeds")
    stat_cols = list(dict.fromkeys([*objs, "p50_tail_max_xyz", "p95_tail_max_xyz"]))
    cols = ["design", "n_seeds", "divergence_rate [-] (95 %)",
            *(metric_label(c) for c in stat_cols)]
    rows = []
    for label, s in st.validation.items():
        rows.append([label, str(int(s.get("n_seeds", 0))),
                     f"{_g(s['divergence_rate'])} [{_g(s['divergence_rate_low'])}, "
                     f"{_g(s['divergence_rate_high'])}]",
                     *(_g(s.get(c, math.nan)) for c in stat_cols)])
    notes = []
    for b in st.best():
        vals = ", ".join(f"{o} {_g(v)}" for o, v in zip(objs, b["values"], strict=True))
        par = ", ".join(f"{_label(p, st.units.get(f'param:{p}', ''))} = {_g(v)}"
                        if isinstance(v, float) else f"{p} = {json.dumps(v)}"
                        for p, v in b["params"].items())
        notes.append(f"best trial {b['number']} ({vals} on the tuning seeds): {par}")
    if not st.best():
        notes.append("no trial completed (every one was pruned or failed): no best design")
    if not rows:
        notes.append("no validation (no tune.validation_seeds)")
    return Shown("tune", heading, cols, rows, notes)
