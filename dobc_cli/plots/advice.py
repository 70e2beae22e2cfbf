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

#: Line style of each input channel (tau_phi and tau_theta coincide on a symmetric vehicle:
#: tau_theta is dashed on top so tau_phi stays visible beneath it).
CHANNEL_STYLE = {"T": {"color": "#444444", "ls": "-", "lw": 1.3},
                 "tau_phi": {"color": "#1f77b4", "ls": "-", "lw": 2.6, "alpha": 0.55},
                 "tau_theta": {"color": "#d62728", "ls": "--", "lw": 1.2},
                 "tau_psi": {"color": "#2ca02c", "ls": "-.", "lw": 1.3}}


def crossings(omega: np.ndarray, L: np.ndarray) -> tuple[list, list]:
    """The gain crossings (|L| = 1: ``(omega, phase margin [deg])``) and the phase crossings
    (phase = -180 mod 360: ``(omega, gain margin [dB])``) of a sampled return ratio, each
    interpolated linearly between the two samples that bracket it."""
    mag = 20 * np.log10(np.maximum(np.abs(L), 1e-300))
    ph = np.degrees(np.unwrap(np.angle(L)))
    gains, phases = [], []
    for k in np.flatnonzero(np.sign(mag[:-1]) * np.sign(mag[1:]) < 0):
        f = mag[k] / (mag[k] - mag[k + 1])
        gains.append((float(omega[k] + f * (omega[k + 1] - omega[k])),
                      _pm(ph[k] + f * (ph[k + 1] - ph[k]))))
    q = (ph + 180.0) / 360.0  # integer at -180 mod 360
    for k in np.flatnonzero(np.floor(q[:-1]) != np.floor(q[1:])):
        n = max(np.floor(q[k]), np.floor(q[k + 1]))
        f = (n - q[k]) / (q[k + 1] - q[k])
        phases.append((float(omega[k] + f * (omega[k + 1] - omega[k])),
                       float(-(mag[k] + f * (mag[k + 1] - mag[k])))))
    return gains, phases


def _pm(phase_deg: float) -> float:
    """Phase margin [deg] of a gain crossing at ``phase_deg``: its distance from -180 (mod
    360), in [-180, 180)."""
    return float((phase_deg + 360.0) % 360.0 - 180.0)


def plot_margins(path: Path, resp, title: str) -> Path:
    """Bode (magnitude [dB], unwrapped phase [deg]) and Nyquist of the per-channel loops at the
    input, each channel's smallest gain margin (GM) and phase margin (PM) marked."""
    fig = new_figure((11, 7.2))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.45, 1))
    ax_m, ax_p, ax_n = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0]), \
        fig.add_subplot(gs[:, 1])
    ax_p.sharex(ax_m)
    notes = []
    for j, c in enumerate(INPUT_NAMES):
        L = resp.channel[j]
        st = CHANNEL_STYLE.get(c, {})
        mag = 20 * np.log10(np.maximum(np.abs(L), 1e-300))
        ph = np.degrees(np.unwrap(np.angle(L)))
        ax_m.semilogx(resp.omega, mag, label=c, **st)
        ax_p.semilogx(resp.omega, ph, label=c, **st)
        # Nyquist inside |L| <= 5 (the loop has poles on the unit circle: D's and the plant's
        # integrators, where |L| is unbounded).
        Lc = np.where(np.abs(L) <= 5, L, np.nan)
        ax_n.plot(Lc.real, Lc.imag, label=c, **st)
        gains, phases = crossings(resp.omega, L)
        col = st.get("color", "k")
        parts = []
        if gains:
            w, pm = min(gains, key=lambda g: abs(g[1]))
            ax_m.plot([w], [0.0], "o", color=col, ms=6, mfc="none", mew=1.5)
            k = int(np.argmin(np.abs(resp.omega - w)))
            ax_p.plot([w], [ph[k]], "o", color=col, ms=6, mfc="none", mew=1.5)
            parts.append(f"PM {pm:+.3g} deg at {w:.3g} rad/s")
        if phases:
            w, gm = min(phases, key=lambda g: abs(g[1]))
            ax_m.plot([w], [-gm], "s", color=col, ms=6, mfc="none", mew=1.5)
            parts.append(f"GM {gm:+.3g} dB at {w:.3g} rad/s")
        notes.append(f"{c:>9}: " + ("; ".join(parts) if parts else "no crossing in the band"))
    ax_m.axhline(0, color="k", lw=0.8)
    ax_m.set_ylim(bottom=max(ax_m.get_ylim()[0], -120))
    lo, hi = ax_p.get_ylim()
    for k in range(int(np.floor((lo - 180) / 360)), int(np.ceil((hi - 180) / 360)) + 1):
        ax_p.axhline(180 + 360 * k, color="k", lw=0.8, ls=":")  # -180 mod 360
    ax_p.set_ylim(lo, hi)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase of L [deg], unwrapped\n(dotted: -180 mod 360)")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.legend(fontsize=8, ncol=4, loc="lower left")
    ax_m.set_title("o: gain crossing (PM), square: phase crossing (GM)", fontsize=8)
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
    if np.allclose(resp.channel[1], resp.channel[2], rtol=1e-9, atol=1e-12):
        notes.append("tau_phi and tau_theta coincide (symmetric vehicle): tau_theta dashed "
                     "over tau_phi")
    fig.suptitle(f"{title}: loop broken at the plant input, one channel at a time (the "
                 "others closed)", fontsize=10)
    fig.tight_layout(rect=(0, 0.02 + 0.025 * len(notes), 1, 0.97))
    fig.text(0.01, 0.01, "\n".join(notes), fontsize=7.5, va="bottom", ha="left",
             family="monospace")
    save_figure(fig, path)
    return path


#: Unit of each channel's gain to the tracking error (sensitivity.png): the output it moves
#: over the channel's unit.
GAIN_UNITS = {"T": "m/N", "tau_phi": "m/(N m)", "tau_theta": "m/(N m)", "tau_psi": "rad/(N m)"}


def plot_sensitivity(path: Path, omega: np.ndarray, gains: dict[str, np.ndarray],
                     marks: dict[str, float], title: str) -> Path:
    """Gain [dB] from each input (label -> |G(e^{jwTs})|) to the tracking error vs frequency,
    with vertical lines at ``marks`` (label -> frequency [rad/s])."""
    fig = new_figure((9, 5.2))
    ax = fig.add_subplot(1, 1, 1)
    for label, g in gains.items():
        st = next((v for k, v in CHANNEL_STYLE.items() if f" {k} " in f" {label} "),
                  {"color": "#9467bd", "ls": "-", "lw": 1.8})
        ax.semilogx(omega, 20 * np.log10(np.maximum(g, 1e-300)), label=label, **st)
    for k, (label, w) in enumerate(marks.items()):
        ax.axvline(w, color=f"C{k + 5}", ls=":", lw=1.2, label=label)
    ax.set_ylim(bottom=max(ax.get_ylim()[0], -120))  # the ZOH zero at Nyquist dives to -inf
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("gain to the tracking error [dB re its unit]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_title(f"{title}: input disturbance and reference to tracking error\n(true plant, "
                 "nominal design; largest singular value over the outputs)", fontsize=9)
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
        # Thrust and roll/pitch torques move the position (e_x, e_y, e_z) [m]; the yaw torque
        # the heading e_psi [rad]: one unit per curve.
        rows = slice(3, 4) if c == "tau_psi" else slice(0, 3)
        G = frequency_response(sys.M, sys.Bv[:, j:j + 1], sys.Ce[rows], zs)[:, :, 0]
        to = "e_psi" if c == "tau_psi" else "e_xyz"
        gains[f"{c} -> {to} [{GAIN_UNITS[c]}]"] = np.abs(G).max(axis=1)
    Gr = frequency_response(sys.M, sys.Br, sys.Ce, zs) - np.eye(4)
    gains["reference -> e (sensitivity) [-]"] = np.linalg.svd(Gr, compute_uv=False)[:, 0]
    marks = {f"D root {a / Ts:.3g} rad/s": a / Ts for a, _ in unit_circle_roots(design.D)
             if a > 1e-9}
    tr = scenario.trajectory
    if tr.type in ("spiral", "conic") and tr.angular_rate:
        marks[f"reference {abs(tr.angular_rate):.3g} rad/s"] = abs(tr.angular_rate)
    out = Path(out_dir)
    return [plot_margins(out / "margins.png", resp, scenario.name),
            plot_sensitivity(out / "sensitivity.png", resp.omega, gains, marks, scenario.name)]
