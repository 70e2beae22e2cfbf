"""Suggest ``expect`` bounds for scenario files from measured metrics.

    python experiments/calibrate_bounds.py configs/*.yaml

The rule (stated in the README, used for every shipped bound): an upper bound is
``1.5 x measured + floor`` with a floor of 1e-4 m for lengths and 0.1 s for times; the
suggestion is printed, never written into a file: a person decides when a bound moves.
"""

from __future__ import annotations

import math
import sys

from dobc_cli.runner import simulate_scenario
from dobc_cli.scenario import load_scenario

METRICS = ("rmse_xyz", "tail_rmse_xyz", "tail_max_xyz", "convergence_time")
FACTOR = 1.5


def _round_up(x: float) -> float:
    if x == 0:
        return 0.0
    e = math.floor(math.log10(abs(x))) - 1
    return math.ceil(x / 10**e) * 10**e


def main(paths: list[str]) -> None:
    for p in paths:
        sc = load_scenario(p)
        _, runs, metrics = simulate_scenario(sc)
        print(f"# {p}: status {runs['dobc'].status}")
        print("expect:\n  dobc:")
        for k in METRICS:
            v = metrics["dobc"][k]
            floor = 0.1 if k == "convergence_time" else 1e-4
            bound = _round_up(FACTOR * v + floor) if math.isfinite(v) else None
            print(f"    {k}: {{max: {bound:.3g}}}   # measured {v:.4g}")


if __name__ == "__main__":
    main(sys.argv[1:])
