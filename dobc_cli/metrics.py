"""Tracking-error metrics of one flight, computed from the stored arrays only.

Errors are ``e = y - r`` per output (x, y, z [m], psi [rad]) and the 3-D position error norm
``|e_xyz|`` [m]. Samples after a divergence are NaN and are left out (a diverged run's metrics
describe the flight up to the divergence; its status says it diverged).

Names (all floats): ``rmse_<a>``, ``max_<a>``, ``tail_rmse_<a>``, ``tail_max_<a>`` for
a in x, y, z, psi, xyz; ``convergence_time`` [s] (the first sample time after which
``|e_xyz|`` stays inside the band; ``inf`` when it never settles) and ``convergence_time_<a>``
for a in x, y, z (the same on ``|e_a|``); ``rms_u_<c>`` per input
channel; ``rmse_vhat_<c>``, the RMS disturbance-estimation error ``v - v_hat``, NaN (not
applicable) for a controller without a disturbance estimate (:data:`ESTIMATES_DISTURBANCE`:
the PID and the LQR baseline's v_hat is 0, so the error would be just rms(v)); ``max_tilt``
[rad], the largest |phi| or |theta|.

:data:`METRIC_UNITS` is the one table of their units; every writer and figure takes a metric's
unit from it (through :func:`metric_unit`).
"""

from __future__ import annotations

import math

import numpy as np

from .conventions import ESTIMATES_DISTURBANCE
from .scenario import INPUT_NAMES, OUTPUT_NAMES, metric_names

#: The metric a comparison ranks by and a multi-seed run keeps the median series of [m].
PRIMARY_METRIC = "rmse_xyz"


def _unit_of(name: str) -> str:
    # Input-channel metrics first: rms_u_tau_psi is a torque, not an angle.
    if name.startswith(("rms_u_", "rmse_vhat_")):
        return "N" if name.endswith("_T") else "N m"
    if name.startswith("convergence_time"):
        return "s"
    if name == "max_tilt" or name.endswith("_psi"):
        return "rad"
    return "m"


#: The disturbance-estimation metrics, NaN for the other controllers.
VHAT_METRICS = tuple(f"rmse_vhat_{c}" for c in INPUT_NAMES)


def estimates_disturbance(controller: str) -> bool:
    """Whether ``controller`` estimates the input disturbance (has a meaningful v_hat)."""
    return controller in ESTIMATES_DISTURBANCE


#: The unit of every metric (the only table of them): printed tables, metrics.json ``units``,
#: the HDF5 ``units`` attribute of each metrics group, sweep.h5, summary.csv and figure axes.
METRIC_UNITS: dict[str, str] = {k: _unit_of(k) for k in metric_names()}


def metric_unit(name: str) -> str:
    """Unit of a metric, e.g. ``"m"`` for ``rmse_x``, ``"s"`` for ``convergence_time``.

    A derived name that contains a metric at an ``_`` boundary (``mean_rmse_x``,
    ``rmse_x_p95``: a statistic of it) has that metric's unit.

    Raises
    ------
    KeyError
        For a name that is not (derived from) a metric.
    """
    if name in METRIC_UNITS:
        return METRIC_UNITS[name]
    if name.startswith("divergence_rate") or name == "n_seeds":
        return "-"  # Monte Carlo statistics that are counts or shares, not of a metric
    parts = name.split("_")
    # The longest metric name made of consecutive parts of ``name``.
    best = None
    for i in range(len(parts)):
        for j in range(len(parts), i, -1):
            cand = "_".join(parts[i:j])
            if cand in METRIC_UNITS and (best is None or len(cand) > len(best)):
                best = cand
    if best is None:
        raise KeyError(f"unknown metric {name!r}: no unit")
    return METRIC_UNITS[best]


def metric_label(name: str) -> str:
    """``"name [unit]"``, the form of every metric column header and axis label."""
    return f"{name} [{metric_unit(name)}]"


def _rms_max(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RMS and max |.| of each row of ``a`` over its finite entries (NaN for a row with none).

    One pass over a 2-D array instead of one NumPy call per metric: the per-call overhead,
    not the arithmetic, was the cost (a sweep computes the metrics of every point). Rows are
    contiguous, so each sum is NumPy's pairwise summation, as ``np.mean`` of the row would be.
    """
    a = np.ascontiguousarray(a, dtype=float)
    fin = np.isfinite(a)
    a0 = np.where(fin, a, 0.0)
    n = fin.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(np.sum(a0 * a0, axis=1) / n)
    mx = np.max(np.abs(a0), axis=1, initial=0.0)
    none = n == 0
    rms[none] = math.nan
    mx[none] = math.nan
    return rms, mx


def convergence_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """First sample time after which ``err`` stays ``<= band`` to the end; ``inf`` if never.

    Parameters
    ----------
    t : (n,) ndarray
        Times [s].
    err : (n,) ndarray
        Non-negative error [m]; NaN (after a divergence) counts as outside.
    band : float
        Band [m].
    """
    outside = ~(err <= band)
    if not outside.any():
        return float(t[0])
    if outside[-1]:
        return math.inf
    return float(t[int(np.nonzero(outside)[0][-1]) + 1])


def compute_metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, u: np.ndarray, v: np.ndarray,
                    v_hat: np.ndarray, x: np.ndarray, *, tail_start: float,
                    convergence_band: float, estimates: bool = True) -> dict[str, float]:
    """Compute every metric of one flight.

    Parameters
    ----------
    t : (N+1,) ndarray
        Times [s].
    r, y : (N+1, 4) ndarray
        Reference and output.
    u, v, v_hat : (N, 4) ndarray
        Control, true and estimated input disturbance.
    x : (N+1, 12) ndarray
        True state (for the tilt).
    tail_start : float
        Start of the tail window [s].
    convergence_band : float
        Band on ``|e_xyz|`` [m].
    estimates : bool
        The controller estimates the disturbance; else ``rmse_vhat_<c>`` is NaN (not
        applicable).

    Returns
    -------
    dict of str to float
    """
    e = y - r
    exyz = np.sqrt(np.sum(e[:, :3] ** 2, axis=1))
    names = (*OUTPUT_NAMES, "xyz")
    cols = np.vstack([e.T, exyz])  # (5, N+1): x, y, z, psi, xyz
    tail = t >= tail_start - 1e-12
    rms, mx = _rms_max(cols)
    trms, tmx = _rms_max(cols[:, tail])
    out: dict[str, float] = {}
    for k, name in enumerate(names):
        out[f"rmse_{name}"] = float(rms[k])
        out[f"max_{name}"] = float(mx[k])
        out[f"tail_rmse_{name}"] = float(trms[k])
        out[f"tail_max_{name}"] = float(tmx[k])
    out["convergence_time"] = convergence_time(t, exyz, convergence_band)
    for k, name in enumerate(OUTPUT_NAMES[:3]):
        out[f"convergence_time_{name}"] = convergence_time(t, np.abs(cols[k]), convergence_band)
    urms, _ = _rms_max(np.vstack([u.T, (v - v_hat).T]))
    for k, c in enumerate(INPUT_NAMES):
        out[f"rms_u_{c}"] = float(urms[k])
        out[f"rmse_vhat_{c}"] = float(urms[4 + k]) if estimates else math.nan
    out["max_tilt"] = float(_rms_max(x[:, 6:8].reshape(1, -1))[1][0])
    return out


def metric_window(spec, duration: float) -> tuple[float, float]:
    """The ``(tail_start [s], convergence_band [m])`` a ``MetricsSpec`` resolves to for a
    flight of ``duration`` [s] (the tail defaults to its second half)."""
    tail = spec.tail_start if spec.tail_start is not None else 0.5 * duration
    return float(tail), float(spec.convergence_band)


def metrics_of(result, spec, duration: float) -> dict[str, float]:
    """Metrics of a :class:`~dobc_cli.core.simulation.SimResult` under a ``MetricsSpec``."""
    tail, band = metric_window(spec, duration)
    return compute_metrics(result.t, result.r, result.y, result.u, result.v, result.v_hat,
                           result.x, tail_start=tail, convergence_band=band,
                           estimates=estimates_disturbance(result.controller))


def best_controller(statistics: dict[str, dict[str, float]], metric: str = PRIMARY_METRIC,
                    stat: str = "p50") -> str | None:
    """The controller with the lowest ``<stat>_<metric>`` among those with the lowest divergence
    rate (None when every realisation of those diverged)."""
    from .scenario import DIVERGENCE_RATE

    if not statistics:
        return None
    low = min(s[DIVERGENCE_RATE] for s in statistics.values())
    cands = {c: s[f"{stat}_{metric}"] for c, s in statistics.items()
             if s[DIVERGENCE_RATE] == low and not math.isnan(s[f"{stat}_{metric}"])}
    return min(cands, key=cands.__getitem__) if cands else None
