"""One colour per controller in every figure of the project (runs, compare, seeds, paired,
sweeps, the paper figures), and the legend entry of a multi-seed run's controller.

DOBC blue, PID green, LQR red; a further run of the same controller (``dobc compare``) a shade
of its hue, never another controller's colour; any other name (a plug-in) one of
:data:`_EXTRA_COLOURS` by its index.
"""

from __future__ import annotations

#: Colour of each controller, the same in every figure (paper: response in blue).
CTRL_COLOURS = {"dobc": "#1f4fd8", "pid": "#2ca02c", "lqr": "#d62728", "lqi": "#bcbd22"}
_EXTRA_COLOURS = ("#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#7f7f7f")


#: Further shades of each controller's hue (a second DOBC run in ``dobc compare``).
CTRL_SHADES = {"dobc": ("#1f4fd8", "#6fa8ff", "#0b2470", "#3d8bd9", "#9bb7f0"),
               "pid": ("#2ca02c", "#8fd18f", "#125c12", "#5fbf3f", "#b5e0a0"),
               "lqr": ("#d62728", "#ff9896", "#7a1010", "#e8603c", "#f5b0b0")}


def controller_shade(name: str, k: int, index: int = 0) -> str:
    """The ``k``-th shade of a controller's colour (k = 0: :func:`controller_colour`)."""
    if name in CTRL_SHADES:
        shades = CTRL_SHADES[name]
        return shades[k % len(shades)]
    return controller_colour(name, index)


def controller_colour(name: str, index: int = 0) -> str:
    """The colour of a controller (or of the ``index``-th run of ``dobc compare``)."""
    if name in CTRL_COLOURS:
        return CTRL_COLOURS[name]
    return _EXTRA_COLOURS[index % len(_EXTRA_COLOURS)]


def diverged_fraction(status) -> tuple[int, int]:
    """(diverged, total) of a per-seed status array."""
    k = sum(str(s) != "ok" for s in status)
    return k, len(status)


def diverged_label(name: str, status) -> str:
    """``dobc (diverged 15/20)`` -- every multi-seed legend says how many diverged."""
    k, n = diverged_fraction(status)
    return f"{name} (diverged {k}/{n})"
