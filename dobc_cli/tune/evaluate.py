"""One trial, evaluated: build its scenario, check the advisor's figures before flying, fly its
realisations in batches on the library's Monte Carlo path, stop early once the divergence cap
cannot be met, and score the statistics.

:func:`evaluate` is a plain function of picklable data (:class:`TrialTask`), so a local process
or a Dask worker runs it as it is; it imports optuna nowhere.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError, DesignError
from ..scenario import TuneConstraints, TuneObjective, TuneParameter

__all__ = ["COMPLETE", "FAILED", "PRUNED", "TrialOutcome", "TrialTask", "evaluate"]

COMPLETE, PRUNED, FAILED = "complete", "pruned", "failed"


@dataclass(frozen=True)
class TrialTask:
    """What a worker needs to evaluate one trial (a few kB)."""

    number: int
    base_json: str
    params: tuple[TuneParameter, ...]
    values: dict[str, Any]
    seeds: tuple[int, ...]
    objectives: tuple[TuneObjective, ...]
    constraints: TuneConstraints
    batch: int


@dataclass(frozen=True)
class TrialOutcome:
    """A trial's result.

    Attributes
    ----------
    number : int
        optuna's trial number.
    state : str
        ``complete``, ``pruned`` (not flown, or stopped early) or ``failed`` (an error).
    values : tuple of float
        The objective values (complete trials; NaN otherwise).
    reason : str
        Why a trial was pruned or failed ("" when complete).
    n_flown, n_diverged : int
        Realisations flown and diverged [-].
    divergence_rate, divergence_high : float
        Over the flown realisations; the Wilson 95 % upper bound over the trial's seeds if
        none of the rest diverged [-].
    disk_margin, predicted_tilt : float
        The advisor's smallest disk margin [-] and largest tilt [rad] (NaN when not asked).
    duration_s : float
        Wall time of the evaluation [s].
    stats : dict of str to float
        The objective statistics over the flown realisations.
    """

    number: int
    state: str
    values: tuple[float, ...]
    reason: str = ""
    n_flown: int = 0
    n_diverged: int = 0
    divergence_rate: float = math.nan
    divergence_high: float = math.nan
    disk_margin: float = math.nan
    predicted_tilt: float = math.nan
    duration_s: float = 0.0
    stats: dict[str, float] = field(default_factory=dict)


def _advisor(sc: Any, design: Any, cons: TuneConstraints) -> tuple[float, float, str]:
    """``(disk margin, predicted tilt, problem)`` of the constraints checked before flying."""
    from ..advise import linear_validity, margins
    from ..robustness import loop_system

    dm = tilt = math.nan
    problems = []
    sys = loop_system(design, sc.true_vehicle())
    if cons.disk_margin is not None:
        pred = margins(sc, design, sys).predicted
        dm = float(min(v["disk_margin"] for v in pred.values()  # each input, and all at once
                       if isinstance(v, Mapping) and "disk_margin" in v))
        if not dm >= cons.disk_margin:
            problems.append(f"disk margin {dm:.3g} < {cons.disk_margin:g}")
    if cons.max_tilt is not None:
        tilt = float(linear_validity(sc, sys).predicted["max_tilt"])
        if not tilt <= cons.max_tilt:
            problems.append(f"predicted tilt {tilt:.3g} rad > {cons.max_tilt:g} rad")
    return dm, tilt, "; ".join(problems)


def cap_unreachable(n_diverged: int, n: int, cap: float) -> bool:
    """Whether ``n_diverged`` divergences among ``n`` seeds already put the Wilson upper bound
    above ``cap`` (the bound only grows with more divergences)."""
    from ..montecarlo import wilson_interval

    return cap < 1.0 and wilson_interval(n_diverged, n)[1] > cap


def evaluate(task: TrialTask) -> TrialOutcome:
    """Evaluate one trial (see the module docstring); never raises for a bad trial."""
    from ..design import design_for
    from ..montecarlo import run_seeds, seed_statistics, wilson_interval
    from ..scenario import metric_names
    from .space import scenario_of

    t0 = time.perf_counter()
    nan = tuple(math.nan for _ in task.objectives)
    cons = task.constraints

    def out(state: str, values: tuple = nan, **kw: Any) -> TrialOutcome:
        return TrialOutcome(number=task.number, state=state, values=values,
                            duration_s=time.perf_counter() - t0, **kw)

    try:
        sc = scenario_of(json.loads(task.base_json), task.params, task.values,
                         source=f"trial {task.number}")
        design = design_for(sc)
    except (ConfigError, DesignError) as e:  # the sampled values do not make a design
        return out(PRUNED, reason=f"not flown: {e}")
    dm = tilt = math.nan
    if cons.disk_margin is not None or cons.max_tilt is not None:
        dm, tilt, problem = _advisor(sc, design, cons)
        if problem:
            return out(PRUNED, reason=f"not flown: {problem}", disk_margin=dm,
                       predicted_tilt=tilt)
    ctrl = sc.controllers[0]
    n = len(task.seeds)
    names = metric_names()
    cols: dict[str, list[np.ndarray]] = {m: [] for m in names}
    k = flown = 0
    try:
        for i in range(0, n, task.batch):
            chunk = task.seeds[i:i + task.batch]
            mc = run_seeds(sc.model_copy(update={"seeds": tuple(chunk)}), workers=1)
            tab = mc.tables[ctrl]
            for m in names:
                cols[m].append(tab.metrics[m])
            k += tab.n_diverged
            flown += len(chunk)
            if flown < n and cap_unreachable(k, n, cons.divergence_rate):
                break
    except Exception as e:  # noqa: BLE001 - a bug in one trial must not end the study
        return out(FAILED, reason=f"{type(e).__name__}: {e}", disk_margin=dm,
                   predicted_tilt=tilt)
    metrics = {m: np.concatenate(v) for m, v in cols.items()}
    st = seed_statistics(metrics, k, flown)
    stats = {o.name: st[o.name] for o in task.objectives}
    common = dict(n_flown=flown, n_diverged=k, divergence_rate=k / flown,
                  divergence_high=wilson_interval(k, n)[1], disk_margin=dm,
                  predicted_tilt=tilt, stats=stats)
    if cap_unreachable(k, n, cons.divergence_rate):
        stop = f"after {flown} of {n} seeds" if flown < n else f"over {n} seeds"
        return out(PRUNED, reason=f"{k} diverged {stop}: the divergence-rate bound "
                   f"{wilson_interval(k, n)[1]:.3g} exceeds the cap "
                   f"{cons.divergence_rate:g}", **common)
    values = tuple(st[o.name] for o in task.objectives)
    if not all(math.isfinite(v) for v in values):
        return out(PRUNED, reason="no realisation survived (the objective is undefined)",
                   **common)
    return out(COMPLETE, values, **common)
