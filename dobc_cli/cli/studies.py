"""Commands over many flights or files: robustness, check, sweep."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import ConfigError
from .common import (
    SetOpt,
    StrictOpt,
    _Errors,
    app,
)
from .flying import _print_shown
from .plugin_option import AllowPluginsOpt, refuse_files_unless_allowed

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
    from ..outpaths import check_output_dir, check_output_file
    from ..plots.robustness import plot_map
    from ..results.layout import write_map
    from ..results.show import show_map
    from ..results.units import parameter_label
    from ..robustness import robustness_map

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
    from ..outpaths import StagedFiles

    with _Errors(writing=f"{out_dir}: cannot write the robustness map"), \
            StagedFiles(out_dir) as stage:  # both files or neither, the old ones byte for byte
        write_map(stage.path("robustness.h5"), rmap, sc.to_yaml())
        plot_map(stage.path("robustness.png"), rmap, sc.name)
        stage.commit()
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
    allow_plugins: AllowPluginsOpt = False,
) -> None:
    """Run scenarios and compare their metrics with their expect bounds (a CI gate).

    Exit 0 when every bound holds, 1 when any is violated, 2 when a file is invalid (or, with
    --strict, when the advisor warns about a scenario: its warnings are printed).
    """
    from rich.console import Console

    from ..check import gate_exit_code, junit_xml, report_table, run_checks, scenario_files
    from ..results.layout import atomic_write_text

    with _Errors():
        files = scenario_files(paths)
        refuse_files_unless_allowed(files, allow_plugins)
        if junit is not None:
            from ..outpaths import check_output_file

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
    allow_plugins: AllowPluginsOpt = False,
) -> None:
    """Run a parameter sweep / Monte Carlo study in parallel; resumes an interrupted one.

    Exit 0: every point finished (a diverged point is a result);
    2: invalid input or another sweep in the output directory (nothing written);
    4: some points failed (re-run to retry them); 130: interrupted (re-run to resume).
    """
    from .sweep_report import sweep_command

    with _Errors(config):
        refuse_files_unless_allowed([config], allow_plugins, set_ or (), load=True)
        code = sweep_command(config, overrides=set_ or (), out=out, workers=workers,
                             scheduler=scheduler, save_series=save_series, plots=not no_plots,
                             fresh=fresh)
    raise typer.Exit(code)


