"""Reproducible tuning of the PID baseline's bandwidths on the nominal model.

    python experiments/tune_pid.py

Pole placement (:func:`dobc_cli.baselines.pid_gains`) turns four bandwidths and a damping ratio
into gains; this script grid-searches the bandwidths on the *nominal* nonlinear plant (no
disturbance, no wind) over two tuning flights -- the conic of ``configs/conic_nonlinear.yaml``
and the line of ``configs/line_nonlinear.yaml`` -- minimising the sum of their ``rmse_xyz``,
with the attitude loop at least 4x faster than the position loop (cascade separation), the
attitude bandwidth at most omega_s / 20 = 15.7 rad/s (omega_s = 2 pi / Ts, the usual limit for
a loop sampled at Ts = 0.02 s with a hold) and every flight ``ok`` on both plants. It prints
the ranking; the winner's gains are the defaults of :class:`dobc_cli.scenario.PIDGains`.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from dobc_cli.baselines import pid_gains
from dobc_cli.core.simulation import simulate
from dobc_cli.design import design_for
from dobc_cli.metrics import metrics_of
from dobc_cli.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
FLIGHTS = ("configs/conic_nonlinear.yaml", "configs/line_nonlinear.yaml")
W_XY = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5)
W_Z = (1.5, 2.0, 2.5, 3.0, 3.5)
W_ATT = (8.0, 10.0, 12.0, 14.0, 15.7)
ZETA = 0.8


def score(w_xy: float, w_z: float, w_att: float) -> float | None:
    total = 0.0
    for f in FLIGHTS:
        for model in ("nonlinear", "linear"):
            base = load_scenario(ROOT / f, [f"plant.model={model}", "disturbance.intensity=0"])
            gains = pid_gains(base.design.model, w_att=w_att, w_yaw=w_att / 2, w_xy=w_xy,
                              w_z=w_z, zeta=ZETA)
            sc = base.model_copy(update={"pid": gains})
            res = simulate(sc, design_for(sc), "pid")
            if res.status != "ok":
                return None
            if model == "nonlinear":
                total += metrics_of(res, sc.metrics, sc.duration)["rmse_xyz"]
    return total


def main() -> None:
    rows = []
    for w_xy, w_z, w_att in itertools.product(W_XY, W_Z, W_ATT):
        if w_att < 4 * max(w_xy, w_z):
            continue
        s = score(w_xy, w_z, w_att)
        rows.append((float("inf") if s is None else s, w_xy, w_z, w_att))
    rows.sort()
    print("sum rmse_xyz [m]   w_xy  w_z  w_att  (w_yaw = w_att/2, zeta = 0.8)")
    for s, w_xy, w_z, w_att in rows[:10]:
        print(f"{s:14.5f}   {w_xy:4.1f} {w_z:4.1f} {w_att:5.1f}")
    best = rows[0]
    g = pid_gains(load_scenario(ROOT / FLIGHTS[0]).design.model, w_att=best[3],
                  w_yaw=best[3] / 2, w_xy=best[1], w_z=best[2], zeta=ZETA)
    print("\nbest gains:", g)


if __name__ == "__main__":
    main()
