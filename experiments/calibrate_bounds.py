"""Suggest ``expect`` bounds for scenario files from measured metrics.

    python experiments/calibrate_bounds.py configs/*.yaml
    python experiments/calibrate_bounds.py --max tail_max_y,convergence_time_y --min tail_max_z F

The rule (stated in the README, used for every shipped bound): an upper bound is
``1.5 x measured + floor`` and a lower bound ("this must fail") is ``measured / 1.5``, with a
floor of 1e-4 m for lengths and 0.1 s for times, rounded outward to two significant digits. The
suggestion is printed, never written into a file: a person decides when a bound moves.
"""

from __future__ import annotations

import argparse
import math

from dobc_cli.runner import simulate_scenario
from dobc_cli.scenario import load_scenario

DEFAULT_MAX = ("rmse_xyz", "tail_rmse_xyz", "tail_max_xyz", "convergence_time")
FACTOR = 1.5


def _round(x: float, up: bool) -> float:
    if x == 0:
        return 0.0
    e = math.floor(math.log10(abs(x))) - 1
    f = math.ceil if up else math.floor
    return f(x / 10**e) * 10**e


def suggest(metrics: dict, maxes: tuple[str, ...], mins: tuple[str, ...],
            controller: str = "dobc") -> list[str]:
    """YAML lines of an ``expect.<controller>`` block for the given metrics."""
    lines = ["expect:", f"  {controller}:"]
    for k in maxes:
        v = metrics[k]
        floor = 0.1 if k.startswith("convergence_time") else 1e-4
        if math.isfinite(v):
            lines.append(f"    {k}: {{max: {_round(FACTOR * v + floor, True):.3g}}}"
                         f"   # measured {v:.4g}")
    for k in mins:
        v = metrics[k]
        lines.append(f"    {k}: {{min: {_round(v / FACTOR, False):.3g}}}   # measured {v:.4g}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--max", default=",".join(DEFAULT_MAX), help="metrics with upper bounds")
    ap.add_argument("--min", default="", help="metrics with lower bounds")
    a = ap.parse_args()
    maxes = tuple(m for m in a.max.split(",") if m)
    mins = tuple(m for m in a.min.split(",") if m)
    for p in a.files:
        sc = load_scenario(p)
        _, runs, metrics = simulate_scenario(sc)
        print(f"# {p}: status " + ", ".join(f"{c} {r.status}" for c, r in runs.items()))
        print("expect:")
        for c in runs:
            if runs[c].status == "ok":
                print("\n".join(suggest(metrics[c], maxes, mins, c)[1:]))


if __name__ == "__main__":
    main()
