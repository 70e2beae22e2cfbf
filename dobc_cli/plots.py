"""Figures of one flight (matplotlib, Agg backend, PNG).

Colours follow the paper's figures: reference in brown, response in blue. Each function takes
arrays/SimResult objects and a path; none computes anything but what it draws.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .scenario import INPUT_NAMES, OUTPUT_NAMES

REF_COLOUR = "#8B4513"  # brown, as in the paper
RESP_COLOUR = "#1f4fd8"  # blue
CTRL_COLOURS = {"dobc": RESP_COLOUR, "pid": "#2ca02c", "lqr": "#d62728"}
DPI = 90


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _figure(figsize: tuple[float, float]):
    """A bare Agg :class:`~matplotlib.figure.Figure` (no pyplot: its import and figure
    manager cost a third of a second and are not needed to write PNG files)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> None:
    from .results import atomic_write

    atomic_write(path, lambda p: fig.savefig(p, dpi=DPI, format="png"))


def _stack(ylabels: tuple[str, ...], *, left: float):
    """A figure of stacked time axes sharing t, one per label, with fixed margins.

    Margins (and legend places, see :func:`_finish`) are fixed: tight_layout measures every
    tick label and loc="best" searches against every plotted point, which was most of the
    drawing time.
    """
    fig = _figure((7, 8))
    axes = fig.subplots(len(ylabels), 1, sharex=True)
    fig.subplots_adjust(left=left, right=0.97, top=0.95, bottom=0.07, hspace=0.2)
    for ax, label in zip(axes, ylabels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    return fig, axes


def _finish(fig, axes, title: str, path: Path, *, loc: str, fontsize: int) -> Path:
    """Title on top, legend in the top axes at ``loc``, t label at the bottom; write ``path``."""
    axes[0].legend(loc=loc, fontsize=fontsize)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    _save(fig, path)
    return path


def plot_all(runs: Mapping[str, object], out_dir: Path, title: str) -> list[Path]:
    """Write every figure of a result; returns the paths written.

    Parameters
    ----------
    runs : mapping of str to SimResult
        One flight per controller (the reference is taken from the first).
    out_dir : Path
        Directory for the PNG files.
    title : str
        Figure title prefix (the scenario name).
    """
    out_dir = Path(out_dir)
    first = next(iter(runs.values()))
    t = first.t
    paths = []
    units = ("m", "m", "m", "rad")

    fig, axes = _stack(tuple(f"{OUTPUT_NAMES[k]} [{units[k]}]" for k in range(4)), left=0.13)
    for k, ax in enumerate(axes):
        ax.plot(t, first.r[:, k], color=REF_COLOUR, lw=1.6, label="reference")
        for c, res in runs.items():
            ax.plot(t, res.y[:, k], color=CTRL_COLOURS.get(c, None), lw=1.0, label=c)
    paths.append(_finish(fig, axes, f"{title}: reference vs response", out_dir / "tracking.png",
                         loc="upper left", fontsize=8))

    fig = _figure((6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(first.r[:, 0], first.r[:, 1], first.r[:, 2], color=REF_COLOUR, lw=1.6,
            label="reference")
    for c, res in runs.items():
        ax.plot(res.y[:, 0], res.y[:, 1], res.y[:, 2], color=CTRL_COLOURS.get(c), lw=1.0, label=c)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{title}: 3-D path")
    paths.append(out_dir / "path3d.png")
    _save(fig, paths[-1])

    fig = _figure((7, 5))
    axes = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.93, bottom=0.1, hspace=0.15)
    for c, res in runs.items():
        e = res.y - res.r
        axes[0].plot(t, np.sqrt(np.sum(e[:, :3] ** 2, axis=1)), color=CTRL_COLOURS.get(c),
                     label=c)
        for k in range(3):
            axes[1].plot(t, e[:, k], lw=0.9, label=f"{c} e_{OUTPUT_NAMES[k]}")
    axes[0].set_ylabel("|e_xyz| [m]")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("e [m]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(f"{title}: tracking error")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    paths.append(out_dir / "error.png")
    _save(fig, paths[-1])

    iu = ("N", "N m", "N m", "N m")
    fig, axes = _stack(tuple(f"u_{INPUT_NAMES[k]} [{iu[k]}]" for k in range(4)), left=0.15)
    for k, ax in enumerate(axes):
        for c, res in runs.items():
            ax.plot(t[:-1], res.u[:, k], color=CTRL_COLOURS.get(c), lw=0.9, label=c)
    paths.append(_finish(fig, axes, f"{title}: control input (deviation from hover)",
                         out_dir / "control.png", loc="upper right", fontsize=7))

    # The disturbance estimate of the observer-based controller (the baselines have none).
    est = runs.get("dobc", first)
    fig, axes = _stack(tuple(f"v_{INPUT_NAMES[k]} [{iu[k]}]" for k in range(4)), left=0.15)
    for k, ax in enumerate(axes):
        ax.plot(t[:-1], est.v[:, k], color=REF_COLOUR, lw=1.4, label="v (true)")
        ax.plot(t[:-1], est.v_hat[:, k], color=RESP_COLOUR, lw=0.9, ls="--", label="v_hat")
    paths.append(_finish(fig, axes, f"{title}: input disturbance, true vs estimated "
                         f"({est.controller})", out_dir / "disturbance.png", loc="upper right",
                         fontsize=7))
    return paths
