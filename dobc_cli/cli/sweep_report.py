"""``dobc sweep`` on the command line: progress bar, report tables, exit codes.

The library's :func:`dobc_cli.sweep.run_sweep` reports through two callbacks
(``progress(done, total)`` and ``note(message)``); this module draws them with rich.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..sweep import SweepOutcome, run_sweep
from .common import start_up, start_up_done


def progress_bar(console: Any) -> Any:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task: Any) -> Text:
            s = task.finished_speed or task.speed
            return Text(f"{s:,.0f} pts/s" if s else "- pts/s", style="progress.data.speed")

    # No auto-refresh thread: the local pool may fork while this is live. Not on a terminal
    # (a log, a pipe) no bar: its last frame would sit among the messages.
    return Progress(TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(),
                    TaskProgressColumn(), RateColumn(), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), console=console, auto_refresh=False,
                    disable=not console.is_terminal)


@contextmanager
def sweep_progress(console: Any) -> Iterator[Callable[[int, int], None]]:
    """A live progress bar on ``console`` as a ``progress(done, total)`` callback."""
    bar = progress_bar(console)
    task = None
    with bar:
        def update(done: int, total: int) -> None:
            nonlocal task
            if task is None:
                task = bar.add_task("sweep", total=total, completed=done)
            else:
                bar.update(task, completed=done)
            bar.refresh()

        yield update


def print_report(outcome: SweepOutcome, console: Any) -> None:
    """The final tables: counts, timing, and the first metric per grid point."""
    from rich.markup import escape
    from rich.table import Table

    c = outcome.counts
    t = Table(title=escape(f"dobc sweep: {outcome.out_dir}"))
    t.add_column("")
    t.add_column("value", justify="right")
    rows = [("points", outcome.n_points), ("ok", c.get("ok", 0)),
            ("diverged", c.get("diverged", 0)), ("failed", c.get("failed", 0)),
            ("missing", c.get("missing", 0)), ("resumed (already done)", outcome.n_resumed),
            ("computed by this run", outcome.n_computed),
            ("executor", f"{outcome.executor}, {outcome.workers} worker(s)"),
            ("chunk size", outcome.chunk_size), ("chunks retried", outcome.retried_chunks),
            ("designs computed in workers", outcome.designs_computed),
            ("compute wall time (s)", f"{outcome.compute_seconds:.2f}"),
            ("points/s", f"{outcome.points_per_second:,.0f}"
             if math.isfinite(outcome.points_per_second) else "-"),
            ("total wall time (s)", f"{outcome.total_seconds:.2f}")]
    for k, v in rows:
        t.add_row(k, escape(str(v)))
    console.print(t)
    per = outcome.controller_rows or ({"": outcome.grid_rows} if outcome.grid_rows else {})
    for controller, rows in per.items():
        # One table per controller flown (a point's counts above: its worst controller).
        who = f"{controller}: " if len(per) > 1 else ""
        g = Table(title=escape(f"{who}{outcome.metric} over seeds ({outcome.grid_rows_note})"))
        for col in ("grid point", "ok", "div", "fail", "mean", "std", "min", "max"):
            g.add_column(col, justify="left" if col == "grid point" else "right")
        for desc, nok, ndiv, nf, *vals in rows:
            g.add_row(escape(desc), str(nok), str(ndiv), str(nf), *(f"{v:.4g}" for v in vals))
        console.print(g)


def sweep_command(config: Path, *, overrides: Sequence[str] = (), out: Path | None = None,
                  workers: int | None = None, scheduler: str | None = None,
                  save_series: bool = False, plots: bool = True, fresh: bool = False) -> int:
    """``dobc sweep``: load, run, report; returns the exit code.

    Exit codes: 0 every point finished (ok or diverged: a diverged point is a result); 3 some
    points failed (re-run to retry them); 130 interrupted (re-run to resume). Invalid input
    raises :class:`~dobc_cli.errors.DobcError` (exit 2) before anything is written.
    """
    start_up()  # until the sweep starts (common.start_up_done)
    from rich.console import Console

    from ..scenario import load_scenario

    sc = load_scenario(config, overrides)
    err = Console(stderr=True)
    start_up_done()
    with sweep_progress(err) as progress:
        outcome = run_sweep(sc, source=str(config), out_dir=out, workers=workers,
                            scheduler=scheduler, save_series=save_series, plots=plots,
                            fresh=fresh, progress=progress,
                            note=lambda m: err.print(m, markup=False, highlight=False))
    print_report(outcome, Console(width=110))
    if outcome.interrupted:
        Console(stderr=True).print("interrupted: re-run the same command to resume")
        return 130
    return 4 if outcome.counts.get("failed", 0) else 0
