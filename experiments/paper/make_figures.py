"""Regenerate the paper's figures and the claims table.

    python experiments/paper/make_figures.py            # PNGs into experiments/paper/figures/

Runs every scenario of this folder on the linear plant (the paper's) and its twin in
``nonlinear/``, draws each figure in the paper's style (reference brown, response blue), and
prints the table of the paper's claims against dobc's measured values (Markdown, for README.md).
The noise-free column reruns the linear scenario with ``disturbance.intensity = 0``.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dobc_cli.plots import REF_COLOUR, RESP_COLOUR  # noqa: E402
from dobc_cli.results import atomic_write  # noqa: E402
from dobc_cli.runner import simulate_scenario  # noqa: E402
from dobc_cli.scenario import load_scenario  # noqa: E402

HERE = Path(__file__).resolve().parent
FIG_DIR = HERE / "figures"
FIGS = ("fig1_line", "fig2_spiral", "fig3_conic", "fig4_conic_mismatch", "fig5a_mass_minus30",
        "fig5b_inertia_minus15", "fig5c_mass_1p5kg")
CYCLE = 2 * math.pi / 2.5  # one oscillation at 2.5 rad/s [s]


def run(path: Path, *overrides: str):
    sc = load_scenario(path, overrides)
    _, runs, metrics = simulate_scenario(sc)
    return sc, runs["dobc"], metrics["dobc"]


def figure(name: str, lin, non) -> Path:
    """Reference vs response for x, y, z: linear plant (left), nonlinear plant (right)."""
    fig, axes = plt.subplots(3, 2, figsize=(8, 5.5), sharex=True)
    for col, (label, res) in enumerate((("linear plant (paper)", lin),
                                        ("nonlinear 6-DOF plant", non))):
        for k, ax in enumerate(axes[:, col]):
            ax.plot(res.t, res.r[:, k], color=REF_COLOUR, lw=1.6)
            ax.plot(res.t, res.y[:, k], color=RESP_COLOUR, lw=0.9)
            ax.set_ylabel("xyz"[k] + " [m]")
            ax.grid(alpha=0.3)
        axes[0, col].set_title(f"{label}: {res.status}", fontsize=9)
        axes[-1, col].set_xlabel("t [s]")
    fig.suptitle(f"{name}: reference (brown) and response (blue)", fontsize=10)
    fig.tight_layout()
    out = FIG_DIR / f"{name}.png"
    atomic_write(out, lambda p: fig.savefig(p, dpi=70, format="png"))
    plt.close(fig)
    return out


def fmt(v: float, unit: str = "m") -> str:
    if not math.isfinite(v):
        return "never"
    return f"{v:.3g} {unit}"


def main() -> None:
    FIG_DIR.mkdir(exist_ok=True)
    m = {}
    for name in FIGS:
        _, lin, ml = run(HERE / f"{name}.yaml")
        _, non, mn = run(HERE / "nonlinear" / f"{name}.yaml")
        _, _, m0 = run(HERE / f"{name}.yaml", "disturbance.intensity=0")
        m[name] = (ml, mn, m0)
        print(f"wrote {figure(name, lin, non).relative_to(HERE.parent.parent)}")

    def row(claim, key, name, test, unit="m"):
        ml, mn, m0 = m[name]
        vals = (ml[key], mn[key], m0[key])
        # A convergence time of 0 means the error never left the band: nothing to judge.
        verdict = ["no transient" if key.startswith("convergence_time") and v == 0
                   else "holds" if test(v) else "does not hold" for v in vals]
        return (f"| {claim} | `{key}` | {fmt(vals[0], unit)} ({verdict[0]}) | "
                f"{fmt(vals[1], unit)} ({verdict[1]}) | {fmt(vals[2], unit)} |")

    small = lambda v: v < 0.01  # noqa: E731 - "tracks": a 1 cm tail error
    print("\n| paper's claim | metric | linear plant | nonlinear plant | linear, no noise |")
    print("|---|---|---|---|---|")
    print(row("Fig. 1: the line is tracked (integrator D, random walk)", "tail_max_xyz",
              "fig1_line", small))
    print(row("Fig. 2: the spiral is tracked (sinusoidal D)", "tail_max_xyz", "fig2_spiral",
              small))
    print(row("Fig. 3: the conic is tracked (sinusoidal D)", "tail_max_xyz", "fig3_conic", small))
    print(row("Fig. 4: integrator D on the conic fails to track", "tail_max_y",
              "fig4_conic_mismatch", lambda v: v > 0.05))
    print(row("Fig. 5A: mass -30 %: y approaches the reference after ~2 cycles "
              f"({2 * CYCLE:.1f} s)", "convergence_time_y", "fig5a_mass_minus30",
              lambda v: v <= 2.5 * CYCLE, "s"))
    print(row("Fig. 5A: mass -30 %: tracking as good as before (all axes)", "tail_max_xyz",
              "fig5a_mass_minus30", small))
    print(row(f"Fig. 5B: inertia -15 %: converges after ~3 cycles ({3 * CYCLE:.1f} s)",
              "convergence_time_y", "fig5b_inertia_minus15", lambda v: v <= 3.5 * CYCLE, "s"))
    print(row("Fig. 5B: inertia -15 %: errors stay within 0.002 m", "tail_max_y",
              "fig5b_inertia_minus15", lambda v: v <= 0.002))
    print(row("Mass up to 1.5 kg: high tracking performance (y)", "tail_max_y",
              "fig5c_mass_1p5kg", small))
    print(row("Mass up to 1.5 kg: high tracking performance (all axes)", "tail_max_xyz",
              "fig5c_mass_1p5kg", small))


if __name__ == "__main__":
    main()
