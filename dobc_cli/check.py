"""``dobc check``: scenario ``expect`` bounds as a regression gate.

Each scenario is simulated over its seeds (no files written), its metrics compared with its
bounds, and one row per (scenario, controller, bound) reported. A scenario with no bounds is
reported and counts as neither pass nor fail.

A diverged flight is not a score. One realisation: a run whose status differs from the
expected one (``ok`` unless ``expect.status`` says ``diverged``) fails, and so does every bound
on a diverged flight (its value reads "diverged at t = ... s"). With ``seeds``:

* ``divergence_rate: {max: ...}`` bounds the fraction of diverged realisations; without one,
  the status row asks for none diverged (``ok``) or all (``diverged``);
* a statistic (``p95_tail_max_xyz``, ``mean_rmse_xyz``, ...) is over the realisations that did
  not diverge (NaN, so failing, when none survived);
* a plain metric bound must hold in *every* realisation that did not diverge; the value shown
  is the worst one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ConfigError, DesignError, one_line


@dataclass(frozen=True)
class Row:
    """One compared bound. ``kind`` is ``"max"``, ``"min"`` or ``"status"``."""

    scenario: str
    controller: str
    metric: str
    kind: str
    bound: float | str
    value: float | str
    passed: bool
    margin: float  # relative distance to the bound, positive inside [-]
    source: str


@dataclass(frozen=True)
class FileReport:
    """Result of checking one scenario file."""

    path: str
    rows: tuple[Row, ...] = ()
    error: str = ""  # non-empty: the file is invalid (exit 2)
    seconds: float = 0.0
    warnings: tuple[str, ...] = ()  # the advisor's warnings (with --strict: exit 2)


def scenario_files(paths: Iterable[str | Path]) -> list[Path]:
    """Expand files and directories (recursively: ``*.yaml``, ``*.yml``) in sorted order.

    Raises
    ------
    ConfigError
        A path that does not exist, or a directory without scenario files.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted([*p.rglob("*.yaml"), *p.rglob("*.yml")])
            if not found:
                raise ConfigError(f"{p}: directory holds no scenario files (*.yaml)")
            out += found
        elif p.exists():
            out.append(p)
        else:
            raise ConfigError(f"{p}: no such file or directory")
    seen, unique = set(), []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique


def _margin(kind: str, bound: float, value: float) -> float:
    if not math.isfinite(value):
        return -math.inf
    scale = abs(bound) if bound != 0 else 1.0
    return (bound - value) / scale if kind == "max" else (value - bound) / scale


def _holds(kind: str, bound: float, v: float) -> bool:
    return not math.isnan(v) and (v <= bound if kind == "max" else v >= bound)


def compare(scenario, mc, source: str) -> list[Row]:
    """Compare a :class:`~dobc_cli.montecarlo.MonteCarlo` outcome with ``expect``."""
    from .results.tables import diverged_text, rate_text
    from .scenario import DIVERGENCE_RATE, split_statistic

    rows: list[Row] = []
    exp = scenario.expect
    many = scenario.seeds is not None
    bounds_of = {**exp.controllers(), **scenario.plugin_bounds()}
    for ctrl, tab in mc.tables.items():
        want = exp.status.get(ctrl, "ok")
        if many:
            if DIVERGENCE_RATE in bounds_of.get(ctrl, {}):
                continue  # the rate bound decides
            k, n = tab.n_diverged, len(tab.status)
            ok = k == (0 if want == "ok" else n)
            rows.append(Row(scenario.name, ctrl, "status", "status", f"{want} (every seed)",
                            f"diverged {rate_text(tab.statistics())}", ok,
                            0.0 if ok else -math.inf, source))
        else:
            status = tab.status[0]
            rows.append(Row(scenario.name, ctrl, "status", "status", want, status,
                            status == want, 0.0 if status == want else -math.inf, source))
    for ctrl, bounds in bounds_of.items():
        tab = mc.tables[ctrl]
        stats = tab.statistics()
        alive = np.array([s == "ok" for s in tab.status])
        for name, b in bounds.items():
            stat, metric = split_statistic(name)
            for kind, bound in (("min", b.min), ("max", b.max)):
                if bound is None:
                    continue
                shown: float | str
                label = name
                if stat is not None:
                    v = stats[name]
                    shown = v
                    if stat == DIVERGENCE_RATE:
                        shown = rate_text(stats)
                elif not many:
                    v = tab.metrics[metric][0]
                    shown = v if alive[0] else diverged_text(float(tab.diverged_at[0]),
                                                             tab.reasons[0])
                else:
                    vals = tab.metrics[metric][alive]
                    v = (float(vals.max() if kind == "max" else vals.min()) if vals.size
                         else math.nan)
                    shown = v
                    label = f"{name} (all {vals.size} ok)"
                ok = _holds(kind, bound, v)
                rows.append(Row(scenario.name, ctrl, label, kind, bound, shown, ok,
                                _margin(kind, bound, v), source))
    return rows


def check_file(path: str | Path, workers: int | None = None, strict: bool = False
               ) -> FileReport:
    """Load, simulate (every seed) and compare one scenario file (never raises for a bad
    file); ``workers`` as in :func:`~dobc_cli.montecarlo.run_seeds`.

    With ``strict`` the advisor runs first; a scenario it warns about is not simulated and its
    report carries the warnings (one ``warning: FILE: CODE: message`` line each).
    """
    import time

    from .montecarlo import run_seeds
    from .scenario import load_scenario

    t0 = time.perf_counter()
    try:
        sc = load_scenario(path)
        if strict:
            from .advise import WARNING, advise
            from .design import design_for

            warns = tuple(f"{f.severity}: {path}: {f.code}: {f.message}"
                          for f in advise(sc, design_for(sc)) if f.severity == WARNING)
            if warns:
                return FileReport(str(path), warnings=warns, seconds=time.perf_counter() - t0)
        mc = run_seeds(sc, workers=workers)
    except ConfigError as e:
        return FileReport(str(path), error=one_line(str(e)), seconds=time.perf_counter() - t0)
    except DesignError as e:
        from .scenario import locate

        where = locate(path, e.path) if e.path else str(path)
        return FileReport(str(path), error=one_line(f"{where}: {e.path}: {e}"),
                          seconds=time.perf_counter() - t0)
    rows = compare(sc, mc, str(path))
    return FileReport(str(path), tuple(rows), seconds=time.perf_counter() - t0)


def _check_one_process(path: str, strict: bool = False) -> FileReport:
    return check_file(path, workers=1, strict=strict)  # already one of several processes


def check_files(paths: Sequence[Path], executor: Executor | None = None, *,
                strict: bool = False) -> list[FileReport]:
    """Check every file, in order; in parallel when an executor is given (``strict``: see
    :func:`check_file`)."""
    if executor is None:
        return [check_file(p, strict=strict) for p in paths]
    return list(executor.map(_check_one_process, [str(p) for p in paths],
                             [strict] * len(paths)))


def exit_code(reports: Sequence[FileReport]) -> int:
    """2 if any file is invalid, else 1 if any bound failed, else 0."""
    if any(r.error for r in reports):
        return 2
    if any(not row.passed for r in reports for row in r.rows):
        return 1
    return 0


def junit_xml(reports: Sequence[FileReport]) -> str:
    """JUnit XML: one testsuite per file, one testcase per bound."""
    from xml.etree import ElementTree as ET

    root = ET.Element("testsuites", name="dobc check")
    for rep in reports:
        fails = sum(not r.passed for r in rep.rows)
        suite = ET.SubElement(root, "testsuite", name=rep.path, tests=str(max(1, len(rep.rows))),
                              failures=str(fails), errors=str(int(bool(rep.error))),
                              time=f"{rep.seconds:.3f}")
        if rep.error:
            case = ET.SubElement(suite, "testcase", classname=rep.path, name="load")
            ET.SubElement(case, "error", message=rep.error)
            continue
        for r in rep.rows:
            case = ET.SubElement(suite, "testcase", classname=f"{r.scenario}.{r.controller}",
                                 name=f"{r.metric} {r.kind} {r.bound}")
            if not r.passed:
                ET.SubElement(case, "failure",
                              message=f"{r.metric} = {r.value} violates {r.kind} {r.bound}")
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def run_checks(files: Sequence[Path], *, jobs: int = 1, strict: bool = False
               ) -> list[FileReport]:
    """Check ``files``, in ``jobs`` processes when there are several files."""
    if jobs > 1 and len(files) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(jobs, len(files))) as ex:
            return check_files(files, ex, strict=strict)
    return check_files(files, strict=strict)


def unbounded(reports: Sequence[FileReport]) -> list[str]:
    """Valid files that bound no metric (status rows only): a gate that cannot fail."""
    return [r.path for r in reports if not r.error and all(row.kind == "status" for row in r.rows)]


def gate_exit_code(reports: Sequence[FileReport], *, strict: bool = False,
                   require_bounds: bool = False) -> int:
    """``dobc check``'s exit code: :func:`exit_code`; 2 with ``strict`` when the advisor
    warned; 1 with ``require_bounds`` when a file bounds nothing (and nothing else failed)."""
    code = exit_code(reports)
    if strict and any(r.warnings for r in reports):
        code = 2
    return 1 if code == 0 and require_bounds and unbounded(reports) else code


def _fmt(v: object) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _metric_with_unit(name: str) -> str:
    """``name [unit]`` (the name alone when it has none)."""
    from .metrics import metric_unit

    try:
        return f"{name} [{metric_unit(name)}]"
    except KeyError:
        return name


def report_table(reports: Sequence[FileReport], *, strict: bool = False
                 ) -> tuple[object, list[str], list[str]]:
    """The gate's report: a rich table (one row per bound; names escaped, they come from
    files), the lines for standard output (notes, the count) and those for standard error
    (invalid files, advisor warnings, files without bounds; with ``strict``, that the
    warnings fail the gate)."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"dobc check: {len(reports)} scenario file(s)")
    for col in ("scenario", "controller", "metric", "bound", "value", "result", "margin"):
        table.add_column(col, justify="right" if col in ("bound", "value", "margin") else "left")
    for rep in reports:
        stem = escape(one_line(Path(rep.path).stem))
        if rep.error:
            table.add_row(escape(one_line(rep.path)), "-", "-", "-", "-", "[red]INVALID[/red]",
                          "-")
            continue
        if rep.warnings and not rep.rows:
            table.add_row(stem, "-", "(advisor warnings)", "-", "-", "[red]STRICT[/red]", "-")
            continue
        if not rep.rows or all(r.kind == "status" for r in rep.rows):
            table.add_row(stem, "-", "(no bounds)", "-", "-", "[yellow]none[/yellow]", "-")
        for r in rep.rows:
            bound = r.bound if r.kind == "status" else f"{r.kind} {_fmt(r.bound)}"
            res = "[green]pass[/green]" if r.passed else "[red]FAIL[/red]"
            margin = "-" if r.kind == "status" else (
                f"{r.margin:+.0%}" if abs(r.margin) < 10 else ("< -999%" if r.margin < 0
                                                               else "> +999%"))
            metric = r.metric if r.kind == "status" else _metric_with_unit(r.metric)
            table.add_row(escape(r.scenario), r.controller, escape(metric), escape(str(bound)),
                          _fmt(r.value), res, margin)
    notes, errors = [], []
    if any(" ok)" in row.metric for r in reports for row in r.rows):
        notes.append("a plain metric bound on a multi-seed scenario must hold in each "
                     "realisation that did not diverge (value: the worst of them)")
    for rep in reports:
        if rep.error:
            errors.append(f"error: {one_line(rep.error)}")
        errors.extend(rep.warnings)
    free = unbounded(reports)
    if free:
        errors.append(one_line(f"{len(free)} file(s) without metric bounds: {', '.join(free)}"))
    n_rows = sum(len(r.rows) for r in reports)
    n_fail = sum(not row.passed for r in reports for row in r.rows)
    n_bad = sum(bool(r.error) for r in reports)
    notes.append(f"dobc check: {n_rows - n_fail} of {n_rows} bounds held, {n_fail} violated, "
                 f"{n_bad} invalid file(s)")
    if strict and any(r.warnings for r in reports):
        errors.append(f"error: --strict: {sum(len(r.warnings) for r in reports)} advisor "
                      "warning(s)")
    return table, notes, errors
