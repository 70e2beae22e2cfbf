"""The robustness map's figure: the spectral radius of the closed loop over one or two plant
parameters (:mod:`dobc_cli.robustness` computes it), with the stability boundary rho = 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..results.units import parameter_label
from ..robustness import RobustnessMap
from .factory import new_figure, save_figure

#: Below this |1 - rho| the colour scale is linear (a symmetric log scale beyond it).
LIN_MARGIN = 1e-4


def plot_map(path: Path, rmap: RobustnessMap, title: str) -> Path:
    """Heatmap of the stability margin 1 - rho (2-D) or rho on a line (1-D), with the stability
    boundary rho = 1.

    2-D: the first swept parameter on x and the second on y (the sweep heatmap's order); the
    colour is 1 - rho on a symmetric log scale centred on 0 (blue stable, red unstable, white
    at the boundary), so 0.98 and 0.9999 are told apart; the rho = 1 contour is drawn and
    labelled wherever the map crosses it.
    """
    from matplotlib.colors import SymLogNorm

    fig = new_figure((7.2, 5.0))
    ax = fig.subplots()
    if rmap.rho.ndim == 1:
        ax.plot(rmap.axes[0], rmap.rho, marker="o", ms=3)
        ax.axhline(1.0, color="k", ls="--", lw=1, label="stability boundary rho = 1")
        ax.set_xlabel(parameter_label(rmap.paths[0]))
        ax.set_ylabel("spectral radius rho [-]")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    else:
        x, y = rmap.axes[0], rmap.axes[1]
        rho = np.asarray(rmap.rho, dtype=float).T  # rows: y (the second parameter)
        margin = 1.0 - rho
        big = float(np.nanmax(np.abs(margin))) if np.isfinite(margin).any() else 1.0
        small = np.abs(margin[np.isfinite(margin) & (margin != 0)])
        # Linear only well below the smallest distance on the map: its whole range is on the
        # log part of the scale, so 0.98 and 0.996 differ visibly.
        lin = min(LIN_MARGIN, float(small.min()) / 10) if small.size else LIN_MARGIN
        big = max(big, 10 * lin)
        norm = SymLogNorm(linthresh=lin, vmin=-big, vmax=big, base=10)
        im = ax.pcolormesh(x, y, margin, shading="nearest", cmap="RdBu", norm=norm)
        cb = fig.colorbar(im, ax=ax)
        cb.set_label("stability margin 1 - rho [-] (< 0: unstable)")
        near = [v for v in (0.9, 0.99) if np.nanmin(rho) < v < np.nanmax(rho)]
        if near:  # how far from 1, as text on the map
            cn = ax.contour(x, y, rho, levels=near, colors="#555555", linewidths=0.7,
                            linestyles="--")
            ax.clabel(cn, fmt={v: f"rho = {v:g}" for v in near}, fontsize=7)
        if np.nanmin(rho) < 1.0 < np.nanmax(rho):
            cs = ax.contour(x, y, rho, levels=[1.0], colors="k", linewidths=1.6)
            ax.clabel(cs, fmt={1.0: "rho = 1"}, fontsize=8)
        unstable = rho >= 1.0
        if unstable.any():
            xx, yy = np.meshgrid(x, y, indexing="xy")
            ax.scatter(xx[unstable], yy[unstable], marker="x", color="k", s=10, lw=0.7,
                       label="unstable (rho >= 1)")
            # Below the axes, outside the map.
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize=8,
                      frameon=False)
        ax.set_xlabel(parameter_label(rmap.paths[0]))
        ax.set_ylabel(parameter_label(rmap.paths[1]))
        ax.set_title(f"rho from {np.nanmin(rho):.6g} to {np.nanmax(rho):.6g}", fontsize=8,
                     loc="right")
    fig.suptitle(f"{title}: nominal design on perturbed plants", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
