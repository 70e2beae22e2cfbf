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


def save_figure(fig: Any, path: Path, *, dpi: int = SCREEN_DPI) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically (temp + rename) at ``dpi`` [1/in]."""
    from ..results.layout import atomic_write

    path = Path(path)
    atomic_write(path, lambda p: fig.savefig(p, dpi=dpi, format="png"))
    return path
