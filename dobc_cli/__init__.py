"""dobc: disturbance-observer-based state-feedback control (DOBC) of quadrotors.

The Python API (the CLI is one of its users)::

    import dobc_cli as dobc

    sc = dobc.load_scenario("configs/conic.yaml").with_values({"plant.mass": 0.6})
    out = dobc.run_scenario(sc, write=False)        # design, fly, metrics; no files
    out.metrics["dobc"]["tail_max_xyz"]             # [m]

    design = dobc.design_for(sc)                    # K, K_ob, augmented model, checks
    res = dobc.simulate(sc, design, "dobc")         # one SimResult: t, r, y, x, u, v, v_hat
    stored = dobc.open_result("results/conic/result.h5")
    findings = dobc.advise(sc, design)              # the advisor's Findings, before flying

Names are imported on first use, so ``import dobc_cli`` (and ``dobc --help``) does not load
scipy, python-control, matplotlib, numba, h5py or dask.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"


def _lazy_exports(package: str, where: Mapping[str, str], namespace: dict[str, Any],
                  listed: Sequence[str] | None = None
                  ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` (PEP 562) of a package whose re-exported names are
    imported on first use: ``where`` maps each name to the module that defines it (absolute,
    or relative to ``package`` with a leading dot); a loaded name is kept in ``namespace``
    (the package's globals), so later look-ups skip the function. ``dir()`` lists ``listed``
    (this package: its ``__all__``), else the package's globals and ``where``'s names. Used by
    this package and :mod:`dobc_cli.sweep`."""

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(listed) if listed is not None else sorted({*namespace, *where})

    return __getattr__, __dir__


#: Public name -> module that defines it.
_API = {
    # scenarios
    "load_scenario": "dobc_cli.scenario",
    "Scenario": "dobc_cli.scenario",
    "validate_data": "dobc_cli.scenario",
    "set_path": "dobc_cli.scenario",
    "metric_names": "dobc_cli.scenario",
    # design and simulation
    "design_for": "dobc_cli.design",
    "Design": "dobc_cli.design",
    "simulate": "dobc_cli.core.simulation",
    "SimResult": "dobc_cli.core.simulation",
    "compute_metrics": "dobc_cli.metrics",
    "metrics_of": "dobc_cli.metrics",
    # the advisor
    "advise": "dobc_cli.advise",
    "Finding": "dobc_cli.advise",
    # whole runs, stored results, sweeps
    "run_scenario": "dobc_cli.runner",
    "RunOutcome": "dobc_cli.runner",
    "open_result": "dobc_cli.results.stored",
    "StoredResult": "dobc_cli.results.stored",
    "StoredRun": "dobc_cli.results.stored",
    "run_sweep": "dobc_cli.sweep",
    "run_tune": "dobc_cli.tune",
    "open_tune": "dobc_cli.tune",
    # controller plug-ins (docs/plugins.md)
    "ControllerPlugin": "dobc_cli.plugins",
    # errors
    "DobcError": "dobc_cli.errors",
    "ConfigError": "dobc_cli.errors",
    "DesignError": "dobc_cli.errors",
    "ResultError": "dobc_cli.errors",
}

__all__ = [  # the same names as _API (a test checks)
    "__version__",
    "load_scenario", "Scenario", "validate_data", "set_path", "metric_names",
    "design_for", "Design", "simulate", "SimResult", "compute_metrics", "metrics_of",
    "advise", "Finding",
    "run_scenario", "RunOutcome", "open_result", "StoredResult", "StoredRun", "run_sweep",
    "run_tune", "open_tune",
    "ControllerPlugin",
    "DobcError", "ConfigError", "DesignError", "ResultError",
]


__getattr__, __dir__ = _lazy_exports(__name__, _API, globals(), __all__)


if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from .advise import Finding, advise
    from .core.simulation import SimResult, simulate
    from .design import Design, design_for
    from .errors import ConfigError, DesignError, DobcError, ResultError
    from .metrics import compute_metrics, metrics_of
    from .plugins import ControllerPlugin
    from .results.stored import StoredResult, StoredRun, open_result
    from .runner import RunOutcome, run_scenario
    from .scenario import Scenario, load_scenario, metric_names, set_path, validate_data
    from .sweep import run_sweep
    from .tune import open_tune, run_tune
