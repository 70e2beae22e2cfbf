"""One scenario end to end: design -> simulate -> metrics -> writers.

The only module that joins the numerical core to the writers; the CLI calls it, and so can
scripts and tests. Every output path is checked before the simulation; the files are written
after it into a staging directory that replaces the target in one step
(:class:`dobc_cli.outpaths.RunDirectory`), so a failure or a kill at any moment leaves the
previous run's directory whole.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .outpaths import check_output_dir
from .scenario import Scenario

if TYPE_CHECKING:  # the numerics import scipy/numba: not at CLI start-up
    from .core.simulation import SimResult
    from .design import Design
    from .montecarlo import MonteCarlo
    from .plots.worker import FigureProcess

__all__ = ["RunOutcome", "check_output_dir", "override_directory", "run_scenario",
           "simulate_scenario"]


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
    from .plugins import fly  # built-ins and plug-ins (docs/plugins.md)

    design = design_for(scenario)
    runs, metrics = {}, {}
    flown = scenario.drawn()  # the realisation of disturbance.seed (uncertainty draws)
    # Every controller flies the identical reference, disturbance and wind realisation.
    for ctrl in scenario.controllers:
        res = fly(flown, design, ctrl)
        runs[ctrl] = res
        metrics[ctrl] = metrics_of(res, flown.metrics, flown.duration)
    return design, runs, metrics


def override_directory(config: Path, overrides: Sequence[str], scenario: Scenario) -> Scenario:
    """The scenario with its own output directory when ``--set`` overrides change it.

    ``results/conic/`` stays the nominal run's: overrides that change anything but ``name`` and
    ``output`` send the run to ``<directory>@<hash>``, the first 8 hex digits of the SHA-256 of
    the overridden keys and their validated values (the same overrides, however written, give
    the same directory).
    """
    import hashlib
    import json

    from .errors import ConfigError
    from .scenario import load_scenario, lookup, parse_override

    parsed = [parse_override(o) for o in overrides]
    # Each overridden key with its validated value, so 0.4 and 4e-1 are one override.
    resolved = scenario.model_dump(mode="json")
    relevant = [(".".join(k), lookup(resolved, k) if lookup(resolved, k) is not None else v)
                for k, v in parsed if k[0] not in ("name", "output")]
    if not relevant:
        return scenario
    try:
        base = load_scenario(config, [o for o, (k, _) in zip(overrides, parsed, strict=True)
                                      if k[0] in ("name", "output")])
    except ConfigError:
        base = None  # the overrides repair an invalid file: certainly a different scenario
    skip = {"name", "output"}
    if base is not None and base.model_dump(exclude=skip) == scenario.model_dump(exclude=skip):
        return scenario
    tag = hashlib.sha256(json.dumps(relevant, sort_keys=True, default=str).encode()
                         ).hexdigest()[:8]

    directory = f"{scenario.output_dir()}@{tag}"
    return scenario.model_copy(update={"output": scenario.output.model_copy(
        update={"directory": directory})})


def run_scenario(scenario: Scenario, out_dir: Path | None = None, *, write: bool = True,
                 plots: bool = True, progress=None, advice: Sequence | None = None,
                 overrides: Sequence[str] = (), figures: FigureProcess | None = None
                 ) -> RunOutcome:
    """Design, fly every controller and (by default) write the results.

    With ``seeds`` every controller flies every realisation (:mod:`dobc_cli.montecarlo`) and
    the files hold the per-seed table and the statistics besides the kept realisation's series.
    The target directory is checked before simulating and replaced as a whole once every file
    is written (:class:`dobc_cli.outpaths.RunDirectory`).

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
    overrides : sequence of str
        The ``--set`` items the scenario was loaded with, listed at the top of config.yaml.
    figures : FigureProcess, optional
        A started :class:`dobc_cli.plots.worker.FigureProcess` (``dobc run`` starts one
        before it designs): the figures are drawn there while the other files are written;
        None: drawn in this process. The files are the same either way.

    Returns
    -------
    RunOutcome

    Raises
    ------
    ConfigError
        The output directory cannot be a run directory (checked before simulating).
    DesignError
        The design fails a check.
    ResultError
        Writing failed (e.g. a full disk); the previous directory is unchanged.
    """
    from .argcheck import need_bool, need_path, need_strings
    from .dirlock import holds_lock, run_lock
    from .outpaths import check_run_dir
    from .scenario.door import need_scenario

    need_scenario("run_scenario", scenario)
    if out_dir is not None:
        need_path("run_scenario", "out_dir", out_dir)
    need_bool("run_scenario", "write", write)
    need_bool("run_scenario", "plots", plots)
    need_strings("run_scenario", "overrides", overrides)
    if figures is not None:
        from .plots.worker import FigureProcess

        if not isinstance(figures, FigureProcess):
            from .errors import ConfigError

            raise ConfigError("run_scenario: figures must be a FigureProcess or None, got "
                              f"{type(figures).__name__}")
    if progress is not None and not callable(progress):
        from .errors import ConfigError

        raise ConfigError(f"run_scenario: progress must be callable, got "
                          f"{type(progress).__name__}")
    out = Path(out_dir) if out_dir is not None else scenario.output_dir()
    if not write:
        return _run(scenario, out, write=False, plots=plots, progress=progress, advice=advice,
                    overrides=overrides, figures=None)
    out = check_run_dir(out)
    lock = run_lock(out)
    if not holds_lock(lock.path):  # the CLI takes it before the advisor
        lock.acquire()  # a second run into the same directory is refused here, at once
    try:
        return _run(scenario, out, write=True, plots=plots, progress=progress, advice=advice,
                    overrides=overrides, figures=figures)
    finally:
        lock.release(remove=True)


def _run(scenario: Scenario, out: Path, *, write: bool, plots: bool, progress,
         advice: Sequence | None, overrides: Sequence[str],
         figures: FigureProcess | None) -> RunOutcome:
    from .metrics import metric_window
    from .outpaths import RunDirectory
    from .results.layout import atomic_write_text, metrics_json, write_result
    from .results.provenance import provenance

    mc = tables = stats = None
    prepared: dict = {}

    def prepare() -> None:
        """What writing needs besides the flights (run while a large study's workers fly)."""
        import importlib

        tail, band = metric_window(scenario.metrics, scenario.duration)
        prepared["prov"] = provenance(tail_start=tail, convergence_band=band)
        prepared["cfg"] = scenario.to_yaml()
        # The writers' own imports (h5py; the tables' rich; the paired tables' and what they
        # compute with, for more than one controller): loaded now rather than after the flights.
        for name in ("h5py", ".results.tables"):
            try:
                importlib.import_module(name, __package__)
            except ImportError:  # pragma: no cover - imported (and reported) where used
                pass
        if len(scenario.controllers) > 1:
            from .results.paired import preload

            preload()

    if scenario.seeds is None:
        design, runs, metrics = simulate_scenario(scenario)
    else:
        from .montecarlo import run_seeds

        mc = run_seeds(scenario, progress=progress, while_flying=prepare if write else None)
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
    if not prepared:
        prepare()
    cfg, prov = prepared["cfg"], prepared["prov"]
    header = "".join(f"#   --set {o}\n" for o in overrides)
    if header:
        header = "# dobc run with overrides (already applied below):\n" + header
    names = ["result.h5", "metrics.json", "config.yaml"]
    existed = out.exists()
    try:
        staging = RunDirectory(out)
        with staging as stage:
            if plots:  # first: the figures are drawn while the other files are written
                from .plots.flight import figure_jobs
                from .plots.worker import FigureProcess

                drawer = figures if figures is not None else FigureProcess()
                drawer.submit(stage, figure_jobs(runs, scenario.name, scenario=scenario,
                                                 design=design, seed_tables=tables))
            try:
                write_result(stage / names[0], config_yaml=cfg, seed=scenario.disturbance.seed,
                             name=scenario.name, design=design, runs=runs, metrics=metrics,
                             attrs=prov, seed_tables=tables, advice=found)
                atomic_write_text(stage / names[1],
                                  metrics_json(scenario.name, runs, metrics, prov, stats,
                                               found, seed_tables=tables))
                if tables is not None and len(tables) > 1:  # paired per-seed comparisons
                    from .results.paired import of_seed_tables, paired_csv

                    atomic_write_text(stage / "paired.csv",
                                      paired_csv(of_seed_tables(tables)))
                    names.append("paired.csv")
                atomic_write_text(stage / names[2], header + cfg)
                if plots:
                    names += drawer.wait()
            finally:
                if plots:  # before the staging directory goes (an error, Ctrl-C)
                    drawer.close()
            staging.commit(names)
    except OSError as e:  # e.g. the disk filled up
        from .errors import ResultError

        kept = "the previous results there are unchanged" if existed else "nothing was written"
        raise ResultError(f"{out}: cannot write the results ({e.strerror or e}); {kept}"
                          ) from None
    return RunOutcome(scenario=scenario, design=design, runs=runs, metrics=metrics,
                      files=tuple(out / n for n in names), montecarlo=mc)
