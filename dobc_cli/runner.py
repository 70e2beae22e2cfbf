"""One scenario end to end: design -> simulate -> metrics -> writers.

The only module that joins the numerical core to the writers; the CLI calls it, and so can
scripts and tests. Output is written only after the simulation has finished, file by file
atomically, so a failure before that leaves nothing behind.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .scenario import Scenario

if TYPE_CHECKING:  # the numerics import scipy/numba: not at CLI start-up
    from .design import Design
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
    """

    scenario: Scenario
    design: Design
    runs: dict[str, SimResult]
    metrics: dict[str, dict[str, float]]
    files: tuple[Path, ...]

    @property
    def diverged(self) -> bool:
        """True when any controller's flight diverged."""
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
                 plots: bool = True) -> RunOutcome:
    """Design, fly every controller and (by default) write the results.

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
    if not write:
        design, runs, metrics = simulate_scenario(scenario)
        return RunOutcome(scenario=scenario, design=design, runs=runs, metrics=metrics,
                          files=())
    from .metrics import metric_window
    from .provenance import provenance
    from .results import atomic_write_text, metrics_json, write_result

    out = Path(out_dir) if out_dir is not None else scenario.output_dir()
    check_output_dir(out)
    design, runs, metrics = simulate_scenario(scenario)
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
                     name=scenario.name, design=design, runs=runs, metrics=metrics, attrs=prov)
        atomic_write_text(files[1], metrics_json(scenario.name, runs, metrics, prov))
        atomic_write_text(files[2], cfg)
        if plots:
            from .plots import plot_all

            files += plot_all(runs, out, scenario.name, scenario=scenario, design=design)
    except OSError as e:  # e.g. the disk filled up: each file is whole or absent
        from .errors import ResultError

        raise ResultError(f"writing results to {out} failed: {e}") from None
    return RunOutcome(scenario=scenario, design=design, runs=runs, metrics=metrics,
                      files=tuple(files))
