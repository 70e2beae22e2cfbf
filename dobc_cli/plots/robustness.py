"""The robustness map's figure: the spectral radius of the closed loop over one or two plant
parameters (:mod:`dobc_cli.robustness` computes it), with the stability boundary rho = 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..results.units import parameter_label
from ..robustness import RobustnessMap
from .factory import new_figure, save_figure


def plot_map(path: Path, rmap: RobustnessMap, title: str) -> Path:
    """Heatmap of rho (2-D) or a line (1-D), with the stability boundary rho = 1."""
    fig = new_figure((6.5, 4.5))
    ax = fig.subplots()
    if rmap.rho.ndim == 1:
        ax.plot(rmap.axes[0], rmap.rho, marker="o", ms=3)
        ax.axhline(1.0, color="k", ls="--", lw=1, label="stability boundary")
        ax.set_xlabel(parameter_label(rmap.paths[0]))
        ax.set_ylabel("spectral radius [-]")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    else:
        x, y = rmap.axes[1], rmap.axes[0]
        im = ax.pcolormesh(x, y, rmap.rho, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label="spectral radius of the closed loop [-]")
        if rmap.rho.min() < 1.0 < rmap.rho.max():
            ax.contour(x, y, rmap.rho, levels=[1.0], colors="r", linewidths=1.5)
        unstable = rmap.rho >= 1.0
        if unstable.any():
            yy, xx = np.meshgrid(y, x, indexing="ij")
            ax.scatter(xx[unstable], yy[unstable], marker="x", color="r", s=12,
                       label="unstable (rho >= 1)")
            # Below the axes, outside the map.
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize=8,
                      frameon=False)
        ax.set_xlabel(parameter_label(rmap.paths[1]))
        ax.set_ylabel(parameter_label(rmap.paths[0]))
    ax.set_title(f"{title}: nominal design on perturbed plants", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
