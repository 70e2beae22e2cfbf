"""Figures of one flight (matplotlib, Agg backend, PNG written atomically).

Conventions shared by every figure (and by ``dobc compare`` and the paper figures):

* one colour per controller (:func:`controller_colour`: DOBC blue, PID green, LQR red), the
  reference always black and dashed (:data:`REF_STYLE`);
* one legend per figure, above the axes (outside the data);
* an axis whose data span is below :data:`FLAT_FLOOR` (in the axis unit) is rounding noise: it
  is drawn flat, with one tick at its value, and labelled ``≡ 0 (|max| = ...)`` instead of
  being autoscaled to fill the panel; a log axis is cut at the floor;
* a diverged flight ends at a vertical dotted line in its colour, labelled with the time.

Each function takes arrays / SimResult-like objects (attributes ``t, r, y, u, v, v_hat, wind,
status, diverged_at``, optional ``saturated``) and a path. What the disturbance figure shows
beyond v and v_hat is computed in :mod:`dobc_cli.lumped`, not here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..conventions import INPUT_NAMES, INPUT_UNITS_LIST, OUTPUT_NAMES, OUTPUT_UNITS_LIST
from .colours import controller_colour, diverged_label
from .factory import new_figure, save_figure

#: Data spans below this (in the axis unit: m, rad, N, N m, m/s) are drawn flat as ≡ 0.
FLAT_FLOOR = 1e-9
REF_COLOUR = "#000000"
#: The reference line: black, dashed, on top of the responses.
REF_STYLE = {"color": REF_COLOUR, "ls": "--", "lw": 1.3, "zorder": 5}
#: Injected disturbance and lumped disturbance in the disturbance figure.
V_STYLE = {"color": "#8B4513", "ls": "-", "lw": 1.4}
LUMPED_STYLE = {"color": "#000000", "ls": "-.", "lw": 0.9, "zorder": 6}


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
    # One tick, at the value: the span of the axis is no scale of the data.
    getattr(ax, f"set_{axis}ticks")([centre])
    if axis == "z":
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
        width, height = fig.get_size_inches()
        # As many columns as the widest label allows across the figure, rows beyond that;
        # the axes move down to make room (no entry is cut at the figure's edge).
        entry = max(len(lab) for lab in labels) * 0.0075 * fontsize + 0.5  # [in]
        fit = max(1, int(width * 0.98 // entry))
        cols = max(1, min(ncol or min(len(labels), 5), fit, len(labels)))
        rows = -(-len(labels) // cols)
        room = 1.0 - (0.32 + 0.175 * rows) / height  # the title above the legend
        top = max(ax.get_position().y1 for ax in axes)
        if room < top:
            fig.subplots_adjust(top=room)
            top = max(ax.get_position().y1 for ax in axes)
        fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, top + 0.004),
                   ncol=cols, fontsize=fontsize, frameon=False)


def _finish(fig, axes, title: str, path: Path, *, ncol: int | None = None) -> Path:
    """Title on top, one legend above the axes, t label at the bottom; write ``path``."""
    _legend(fig, axes, ncol=ncol)
    fig.suptitle(title, y=0.995, va="top", fontsize=10)
    axes[-1].set_xlabel("t [s]")
    save_figure(fig, path)
    return path


def _label(name: str, res) -> str:
    """A run's legend entry: its own (``Drawn.legend``: a multi-seed run's "dobc (diverged
    15/20)") or the name, "(diverged)" when the drawn flight diverged."""
    legend = getattr(res, "legend", None) or name
    return legend if getattr(res, "status", "ok") == "ok" else f"{legend}; this flight diverged"


def _colour(name: str, index: int, res) -> str:
    """A run's colour: its own (``Drawn.colour``) or its controller's."""
    return getattr(res, "colour", None) or controller_colour(name, index)


class Drawn:
    """A flight as drawn: the SimResult-like ``res`` (every attribute forwarded) with its own
    ``legend`` and ``colour`` (None: the controller's)."""

    def __init__(self, res, legend: str | None = None, colour: str | None = None) -> None:
        self._res = res
        self.legend = legend
        self.colour = colour

    def __getattr__(self, name: str):
        if name.startswith("__") or name == "_res":  # pickle's probes before _res is set
            raise AttributeError(name)
        return getattr(self._res, name)


def tracking_figure(runs: Mapping[str, object], path: Path, title: str) -> Path:
    """Reference and response for x, y, z, psi, one colour per run."""
    first = next(iter(runs.values()))
    fig, axes = _stack(tuple(f"{OUTPUT_NAMES[k]} [{OUTPUT_UNITS_LIST[k]}]" for k in range(4)),
                       left=0.13)
    for k, ax in enumerate(axes):
        ax.plot(first.t, first.r[:, k], label="reference", **REF_STYLE)
        for i, (c, res) in enumerate(runs.items()):
            ax.plot(res.t, res.y[:, k], color=_colour(c, i, res), lw=1.0,
                    label=_label(c, res))
        flatten_if_noise(ax, first.r[:, k], *(res.y[:, k] for res in runs.values()))
    for i, (c, res) in enumerate(runs.items()):
        mark_divergence(axes, res, _colour(c, i, res), c)
    return _finish(fig, axes, f"{title}: reference vs response", path)


def path3d_figure(runs: Mapping[str, object], path: Path, title: str) -> Path:
    """The 3-D path beside its x-y view (top view, equal scales); an axis with no motion
    above the floor is drawn flat and says so."""
    first = next(iter(runs.values()))
    fig = new_figure((11, 5.4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    fig.subplots_adjust(left=0.02, right=0.97, top=0.84, bottom=0.1, wspace=0.15)
    ax.plot(first.r[:, 0], first.r[:, 1], first.r[:, 2], label="reference", **REF_STYLE)
    top.plot(first.r[:, 0], first.r[:, 1], **REF_STYLE)
    for i, (c, res) in enumerate(runs.items()):
        col = _colour(c, i, res)
        ax.plot(res.y[:, 0], res.y[:, 1], res.y[:, 2], color=col, lw=1.0, label=_label(c, res))
        top.plot(res.y[:, 0], res.y[:, 1], color=col, lw=1.0)
        ok = np.isfinite(res.y[:, 0])
        if ok.any():
            top.plot([res.y[ok, 0][0]], [res.y[ok, 1][0]], "o", color=col, ms=4)
        if res.status != "ok" and ok.any():
            j = int(np.nonzero(ok)[0][-1])
            ax.scatter([res.y[j, 0]], [res.y[j, 1]], [res.y[j, 2]], marker="X", s=50,
                       color=col, label=f"{c} diverged (t = {res.diverged_at:.2f} s)")
            top.plot([res.y[j, 0]], [res.y[j, 1]], "X", color=col, ms=7)
    for k, name in enumerate("xyz"):
        getattr(ax, f"set_{name}label")(f"{name} [m]")
        flatten_if_noise(ax, first.r[:, k], *(res.y[:, k] for res in runs.values()), axis=name)
    ax.xaxis.set_major_locator(_few_ticks())
    ax.yaxis.set_major_locator(_few_ticks())
    ax.tick_params(labelsize=7)
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.set_title("x-y (top view; o start)", fontsize=9)
    _legend(fig, [ax], ncol=4)
    fig.suptitle(f"{title}: 3-D path", y=0.995, va="top", fontsize=10)
    save_figure(fig, path)
    return path


def _few_ticks():
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(4)


#: A tail panel (or a symlog axis) is added when the whole flight's peak exceeds the tail's by
#: this factor: the start-up would otherwise set the scale and hide the steady state.
TAIL_RATIO = 20.0


def _tail_mask(t: np.ndarray, tail_start: float | None, n: int | None = None) -> np.ndarray:
    tt = np.asarray(t)[: n if n is not None else None]
    return tt >= (tail_start if tail_start is not None else np.inf)


def _peak(a: np.ndarray) -> float:
    a = np.abs(np.asarray(a, dtype=float))
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else 0.0


def error_figure(runs: Mapping[str, object], path: Path, title: str,
                 bands: Mapping[str, tuple[np.ndarray, int]] | None = None,
                 diverged: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                 tail_start: float | None = None) -> Path:
    """|e_xyz| (log, cut at the floor) and the per-axis errors, one colour per run.

    ``bands`` (multi-seed runs): per controller, its (N_steps+1, 3) p5/p50/p95 of |e_xyz| [m]
    over the realisations that did not diverge and how many they are; the p5-p95 band is
    shaded in the controller's colour behind its representative flight. ``diverged``: per
    controller, ``(seeds (K,), |e_xyz| (K, N_steps+1))`` of diverged realisations, drawn
    faintly up to their divergence. ``tail_start`` [s]: when the start-up dwarfs the steady
    state (:data:`TAIL_RATIO`), a third panel shows the per-axis errors over the tail alone.
    """
    e_of = {c: res.y - res.r for c, res in runs.items()}
    first = next(iter(runs.values()))
    tail = _tail_mask(first.t, tail_start)
    whole = max(_peak(e[:, :3]) for e in e_of.values())
    steady = max(_peak(e[tail, :3]) for e in e_of.values()) if tail.any() else 0.0
    with_tail = bool(tail.any()) and steady > 0 and whole > TAIL_RATIO * steady
    labels = ("|e_xyz| [m]", "e [m]") + ((f"tail, t >= {tail_start:g} s: e [m]",)
                                         if with_tail else ())
    fig, axes = _stack(labels, left=0.13, height=7.5 if with_tail else 5.5)
    styles = ("-", "--", ":")
    e_all, norms = [], []  # per-axis errors; |e_xyz| and the bands' edges (the y range)
    for i, (c, res) in enumerate(runs.items()):
        col = _colour(c, i, res)
        e = e_of[c]
        e_all.append(e[:, :3])
        enorm = np.sqrt(np.sum(e[:, :3] ** 2, axis=1))
        norms.append(enorm)
        band, n_band = (bands or {}).get(c, (None, 0))
        if band is not None and np.isfinite(band).any():
            axes[0].fill_between(res.t, band[:, 0], band[:, 2], color=col, alpha=0.2, lw=0,
                                 label=f"{c} p5-p95, {n_band} seeds")
            norms.append(band[:, [0, 2]].ravel())
        div = (diverged or {}).get(c)
        if div is not None and len(div[0]):
            for row in np.atleast_2d(div[1]):
                axes[0].plot(res.t[: row.size], row, color=col, lw=0.6, alpha=0.3)
            axes[0].plot([], [], color=col, lw=0.6, alpha=0.5,
                         label=f"{c}: {len(div[0])} diverged seeds, until divergence")
            d = np.asarray(div[1], dtype=float)
            norms.append(d[np.isfinite(d) & (d < 1e3)])
        axes[0].plot(res.t, enorm, color=col, lw=1.0,
                     label=_label(c, res))
        for k in range(3):
            axes[1].plot(res.t, e[:, k], color=col, ls=styles[k], lw=0.9)
            if with_tail:
                axes[2].plot(res.t[tail], e[tail, k], color=col, ls=styles[k], lw=0.9)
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
    if with_tail:
        # The tail panel shares t; its y range is the tail's alone (the x range stays whole,
        # so the panel reads "the same flight, zoomed in y after t_tail").
        axes[2].set_ylim(-1.15 * steady, 1.15 * steady)
        axes[2].axvspan(first.t[0], tail_start, color="#f2f2f2", zorder=0)
        axes[2].text(0.5 * (first.t[0] + tail_start), 0.0, "start-up: see above",
                     ha="center", va="center", fontsize=8, color="#777777")
        axes[2].axvline(tail_start, color="#888888", lw=0.8)
        axes[1].axvline(tail_start, color="#888888", lw=0.8)
    for i, (c, res) in enumerate(runs.items()):
        mark_divergence(axes, res, _colour(c, i, res), c)
    # With bands: a column per controller (band over line), then the axes' line styles.
    ncol = len(runs) + 2 if len(norms) > len(runs) else 6
    return _finish(fig, axes, f"{title}: tracking error", path, ncol=ncol)


def rotor_limits(scenario) -> dict[int, tuple[float, str]]:
    """Per input channel k, the rotors' attainable |u_k| (roll/pitch ``d_mm b_t omega_max^2``,
    yaw ``2 k_d omega_max^2``, the advisor's ``linear-validity`` numbers [N m]) and a note
    whether the plant enforces them (``plant.rotors.enabled``)."""
    rot = scenario.plant.rotors
    on = "enforced" if rot.enabled else "not enforced: plant.rotors off"
    tau = rot.d_mm * rot.b_t * rot.omega_max ** 2
    yaw = 2 * rot.k_d * rot.omega_max ** 2
    return {1: (tau, on), 2: (tau, on), 3: (yaw, on)}


def control_figure(runs: Mapping[str, object], path: Path, title: str,
                   limits: Mapping[int, tuple[float, str]] | None = None,
                   tail_start: float | None = None) -> Path:
    """Control inputs (deviation from hover); a panel of saturated rotors when limits hit.

    ``limits`` (:func:`rotor_limits`): per channel, the rotors' attainable |u| drawn as two
    grey dash-dot lines. ``tail_start`` [s]: when a channel's start-up peak exceeds its tail's
    by :data:`TAIL_RATIO`, a second column shows every channel over the tail alone, on its own
    scale, so the steady state stays readable beside the spike.
    """
    sat = {c: r.saturated for c, r in runs.items() if getattr(r, "saturated", None) is not None}
    hit = any(np.any(np.asarray(s) > 0) for s in sat.values())
    labels = tuple(f"u_{INPUT_NAMES[k]} [{INPUT_UNITS_LIST[k]}]" for k in range(4))
    first = next(iter(runs.values()))
    tail = _tail_mask(first.t, tail_start, first.u.shape[0])
    whole = [max(_peak(res.u[:, k]) for res in runs.values()) for k in range(4)]
    steady = [max(_peak(res.u[tail, k]) for res in runs.values()) if tail.any() else 0.0
              for k in range(4)]
    zoom = any(st > FLAT_FLOOR and w > TAIL_RATIO * st for w, st in zip(whole, steady,
                                                                         strict=True))
    fig, axes = _stack(labels + (("rotors at a limit [-]",) if hit else ()), left=0.15,
                       height=9.5 if hit else 8.0)
    right = []
    if zoom:
        fig.set_size_inches(11.5, fig.get_size_inches()[1])
        fig.subplots_adjust(left=0.09, right=0.62)
        for k, ax in enumerate(axes[:4]):
            pos = ax.get_position()
            rax = fig.add_axes((0.71, pos.y0, 0.27, pos.height),
                               sharex=right[0] if right else None)
            rax.grid(alpha=0.3)
            if k < 3:
                rax.tick_params(labelbottom=False)
            right.append(rax)
        right[0].set_title(f"tail, t >= {tail_start:g} s (own scale)", fontsize=9)
    for k in range(4):
        for i, (c, res) in enumerate(runs.items()):
            axes[k].plot(res.t[:-1], res.u[:, k], color=_colour(c, i, res), lw=0.9,
                         label=_label(c, res))
            if zoom:
                right[k].plot(res.t[:-1][tail], res.u[tail, k], color=_colour(c, i, res),
                              lw=0.9)
        if zoom:
            flatten_if_noise(right[k], *(res.u[tail, k] for res in runs.values()))
        if flatten_if_noise(axes[k], *(res.u[:, k] for res in runs.values())):
            continue
        if limits and k in limits:
            lim, note = limits[k]
            for sign in (1, -1):
                axes[k].axhline(sign * lim, color="#555555", ls="-.", lw=0.9,
                                label=f"rotors' attainable torque ({note})" if sign > 0
                                else "_")
            axes[k].annotate(f"±{lim:.3g} N m", (1.0, lim), xycoords=("axes fraction", "data"),
                             xytext=(-2, 2), textcoords="offset points", ha="right",
                             va="bottom", fontsize=7, color="#555555")
    if zoom:
        right[-1].set_xlabel("t [s]")
    note = ""
    if hit:
        for i, (c, res) in enumerate(runs.items()):
            if c in sat:
                axes[4].step(res.t[:-1], sat[c], where="post", color=_colour(c, i, res),
                             lw=0.9)
        axes[4].set_ylim(-0.2, 4.2)
        note = " (rotor limits hit)"
    elif sat:
        note = " (rotor limits on, never reached)"
    for i, (c, res) in enumerate(runs.items()):
        mark_divergence(axes, res, _colour(c, i, res), c)
    return _finish(fig, axes, f"{title}: control input, deviation from hover{note}", path)


def disturbance_figure(res, path: Path, title: str, lumped: np.ndarray | None = None,
                       name: str = "dobc") -> Path:
    """Injected v, the estimate v_hat and (when given) the lumped input-equivalent disturbance
    that v_hat really estimates (:mod:`dobc_cli.lumped`), per input channel."""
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
                    label=f"v_hat, estimate ({getattr(res, 'legend', None) or name})")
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


#: What the figures read of a flight (:func:`_light`).
_DRAWN_FIELDS = ("t", "r", "y", "u", "v", "v_hat", "wind", "status", "diverged_at",
                 "diverged_reason", "saturated", "controller")


def _light(res) -> Drawn:
    """``res`` as drawn, holding only what the figures read (:data:`_DRAWN_FIELDS`, the same
    arrays, no copy), so a job pickles without the flight's class (whose module imports the
    numerical core)."""
    from types import SimpleNamespace

    inner = res._res if isinstance(res, Drawn) else res
    data = SimpleNamespace(**{f: getattr(inner, f, None) for f in _DRAWN_FIELDS})
    data.status = data.status or "ok"
    return Drawn(data, getattr(res, "legend", None), getattr(res, "colour", None))


class FigureJob:
    """One figure of a result to draw: ``func(*args, path=out_dir / name, **kwargs)``.

    Self-contained (the function of this package and the data it draws, no scenario or
    design), so another process can draw it (:mod:`dobc_cli.plots.worker`); ``weight`` is its
    relative drawing time, to share the jobs between processes."""

    def __init__(self, name: str, func, args: tuple, kwargs: dict, weight: float) -> None:
        self.name, self.func, self.args, self.kwargs, self.weight = (name, func, args, kwargs,
                                                                     weight)

    def draw(self, out_dir: Path) -> Path:
        """Write the figure into ``out_dir``; returns its path."""
        return self.func(*self.args, path=Path(out_dir) / self.name, **self.kwargs)


def figure_jobs(runs: Mapping[str, object], title: str, *, scenario=None, design=None,
                seed_tables: Mapping[str, object] | None = None) -> list[FigureJob]:
    """The figures of a result as :class:`FigureJob` s, in the order :func:`plot_all` writes
    them (same arguments as :func:`plot_all`). What a figure draws beyond the flights (the
    lumped disturbance, the tail window, the rotors' limits) is computed here."""
    tables = dict(seed_tables or {})
    many = bool(tables) and len(next(iter(tables.values())).status) > 1
    bands = {c: (t.exyz_band, t.band_realisations) for c, t in tables.items()
             if getattr(t, "exyz_band", None) is not None}
    diverged = {c: t.diverged_exyz for c, t in tables.items()
                if getattr(t, "diverged_exyz", None) is not None}
    if many:
        t0 = next(iter(tables.values()))
        rule = getattr(t0, "series_rule", "") or f"of {len(t0.status)} seeds"
        title = f"{title}, seed {t0.series_seed} ({rule})"
        runs = {c: Drawn(r, diverged_label(c, tables[c].status)) if c in tables else r
                for c, r in runs.items()}
    tail = limits = None
    if scenario is not None:
        from ..metrics import metric_window

        tail = metric_window(scenario.metrics, scenario.duration)[0]
        limits = rotor_limits(scenario)
    flown, runs = runs, {c: _light(r) for c, r in runs.items()}
    jobs = [FigureJob("tracking.png", tracking_figure, (runs,), {"title": title}, 1.0),
            FigureJob("path3d.png", path3d_figure, (runs,), {"title": title}, 0.7),
            FigureJob("error.png", error_figure, (runs,),
                      {"title": title, "bands": bands, "diverged": diverged,
                       "tail_start": tail}, 0.9),
            FigureJob("control.png", control_figure, (runs,),
                      {"title": title, "limits": limits, "tail_start": tail}, 1.3)]
    name = "dobc" if "dobc" in runs else next(iter(runs))
    est = runs[name]
    lumped = None
    if scenario is not None and design is not None:
        from ..advise.lumped import lumped_of

        lumped = lumped_of(flown[name], design, scenario.design.model)[0]
    jobs.append(FigureJob("disturbance.png", disturbance_figure, (est,),
                          {"title": title, "lumped": lumped, "name": name}, 0.7))
    wind_on = scenario.wind.enabled if scenario is not None else bool(np.any(est.wind != 0))
    if wind_on:
        mean = scenario.wind.mean if scenario is not None else np.nanmean(est.wind, axis=0)
        jobs.append(FigureJob("wind.png", wind_figure, (est.t, est.wind, tuple(mean)),
                              {"title": title}, 0.7))
    if many:
        from .seeds import paired_figure, seeds_figure

        name = scenario.name if scenario is not None else title
        jobs.append(FigureJob("seeds.png", seeds_figure, (tables,), {"title": name}, 1.5))
        if len(tables) > 1:
            jobs.append(FigureJob("paired.png", paired_figure, (tables,), {"title": name},
                                  1.0))
    return jobs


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
        Gives the mean wind (``wind.png`` is drawn whenever its wind is on), the tail window
        and the rotors' limits.
    design : Design, optional
        With ``scenario``: the nominal model for the lumped disturbance.
    seed_tables : mapping of str to SeedTable, optional
        A multi-seed run's tables (:mod:`dobc_cli.montecarlo`): every title names the
        representative seed, every legend the fraction diverged; the |e_xyz| bands and the
        diverged realisations are drawn in ``error.png``; ``seeds.png`` (and, with two or more
        controllers, ``paired.png``) are written.

    Files: ``tracking.png``, ``path3d.png``, ``error.png``, ``control.png``,
    ``disturbance.png`` (of DOBC, or the first controller), ``wind.png`` (wind on),
    ``seeds.png`` and ``paired.png`` (multi-seed). :func:`figure_jobs` gives the same figures
    as jobs another process can draw (``dobc run``: :mod:`dobc_cli.plots.worker`).
    """
    return [job.draw(out_dir) for job in figure_jobs(runs, title, scenario=scenario,
                                                     design=design, seed_tables=seed_tables)]
