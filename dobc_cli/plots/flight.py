"""Figures of one flight (matplotlib, Agg backend, PNG written atomically).

Conventions shared by every figure (and by ``dobc compare`` and the paper figures):

* one colour per controller (:func:`controller_colour`: DOBC blue, PID green, LQR red), the
  reference always black and dashed (:data:`REF_STYLE`);
* one legend per figure, above the axes (outside the data);
* an axis whose data span is below :data:`FLAT_FLOOR` (in the axis unit) is rounding noise: it
  is drawn flat and labelled ``≡ 0 (|max| = ...)`` instead of being autoscaled to fill the
  panel; a log axis is cut at the floor;
* a diverged flight ends at a vertical dotted line in its colour, labelled with the time.

Each function takes arrays / SimResult-like objects (attributes ``t, r, y, u, v, v_hat, wind,
status, diverged_at``, optional ``saturated``) and a path. What the disturbance figure shows
beyond v and v_hat is computed in :mod:`dobc_cli.advise.lumped`, not here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..conventions import INPUT_NAMES, INPUT_UNITS_LIST, OUTPUT_NAMES, OUTPUT_UNITS_LIST
from .factory import new_figure, save_figure

#: Data spans below this (in the axis unit: m, rad, N, N m, m/s) are drawn flat as ≡ 0.
FLAT_FLOOR = 1e-9
REF_COLOUR = "#000000"
#: The reference line: black, dashed, on top of the responses.
REF_STYLE = {"color": REF_COLOUR, "ls": "--", "lw": 1.3, "zorder": 5}
#: Colour of each controller, the same in every figure (paper: response in blue).
CTRL_COLOURS = {"dobc": "#1f4fd8", "pid": "#2ca02c", "lqr": "#d62728", "lqi": "#ff7f0e"}
_EXTRA_COLOURS = ("#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#7f7f7f")
#: Injected disturbance and lumped disturbance in the disturbance figure.
V_STYLE = {"color": "#8B4513", "ls": "-", "lw": 1.4}
LUMPED_STYLE = {"color": "#000000", "ls": "-.", "lw": 0.9, "zorder": 6}


def controller_colour(name: str, index: int = 0) -> str:
    """The colour of a controller (or of the ``index``-th run of ``dobc compare``)."""
    if name in CTRL_COLOURS:
        return CTRL_COLOURS[name]
    return _EXTRA_COLOURS[index % len(_EXTRA_COLOURS)]


def flat_span(*arrays: np.ndarray) -> tuple[bool, float]:
    """Whether the finite data of ``arrays`` spans less than :data:`FLAT_FLOOR`, and its largest
    magnitude (0 when there is no finite data)."""
    vals = [np.asarray(a, dtype=float).ravel() for a in arrays]
    data = np.concatenate(vals) if vals else np.zeros(0)
    data = data[np.isfinite(data)]
    if data.size == 0:
        return True, 0.0
    return bool(np.ptp(data) < FLAT_FLOOR), float(np.max(np.abs(data)))


def flat_label(biggest: float, centre: float = 0.0) -> str:
    """The label of a flat axis: ``≡ 0 (|max| = 3.1e-14)`` (or ``≡ c`` for a constant)."""
    if abs(centre) < FLAT_FLOOR:
        return f"≡ 0 (|max| = {biggest:.2g})"
    return f"≡ {centre:.6g}"


def flatten_if_noise(ax, *arrays: np.ndarray, axis: str = "y") -> bool:
    """Draw ``axis`` of ``ax`` flat when its data is below the floor; returns whether it did."""
    flat, biggest = flat_span(*arrays)
    if not flat:
        return False
    data = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays])
    data = data[np.isfinite(data)]
    centre = float(np.mean(data)) if data.size else 0.0
    if abs(centre) < FLAT_FLOOR:
        centre = 0.0
    text = flat_label(biggest, centre)
    getattr(ax, f"set_{axis}lim")(centre - 1.0, centre + 1.0)
    if axis == "z":
        ax.set_zticks([centre])
        ax.set_zlabel(f"{ax.get_zlabel()} {text}")
    else:
        ax.text(0.5, 0.8, text, transform=ax.transAxes, ha="center", va="center", fontsize=8,
                color="#444444", bbox={"fc": "white", "ec": "#bbbbbb", "alpha": 0.85})
    return True


def mark_divergence(axes: Sequence, res, colour: str, label: str) -> None:
    """A vertical dotted line at a diverged flight's end in every axis, labelled on the first."""
    if getattr(res, "status", "ok") == "ok" or not np.isfinite(res.diverged_at):
        return
    for ax in axes:
        ax.axvline(res.diverged_at, color=colour, ls=":", lw=1.4)
    axes[0].annotate(f"{label} diverged\nt = {res.diverged_at:.2f} s", (res.diverged_at, 1.0),
                     xycoords=("data", "axes fraction"), xytext=(3, -3),
                     textcoords="offset points", ha="left", va="top", fontsize=7, color=colour)


def _stack(ylabels: tuple[str, ...], *, left: float, height: float = 8.0, head: float = 0.75):
    """A figure of stacked time axes sharing t, one per label, with fixed margins (``head``
    inches above the axes for the title and the legend).

    Margins are fixed: tight_layout measures every tick label, which was most of the drawing
    time.
    """
    fig = new_figure((7, height))
    axes = fig.subplots(len(ylabels), 1, sharex=True, squeeze=False)[:, 0]
    top = 1.0 - head / height
    fig.subplots_adjust(left=left, right=0.97, top=top, bottom=0.55 / height, hspace=0.2)
    for ax, label in zip(axes, ylabels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    return fig, axes


def _legend(fig, axes, *, ncol: int | None = None, fontsize: int = 8) -> None:
    """One legend for the figure, above the axes: every distinct label of every axis."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels and not lab.startswith("_"):
                handles.append(h)
                labels.append(lab)
    if handles:
        top = max(ax.get_position().y1 for ax in axes)
        fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, top + 0.004),
                   ncol=ncol or min(len(labels), 5), fontsize=fontsize, frameon=False)


def _finish(fig, axes, title: str, path: Path, *, ncol: int | None = None) -> Path:
    """Title on top, one legend above the axes, t label at the bottom; write ``path``."""
    _legend(fig, axes, ncol=ncol)
    fig.suptitle(title, y=0.995, va="top", fontsize=10)
    axes[-1].set_xlabel("t [s]")
    save_figure(fig, path)
    return path


def _label(name: str, res) -> str:
    return name if getattr(res, "status", "ok") == "ok" else f"{name} (diverged)"


def tracking_figure(runs: Mapping[str, object], path: Path, title: str) -> Path:
    """Reference and response for x, y, z, psi, one colour per run."""
    first = next(iter(runs.values()))
    fig, axes = _stack(tuple(f"{OUTPUT_NAMES[k]} [{OUTPUT_UNITS_LIST[k]}]" for k in range(4)),
                       left=0.13)
    for k, ax in enumerate(axes):
        ax.plot(first.t, first.r[:, k], label="reference", **REF_STYLE)
        for i, (c, res) in enumerate(runs.items()):
            ax.plot(res.t, res.y[:, k], color=controller_colour(c, i), lw=1.0,
                    label=_label(c, res))
        flatten_if_noise(ax, first.r[:, k], *(res.y[:, k] for res in runs.values()))
    for i, (c, res) in enumerate(runs.items()):
        mark_divergence(axes, res, controller_colour(c, i), c)
    return _finish(fig, axes, f"{title}: reference vs response", path)


def path3d_figure(runs: Mapping[str, object], path: Path, title: str) -> Path:
    """The 3-D path; an axis with no motion above the floor is drawn flat and says so."""
    first = next(iter(runs.values()))
    fig = new_figure((6, 5.4))
    ax = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0.02, right=0.92, top=0.86, bottom=0.04)
    ax.plot(first.r[:, 0], first.r[:, 1], first.r[:, 2], label="reference", **REF_STYLE)
    for i, (c, res) in enumerate(runs.items()):
        col = controller_colour(c, i)
        ax.plot(res.y[:, 0], res.y[:, 1], res.y[:, 2], color=col, lw=1.0, label=_label(c, res))
        if res.status != "ok":
            ok = np.isfinite(res.y[:, 0])
            if ok.any():
                j = int(np.nonzero(ok)[0][-1])
                ax.scatter([res.y[j, 0]], [res.y[j, 1]], [res.y[j, 2]], marker="X", s=50,
                           color=col, label=f"{c} diverged (t = {res.diverged_at:.2f} s)")
    for k, name in enumerate("xyz"):
        getattr(ax, f"set_{name}label")(f"{name} [m]")
        flatten_if_noise(ax, first.r[:, k], *(res.y[:, k] for res in runs.values()), axis=name)
    _legend(fig, [ax], ncol=4)
    fig.suptitle(f"{title}: 3-D path", y=0.995, va="top", fontsize=10)
    save_figure(fig, path)
    return path


def error_figure(runs: Mapping[str, object], path: Path, title: str,
                 bands: Mapping[str, tuple[np.ndarray, int]] | None = None) -> Path:
    """|e_xyz| (log, cut at the floor) and the per-axis errors, one colour per run.

    ``bands`` (multi-seed runs): per controller, its (N_steps+1, 3) p5/p50/p95 of |e_xyz| [m]
    over the realisations that did not diverge and how many they are; the p5-p95 band is
    shaded in the controller's colour behind its kept (median-rmse) flight.
    """
    fig, axes = _stack(("|e_xyz| [m]", "e [m]"), left=0.13, height=5.5)
    styles = ("-", "--", ":")
    e_all, norms = [], []  # per-axis errors; |e_xyz| and the bands' edges (the y range)
    for i, (c, res) in enumerate(runs.items()):
        col = controller_colour(c, i)
        e = res.y - res.r
        e_all.append(e[:, :3])
        enorm = np.sqrt(np.sum(e[:, :3] ** 2, axis=1))
        norms.append(enorm)
        band, n_band = (bands or {}).get(c, (None, 0))
        if band is not None and np.isfinite(band).any():
            axes[0].fill_between(res.t, band[:, 0], band[:, 2], color=col, alpha=0.2, lw=0,
                                 label=f"{c} p5-p95, {n_band} seeds")
            norms.append(band[:, [0, 2]].ravel())
        axes[0].plot(res.t, enorm, color=col, lw=1.0,
                     label=_label(c, res))
        for k in range(3):
            axes[1].plot(res.t, e[:, k], color=col, ls=styles[k], lw=0.9)
    # Line styles name the axes once (black handles), colours the runs.
    for k in range(3):
        axes[1].plot([], [], color="k", ls=styles[k], lw=0.9, label=f"e_{OUTPUT_NAMES[k]}")
    norm = np.concatenate(norms)
    if not flatten_if_noise(axes[0], norm):
        axes[0].set_yscale("log")
        top = np.nanmax(norm)
        positive = norm[np.isfinite(norm) & (norm > FLAT_FLOOR)]
        axes[0].set_ylim(max(FLAT_FLOOR, positive.min() / 2) if positive.size else FLAT_FLOOR,
                         top * 2)
    flatten_if_noise(axes[1], *e_all)
    for i, (c, res) in enumerate(runs.items()):
        mark_divergence(axes, res, controller_colour(c, i), c)
    # With bands: a column per controller (band over line), then the axes' line styles.
    ncol = len(runs) + 2 if len(norms) > len(runs) else 6
    return _finish(fig, axes, f"{title}: tracking error", path, ncol=ncol)


def control_figure(runs: Mapping[str, object], path: Path, title: str) -> Path:
    """Control inputs (deviation from hover); a panel of saturated rotors when limits hit."""
    sat = {c: r.saturated for c, r in runs.items() if getattr(r, "saturated", None) is not None}
    hit = any(np.any(np.asarray(s) > 0) for s in sat.values())
    labels = tuple(f"u_{INPUT_NAMES[k]} [{INPUT_UNITS_LIST[k]}]" for k in range(4))
    fig, axes = _stack(labels + (("rotors at a limit [-]",) if hit else ()), left=0.15,
                       height=9.5 if hit else 8.0)
    for k in range(4):
        for i, (c, res) in enumerate(runs.items()):
            axes[k].plot(res.t[:-1], res.u[:, k], color=controller_colour(c, i), lw=0.9,
                         label=_label(c, res))
        flatten_if_noise(axes[k], *(res.u[:, k] for res in runs.values()))
    note = ""
    if hit:
        for i, (c, res) in enumerate(runs.items()):
            if c in sat:
                axes[4].step(res.t[:-1], sat[c], where="post", color=controller_colour(c, i),
                             lw=0.9)
        axes[4].set_ylim(-0.2, 4.2)
        note = " (rotor limits hit)"
    elif sat:
        note = " (rotor limits on, never reached)"
    for i, (c, res) in enumerate(runs.items()):
        mark_divergence(axes, res, controller_colour(c, i), c)
    return _finish(fig, axes, f"{title}: control input, deviation from hover{note}", path)


def disturbance_figure(res, path: Path, title: str, lumped: np.ndarray | None = None,
                       name: str = "dobc") -> Path:
    """Injected v, the estimate v_hat and (when given) the lumped input-equivalent disturbance
    that v_hat really estimates (:mod:`dobc_cli.advise.lumped`), per input channel."""
    fig, axes = _stack(tuple(f"{INPUT_NAMES[k]} [{INPUT_UNITS_LIST[k]}]" for k in range(4)),
                       left=0.15, height=8.6, head=1.1)
    t = res.t[:-1]
    # Only DOBC estimates v (the LQR baseline's v_hat is 0, the PID has none).
    observer = name == "dobc"
    for k, ax in enumerate(axes):
        ax.plot(t, res.v[:, k], label="v, injected input disturbance", **V_STYLE)
        if lumped is not None:
            ax.plot(t, lumped[:, k], label="lumped d = v + wind drag + model mismatch "
                    "- reference feed-forward (true plant, through Bn)", **LUMPED_STYLE)
        if observer:
            ax.plot(t, res.v_hat[:, k], color=controller_colour(name), lw=1.6, alpha=0.75,
                    label=f"v_hat, estimate ({name})")
        flatten_if_noise(ax, res.v[:, k], *((res.v_hat[:, k],) if observer else ()),
                         *(() if lumped is None else (lumped[:, k],)))
    mark_divergence(axes, res, controller_colour(name), name)
    what = "injected, estimated and lumped" if observer else \
        f"injected and lumped ({name}: no disturbance observer)"
    return _finish(fig, axes, f"{title}: input disturbance: {what}", path, ncol=1)


def wind_figure(t: np.ndarray, wind: np.ndarray, mean: Sequence[float], path: Path,
                title: str) -> Path:
    """Wind per world axis: its gust (wind - mean) and its mean."""
    fig, axes = _stack(tuple(f"w_{a} [m/s]" for a in "xyz"), left=0.13, height=6.5)
    for k, ax in enumerate(axes):
        ax.plot(t, wind[:, k] - mean[k], color="#1f77b4", lw=0.9, label="gust (Dryden)")
        ax.axhline(mean[k], color="k", ls="--", lw=1.2, label="mean wind")
        flatten_if_noise(ax, wind[:, k] - mean[k], [mean[k]])
    return _finish(fig, axes, f"{title}: wind velocity (world frame)", path)


def plot_all(runs: Mapping[str, object], out_dir: Path, title: str, *, scenario=None,
             design=None, seed_tables: Mapping[str, object] | None = None) -> list[Path]:
    """Write every figure of a result; returns the paths written.

    Parameters
    ----------
    runs : mapping of str to SimResult
        One flight per controller (the reference is taken from the first).
    out_dir : Path
        Directory for the PNG files.
    title : str
        Figure title prefix (the scenario name).
    scenario : Scenario, optional
        Gives the mean wind (``wind.png`` is drawn whenever its wind is on).
    design : Design, optional
        With ``scenario``: the nominal model for the lumped disturbance.
    seed_tables : mapping of str to SeedTable, optional
        A multi-seed run's tables (:mod:`dobc_cli.montecarlo`): their |e_xyz| bands are shaded
        in ``error.png``.

    Files: ``tracking.png``, ``path3d.png``, ``error.png``, ``control.png``,
    ``disturbance.png`` (of DOBC, or the first controller), ``wind.png`` (wind on).
    """
    out_dir = Path(out_dir)
    bands = {c: (t.exyz_band, t.band_realisations) for c, t in (seed_tables or {}).items()
             if getattr(t, "exyz_band", None) is not None}
    paths = [tracking_figure(runs, out_dir / "tracking.png", title),
             path3d_figure(runs, out_dir / "path3d.png", title),
             error_figure(runs, out_dir / "error.png", title, bands),
             control_figure(runs, out_dir / "control.png", title)]
    name = "dobc" if "dobc" in runs else next(iter(runs))
    est = runs[name]
    lumped = None
    if scenario is not None and design is not None:
        from ..advise.lumped import lumped_of

        lumped = lumped_of(est, design, scenario.design.model)[0]
    paths.append(disturbance_figure(est, out_dir / "disturbance.png", title, lumped, name))
    wind_on = scenario.wind.enabled if scenario is not None else bool(np.any(est.wind != 0))
    if wind_on:
        mean = scenario.wind.mean if scenario is not None else np.nanmean(est.wind, axis=0)
        paths.append(wind_figure(est.t, est.wind, tuple(mean), out_dir / "wind.png", title))
    return paths
