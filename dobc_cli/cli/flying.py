"""Commands that design and fly one scenario: validate, design, run, advise."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ..errors import one_line
from .common import (
    EXIT_DIVERGED,
    SetOpt,
    StrictOpt,
    _advice_lines,
    _advise,
    _Errors,
    app,
    on_interrupt,
    start_up,
    start_up_done,
)
from .plugin_option import AllowPluginsOpt, refuse_unless_allowed


@app.command()
def validate(config: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
             set_: SetOpt = None) -> None:
    """Validate a scenario file (and overrides) without simulating: the schema, then the
    design checks (weight shapes for the augmented model, controllability, observability,
    stability), and every point of a sweep section, so a file that passes here is one
    `dobc run` and `dobc sweep` accept."""
    from ..advise import loop_verdict
    from ..design import design_for

    with _Errors(config) as err:
        sc = err.load(set_)
        d = design_for(sc)
        points = ""
        if sc.sweep is not None:
            import time

            from ..sweep import estimate_seconds, expand, format_duration

            t = time.perf_counter()
            plan, _ = expand(sc, source=str(config))
            took = time.perf_counter() - t
            est, flight, nw = estimate_seconds(plan)
            flown = f" x {plan.n_controllers} controllers" if plan.n_controllers > 1 else ""
            points = (f"; sweep: {plan.n_points:,} points{flown} valid (planned in {took:.1f} "
                      "s), "
                      f"estimated {format_duration(est)} on {nw} local worker(s) at "
                      f"{1e3 * flight:.2g} ms a flight")
        _advise(config, sc, d)
    typer.echo(one_line(f"{config}: valid ({sc.name}: {sc.trajectory.type} trajectory, "
                        f"{sc.plant.model} plant, {sc.design.n_steps} steps; design: {d.nx} "
                        f"observer states, closed loop with the true plant "
                        f"{loop_verdict(sc, d)}{points})"))


@app.command()
def design(config: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
           set_: SetOpt = None) -> None:
    """Compute and print the DOBC design: K, K_ob, eigenvalue magnitudes and ranks."""
    import numpy as np

    from ..design import design_for

    with _Errors(config) as err:
        sc = err.load(set_)
        d = design_for(sc)
    with np.printoptions(precision=4, suppress=True, linewidth=160):
        typer.echo(f"D(z^-1) coefficients: {np.round(d.D, 6).tolist()}   nx = {d.nx}")
        typer.echo(f"K (4 x 12; the paper prints K^T):\n{d.K}")
        typer.echo(f"K_ob ({d.nx} x 4):\n{d.Kob}")
        if d.K_full is not None:
            typer.echo(f"K_full (4 x {d.K_full.shape[1]}; the kernel's law u = -v_hat - K_full "
                       f"x_hat - Dfb (y_m - r)):\n{d.K_full}")
        if d.Dfb is not None:
            typer.echo(f"Dfb (4 x 4; current-estimator feedthrough):\n{d.Dfb}")
        typer.echo(f"|eig(An - Bn K)|  max {np.abs(d.eig_ctrl).max():.6f}:\n"
                   f"{np.sort(np.abs(d.eig_ctrl))[::-1]}")
        typer.echo(f"|eig(A - K_ob C)| max {np.abs(d.eig_obs).max():.6f}:\n"
                   f"{np.sort(np.abs(d.eig_obs))[::-1]}")
    typer.echo(f"controllability (An, Bn): PBH rank {d.ctrb_rank} of 12")
    typer.echo(f"observability (A, C): PBH rank {d.obsv_rank} of {d.nx}")
    from ..advise import design_summary

    for line in design_summary(sc, d):
        typer.echo(line)


def _print_metrics(metrics: dict, status: dict, stats: dict | None = None,
                   series_seeds: dict | None = None, paired: list | None = None) -> None:
    """The side-by-side table (statistics when there are seeds), the paired per-seed
    comparisons (``paired``) and the best-controller line; ``status[c]`` is
    ``(status, diverged_at, reason)``."""
    from rich.console import Console

    from ..results.tables import metrics_table, statistics_table, summary_line

    many = stats is not None and next(iter(stats.values()))["n_seeds"] > 1
    table = statistics_table(stats, series_seeds) if many else metrics_table(metrics, status)
    Console(width=120).print(table)
    if paired:
        from ..results.paired import paired_table

        Console(width=120).print(paired_table(paired))
    typer.echo(summary_line(metrics, status, stats if many else None))


def _seed_progress(scenario):
    """A progress bar (stderr, terminal only) for a long multi-seed run, else None."""
    from ..montecarlo import PROGRESS_MIN_SAMPLES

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


def _compile_notice(scenario) -> None:
    """The compile notice now, when the kernels this run flies are not cached
    (:func:`~dobc_cli.core.compiled.notice_ahead`): with seeds those
    :func:`~dobc_cli.montecarlo.kernel_kinds` names, else one flight; nothing when only
    plug-ins fly."""
    from ..core.compiled import notice_ahead

    if all(c in scenario.plugins for c in scenario.controllers):
        return
    if scenario.seeds is None:  # one flight (without importing montecarlo)
        notice_ahead(("flight",))
        return
    from ..montecarlo import kernel_kinds

    notice_ahead(kernel_kinds(scenario))  # what run_seeds will fly, as it decides it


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
    allow_plugins: AllowPluginsOpt = False,
) -> None:
    """Design, simulate and write HDF5 results, metrics.json and plots for one scenario.

    With seeds (the scenario key or --seeds) every controller flies the same N realisations
    and the tables are statistics over them. Exit 3 when any flight diverged. The advisor's
    findings (see `dobc advise`) are printed on stderr before the flight and stored with the
    results.
    """
    start_up()  # until the flying starts (common.start_up_done)
    from contextlib import ExitStack

    from ..design import design_for
    from ..dirlock import run_lock
    from ..outpaths import check_run_dir
    from ..runner import run_scenario

    with ExitStack() as stack, _Errors(config) as err:
        overrides = [*(set_ or ()), *([f"seeds={seeds}"] if seeds is not None else [])]
        sc = err.load(overrides)
        refuse_unless_allowed(sc, allow_plugins, config, load=True)
        if out is None and overrides:
            from ..runner import override_directory

            sc = override_directory(config, overrides, sc)
        target = check_run_dir(out if out is not None else sc.output_dir())  # before output
        lock = run_lock(target)
        lock.acquire()  # a second run into the same directory: exit 2 here, at once
        stack.callback(lock.release, remove=True)
        _compile_notice(sc)  # on a cold cache the first line, before the advisor's
        if sc.sweep is not None:  # decided in docs/sweeps.md: fly the base, say so
            typer.echo(f"{config}: 'dobc run' flies the base scenario; its sweep section is "
                       f"flown by 'dobc sweep {config}'", err=True)
        figures = None
        # matplotlib loads and warms up in a second process while this one designs and flies,
        # and draws there; a process that has drawn already (a notebook, the tests) draws here.
        if not no_plots and "matplotlib" not in sys.modules:
            from ..plots.worker import FigureProcess

            figures = stack.enter_context(FigureProcess()).start(
                ("dobc_cli.montecarlo",) if sc.seeds is not None else ())
        on_interrupt(f"nothing was written; the previous results in {target} are unchanged"
                     if target.exists() else f"nothing was written ({target} not created)")
        findings = _advise(config, sc, design_for(sc), strict=strict)
        start_up_done()
        outcome = run_scenario(sc, out, plots=not no_plots, progress=_seed_progress(sc),
                               advice=findings, overrides=overrides, figures=figures)
    mc = outcome.montecarlo
    status = {c: (r.status, r.diverged_at, r.diverged_reason) for c, r in outcome.runs.items()}
    paired = None
    if mc is not None and mc.n_seeds > 1 and len(mc.tables) > 1:
        from ..results.paired import of_seed_tables

        paired = of_seed_tables(mc.tables)
    _print_metrics(outcome.metrics, status, mc.statistics() if mc is not None else None,
                   {c: t.series_seed for c, t in mc.tables.items()} if mc is not None else None,
                   paired)
    typer.echo(one_line(f"wrote {len(outcome.files)} files to {outcome.files[0].parent}"))
    if mc is None:
        for c, r in outcome.runs.items():
            if r.status == "failed":  # a plug-in's one line: its name, the step, the problem
                typer.echo(r.diverged_reason, err=True)
            elif r.status != "ok":
                typer.echo(f"{c}: diverged at t = {r.diverged_at:.3f} s: {r.diverged_reason}",
                           err=True)
    else:
        from ..results.tables import rate_text

        for c, t in mc.tables.items():
            failed = [why for s, why in zip(t.status, t.reasons, strict=True) if s == "failed"]
            if failed:
                typer.echo(f"{failed[0]} (failed in {len(failed)} of {len(t.status)} "
                           "realisations)", err=True)
            if t.n_diverged > len(failed):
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
    from ..design import design_for

    with _Errors(config) as err:
        sc = err.load(set_)
        d = design_for(sc)
        if plots is not None:
            from ..runner import check_output_dir

            check_output_dir(plots)
        findings = _advise(config, sc, d, echo=False)
    if json_:
        import json

        typer.echo(json.dumps([f.as_dict() for f in findings], indent=2, allow_nan=False))
    else:
        for line in _advice_lines(config, findings):
            typer.echo(line)
    if plots is not None:
        from ..plots.advice import plot_advice

        plots.mkdir(parents=True, exist_ok=True)
        written = plot_advice(sc, d, plots)
        typer.echo(f"wrote {', '.join(str(p) for p in written)}", err=True)


