"""The figures of `dobc run` drawn in a second process (dobc_cli.plots.worker): the same
bytes as drawn in this process, drawn here when that process is gone, and ended (nothing
left behind) when the run fails after the figures were sent."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from dobc_cli.plots.flight import figure_jobs, plot_all
from dobc_cli.plots.worker import FigureProcess
from dobc_cli.runner import run_scenario, simulate_scenario
from dobc_cli.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def flown():
    sc = load_scenario(ROOT / "configs" / "conic.yaml", ["design.steps=150"])
    design, runs, _ = simulate_scenario(sc)
    return sc, design, runs


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_the_second_process_draws_the_bytes_plot_all_draws(flown, tmp_path):
    sc, design, runs = flown
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    expected = [p.name for p in plot_all(runs, here, sc.name, scenario=sc, design=design)]
    with FigureProcess() as fig:
        fig.start()
        pid = fig.pid
        fig.submit(there, figure_jobs(runs, sc.name, scenario=sc, design=design))
        names = fig.wait()
    assert names == expected == ["tracking.png", "path3d.png", "error.png", "control.png",
                                 "disturbance.png"]
    assert fig.drawn_here == []  # every one drawn by the other process
    for n in names:
        assert (there / n).read_bytes() == (here / n).read_bytes(), n
    assert sorted(p.name for p in there.iterdir()) == sorted(names)  # no temporary left
    assert not _alive(pid)


def test_a_dead_figure_process_costs_time_not_figures(flown, tmp_path):
    sc, design, runs = flown
    with FigureProcess() as fig:
        fig.start()
        os.kill(fig.pid, signal.SIGKILL)
        jobs = figure_jobs(runs, sc.name, scenario=sc, design=design)
        fig.submit(tmp_path, jobs)
        names = fig.wait()
    assert fig.drawn_here == names == [j.name for j in jobs]
    assert all((tmp_path / n).stat().st_size > 10_000 for n in names)


def test_a_run_that_fails_after_sending_the_figures_ends_the_process_and_writes_nothing(
        flown, tmp_path, monkeypatch):
    sc, _, _ = flown
    import dobc_cli.results.layout as layout

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(layout, "write_result", full_disk)
    from dobc_cli.errors import ResultError

    out = tmp_path / "run"
    with FigureProcess() as fig:
        fig.start()
        pid = fig.pid
        with pytest.raises(ResultError, match="No space left"):
            run_scenario(sc, out, figures=fig)
        assert fig.pid is None and not _alive(pid)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no staging directory, no stray figure


def test_dobc_run_in_a_fresh_process_writes_the_figures_of_its_figure_process(tmp_path, flown,
                                                                            design_cache):
    import subprocess
    import sys

    from conftest import seed_design

    seed_design(flown[0])  # the run's design is not what this is about: it loads it
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", "import sys; from dobc_cli.cli import main; "
         "sys.argv[0] = 'dobc'; main()", "run", str(ROOT / "configs" / "conic.yaml"),
         "--set", "design.steps=150", "--out", str(out)],
        env=env, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["control.png", "disturbance.png", "error.png", "path3d.png",
                    "tracking.png"]
    assert "wrote 8 files" in proc.stdout
    from dobc_cli.outpaths import MANIFEST

    assert set(pngs) <= set((out / MANIFEST).read_text().split())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no staging left
