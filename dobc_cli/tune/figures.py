"""Figures of a tuning study, from its trial table (matplotlib through
:mod:`dobc_cli.plots.factory`): the optimisation history, the Pareto front (two objectives),
the parameter importances (optuna's PED-ANOVA evaluator: no scikit-learn) and a
parallel-coordinates view."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..scenario import Scenario

__all__ = ["plot_all"]


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def _history(path: Path, cols: dict, units: dict, obj: str, minimize: bool) -> Path:
    from ..plots.factory import new_figure, save_figure

    fig = new_figure((7.0, 4.0))
    ax = fig.add_subplot()
    num = np.asarray(cols["number"])
    y = np.asarray(cols["objective_0"], float)
    state = np.asarray(cols["state"])
    ok = state == "complete"
    ax.plot(num[ok], y[ok], "o", ms=4, label="complete")
    if ok.any():
        acc = np.minimum.accumulate if minimize else np.maximum.accumulate
        best = acc(np.where(ok, y, np.inf if minimize else -np.inf))
        ax.step(num, np.where(np.isfinite(best), best, np.nan), where="post", color="C3",
                label="best so far")
    pr = state == "pruned"
    if pr.any():
        lo = np.nanmin(y[ok]) if ok.any() else 0.0
        ax.plot(num[pr], np.full(pr.sum(), lo), "x", color="0.5", ms=4,
                label="pruned / not flown (at the bottom)")
    ax.set_xlabel("trial [-]")
    ax.set_ylabel(_label(obj, units["objective_0"]))
    if ok.any() and np.all(y[ok] > 0) and np.nanmax(y[ok]) / np.nanmin(y[ok]) > 30:
        ax.set_yscale("log")
    ax.set_title("optimisation history")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def _pareto(path: Path, cols: dict, units: dict, objs: list[str], front: list[int]) -> Path:
    from ..plots.factory import new_figure, save_figure

    fig = new_figure((5.5, 4.5))
    ax = fig.add_subplot()
    num = list(cols["number"])
    ok = np.asarray(cols["state"]) == "complete"
    x = np.asarray(cols["objective_0"], float)
    y = np.asarray(cols["objective_1"], float)
    ax.plot(x[ok], y[ok], "o", ms=4, color="0.6", label="trials")
    idx = sorted((num.index(n) for n in front), key=lambda i: x[i])
    ax.plot(x[idx], y[idx], "o-", color="C3", ms=5, label="Pareto front")
    for v, setter in ((x[ok], ax.set_xscale), (y[ok], ax.set_yscale)):
        if v.size and np.all(v > 0) and v.max() / v.min() > 30:
            setter("log")
    ax.set_xlabel(_label(objs[0], units["objective_0"]))
    ax.set_ylabel(_label(objs[1], units["objective_1"]))
    ax.set_title("Pareto front")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def _importances(path: Path, study: Any, two: bool) -> Path | None:
    import optuna

    from ..plots.factory import new_figure, save_figure

    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if len(complete) < 2:
        return None
    import warnings

    try:
        with warnings.catch_warnings():  # e.g. "all importances equal" on a flat objective
            warnings.simplefilter("ignore")
            imp = optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator(),
                target=(lambda t: t.values[0]) if two else None)
    except (RuntimeError, ValueError, ZeroDivisionError):  # too few distinct trials
        return None
    if not imp:
        return None
    names = list(imp)[::-1]
    fig = new_figure((6.5, 0.5 + 0.45 * len(names)))
    ax = fig.add_subplot()
    ax.barh(names, [imp[n] for n in names], color="C0")
    ax.set_xlabel("importance (optuna PED-ANOVA, normalised to sum 1) [-]")
    ax.set_title("parameter importances")
    fig.tight_layout()
    return save_figure(fig, path)


def _axis_values(col: list, p: Any) -> tuple[np.ndarray, list[str] | None]:
    """A parameter column on [0, 1] of its search range (choices: evenly spaced), and the
    choice labels."""
    if col and isinstance(col[0], str):
        labels = list(dict.fromkeys(col))
        pos = np.array([labels.index(c) for c in col], float)
        return (pos / max(1, len(labels) - 1)), labels
    v = np.asarray(col, float)
    lo, hi = p.low, p.high
    if p.log:
        v, lo, hi = np.log10(v), np.log10(lo), np.log10(hi)
    return ((v - lo) / (hi - lo) if hi > lo else np.full_like(v, 0.5)), None


def _parallel(path: Path, scenario: Scenario, cols: dict, units: dict, obj: str) -> Path:
    from ..plots.factory import colormap, new_figure, save_figure

    params = scenario.tune.parameters
    ok = np.asarray(cols["state"]) == "complete"
    y = np.asarray(cols["objective_0"], float)[ok]
    axes = []
    for p in params:
        col = [c for c, k in zip(cols[f"param:{p.path}"], ok, strict=True) if k]
        axes.append((p.path, *_axis_values(col, p)))
    yv = np.log10(y) if (y.size and np.all(y > 0) and y.max() / y.min() > 30) else y
    lo, hi = (np.nanmin(yv), np.nanmax(yv)) if y.size else (0.0, 1.0)
    ynorm = (yv - lo) / (hi - lo) if hi > lo else np.full_like(yv, 0.5)
    fig = new_figure((1.6 * (len(axes) + 1) + 1.5, 4.5))
    ax = fig.add_subplot()
    cmap = colormap("viridis_r")
    xs = np.arange(len(axes) + 1)
    order = np.argsort(-ynorm)  # the best drawn last, on top
    for i in order:
        ax.plot(xs, [*(a[1][i] for a in axes), ynorm[i]], color=cmap(ynorm[i]), lw=1,
                alpha=0.8)
    for k, (_, _, labels) in enumerate(axes):
        ax.axvline(k, color="0.3", lw=0.8)
        if labels:
            for j, lab in enumerate(labels):
                ax.text(k + 0.03, j / max(1, len(labels) - 1), lab, fontsize=7)
    ax.axvline(len(axes), color="0.3", lw=0.8)
    ax.set_xticks(xs)
    ax.set_xticklabels([*(f"{a[0]}{' (log)' if p.log else ''}" for a, p in zip(axes, params,
                                                                             strict=True)),
                        f"{_label(obj, units['objective_0'])}{' (log)' if yv is not y else ''}"],
                       rotation=20, fontsize=8, ha="right")
    ax.set_yticks([0, 1])
    ax.set_yticklabels(["low", "high"])
    ax.set_title(f"parallel coordinates of the {int(ok.sum())} complete trials (parameters "
                 "on their search range, the objective on its range)")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_all(out: Path, scenario: Scenario, study: Any, cols: dict, units: dict,
             front: list[int]) -> list[Path]:
    """Write the figures into ``out`` (``front``: the best trials' numbers); returns their
    paths (a figure with nothing to show is skipped)."""
    tn = scenario.tune
    objs = [o.name for o in (tn.objective, tn.second_objective) if o is not None]
    files = [_history(out / "history.png", cols, units, objs[0],
                      tn.objective.direction == "minimize")]
    n_ok = sum(s == "complete" for s in cols["state"])
    if len(objs) == 2 and n_ok:
        files.append(_pareto(out / "pareto.png", cols, units, objs, front))
    imp = _importances(out / "importances.png", study, len(objs) == 2)
    if imp is not None:
        files.append(imp)
    if n_ok:
        files.append(_parallel(out / "parallel.png", scenario, cols, units, objs[0]))
    return files
