"""Figures of the advisor: the loop at the plant input and the disturbance-to-error gain.

``margins.png``: Bode magnitude and phase of each input channel's return ratio (the other
channels closed) and its Nyquist plot, with the unit circle and the critical point.
``sensitivity.png``: the gain from each plant-input disturbance channel and from the reference
to the tracking error (largest singular value over the outputs) against frequency, with the
reference's angular rate and D's frequencies marked. Nothing is computed here but what is drawn
(the numbers come from :mod:`dobc_cli.advise`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..conventions import INPUT_NAMES
from ..scenario import Scenario
from .factory import new_figure, save_figure


def plot_margins(path: Path, resp, title: str) -> Path:
    """Bode (magnitude [dB], phase [deg]) and Nyquist of the per-channel loops at the input."""
    fig = new_figure((10, 6.5))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.4, 1))
    ax_m, ax_p, ax_n = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0]), \
        fig.add_subplot(gs[:, 1])
    for j, c in enumerate(INPUT_NAMES):
        L = resp.channel[j]
        ax_m.semilogx(resp.omega, 20 * np.log10(np.abs(L)), label=c)
        ax_p.semilogx(resp.omega, np.degrees(np.unwrap(np.angle(L))), label=c)
        # Nyquist inside |L| <= 5 (the loop has poles on the unit circle: D's and the plant's
        # integrators, where |L| is unbounded).
        Lc = np.where(np.abs(L) <= 5, L, np.nan)
        ax_n.plot(Lc.real, Lc.imag, label=c)
    ax_m.axhline(0, color="k", lw=0.8)
    ax_m.set_ylim(bottom=max(ax_m.get_ylim()[0], -120))
    for k in (-180, 180):
        ax_p.axhline(k, color="k", lw=0.8, ls="--")
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase of L [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.legend(fontsize=8)
    th = np.linspace(0, 2 * math.pi, 200)
    ax_n.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    ax_n.plot([-1], [0], "r+", ms=12, mew=2)
    ax_n.set_xlim(-3, 3)
    ax_n.set_ylim(-3, 3)
    ax_n.set_aspect("equal")
    ax_n.set_xlabel("Re L")
    ax_n.set_ylabel("Im L")
    ax_n.set_title("Nyquist (|L| <= 5), critical point -1", fontsize=9)
    for ax in (ax_m, ax_p, ax_n):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{title}: loop broken at the plant input, one channel at a time", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    return path


def plot_sensitivity(path: Path, omega: np.ndarray, gains: dict[str, np.ndarray],
                     marks: dict[str, float], title: str) -> Path:
    """Gain [dB] from each input (label -> |G(e^{jwTs})|) to the tracking error vs frequency,
    with vertical lines at ``marks`` (label -> frequency [rad/s])."""
    fig = new_figure((8, 4.8))
    ax = fig.add_subplot(1, 1, 1)
    for label, g in gains.items():
        ax.semilogx(omega, 20 * np.log10(np.maximum(g, 1e-300)), label=label)
    for k, (label, w) in enumerate(marks.items()):
        ax.axvline(w, color=f"C{k + 5}", ls="--", lw=1, label=label)
    ax.set_ylim(bottom=max(ax.get_ylim()[0], -120))  # the ZOH zero at Nyquist dives to -inf
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("largest singular value to e = y - r [dB]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"{title}: disturbance and reference to tracking error (true plant, nominal "
                 "design)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    return path


def plot_advice(scenario: Scenario, design, out_dir: Path) -> list[Path]:
    """Write ``margins.png`` and ``sensitivity.png`` for a scenario to ``out_dir``."""
    from ..advise import unit_circle_roots
    from ..advise.margins import frequency_response, loop_at_input
    from ..robustness import loop_system

    sys = loop_system(design, scenario.true_vehicle())
    Ts = design.Ts
    resp = loop_at_input(sys, Ts)
    zs = np.exp(1j * resp.omega * Ts)
    gains = {}
    for j, c in enumerate(INPUT_NAMES):
        G = frequency_response(sys.M, sys.Bv[:, j:j + 1], sys.Ce, zs)[:, :, 0]
        gains[f"input disturbance {c} [m or rad per N or N m]"] = np.abs(G).max(axis=1)
    Gr = frequency_response(sys.M, sys.Br, sys.Ce, zs) - np.eye(4)
    gains["reference (sensitivity) [-]"] = np.linalg.svd(Gr, compute_uv=False)[:, 0]
    marks = {f"D root {a / Ts:.3g} rad/s": a / Ts for a, _ in unit_circle_roots(design.D)
             if a > 1e-9}
    tr = scenario.trajectory
    if tr.type in ("spiral", "conic") and tr.angular_rate:
        marks[f"reference {abs(tr.angular_rate):.3g} rad/s"] = abs(tr.angular_rate)
    out = Path(out_dir)
    return [plot_margins(out / "margins.png", resp, scenario.name),
            plot_sensitivity(out / "sensitivity.png", resp.omega, gains, marks, scenario.name)]
