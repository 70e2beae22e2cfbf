"""The files of a tune directory, built from the study (the journal is the record): the trial
table (``tune.h5``, ``summary.csv``), the best trial's validation and ``best.yaml``, the
figures. Each file is written atomically; rebuilding them is idempotent."""

from __future__ import annotations

import csv
import io
import json
import math
import time
from pathlib import Path
from typing import Any

from ..scenario import Scenario

__all__ = ["best_trials", "trial_columns", "write_outputs"]

#: Files of a tune directory (besides journal.log and the lock).
TUNE_FILES = ("tune.h5", "summary.csv", "best.yaml", "history.png", "pareto.png",
              "importances.png", "parallel.png")


def _state(t: Any) -> str:
    if t.user_attrs.get("interrupted"):
        return "interrupted"
    return {"COMPLETE": "complete", "PRUNED": "pruned", "FAIL": "failed"}.get(t.state.name,
                                                                           t.state.name.lower())


def trial_columns(scenario: Scenario, trials: list) -> tuple[dict[str, list], dict[str, str]]:
    """The trial table: columns (by trial number) and their units."""
    from ..metrics import metric_unit
    from ..results.tune_file import COLUMN_UNITS
    from ..results.units import parameter_unit
    from .space import _scalar_choices

    tn = scenario.tune
    objs = [o for o in (tn.objective, tn.second_objective) if o is not None]
    cols: dict[str, list] = {k: [] for k in COLUMN_UNITS}
    for k in range(len(objs)):
        cols[f"objective_{k}"] = []
    for p in tn.parameters:
        cols[f"param:{p.path}"] = []
    for t in sorted(trials, key=lambda t: t.number):
        ua = t.user_attrs.get("dobc", {})
        cols["number"].append(t.number)
        cols["state"].append(_state(t))
        cols["reason"].append(str(ua.get("reason", "")))
        for k in ("n_flown", "n_diverged"):
            cols[k].append(int(ua.get(k, 0)))
        for k in ("divergence_rate", "divergence_high", "disk_margin", "predicted_tilt",
                  "duration_s"):
            v = ua.get(k)
            cols[k].append(float(v) if v is not None else math.nan)
        vals = t.values if t.values is not None else [math.nan] * len(objs)
        for k in range(len(objs)):
            cols[f"objective_{k}"].append(float(vals[k]))
        for p in tn.parameters:
            v = t.params.get(p.path)
            if p.choices is not None:
                v = p.choices[v] if (v is not None and not _scalar_choices(p)) else v
                cols[f"param:{p.path}"].append(json.dumps(v))
            else:
                cols[f"param:{p.path}"].append(math.nan if v is None else float(v))
    units = dict(COLUMN_UNITS)
    for k, o in enumerate(objs):
        units[f"objective_{k}"] = metric_unit(o.metric)
    for p in tn.parameters:
        units[f"param:{p.path}"] = "factor" if p.scale else parameter_unit(p.path)
    return cols, units


def best_trials(study: Any, scenario: Scenario) -> list:
    """The best complete trial (two objectives: the Pareto front, best first objective
    first); empty when none completed."""
    from optuna.trial import TrialState

    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not done:
        return []
    if scenario.tune.second_objective is None:
        return [study.best_trial]
    sign = 1 if scenario.tune.objective.direction == "minimize" else -1
    return sorted(study.best_trials, key=lambda t: (sign * t.values[0], t.number))


def _csv(cols: dict[str, list], units: dict[str, str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f"{k} [{units[k]}]" if units.get(k) else k for k in cols])
    n = len(next(iter(cols.values()))) if cols else 0
    for i in range(n):
        w.writerow([repr(c[i]) if isinstance(c[i], float) else c[i] for c in cols.values()])
    return buf.getvalue()


def write_outputs(out: Path, scenario: Scenario, study: Any, outcome: Any, *,
                  plots: bool = True, config: str | None = None) -> None:
    """Validate the best trial and write every file of the tune directory into ``out``;
    fills ``outcome.best``, ``outcome.validation``, ``outcome.counts``, ``outcome.files``."""
    from .. import __version__
    from ..results.layout import atomic_write_text
    from ..results.tune_file import write_tune
    from .validation import best_scenario, best_yaml, validate

    tn = scenario.tune
    trials = study.get_trials(deepcopy=False)
    cols, units = trial_columns(scenario, trials)
    best = best_trials(study, scenario)
    states = cols["state"]
    outcome.counts = {s: states.count(s) for s in ("complete", "pruned", "failed",
                                                   "interrupted")}
    outcome.best = [{"number": t.number, "params": dict(t.params), "values": list(t.values)}
                    for t in best]
    vseeds = tn.validation_list()
    tseeds = tn.seed_list(scenario.disturbance.seed)
    validation: dict[str, dict[str, float]] = {}
    files = []
    if vseeds:
        validation = validate(scenario, dict(best[0].params) if best else None, vseeds)
    if best:
        best_sc = best_scenario(scenario, dict(best[0].params), vseeds or tseeds)
        text = best_yaml(scenario, best_sc, best[0].number, config or scenario.name,
                         validation.get(f"tuned {tn.controller}"))
        atomic_write_text(out / "best.yaml", text)
        files.append(out / "best.yaml")
    elif (out / "best.yaml").exists():  # a --fresh study without a complete trial
        (out / "best.yaml").unlink()
    outcome.validation = validation
    objs = [o.name for o in (tn.objective, tn.second_objective) if o is not None]
    attrs = {"kind": "tune", "config_yaml": scenario.to_yaml(), "name": scenario.name,
             "controller": tn.controller, "sampler": tn.sampler_name,
             "objectives": json.dumps(objs),
             "directions": json.dumps([o.direction for o in (tn.objective, tn.second_objective)
                                       if o is not None]),
             "paths": json.dumps([p.path for p in tn.parameters]),
             "n_trials": outcome.n_trials, "n_complete": outcome.counts["complete"],
             "n_pruned": outcome.counts["pruned"], "n_failed": outcome.counts["failed"],
             "best": json.dumps([t.number for t in best]), "dobc_version": __version__,
             "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    write_tune(out / "tune.h5", attrs=attrs, columns=cols, units=units,
               seeds={"tuning": tseeds, "validation": vseeds}, validation=validation)
    atomic_write_text(out / "summary.csv", _csv(cols, units))
    files += [out / "tune.h5", out / "summary.csv"]
    if plots:
        from .figures import plot_all

        files += plot_all(out, scenario, study, cols, units, [t.number for t in best])
    outcome.files = files
