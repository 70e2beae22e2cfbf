"""The one figure factory and PNG writer of every plot (runs, sweeps, robustness, advice,
comparisons, the paper figures).

DPI policy: figures a run, sweep, comparison or the advisor writes for the screen are saved at
:data:`SCREEN_DPI`; the publication figures (``experiments/paper/make_figures.py``) at
:data:`PAPER_DPI`. Figures are bare Agg :class:`~matplotlib.figure.Figure` objects: pyplot's
import and figure manager cost a third of a second and keep figures alive until closed, and
nothing here shows a window. Every PNG is written atomically (a temporary file in the target
directory, then one rename), so an interrupted run never leaves half a figure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: Screen figures (run, sweep, robustness, advice, compare) [dots per inch].
SCREEN_DPI = 100
#: Publication figures [dots per inch].
PAPER_DPI = 300


def new_figure(figsize: tuple[float, float]) -> Any:
    """A bare Agg figure of ``figsize`` [in] (width, height), no pyplot."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def colormap(name: str) -> Any:
    """The matplotlib colour map ``name`` (without pyplot)."""
    import matplotlib

    return matplotlib.colormaps[name]


#: zlib level of the PNG files: 3 encodes in about half the time of PIL's default 6; with
#: the alpha channel of an opaque figure left out the files are still smaller than before.
PNG_LEVEL = 3


def save_figure(fig: Any, path: Path, *, dpi: int = SCREEN_DPI) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (temp + rename) at ``dpi`` [1/in]:
    RGB when the figure is opaque (it always is here: its alpha channel is all 255), else
    matplotlib's RGBA."""
    from ..results.layout import atomic_write

    path = Path(path)
    opaque = fig.get_facecolor()[3] == 1.0

    def write(p: Path) -> None:
        if not opaque:
            fig.savefig(p, dpi=dpi, format="png")
            return
        import numpy as np
        from PIL import Image

        fig.set_dpi(dpi)
        fig.canvas.draw()
        rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
        Image.fromarray(rgb).save(p, format="png", compress_level=PNG_LEVEL,
                                  dpi=(dpi, dpi))

    atomic_write(path, write)
    return path
