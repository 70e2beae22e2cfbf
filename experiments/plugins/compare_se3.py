"""The SE(3) plug-in beside DOBC and the PID on the nonlinear plant (docs/plugins.md's table).

Usage::

    python experiments/plugins/compare_se3.py [--seeds 20]

Per case, the median over the seeds of ``tail_rmse_xyz`` [m] and the divergence count of each
controller, every controller on the same realisations (``dobc run --seeds``). The cases are
configs/conic_nonlinear.yaml (conic), the same at hover, a figure-eight, and configs/wind.yaml
(Dryden wind, spiral). The SE(3) gains are the defaults of dobc_cli/plugins/se3.py.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import dobc_cli as dobc

ROOT = Path(__file__).resolve().parents[2]
SE3 = {"plugin": "se3", "name": "se3"}


def cases() -> dict:
    conic = dobc.load_scenario(ROOT / "configs" / "conic_nonlinear.yaml")
    wind = dobc.load_scenario(ROOT / "configs" / "wind.yaml")
    both = {"expect": {}, "controllers": ["dobc", "pid", SE3]}
    return {
        "hover": conic.with_values({**both, "trajectory": {"type": "hover"}}),
        "conic": conic.with_values(both),
        "figure8": conic.with_values({**both, "trajectory": {"type": "figure8",
                                                             "ramp_time": 2.0}}),
        "wind": wind.with_values(both),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    a = ap.parse_args(argv)
    out = {}
    print("| case | " + " | ".join(f"{c} tail RMSE [m]" for c in ("dobc", "pid", "se3"))
          + " | diverged (dobc/pid/se3) |")
    print("|---|---|---|---|---|")
    for name, sc in cases().items():
        mc = dobc.run_scenario(sc.with_values({"seeds": a.seeds}), write=False).montecarlo
        row = {c: (float(np.nanmedian(t.metrics["tail_rmse_xyz"])), t.n_diverged)
               for c, t in mc.tables.items()}
        out[name] = row
        print(f"| {name} | " + " | ".join(f"{row[c][0]:.3g}" for c in ("dobc", "pid", "se3"))
              + " | " + "/".join(str(row[c][1]) for c in ("dobc", "pid", "se3")) + " |")
    return out


if __name__ == "__main__":
    main()
