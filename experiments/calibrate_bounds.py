"""Suggest ``expect`` bounds for scenario files from measured metrics or seed statistics.

    python experiments/calibrate_bounds.py configs/*.yaml
    python experiments/calibrate_bounds.py --max tail_max_y,convergence_time_y --min tail_max_z F

The rule (stated in the README, used for every shipped bound): an upper bound is
``1.5 x measured + floor`` and a lower bound ("this must fail") is ``measured / 1.5``, with a
floor of 1e-4 m for lengths and 0.1 s for times, rounded outward to two significant digits.

A multi-seed scenario (``seeds:``) is calibrated from its statistics over the realisations that
did not diverge (by default ``mean_rmse_xyz``, ``p95_tail_rmse_xyz``, ``p95_tail_max_xyz``), and
a controller that diverged in some realisations gets ``divergence_rate: {max: ...}`` at the
upper end of the rate's Wilson 95 % interval, rounded up to two digits (the rate is exactly
reproducible from the seeds; the interval's width is the slack for a change that shifts it by
chance), or, when that upper end rounds to 1 (no gate), ``{min: ...}`` at the lower end rounded
down: it must keep diverging. A controller that never diverged keeps the default status ``ok``
(every seed); one that always diverged is expected ``diverged``. The suggestion is printed,
never written into a file: a person decides when a bound moves.
"""

from __future__ import annotations

import argparse
import math

from dobc_cli.montecarlo import run_seeds
from dobc_cli.scenario import load_scenario, split_statistic

DEFAULT_MAX = ("rmse_xyz", "tail_rmse_xyz", "tail_max_xyz", "convergence_time")
DEFAULT_STAT_MAX = ("mean_rmse_xyz", "p95_tail_rmse_xyz", "p95_tail_max_xyz")
FACTOR = 1.5


def _round(x: float, up: bool) -> float:
    if x == 0:
        return 0.0
    e = math.floor(math.log10(abs(x))) - 1
    f = math.ceil if up else math.floor
    return f(x / 10**e) * 10**e


def suggest(metrics: dict, maxes: tuple[str, ...], mins: tuple[str, ...],
            controller: str = "dobc") -> list[str]:
    """YAML lines of an ``expect.<controller>`` block for the given metrics (or statistics)."""
    lines = ["expect:", f"  {controller}:"]
    for k in maxes:
        v = metrics[k]
        floor = 0.1 if split_statistic(k)[1].startswith("convergence_time") else 1e-4
        if math.isfinite(v):
            lines.append(f"    {k}: {{max: {_round(FACTOR * v + floor, True):.3g}}}"
                         f"   # measured {v:.4g}")
    for k in mins:
        v = metrics[k]
        lines.append(f"    {k}: {{min: {_round(v / FACTOR, False):.3g}}}   # measured {v:.4g}")
    return lines


def rate_bound(stats: dict) -> float:
    """``divergence_rate`` bound: the Wilson 95 % upper end, rounded up to two digits."""
    return min(1.0, math.ceil(stats["divergence_rate_high"] * 100 - 1e-9) / 100)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--max", default=None, help="metrics (or statistics) with upper bounds")
    ap.add_argument("--min", default="", help="metrics (or statistics) with lower bounds")
    a = ap.parse_args()
    mins = tuple(m for m in a.min.split(",") if m)
    for p in a.files:
        sc = load_scenario(p)
        mc = run_seeds(sc)
        many = sc.seeds is not None
        default = DEFAULT_STAT_MAX if many else DEFAULT_MAX
        maxes = tuple(m for m in a.max.split(",") if m) if a.max is not None else default
        stats = mc.statistics()
        print(f"# {p}: " + ", ".join(
            f"{c} diverged {t.n_diverged}/{len(t.status)}" for c, t in mc.tables.items()))
        print("expect:")
        status = {}
        for c, t in mc.tables.items():
            n, k = len(t.status), t.n_diverged
            if k == n:
                status[c] = "diverged"
                continue
            lines = suggest(stats[c] if many else mc.metrics[c], maxes, mins, c)[1:]
            if many and k:
                s = stats[c]
                hi = rate_bound(s)
                # An upper bound of 1 holds whatever happens: bound a controller that nearly
                # always diverges from below instead ("it must keep diverging").
                b = f"{{max: {hi:.2f}}}" if hi < 1.0 else \
                    f"{{min: {math.floor(s['divergence_rate_low'] * 100 + 1e-9) / 100:.2f}}}"
                lines.insert(1, f"    divergence_rate: {b}   # measured {k}/{n}, 95 % interval "
                             f"[{s['divergence_rate_low']:.2f}, {s['divergence_rate_high']:.2f}]")
            print("\n".join(lines))
        if status:
            print("  status: {" + ", ".join(f"{c}: {v}" for c, v in status.items()) + "}")


if __name__ == "__main__":
    main()
