"""One scenario end to end: design -> simulate -> metrics -> writers.

The only module that joins the numerical core to the writers; the CLI calls it, and so can
scripts and tests. Output is written only after the simulation has finished, file by file
atomically, so a failure before that leaves nothing behind.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .scenario import Scenario

if TYPE_CHECKING:  # the numerics import scipy/numba: not at CLI start-up
    from .design import Design
    from .montecarlo import MonteCarlo
    from .simulation import SimResult


@dataclass(frozen=True)
class RunOutcome:
    """What a run produced.

    Attributes
    ----------
    scenario : Scenario
        The resolved scenario that was flown.
    design : Design
        The DOBC design (gains, augmented model, checks).
    runs : dict of str to SimResult
        One flight per controller, in ``scenario.controllers`` order.
    metrics : dict of str to dict of str to float
        Metrics per controller (names: :func:`dobc_cli.scenario.metric_names`; SI units).
    files : tuple of Path
        Files written (empty when ``write=False``).
    montecarlo : MonteCarlo or None
        With ``seeds``: every realisation per controller (``runs`` and ``metrics`` then hold
        the kept, median one); None for a single run.
    """

    scenario: Scenario
    design: Design
    runs: dict[str, SimResult]
    metrics: dict[str, dict[str, float]]
    files: tuple[Path, ...]
    montecarlo: MonteCarlo | None = None

    @property
    def diverged(self) -> bool:
        """True when any controller's flight (any realisation, with seeds) diverged."""
        if self.montecarlo is not None:
            return any(t.n_diverged for t in self.montecarlo.tables.values())
        return any(r.status != "ok" for r in self.runs.values())


def check_output_dir(out_dir: Path) -> None:
    """Fail early (before simulating) if results cannot be written to ``out_dir``.

    Probes by creating (and removing) a file where the results will go; permission bits alone
    say nothing for root, and some file systems (``/proc``) refuse writes whatever they say.
    Nothing is left behind: directories created for the probe are removed again.
    """
    import tempfile

    from .errors import ConfigError

    p = Path(out_dir)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"output directory {p}: exists and is not a directory")
    created = []
    probe = p
    while not probe.exists():
        created.append(probe)
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"output directory {p}: {probe} is not a directory (not writable)")
    try:
        for d in reversed(created):
            d.mkdir()
        with tempfile.NamedTemporaryFile(dir=p, prefix=".dobc-probe-"):
            pass
    except OSError as e:
        raise ConfigError(f"output directory {p}: not writable ({e.strerror or e})") from None
    finally:
        for d in created:
            try:
                d.rmdir()
            except OSError:
                pass


def simulate_scenario(scenario: Scenario
                      ) -> tuple[Design, dict[str, SimResult], dict[str, dict[str, float]]]:
    """Design and simulate every controller of a scenario; no files.

    Returns
    -------
    design, runs, metrics
        ``runs`` and ``metrics`` are keyed by controller name.
    """
    from .design import design_for
    from .metrics import metrics_of
    from .simulation import simulate

    design = design_for(scenario)
    runs, metrics = {}, {}
    # Every controller flies the identical reference, disturbance and wind realisation.
    for ctrl in scenario.controllers:
        res = simulate(scenario, design, ctrl)
        runs[ctrl] = res
        metrics[ctrl] = metrics_of(res, scenario.metrics, scenario.duration)
    return design, runs, metrics


def run_scenario(scenario: Scenario, out_dir: Path | None = None, *, write: bool = True,
                 plots: bool = True, progress=None, advice: Sequence | None = None
                 ) -> RunOutcome:
    """Design, fly every controller and (by default) write the results.

    With ``seeds`` every controller flies every realisation (:mod:`dobc_cli.montecarlo`) and
    the files hold the per-seed table and the statistics besides the kept realisation's series.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario (:func:`dobc_cli.load_scenario`, :meth:`Scenario.with_values`).
    out_dir : Path, optional
        Where to write (default ``scenario.output_dir()``).
    write : bool
        False: simulate only, write nothing (``files`` is empty).
    plots : bool
        Also write the PNG figures (when writing).
    progress : callable, optional
        ``progress(done, total)`` as the realisations of a multi-seed run finish.
    advice : sequence of Finding, optional
        The advisor's findings (:func:`dobc_cli.advise.advise`) stored with the results
        (``/advice``, metrics.json ``advice``); computed here when not given (and writing).

    Returns
    -------
    RunOutcome

    Raises
    ------
    ConfigError
        The output directory cannot be written (checked before simulating).
    DesignError
        The design fails a check.
    ResultError
        Writing failed (each file is whole or absent).
    """
    from .metrics import metric_window
    from .provenance import provenance
    from .results import atomic_write_text, metrics_json, write_result

    out = Path(out_dir) if out_dir is not None else scenario.output_dir()
    if write:
        check_output_dir(out)
    mc = tables = stats = None
    if scenario.seeds is None:
        design, runs, metrics = simulate_scenario(scenario)
    else:
        from .montecarlo import run_seeds

        mc = run_seeds(scenario, progress=progress)
        design, runs, metrics, tables = mc.design, mc.runs, mc.metrics, mc.tables
        stats = mc.statistics()
    if not write:
        return RunOutcome(scenario=scenario, design=design, runs=runs, metrics=metrics,
                          files=(), montecarlo=mc)
    from .advise import advise as _advise
    from .advise import with_measured

    if advice is None:
        advice = _advise(scenario, design)
    # After the flight the linear-validity finding also carries the measured tilt.
    primary = metrics[scenario.controllers[0]]
    found = [a.as_dict() for a in with_measured(tuple(advice), primary["max_tilt"])]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        from .errors import ConfigError

        raise ConfigError(f"output directory {out}: cannot create ({e.strerror or e})") from None
    cfg = scenario.to_yaml()
    tail, band = metric_window(scenario.metrics, scenario.duration)
    prov = provenance(tail_start=tail, convergence_band=band)
    files = [out / "result.h5", out / "metrics.json", out / "config.yaml"]
    try:
        write_result(files[0], config_yaml=cfg, seed=scenario.disturbance.seed,
                     name=scenario.name, design=design, runs=runs, metrics=metrics, attrs=prov,
                     seed_tables=tables, advice=found)
        atomic_write_text(files[1], metrics_json(scenario.name, runs, metrics, prov, stats,
                                                 found))
        atomic_write_text(files[2], cfg)
        if plots:
            from .plots import plot_all

            files += plot_all(runs, out, scenario.name, scenario=scenario, design=design)
    except OSError as e:  # e.g. the disk filled up: each file is whole or absent
        from .errors import ResultError

        raise ResultError(f"writing results to {out} failed: {e}") from None
    return RunOutcome(scenario=scenario, design=design, runs=runs, metrics=metrics,
                      files=tuple(files), montecarlo=mc)
