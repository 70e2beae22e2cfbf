"""``dobc tune``: optuna over Monte Carlo statistics (a few lines over :func:`run_tune`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .common import SetOpt, _Errors, app
from .flying import _print_shown


@app.command()
def tune(
    config: Annotated[Path, typer.Argument(help="Scenario YAML file with a tune section.")],
    trials: Annotated[int | None, typer.Option("--trials", "-n", min=1, help="Trials in all "
                                               "(default tune.trials); finished ones count.")
                      ] = None,
    workers: Annotated[int | None, typer.Option("--workers", "-w", min=1, help="Trials "
                                                "evaluated at once by local processes "
                                                "(default 1).")] = None,
    scheduler: Annotated[str | None, typer.Option("--scheduler", metavar="ADDR",
                                                  help="Evaluate on an existing Dask cluster, "
                                                  "e.g. tcp://host:8786.")] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output directory (default: "
                                             "output.directory or results/<name>_tune/).")
                   ] = None,
    fresh: Annotated[bool, typer.Option("--fresh", help="Discard a study already in the "
                                        "output directory instead of resuming it.")] = False,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the PNG figures.")] = False,
    set_: SetOpt = None,
) -> None:
    """Tune a controller's parameters with optuna; resumes an interrupted study.

    Each trial flies tune.seeds realisations (with the uncertainty draws); the best trial and
    every controller's untuned baseline are flown again on tune.validation_seeds. Exit 0 done;
    2 invalid input, optuna missing, or another sweep or tune in the directory (nothing
    written); 130 interrupted (re-run the same command to resume).
    """
    from rich.console import Console

    from ..results.tune_file import show_tune
    from ..tune import run_tune

    console = Console(stderr=True)
    with _Errors(config) as err:
        sc = err.load(set_)

        def progress(done: int, total: int) -> None:
            console.print(f"\rtrial {done}/{total}", end="", markup=False, highlight=False)

        outcome = run_tune(sc, err.source, out_dir=out, trials=trials, workers=workers,
                           scheduler=scheduler, fresh=fresh, plots=not no_plots,
                           progress=progress if console.is_terminal else None)
    if outcome.n_resumed:
        typer.echo(f"resumed {outcome.n_resumed} finished trials"
                   + (f" ({outcome.n_interrupted} interrupted one(s) queued again)"
                      if outcome.n_interrupted else ""), err=True)
    _print_shown(show_tune(outcome.out_dir / "tune.h5"))
    if outcome.evaluate_s > 0:
        typer.echo(f"optuna's own time {outcome.optuna_s:.3g} s = {outcome.overhead:.2%} of "
                   f"the trials' {outcome.evaluate_s:.3g} s ({outcome.executor})")
    typer.echo(f"wrote {outcome.out_dir}/ ({', '.join(p.name for p in outcome.files)})")
