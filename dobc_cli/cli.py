"""The ``dobc`` command line: thin typer commands over the library.

Exit codes: 0 ok; 2 invalid input (scenario file, override, path, design); 3 a simulation
diverged (results are still written and say so). Heavy modules (scipy, control, numba,
matplotlib, h5py) are imported inside the commands, so ``dobc --help`` starts fast.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from . import __version__
from .errors import ConfigError, DesignError, DobcError, one_line

EXIT_OK, EXIT_INVALID, EXIT_DIVERGED = 0, 2, 3

app = typer.Typer(
    name="dobc",
    help="Disturbance-observer-based state-feedback control (DOBC) of quadrotors: "
    "design, simulate, sweep and check scenarios.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain (click) help: rendering it with rich costs ~0.1 s of imports on every --help.
    rich_markup_mode=None,
)

SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", metavar="KEY=VALUE",
                 help="Override a scenario value before validation, e.g. plant.mass_scale=0.7 "
                 "(repeatable; the value is read as YAML)."),
]


def _fail(err: Exception, code: int = EXIT_INVALID) -> typer.Exit:
    typer.echo(f"error: {one_line(str(err))}", err=True)
    return typer.Exit(code)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"dobc {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """dobc: an experiment runner for DOBC of quadrotors."""


class _Errors:
    """The one place the project's errors become one ``error:`` line and exit code 2.

    ``with _Errors(config) as err:`` around a command's library calls; ``err.load`` reads the
    scenario and keeps where each key came from, so a :class:`DesignError` names
    ``file:line: key`` without reading the file again. An ``OSError`` (a full disk) becomes
    ``writing`` plus its reason when the block writes files; anything else is a bug and keeps
    its traceback.
    """

    def __init__(self, config: Path | None = None, *, writing: str | None = None) -> None:
        self.config = config
        self.writing = writing
        self.source = None

    def load(self, overrides: list[str] | None):
        """Load ``config`` with ``--set`` overrides (a validated Scenario)."""
        from .scenario import load_with_source

        sc, self.source = load_with_source(self.config, overrides or ())
        return sc

    def __enter__(self) -> _Errors:
        return self

    def __exit__(self, kind, err, tb) -> bool:
        if err is None or isinstance(err, typer.Exit):
            return False
        if isinstance(err, DesignError):
            where = (self.source.locate(err.path) if self.source is not None
                     else str(self.config or ""))
            key = f" {err.path}:" if err.path else ""
            raise _fail(f"{where}:{key} {err}") from None
        if isinstance(err, DobcError):
            raise _fail(err) from None
        if isinstance(err, OSError) and self.writing is not None:
            raise _fail(f"{self.writing} ({err.strerror or err})") from None
        return False


StrictOpt = Annotated[bool, typer.Option(
    "--strict", help="Treat the advisor's warnings as errors: exit 2 before flying (for CI).")]


def _advice_lines(config: Path | str, findings) -> list[str]:
    return [f"{f.severity}: {config}: {f.code}: {f.message}" for f in findings]


def _advise(config: Path, sc, design, *, strict: bool = False, echo: bool = True):
    """The advisor's findings, printed on stderr; with ``strict`` a warning exits 2."""
    from .advise import WARNING, advise

    findings = advise(sc, design)
    if echo:
        for line in _advice_lines(config, findings):
            typer.echo(line, err=True)
    n_warn = sum(f.severity == WARNING for f in findings)
    if strict and n_warn:
        raise _fail(f"{config}: --strict: {n_warn} advisor warning(s), nothing run")
    return findings


@app.command()
def validate(config: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
             set_: SetOpt = None) -> None:
    """Validate a scenario file (and overrides) without simulating: the schema, then the
    design checks (weight shapes for the augmented model, controllability, observability,
    stability), and every point of a sweep section, so a file that passes here is one
    `dobc run` and `dobc sweep` accept."""
    from .design import design_for

    with _Errors(config) as err:
        sc = err.load(set_)
        d = design_for(sc)
        points = ""
        if sc.sweep is not None:
            import time

            from .sweep import estimate_seconds, expand, format_duration

            t = time.perf_counter()
            plan, _ = expand(sc, source=str(config))
            took = time.perf_counter() - t
            est, flight, nw = estimate_seconds(plan)
            points = (f"; sweep: {plan.n_points:,} points valid (planned in {took:.1f} s), "
                      f"estimated {format_duration(est)} on {nw} local worker(s) at "
                      f"{1e3 * flight:.2g} ms a flight")
        _advise(config, sc, d)
    typer.echo(one_line(f"{config}: valid ({sc.name}: {sc.trajectory.type} trajectory, "
                        f"{sc.plant.model} plant, {sc.design.n_steps} steps; design: {d.nx} "
                        f"observer states, closed loop stable{points})"))


@app.command()
def design(config: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
           set_: SetOpt = None) -> None:
    """Compute and print the DOBC design: K, K_ob, eigenvalue magnitudes and ranks."""
    import numpy as np

    from .design import design_for

    with _Errors(config) as err:
        sc = err.load(set_)
        d = design_for(sc)
    with np.printoptions(precision=4, suppress=True, linewidth=160):
        typer.echo(f"D(z^-1) coefficients: {np.round(d.D, 6).tolist()}   nx = {d.nx}")
        typer.echo(f"K (4 x 12; the paper prints K^T):\n{d.K}")
        typer.echo(f"K_ob ({d.nx} x 4):\n{d.Kob}")
        typer.echo(f"|eig(An - Bn K)|  max {np.abs(d.eig_ctrl).max():.6f}:\n"
                   f"{np.sort(np.abs(d.eig_ctrl))[::-1]}")
        typer.echo(f"|eig(A - K_ob C)| max {np.abs(d.eig_obs).max():.6f}:\n"
                   f"{np.sort(np.abs(d.eig_obs))[::-1]}")
    typer.echo(f"controllability (An, Bn): PBH rank {d.ctrb_rank} of 12")
    typer.echo(f"observability (A, C): PBH rank {d.obsv_rank} of {d.nx}")


def _print_metrics(metrics: dict, status: dict, stats: dict | None = None,
                   series_seeds: dict | None = None) -> None:
    """The side-by-side table (statistics when there are seeds) and the best-controller line;
    ``status[c]`` is ``(status, diverged_at, reason)``."""
    from rich.console import Console

    from .results.tables import metrics_table, statistics_table, summary_line

    many = stats is not None and next(iter(stats.values()))["n_seeds"] > 1
    table = statistics_table(stats, series_seeds) if many else metrics_table(metrics, status)
    Console(width=120).print(table)
    typer.echo(summary_line(metrics, status, stats if many else None))


def _seed_progress(scenario):
    """A progress bar (stderr, terminal only) for a long multi-seed run, else None."""
    from .montecarlo import PROGRESS_MIN_SAMPLES

    n = len(scenario.seed_list())
    if scenario.seeds is None or not sys.stderr.isatty() or \
            n * len(scenario.controllers) * scenario.design.n_steps < PROGRESS_MIN_SAMPLES:
        return None
    from rich.console import Console
    from rich.progress import Progress

    # No auto-refresh thread: the process pool of a large study may fork while this is live.
    bar = Progress(console=Console(stderr=True), transient=True, auto_refresh=False)
    task = bar.add_task("seeds", total=n)
    bar.start()

    def update(done: int, total: int) -> None:
        bar.update(task, completed=done)
        bar.refresh()
        if done >= total:
            bar.stop()

    return update


@app.command()
def run(
    config: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    out: Annotated[Path | None, typer.Option("--out", "-o",
                                                help="Output directory (default: the "
                                                "scenario's output.directory or "
                                                "results/<name>/).")] = None,
    set_: SetOpt = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    seeds: Annotated[int | None, typer.Option(
        "--seeds", min=1, max=100_000, help="Fly N realisations (disturbance.seed + 0..N-1), "
        "as the scenario key seeds: N.")] = None,
    strict: StrictOpt = False,
) -> None:
    """Design, simulate and write HDF5 results, metrics.json and plots for one scenario.

    With seeds (the scenario key or --seeds) every controller flies the same N realisations
    and the tables are statistics over them. Exit 3 when any flight diverged. The advisor's
    findings (see `dobc advise`) are printed on stderr before the flight and stored with the
    results.
    """
    from .design import design_for
    from .outpaths import check_run_dir
    from .runner import run_scenario

    with _Errors(config) as err:
        overrides = [*(set_ or ()), *([f"seeds={seeds}"] if seeds is not None else [])]
        sc = err.load(overrides)
        if out is None and overrides:
            from .runner import override_directory

            sc = override_directory(config, overrides, sc)
        check_run_dir(out if out is not None else sc.output_dir())  # before any output
        findings = _advise(config, sc, design_for(sc), strict=strict)
        outcome = run_scenario(sc, out, plots=not no_plots, progress=_seed_progress(sc),
                               advice=findings, overrides=overrides)
    mc = outcome.montecarlo
    status = {c: (r.status, r.diverged_at, r.diverged_reason) for c, r in outcome.runs.items()}
    _print_metrics(outcome.metrics, status, mc.statistics() if mc is not None else None,
                   {c: t.series_seed for c, t in mc.tables.items()} if mc is not None else None)
    typer.echo(one_line(f"wrote {len(outcome.files)} files to {outcome.files[0].parent}"))
    if mc is None:
        for c, r in outcome.runs.items():
            if r.status != "ok":
                typer.echo(f"{c}: diverged at t = {r.diverged_at:.3f} s: {r.diverged_reason}",
                           err=True)
    else:
        from .results.tables import rate_text

        for c, t in mc.tables.items():
            if t.n_diverged:
                typer.echo(f"{c}: diverged in {rate_text(t.statistics())} of the realisations",
                           err=True)
    if outcome.diverged:
        raise typer.Exit(EXIT_DIVERGED)


def _print_shown(shown, *, unstable: bool = False) -> None:
    """Print a :class:`~dobc_cli.results.show.Shown` table; ``unstable``: rho >= 1 cells in red."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    typer.echo(shown.heading)
    table = Table()
    for k, col in enumerate(shown.columns):
        table.add_column(escape(col), justify="left" if k == 0 else "right")

    def cell(k: int, c: str) -> str:
        try:
            red = unstable and k > 0 and float(c) >= 1.0
        except ValueError:
            red = False
        return f"[red]{escape(c)}[/red]" if red else escape(c)

    for row in shown.rows:
        table.add_row(*(cell(k, c) for k, c in enumerate(row)))
    Console(width=160).print(table)
    for note in shown.notes:
        typer.echo(note)


@app.command()
def advise(
    config: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    set_: SetOpt = None,
    json_: Annotated[bool, typer.Option("--json", help="Print the findings as a JSON list "
                                        "of {code, severity, message, predicted}.")] = False,
    plots: Annotated[Path | None, typer.Option("--plots", metavar="DIR", help="Write "
                                               "margins.png and sensitivity.png to DIR.")
                     ] = None,
) -> None:
    """Say, without simulating, where the method or the model will mislead: one line per
    finding (warning or note) with the numbers it predicts. Exit 0, or 2 for invalid input."""
    from .design import design_for

    with _Errors(config) as err:
        sc = err.load(set_)
        d = design_for(sc)
        if plots is not None:
            from .runner import check_output_dir

            check_output_dir(plots)
        findings = _advise(config, sc, d, echo=False)
    if json_:
        import json

        typer.echo(json.dumps([f.as_dict() for f in findings], indent=2, allow_nan=False))
    else:
        for line in _advice_lines(config, findings):
            typer.echo(line)
    if plots is not None:
        from .plots.advice import plot_advice

        plots.mkdir(parents=True, exist_ok=True)
        written = plot_advice(sc, d, plots)
        typer.echo(f"wrote {', '.join(str(p) for p in written)}", err=True)


@app.command()
def show(result: Annotated[Path, typer.Argument(help="A result.h5, sweep.h5 or robustness.h5 "
                                                "written by dobc.")]) -> None:
    """Print the stored summary of a result, sweep or robustness file (metrics with units,
    controllers in the scenario's order)."""

    from .results.show import file_kind, show_robustness, show_sweep
    from .results.stored import open_result

    with _Errors():
        kind = file_kind(result)
        if kind != "result":
            shown = show_sweep(result) if kind == "sweep" else show_robustness(result)
        else:
            s = open_result(result)  # controllers in the scenario's order
    if kind != "result":
        _print_shown(shown)
        return
    a = s.attrs
    typer.echo(one_line(f"{result}: scenario {s.name!r}, dobc {a['dobc_version']}, "
                        f"created {a['created_utc']}, seed {a['seed']}"))
    stats = {c: dict(v.statistics) for c, v in s.runs.items() if v.statistics} or None
    _print_metrics({c: dict(v.metrics) for c, v in s.runs.items()},
                   {c: (v.status, v.diverged_at, v.diverged_reason) for c, v in s.runs.items()},
                   stats, {c: v.attrs.get("seed") for c, v in s.runs.items()} if stats else None)
    # The advisor's findings stored with the run, warnings first.
    for a in sorted(s.advice, key=lambda a: a.get("severity") != "warning"):
        typer.echo(f"{a.get('severity')}: {result}: {a.get('code')}: {a.get('message')}")


@app.command()
def compare(
    results: Annotated[list[Path], typer.Argument(help="Two or more result.h5 files.")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output directory (default "
                                             "results/compare/).")] = None,
    label: Annotated[Optional[list[str]], typer.Option(
        "--label", "-l", help="A label per file, in order (repeatable; default: scenario "
        "name and controller).")] = None,
    controller: Annotated[Optional[str], typer.Option(
        "--controller", "-c", help="Compare this controller of every file (default: each "
        "file's first).")] = None,
    allow_different_references: Annotated[bool, typer.Option(
        "--allow-different-references", help="Compare runs whose references differ.")] = False,
) -> None:
    """Overlay one flight of each result file (tracking and error figures) and print their
    metrics side by side with units; writes compare_tracking.png, compare_error.png and
    compare.csv. Exit 2 when the references differ (unless allowed)."""
    from rich.console import Console

    from .results.compare import comparison_table, load_compared, write_comparison
    from .runner import check_output_dir

    out_dir = out if out is not None else Path("results") / "compare"
    with _Errors(writing=f"{out_dir}: cannot write the comparison"):
        check_output_dir(out_dir)
        cmp = load_compared(list(results), labels=label, controller=controller,
                            allow_different_references=allow_different_references)
        files = write_comparison(cmp, out_dir)
    Console(width=max(100, 30 + 16 * len(cmp.labels))).print(comparison_table(cmp))
    typer.echo(f"wrote {len(files)} files to {out_dir}")


@app.command()
def export(
    result: Annotated[Path, typer.Argument(help="A result.h5 written by dobc run.")],
    format_: Annotated[str, typer.Option("--format", "-f", help="csv (one file per "
                                         "controller), mat (MATLAB struct per controller) or "
                                         "netcdf (needs the netcdf extra).")] = "csv",
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output directory (default: "
                                             "the result file's directory).")] = None,
) -> None:
    """Export every flight of a result file as CSV, MATLAB .mat or NetCDF (units included)."""
    from .results.export import export_result

    with _Errors(writing=f"{out or result.parent}: cannot write the export"):
        files = export_result(result, format_, out)
    for f in files:
        typer.echo(f"wrote {f}")


#: The default robustness grid: the paper's mass x inertia study.
ROBUSTNESS_AXES = ("plant.mass=0.35:1.5:24", "plant.inertia_scale=0.85:1.15:13")


def parse_axis(spec: str) -> tuple[str, tuple[float, ...]]:
    """Parse ``path=start:stop:num`` or ``path=v1,v2,...`` into (path, values).

    Raises
    ------
    ConfigError
        With an example of the expected form.
    """
    import numpy as np

    path, sep, rhs = spec.partition("=")
    example = "e.g. --axis plant.mass=0.35:1.5:24 or --axis plant.inertia_scale=0.85,1,1.15"
    try:
        if not sep or not path:
            raise ValueError
        if ":" in rhs:
            a, b, n = rhs.split(":")
            n_i = int(n)
            if n_i < 1 or n_i > 10_000:
                raise ValueError
            vals = tuple(float(v) for v in np.linspace(float(a), float(b), n_i))
        else:
            vals = tuple(float(v) for v in rhs.split(","))
    except ValueError:
        raise ConfigError(f"--axis {spec!r}: expected PATH=START:STOP:NUM (NUM 1..10000) or "
                          f"PATH=V1,V2,...; {example}") from None
    if not all(np.isfinite(vals)):
        raise ConfigError(f"--axis {spec!r}: values must be finite")
    return path.strip(), vals


@app.command()
def robustness(
    config: Annotated[Path, typer.Argument(help="Scenario YAML file (its design is used).")],
    axis: Annotated[Optional[list[str]], typer.Option(
        "--axis", "-a", metavar="PATH=START:STOP:NUM",
        help="A grid axis over a scenario value (repeatable, 1 or 2 axes); default "
        "plant.mass=0.35:1.5:24 and plant.inertia_scale=0.85:1.15:13.")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Output directory "
                                                "(default results/<name>_robustness/).")
                   ] = None,
    set_: SetOpt = None,
) -> None:
    """Spectral radius of the full closed loop (nominal design, perturbed true plant)."""
    from .outpaths import check_output_dir, check_output_file
    from .plots.robustness import plot_map
    from .results.layout import write_map
    from .results.show import show_map
    from .results.units import parameter_label
    from .robustness import robustness_map

    with _Errors(config) as err:
        sc = err.load(set_)
        parsed = [parse_axis(s) for s in axis or ROBUSTNESS_AXES]
        if len(parsed) > 2:
            raise ConfigError("--axis: at most two axes (a map)")
        if len({p for p, _ in parsed}) != len(parsed):
            raise ConfigError(f"--axis: each path at most once, got {[p for p, _ in parsed]}")
        out_dir = out if out is not None else Path("results") / f"{sc.name}_robustness"
        check_output_dir(out_dir)
        for name in ("robustness.h5", "robustness.png"):
            check_output_file(out_dir / name)
        rmap = robustness_map(sc, dict(parsed))
    with _Errors(writing=f"{out_dir}: cannot write the robustness map"):  # files atomic
        out_dir.mkdir(parents=True, exist_ok=True)
        write_map(out_dir / "robustness.h5", rmap, sc.to_yaml())
        plot_map(out_dir / "robustness.png", rmap, sc.name)
    _print_shown(show_map(rmap, f"spectral radius of the closed loop over "
                                f"{' x '.join(parameter_label(p) for p in rmap.paths)}"),
                 unstable=True)
    typer.echo(f"wrote {out_dir}/robustness.h5 and .png")


@app.command()
def check(
    paths: Annotated[list[Path], typer.Argument(help="Scenario files or directories.")],
    junit: Annotated[Path | None, typer.Option("--junit", help="Write JUnit XML here.")
                     ] = None,
    jobs: Annotated[int, typer.Option("-j", "--jobs", min=1,
                                      help="Scenarios run in parallel (processes).")] = 1,
    require_bounds: Annotated[bool, typer.Option(
        "--require-bounds", help="A file without metric bounds fails (a gate that cannot "
        "fail is no gate).")] = False,
    strict: StrictOpt = False,
) -> None:
    """Run scenarios and compare their metrics with their expect bounds (a CI gate).

    Exit 0 when every bound holds, 1 when any is violated, 2 when a file is invalid (or, with
    --strict, when the advisor warns about a scenario: its warnings are printed).
    """
    from rich.console import Console

    from .check import gate_exit_code, junit_xml, report_table, run_checks, scenario_files
    from .results.layout import atomic_write_text

    with _Errors():
        files = scenario_files(paths)
        if junit is not None:
            from .outpaths import check_output_file

            check_output_file(junit)  # fail before running anything
    reports = run_checks(files, jobs=jobs, strict=strict)
    table, notes, errors = report_table(reports, strict=strict)
    Console(width=120).print(table)
    for line in notes:
        typer.echo(line)
    for line in errors:
        typer.echo(line, err=True)
    if junit is not None:
        with _Errors(writing=f"{junit}: cannot write the JUnit report"):  # old one stays whole
            atomic_write_text(junit, junit_xml(reports))
    raise typer.Exit(gate_exit_code(reports, strict=strict, require_bounds=require_bounds))


@app.command()
def sweep(
    config: Annotated[Path, typer.Argument(help="Scenario YAML file with a sweep section.")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output directory (default: "
                                             "output.directory or results/<name>_sweep/).")
                   ] = None,
    set_: SetOpt = None,
    save_series: Annotated[bool, typer.Option("--save-series",
                                              help="Store every point's time series.")] = False,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    workers: Annotated[int | None, typer.Option("--workers", "-w", min=1,
                                                help="Local worker processes (default: all "
                                                "cores).")] = None,
    scheduler: Annotated[str | None, typer.Option("--scheduler", metavar="ADDR",
                                                  help="Run on an existing Dask cluster, e.g. "
                                                  "tcp://host:8786.")] = None,
    fresh: Annotated[bool, typer.Option("--fresh", help="Discard an existing sweep in the "
                                        "output directory instead of resuming it.")] = False,
) -> None:
    """Run a parameter sweep / Monte Carlo study in parallel; resumes an interrupted one.

    Exit 0: every point finished (a diverged point is a result);
    2: invalid input or another sweep in the output directory (nothing written);
    4: some points failed (re-run to retry them); 130: interrupted (re-run to resume).
    """
    from .sweep import sweep_command

    with _Errors(config):
        code = sweep_command(config, overrides=set_ or (), out=out, workers=workers,
                             scheduler=scheduler, save_series=save_series, plots=not no_plots,
                             fresh=fresh)
    raise typer.Exit(code)


@app.command()
def schema(
    out: Annotated[Path | None, typer.Option("--out", "-o", metavar="FILE",
                                             help="Write to this file (atomically) instead "
                                             "of standard output.")] = None,
    markdown: Annotated[bool, typer.Option("--markdown", help="The Markdown scenario reference "
                                           "(docs/scenario-reference.md) instead of the JSON "
                                           "Schema.")] = False,
) -> None:
    """Print the JSON Schema of scenario files (for editors: completion, hover help, checks).

    The committed copies (dobc.schema.json, docs/scenario-reference.md) are rewritten by
    `python experiments/make_scenario_reference.py`.
    """
    from .schema_export import reference_markdown, schema_text

    text = reference_markdown() if markdown else schema_text()
    if out is None:
        typer.echo(text, nl=False)
        return
    from .results.layout import atomic_write_text

    with _Errors(writing=f"{out}: cannot write"):
        if out.is_dir():
            raise ConfigError(f"{out}: is a directory; give a file name")
        atomic_write_text(out, text)
    typer.echo(f"wrote {out}")


@app.command()
def init(
    name: Annotated[str, typer.Argument(metavar="NAME", help="Scenario name; writes NAME.yaml "
                                        "(or NAME if it ends in .yaml).")],
    trajectory: Annotated[str, typer.Option(
        "--trajectory", "-t", metavar="hover|line|spiral|conic", help="Reference kind.")
    ] = "conic",
    plant: Annotated[str, typer.Option("--plant", "-p", metavar="linear|nonlinear",
                                       help="The paper's Jacobian model or the 6-DOF one.")
                     ] = "linear",
    wind: Annotated[bool, typer.Option("--wind", help="Add weak Dryden turbulence (W20 = 1 m/s, "
                                       "below the MIL 'light' level) and a mean wind.")] = False,
    baselines: Annotated[bool, typer.Option("--baselines", help="Fly the PID and LQR "
                                            "baselines beside DOBC.")] = False,
) -> None:
    """Write a commented starter scenario that validates and flies as written (never over an
    existing file: exit 2)."""
    from .schema_export import SCHEMA_FILE, editor_hint
    from .starter import (
        PLANTS,
        TRAJECTORIES,
        StarterOptions,
        find_schema,
        starter_path,
        starter_text,
        write_new,
    )

    with _Errors():
        for opt, value, allowed in (("--trajectory", trajectory, TRAJECTORIES),
                                    ("--plant", plant, PLANTS)):
            if value not in allowed:
                raise ConfigError(f"{opt}: unknown value {value!r}; one of "
                                  f"{', '.join(allowed)}")
        path, stem = starter_path(name)
        found = find_schema(path.parent, SCHEMA_FILE)
        hint = editor_hint(path, found) if found is not None else None
        write_new(path, starter_text(StarterOptions(stem, trajectory, plant, wind, baselines),
                                     hint))
    typer.echo(f"wrote {path}: validate it with 'dobc validate {path}', fly it with "
               f"'dobc run {path}'")


def main() -> None:
    """Console-script entry point.

    A command-line usage error (unknown option or command, a bad option value, a missing
    argument) is one line and exit 2, like a bad scenario file, instead of the framed panel.
    """
    # typer vendors click; its UsageError is reachable through the public BadParameter.
    usage_error = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
    try:
        code = app(standalone_mode=False)
    except usage_error as e:
        ctx = getattr(e, "ctx", None)
        if type(e).__name__ == "NoArgsIsHelpError" and ctx is not None:
            typer.echo(ctx.get_help())
            sys.exit(EXIT_INVALID)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        typer.echo(f"error: {one_line(e.format_message())}{hint}", err=True)
        sys.exit(EXIT_INVALID)
    except (typer.Abort, KeyboardInterrupt):  # pragma: no cover - interactive
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)
