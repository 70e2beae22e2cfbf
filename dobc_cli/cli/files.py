"""Commands over files dobc wrote or writes: show, compare, export, schema, init."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import ConfigError, one_line
from .common import (
    _Errors,
    app,
)
from .flying import _print_metrics, _print_shown


@app.command()
def show(result: Annotated[Path, typer.Argument(help="A result.h5, sweep.h5, robustness.h5 or "
                                                "tune.h5 written by dobc.")]) -> None:
    """Print the stored summary of a result, sweep or robustness file (metrics with units,
    controllers in the scenario's order)."""

    from ..results.show import file_kind, show_robustness, show_sweep
    from ..results.stored import open_result
    from ..results.tune_file import show_tune

    with _Errors():
        kind = file_kind(result)
        if kind != "result":
            shown = {"sweep": show_sweep, "tune": show_tune}.get(kind, show_robustness)(result)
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
                   stats, {c: v.attrs.get("seed") for c, v in s.runs.items()} if stats else None,
                   _stored_paired(s) if stats else None)
    # The advisor's findings stored with the run, warnings first.
    for a in sorted(s.advice, key=lambda a: a.get("severity") != "warning"):
        typer.echo(f"{a.get('severity')}: {result}: {a.get('code')}: {a.get('message')}")


def _stored_paired(s) -> list | None:
    """The paired comparisons of a stored multi-seed result (recomputed from its per-seed
    tables; None when they cannot be)."""
    from ..results.paired import of_stored

    try:
        return of_stored(s.runs) or None
    except (KeyError, ValueError):
        return None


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

    from ..results.compare import comparison_table, load_compared, write_comparison
    from ..runner import check_output_dir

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
                                             "beside the run directory, never in it: "
                                             "results/NAME-export/FORMAT/).")] = None,
) -> None:
    """Export every flight of a result file -- and a multi-seed run's per-seed tables and
    statistics -- as CSV, MATLAB .mat or NetCDF (units included), all or nothing."""
    from ..results.export import default_out, export_result

    with _Errors(writing=f"{out or default_out(result, format_)}: cannot write the export "
                 "(nothing was written)"):
        files = export_result(result, format_, out)
    for f in files:
        typer.echo(f"wrote {f}")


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
    from ..scenario.schema_export import reference_markdown, schema_text

    text = reference_markdown() if markdown else schema_text()
    if out is None:
        typer.echo(text, nl=False)
        return
    from ..outpaths import check_output_file
    from ..results.layout import atomic_write_text

    with _Errors(writing=f"{out}: cannot write"):
        check_output_file(out)  # a directory, a FIFO, a device: refused, never replaced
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
    from ..scenario.schema_export import SCHEMA_FILE, editor_hint
    from ..scenario.starter import (
        PLANTS,
        TRAJECTORIES,
        StarterOptions,
        find_schema,
        starter_path,
        starter_text,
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
        _write_new(path, starter_text(StarterOptions(stem, trajectory, plant, wind, baselines),
                                     hint))
    typer.echo(f"wrote {path}: validate it with 'dobc validate {path}', fly it with "
               f"'dobc run {path}'")


def _write_new(path: Path, text: str) -> None:
    """Write a new file atomically, never over an existing one (``dobc init``).

    Raises
    ------
    ConfigError
        ``path`` exists (it is left untouched), or its directory does not exist or is not
        writable.
    """
    from ..results.layout import atomic_write_text

    exists = f"{path}: already exists; not overwritten (choose another name or delete it)"
    if path.exists() or path.is_symlink():
        raise ConfigError(exists)
    if not path.parent.is_dir():
        raise ConfigError(f"{path}: directory {path.parent} does not exist")
    try:
        atomic_write_text(path, text, exclusive=True)
    except FileExistsError:
        raise ConfigError(exists) from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot write ({e.strerror or e})") from None
