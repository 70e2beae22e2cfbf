"""``dobc compare``: several result files side by side.

One flight per file (its primary controller, the first of its scenario, or the one named) is
overlaid in ``compare_tracking.png`` and ``compare_error.png`` (the conventions of
:mod:`dobc_cli.plots.flight`: one colour per run, the reference black and dashed), and their metrics
are tabulated with units (``compare.csv``; :func:`comparison_table` for the terminal). A diverged
flight is not a score: its metric cells read "-" and its status "diverged at t = ... s
(reason)". A multi-seed run is compared by its statistics over the realisations that did not
diverge (p50 / p95 per metric, the divergence rate with its Wilson 95 % interval) and its
|e_xyz| band is shaded in ``compare_error.png``. Runs whose references differ are refused unless
the caller allows it: a tracking error is only comparable on the same reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from rich.markup import escape

from ..errors import ConfigError, ResultError

#: References equal to this (absolute, [m] / [rad]) are "the same reference".
REFERENCE_TOL = 1e-9


@dataclass(frozen=True)
class Compared:
    """The runs of a comparison, in the order given.

    Attributes
    ----------
    labels : tuple of str
    paths : tuple of Path
    controllers : tuple of str
        The controller taken from each file.
    flights : tuple
        SimResult-like views (``t, r, y, u, v, v_hat, wind, status, diverged_at``).
    metrics : tuple of dict
        Metric name -> value of each flight.
    same_reference : bool
    statistics : tuple of dict
        Monte Carlo statistics of each run (empty for single-seed runs).
    bands : tuple
        Per run, ``(exyz_band (N+1, 3) [m], realisations)`` of a multi-seed run, else None.
    """

    labels: tuple[str, ...]
    paths: tuple[Path, ...]
    controllers: tuple[str, ...]
    flights: tuple
    metrics: tuple[dict, ...]
    same_reference: bool
    statistics: tuple[dict, ...] = ()
    bands: tuple = ()
    #: Per run, ``(seeds (K,), |e_xyz| (K, N+1))`` of its first diverged realisations, or None.
    diverged: tuple = ()

    def multi_seed(self, i: int) -> bool:
        """Whether run ``i`` is a multi-seed run (compared by its statistics)."""
        return bool(self.statistics) and self.statistics[i].get("n_seeds", 1) > 1


def _flight(run) -> SimpleNamespace:
    """A SimResult-like view of a :class:`~dobc_cli.results.stored.StoredRun` (for the plots)."""
    return SimpleNamespace(**run.arrays, status=run.status, diverged_at=run.diverged_at,
                           diverged_reason=run.diverged_reason, controller=run.controller,
                           saturated=run.arrays.get("saturated"), seed=run.attrs.get("seed"))


#: Keys of a stored scenario that never tell two runs apart in a label.
_NOT_DISTINGUISHING = ("name", "description", "output", "expect")
#: At most this many distinguishing settings are named in a label.
LABEL_KEYS = 3


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    """A nested mapping as ``dotted.key -> value`` (lists are values)."""
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def _value_text(v: Any) -> str:
    """A setting as the user would type it after ``--set key=``."""
    import json

    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_value_text(x) for x in v) + "]"
    return v if isinstance(v, str) else json.dumps(v)


def overrides_of(config_yaml: str, run_dir: Path | None = None) -> list[str]:
    """The ``--set`` items a run was made with (the header of the config.yaml beside it), if
    any."""
    if run_dir is None or not (run_dir / "config.yaml").is_file():
        return []
    try:
        text = (run_dir / "config.yaml").read_text(encoding="utf-8")[:100_000]
    except (OSError, UnicodeDecodeError):
        return []
    out = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        if line.startswith("#   --set "):
            out.append(line[len("#   --set "):].strip())
    return out


def distinguishing(configs: list[str], overrides: list[list[str]]) -> list[list[str]]:
    """Per run, the settings that tell it apart from the others: its ``--set`` items that are
    not common to every run, else the keys whose stored values differ between the runs
    (``design.Ro=0.0001``); at most :data:`LABEL_KEYS` each (then ``+N more``)."""
    import yaml

    common = set.intersection(*(set(o) for o in overrides)) if overrides else set()
    own = [[o for o in ov if o not in common and o.split("=", 1)[0].split(".")[0]
            not in _NOT_DISTINGUISHING] for ov in overrides]
    if not all(own):
        flats = []
        for text in configs:
            try:
                doc = yaml.safe_load(text)
            except yaml.YAMLError:
                doc = {}
            flats.append(_flat(doc if isinstance(doc, dict) else {}))
        keys = [k for k in dict.fromkeys(k for f in flats for k in f)
                if k.split(".")[0] not in _NOT_DISTINGUISHING
                and len({repr(f.get(k)) for f in flats}) > 1]
        own = [[f"{k}={_value_text(f.get(k))}" for k in keys] for f in flats]
    return [o[:LABEL_KEYS] + ([f"+{len(o) - LABEL_KEYS} more"] if len(o) > LABEL_KEYS else [])
            for o in own]


def _labels(paths: list[Path], names: list[str], given: list[str] | None,
            settings: list[list[str]] | None = None) -> list[str]:
    if given:
        if len(given) != len(paths):
            raise ConfigError(f"--label: {len(given)} given for {len(paths)} result files "
                              "(one per file, in order)")
        if len(set(given)) != len(given):
            raise ConfigError(f"--label: labels must differ (got {given})")
        return list(given)
    out = list(names)
    if len(set(out)) < len(out) and settings and all(settings):
        # The same scenario twice: tell them apart by what was changed (design.Ro=0.0001).
        out = [f"{n} ({', '.join(s)})" for n, s in zip(names, settings, strict=True)]
    if len(set(out)) < len(out):  # nothing to tell them apart by but the directory
        out = [f"{n} ({p.parent.name or p.stem})" for n, p in zip(names, paths, strict=True)]
    if len(set(out)) < len(out):
        out = [f"{o} #{k + 1}" for k, o in enumerate(out)]
    return out


def reference_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b| of two references (inf when their shapes differ)."""
    if a.shape != b.shape:
        return float("inf")
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def load_compared(paths: list[Path], *, labels: list[str] | None = None,
                  controller: str | None = None, allow_different_references: bool = False
                  ) -> Compared:
    """Read the flights to compare.

    Raises
    ------
    ResultError
        A file is not a result, or lacks the named controller.
    ConfigError
        References differ (and that is not allowed), or bad labels.
    """
    from .layout import result_errors
    from .stored import open_result

    if len(paths) < 2:
        raise ConfigError("compare: give at least two result files")
    flights, metrics, stats, ctrls, names, bands, diverged = [], [], [], [], [], [], []
    configs, overrides = [], []
    for p in paths:
        stored = open_result(Path(p))
        configs.append(stored.config_yaml)
        overrides.append(overrides_of(stored.config_yaml, Path(p).parent))
        c = controller or next(iter(stored.runs))
        if c not in stored.runs:
            raise ResultError(f"{p}: no controller {c!r} (has {', '.join(stored.runs)})")
        flights.append(_flight(stored.runs[c]))
        metrics.append(dict(stored.runs[c].metrics))
        stats.append(dict(stored.runs[c].statistics))
        with result_errors(Path(p)):
            bands.append(_band(Path(p), c))
            diverged.append(_diverged(Path(p), c))
        ctrls.append(c)
        names.append(stored.name + ("" if controller else f" {c}"))
    same = True
    for p, f in zip(paths[1:], flights[1:], strict=True):
        diff = reference_difference(flights[0].r, f.r)
        if diff > REFERENCE_TOL:
            same = False
            if not allow_different_references:
                what = ("has a different number of samples" if diff == float("inf")
                        else f"differs by up to {diff:.3g}")
                raise ConfigError(f"{p}: its reference {what} from {paths[0]}'s; pass "
                                  "--allow-different-references to compare anyway")
    settings = distinguishing(configs, overrides) if not labels else None
    return Compared(labels=tuple(_labels([Path(p) for p in paths], names, labels, settings)),
                    paths=tuple(Path(p) for p in paths), controllers=tuple(ctrls),
                    flights=tuple(flights), metrics=tuple(metrics), same_reference=same,
                    statistics=tuple(stats), bands=tuple(bands), diverged=tuple(diverged))


def _band(path: Path, controller: str) -> tuple[np.ndarray, int] | None:
    """``(exyz_band, realisations)`` of a multi-seed run's controller (None without a band)."""
    import h5py

    with h5py.File(path, "r") as f:
        d = f.get(f"runs/{controller}/seeds/exyz_band")
        if not isinstance(d, h5py.Dataset):
            return None
        return np.asarray(d[()]), int(d.attrs.get("realisations", 0))


def _diverged(path: Path, controller: str) -> tuple[np.ndarray, np.ndarray] | None:
    """``(seeds, |e_xyz|)`` of a multi-seed run's stored diverged realisations (None if none)."""
    import h5py

    with h5py.File(path, "r") as f:
        d = f.get(f"runs/{controller}/seeds/exyz_diverged")
        if not isinstance(d, h5py.Dataset):
            return None
        return np.asarray(d.attrs.get("seeds", [])), np.atleast_2d(np.asarray(d[()]))


def _unit(name: str) -> str:
    from ..metrics import metric_unit

    try:
        return metric_unit(name)
    except KeyError:  # a count or other statistic that is not of a metric
        return "-"


def _metric_keys(cmp: Compared) -> list[str]:
    """Every metric of the runs, in the documented order, then any other name."""
    from ..scenario import metric_names

    present = set().union(*(m.keys() for m in cmp.metrics))
    return [k for k in metric_names() if k in present] + sorted(present - set(metric_names()))


def status_text(flight) -> str:
    """``ok`` or ``diverged at t = ... s (reason)`` of one compared flight."""
    from .tables import diverged_text

    if flight.status == "ok":
        return "ok"
    return diverged_text(float(flight.diverged_at), str(flight.diverged_reason or ""))


def metric_rows(cmp: Compared) -> list[tuple[str, str, list[float]]]:
    """``(metric, unit, values per run)`` in the documented metric order (NaN for a diverged
    flight: not a score), then the Monte Carlo statistics (``<name> (seeds)``) of multi-seed
    runs."""

    rows = [(k, _unit(k), [float(m.get(k, np.nan)) if f.status == "ok" else np.nan
                           for m, f in zip(cmp.metrics, cmp.flights, strict=True)])
            for k in _metric_keys(cmp)]
    stat_keys = sorted(set().union(set(), *(s.keys() for s in cmp.statistics)))
    for k in stat_keys:
        vals = []
        for s in cmp.statistics:
            try:
                vals.append(float(s.get(k, np.nan)))
            except (TypeError, ValueError):
                vals.append(np.nan)
        rows.append((f"{k} (seeds)", _unit(k), vals))
    return rows


def comparison_table(cmp: Compared) -> Any:
    """The side-by-side table of a comparison (a rich Table): per run its controller, each
    metric with its unit ("-" for a diverged flight, "n/a" where the metric does not apply;
    ``p50 / p95`` over the realisations that did not diverge for a multi-seed run, with its
    divergence rate) and its status."""
    from rich.table import Table

    from ..errors import one_line
    from .tables import metric_cell, rate_text, stat_cell

    many = [cmp.multi_seed(i) for i in range(len(cmp.labels))]
    title = "compare"
    if any(many):
        title += ": multi-seed runs as p50 / p95 over the realisations that did not diverge"
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("unit")
    for lab in cmp.labels:
        table.add_column(escape(one_line(lab)), justify="right")
    table.add_row("controller", "", *(escape(one_line(c)) for c in cmp.controllers))
    if any(many):
        table.add_row("diverged [95% CI]", "-", *(
            rate_text(cmp.statistics[i]) if many[i] else
            ("0/1" if cmp.flights[i].status == "ok" else "1/1") for i in range(len(many))))
    for k in _metric_keys(cmp):
        cells = []
        for i, (m, f) in enumerate(zip(cmp.metrics, cmp.flights, strict=True)):
            cells.append(stat_cell(cmp.statistics[i], k) if many[i]
                         else metric_cell(float(m.get(k, np.nan)), f.status == "ok"))
        table.add_row(escape(one_line(k)), escape(_unit(k)), *cells)
    table.add_row("status" + (" (shown flight)" if any(many) else ""), "",
                  *(escape(one_line(status_text(f))) for f in cmp.flights))
    return table


def _csv_cell(v: float, scored: bool) -> str:
    """A metric in compare.csv: "-" for a diverged flight, "n/a" where it does not apply."""
    from .tables import metric_cell

    cell = metric_cell(v, scored)
    return cell if cell in ("-", "n/a") else repr(v)


def _legend_of(cmp: Compared, i: int) -> str:
    """A run's legend: its label, and for a multi-seed run the seed drawn and the fraction of
    its realisations that diverged (``wind dobc, seed 23 (diverged 15/20)``)."""
    label = cmp.labels[i]
    if not cmp.multi_seed(i):
        return label
    st = cmp.statistics[i]
    n = int(st.get("n_seeds", 0))
    k = round(float(st.get("divergence_rate", 0.0)) * n)
    seed = getattr(cmp.flights[i], "seed", None)
    return f"{label}{f', seed {seed}' if seed is not None else ''} (diverged {k}/{n})"


def run_colours(controllers: tuple[str, ...]) -> list[str]:
    """One colour per compared run: its controller's (DOBC blue, PID green, LQR red) for the
    first run of each controller, then shades of the same hue (so a DOBC is always a blue)."""
    from ..plots.colours import controller_shade

    seen: dict[str, int] = {}
    out = []
    for i, c in enumerate(controllers):
        k = seen.get(c, 0)
        seen[c] = k + 1
        out.append(controller_shade(c, k, i))
    return out


def write_comparison(cmp: Compared, out_dir: Path) -> list[Path]:
    """Write ``compare_tracking.png``, ``compare_error.png`` and ``compare.csv`` all or
    nothing (:class:`~dobc_cli.results.layout.StagingDirectory`): a failure leaves the previous
    comparison as it was.

    Raises
    ------
    ResultError
        A file's series cannot be drawn (a forged or foreign file); nothing is written.
    """
    import csv
    import io

    from ..errors import one_line
    from ..plots.flight import Drawn, error_figure, tracking_figure
    from .layout import StagingDirectory, atomic_write_text

    out_dir = Path(out_dir)
    colours = run_colours(cmp.controllers)
    runs = {lab: Drawn(f, legend=_legend_of(cmp, i), colour=col)
            for i, (lab, f, col) in enumerate(zip(cmp.labels, cmp.flights, colours,
                                                 strict=True))}
    note = "" if cmp.same_reference else " (references differ: the first run's is drawn)"
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["metric", "unit", *cmp.labels])
    w.writerow(["controller", "", *cmp.controllers])
    w.writerow(["status", "", *(status_text(f) for f in cmp.flights)])
    for k, unit, vals in metric_rows(cmp):
        if k.endswith(" (seeds)"):  # statistics: NaN when no realisation survived
            w.writerow([k, unit, *(repr(v) for v in vals)])
        else:
            w.writerow([k, unit, *(_csv_cell(v, f.status == "ok")
                                   for v, f in zip(vals, cmp.flights, strict=True))])
    staged = StagingDirectory(out_dir)
    with staged as stage:
        try:
            tracking_figure(runs, stage / "compare_tracking.png", f"compare{note}")
            error_figure(runs, stage / "compare_error.png", "compare",
                         {lab: b for lab, b in zip(cmp.labels, cmp.bands, strict=False)
                          if b is not None},
                         {lab: d for lab, d in zip(cmp.labels, cmp.diverged, strict=False)
                          if d is not None})
        except (ValueError, TypeError, IndexError, KeyError, AttributeError) as e:
            raise ResultError(f"{', '.join(str(p) for p in cmp.paths)}: cannot draw the "
                              f"comparison ({one_line(str(e))}); not in dobc's result layout? "
                              "nothing was written") from None
        atomic_write_text(stage / "compare.csv", buf.getvalue())
        staged.commit()
    return [out_dir / n for n in ("compare_tracking.png", "compare_error.png", "compare.csv")]
