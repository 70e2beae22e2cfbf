"""Regenerate the paper's figures and the claims table.

    python experiments/paper/make_figures.py            # PNGs into experiments/paper/figures/

Runs every scenario of this folder on the linear plant (the paper's), the same scenario on the
nonlinear 6-DOF plant (``--set plant.model=nonlinear``) and its resized twin in ``nonlinear/``.
Figures are at publication size (7 in wide, 300 dpi, text >= 8 pt) with one legend each:

* ``<name>.png``: x, y, z of reference and response, the linear plant on the left and the
  nonlinear plant on the right *on the same reference* when the nonlinear plant can fly it;
  otherwise the linear plant alone, and
* ``<name>_nonlinear.png``: the nonlinear plant on the resized reference of ``nonlinear/``, its
  title saying why (when and how the paper-sized reference diverged).

It prints the table of the paper's claims against dobc's measured values (Markdown, for
README.md). The noise-free column reruns the linear scenario with ``disturbance.intensity = 0``.
"""

from __future__ import annotations

import math
from pathlib import Path

from dobc_cli.plots.factory import PAPER_DPI, new_figure, save_figure
from dobc_cli.plots.flight import (
    REF_STYLE,
    controller_colour,
    flatten_if_noise,
    mark_divergence,
)
from dobc_cli.runner import simulate_scenario
from dobc_cli.scenario import load_scenario

HERE = Path(__file__).resolve().parent
FIG_DIR = HERE / "figures"
FIGS = ("fig1_line", "fig2_spiral", "fig3_conic", "fig4_conic_mismatch", "fig5a_mass_minus30",
        "fig5b_inertia_minus15", "fig5c_mass_1p5kg")
CYCLE = 2 * math.pi / 2.5  # one oscillation at 2.5 rad/s [s]
#: Publication size: 7 in wide at 300 dpi, no text below 8 pt.
WIDTH, FONT = 7.0, 8.5


def run(path: Path, *overrides: str):
    sc = load_scenario(path, overrides)
    _, runs, metrics = simulate_scenario(sc)
    return sc, runs["dobc"], metrics["dobc"]


def _columns(panels: list[tuple[str, object]], title: str, out: Path) -> Path:
    """x, y, z of reference and response, one column per (label, flight); one legend."""
    import textwrap

    title = "\n".join(textwrap.fill(line, 78) for line in title.split("\n"))
    lines = title.count("\n") + 1
    head = 0.85 + 0.17 * lines  # [in]: title lines, the legend, the panel titles
    height = 4.9 + head
    fig = new_figure((WIDTH, height))
    axes = fig.subplots(3, len(panels), sharex=True, squeeze=False)
    fig.subplots_adjust(left=0.1, right=0.98, top=1 - head / height, bottom=0.5 / height,
                        hspace=0.15, wspace=0.3)
    colour = controller_colour("dobc")
    for col, (label, res) in enumerate(panels):
        for k, ax in enumerate(axes[:, col]):
            ax.plot(res.t, res.r[:, k], label="reference", **REF_STYLE)
            ax.plot(res.t, res.y[:, k], color=colour, lw=1.0, label="DOBC response")
            flatten_if_noise(ax, res.r[:, k], res.y[:, k])
            ax.set_ylabel(f"{'xyz'[k]} [m]", fontsize=FONT)
            ax.tick_params(labelsize=FONT)
            ax.grid(alpha=0.3)
            for t in ax.texts:
                t.set_fontsize(FONT)
        mark_divergence(axes[:, col], res, colour, "DOBC")
        axes[0, col].set_title(f"{label}: {res.status}", fontsize=FONT + 0.5)
        axes[-1, col].set_xlabel("t [s]", fontsize=FONT)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center",
               bbox_to_anchor=(0.5, 1 - (head - 0.3) / height), ncol=2, fontsize=FONT,
               frameon=False)
    fig.suptitle(title, y=0.995, va="top", fontsize=FONT + 1.5)
    return save_figure(fig, out, dpi=PAPER_DPI)


def figures(name: str, lin, same, twin_sc, twin) -> list[Path]:
    """The figure(s) of one paper figure; see the module docstring."""
    if same.status == "ok":
        return [_columns([("linear plant (paper)", lin), ("nonlinear 6-DOF plant", same)],
                         f"{name}: linear and nonlinear plant, the same reference",
                         FIG_DIR / f"{name}.png")]
    out = [_columns([("linear plant (paper)", lin)], f"{name}: the paper's linear plant",
                    FIG_DIR / f"{name}.png")]
    why = (f"why resized: on the paper's reference the nonlinear plant diverges at t = "
           f"{same.diverged_at:.2f} s ({same.diverged_reason})")
    out.append(_columns([("nonlinear 6-DOF plant", twin)],
                        f"{twin_sc.name}: resized reference (nonlinear/{name}.yaml)\n{why}",
                        FIG_DIR / f"{name}_nonlinear.png"))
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
        _, same, ms = run(HERE / f"{name}.yaml", "plant.model=nonlinear")
        twin_sc, twin, mn = run(HERE / "nonlinear" / f"{name}.yaml")
        _, _, m0 = run(HERE / f"{name}.yaml", "disturbance.intensity=0")
        m[name] = (ml, ms if same.status == "ok" else same, mn, m0)
        for p in figures(name, lin, same, twin_sc, twin):
            print(f"wrote {p.relative_to(HERE.parent.parent)}")

    def row(claim, key, name, test, unit="m"):
        ml, ms, mn, m0 = m[name]
        if isinstance(ms, dict):
            same = fmt(ms[key], unit)
            same += " (no transient)" if key.startswith("convergence_time") and ms[key] == 0 \
                else (" (holds)" if test(ms[key]) else " (does not hold)")
        else:
            same = f"diverges at {ms.diverged_at:.2f} s"
        vals = (ml[key], mn[key], m0[key])
        # A convergence time of 0 means the error never left the band: nothing to judge.
        verdict = ["no transient" if key.startswith("convergence_time") and v == 0
                   else "holds" if test(v) else "does not hold" for v in vals]
        return (f"| {claim} | `{key}` | {fmt(vals[0], unit)} ({verdict[0]}) | {same} | "
                f"{fmt(vals[1], unit)} ({verdict[1]}) | {fmt(vals[2], unit)} |")

    small = lambda v: v < 0.01  # noqa: E731 - "tracks": a 1 cm tail error
    print("\n| paper's claim | metric | linear plant | nonlinear, paper's reference | "
          "nonlinear, resized reference | linear, no noise |")
    print("|---|---|---|---|---|---|")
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
