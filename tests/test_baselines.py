"""PID and LQR baselines: tuning procedure, invariants, and the identical realisation."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from conftest import make

from dobc_cli.baselines import pid_gains
from dobc_cli.core.simulation import simulate
from dobc_cli.design import design_for
from dobc_cli.runner import run_scenario, simulate_scenario
from dobc_cli.scenario import PIDGains, Vehicle

QUIET = {"intensity": [0, 0, 0, 0]}


def test_default_pid_gains_are_the_documented_procedure():
    assert pid_gains(Vehicle()) == PIDGains()


def test_pid_pole_placement_closed_form():
    # x-loop with the attitude taken as fast: s^3 + (kd + k/m) s^2 + kp s + ki must have its
    # roots at -w and -w (zeta +- j sqrt(1 - zeta^2)).
    g = pid_gains(Vehicle(), w_xy=2.0, zeta=0.8)
    roots = np.sort_complex(np.roots([1.0, g.kd_xy + 0.25 / 0.5, g.kp_xy, g.ki_xy]))
    expect = np.sort_complex(np.array([-2.0, -1.6 + 1.2j, -1.6 - 1.2j]))
    np.testing.assert_allclose(roots, expect, atol=1e-9)


@pytest.mark.parametrize("controller", ["pid", "lqr"])
@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_hover_is_an_equilibrium(controller, model):
    sc = make({"plant": {"model": model}, "trajectory": {"type": "hover"}, "disturbance": QUIET,
               "controllers": [controller]})
    res = simulate(sc, design_for(sc), controller)
    assert res.status == "ok"
    np.testing.assert_array_equal(res.x, 0.0)
    np.testing.assert_array_equal(res.u, 0.0)


def test_pid_integral_rejects_a_constant_disturbance():
    sc = make({"plant": {"model": "nonlinear"}, "trajectory": {"type": "hover"},
               "disturbance": {"intensity": [0, 0, 0, 0], "constant": [0.3, 1e-3, -1e-3, 0]},
               "design": {"duration": 30.0}})
    res = simulate(sc, design_for(sc), "pid")
    assert np.abs(res.y[-1, :3] - res.r[-1, :3]).max() < 1e-4


def test_lqr_is_dobc_without_the_disturbance_model():
    # With a constant input disturbance the integrator-D DOBC returns exactly to the hover
    # point; the LQR (same K, no disturbance states) keeps a steady offset.
    base = {"controller": {"disturbance_model": "integrator"}, "trajectory": {"type": "hover"},
            "disturbance": {"intensity": [0, 0, 0, 0], "constant": [0.1, 0, 0, 0]},
            "design": {"duration": 30.0}}
    sc = make(base)
    d = design_for(sc)
    dobc, lqr = simulate(sc, d, "dobc"), simulate(sc, d, "lqr")
    assert abs(dobc.y[-1, 2]) < 1e-6
    assert abs(lqr.y[-1, 2]) > 0.05
    np.testing.assert_array_equal(lqr.v_hat, 0.0)
    L0 = d.lqr_observer()
    assert L0.shape == (12, 4)
    assert np.abs(np.linalg.eigvals(d.An - L0 @ d.Cn)).max() < 1


def test_same_realisation_for_every_controller(tmp_path):
    sc = make({"name": "cmp", "controllers": ["dobc", "pid", "lqr"],
               "plant": {"model": "nonlinear"},
               "trajectory": {"type": "spiral", "radius": 0.2, "ramp_time": 2.0},
               "wind": {"enabled": True, "altitude": 10, "w20": 2}})
    out = run_scenario(sc, tmp_path / "o", plots=True)
    runs = out.runs
    for c in ("pid", "lqr"):
        np.testing.assert_array_equal(runs[c].v, runs["dobc"].v)
        np.testing.assert_array_equal(runs[c].wind, runs["dobc"].wind)
        np.testing.assert_array_equal(runs[c].r, runs["dobc"].r)
    with h5py.File(tmp_path / "o" / "result.h5", "r") as f:
        assert sorted(f["runs"]) == ["dobc", "lqr", "pid"]
        for c in ("pid", "lqr"):
            assert f["runs"][c]["x"].shape == f["runs/dobc/x"].shape
            assert "rmse_xyz" in f["runs"][c]["metrics"].attrs
    import json

    doc = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert sorted(doc["controllers"]) == ["dobc", "lqr", "pid"]
    # The side-by-side table holds the same numbers, one column per controller.
    table = doc["table"]
    assert sorted(table["columns"]) == ["dobc", "lqr", "pid"]
    for k, row in table["rows"].items():
        assert row == [doc["controllers"][c]["metrics"][k] for c in table["columns"]]
    assert table["rows"]["rmse_xyz"][table["columns"].index("dobc")] > 0


def test_rotor_limits_record_saturation():
    sc = make({"plant": {"model": "nonlinear", "rotors": {"enabled": True, "omega_max": 220.0}},
               "trajectory": {"type": "spiral", "radius": 0.3, "ramp_time": 1.0},
               "controller": {"disturbance_model": "integrator_sinusoidal"}})
    res = simulate(sc, design_for(sc))
    assert res.saturated is not None and res.saturated.shape == (900,)
    assert res.saturated.max() >= 1
    free = simulate(make({**sc.model_dump(mode="json"), "plant": {"model": "nonlinear"}}),
                    design_for(sc))
    assert free.saturated is None
    assert not np.array_equal(free.x, res.x)


def test_rotor_mixing_round_trip():
    from dobc_cli.core.oracle import mixing_matrix, rotor_limits

    rotor = np.array([1.0, 3.13e-5, 7.5e-7, 0.23, 0.0, 330.0**2])
    wrench = np.array([4.9, 0.01, -0.02, 0.001])
    applied, n = rotor_limits(wrench, rotor)
    assert n == 0
    np.testing.assert_allclose(applied, wrench, rtol=1e-12)
    M = mixing_matrix(3.13e-5, 7.5e-7, 0.23)
    w = np.linalg.solve(M, wrench)
    assert (w > 0).all()


def test_wind_scenario_contrast():
    from pathlib import Path

    from dobc_cli.scenario import load_scenario

    sc = load_scenario(Path(__file__).resolve().parents[1] / "configs" / "wind.yaml")
    _, runs, m = simulate_scenario(sc)
    assert all(r.status == "ok" for r in runs.values())
    assert m["dobc"]["tail_max_xyz"] < m["pid"]["tail_max_xyz"] < m["lqr"]["tail_max_xyz"]


def test_lqi_survives_the_wind_with_ten_times_less_tail_error_than_lqr():
    import math
    from pathlib import Path

    from dobc_cli.scenario import load_scenario

    sc = load_scenario(Path(__file__).resolve().parents[1] / "configs" / "wind.yaml")
    sc = sc.with_values({"controllers": ["lqi", "lqr"], "expect": {}})
    for seed in (4, 5, 6):
        _, runs, m = simulate_scenario(sc.with_values({"disturbance.seed": seed}))
        assert runs["lqi"].status == "ok" and runs["lqr"].status == "ok"
        assert m["lqi"]["tail_rmse_xyz"] * 10 < m["lqr"]["tail_rmse_xyz"]
        # No disturbance estimate: w = Ki z is not one.
        assert math.isnan(m["lqi"]["rmse_vhat_T"])


def test_lqi_rejects_a_constant_disturbance_lqr_does_not():
    errs = {}
    for dur in (18.0, 60.0):
        sc = make({"controllers": ["lqi", "lqr"], "trajectory": {"type": "hover"},
                   "design": {"duration": dur},
                   "disturbance": {"intensity": 0.0, "constant": [0.2, 0.001, -0.001, 0.001]}})
        _, runs, _ = simulate_scenario(sc)
        errs[dur] = {c: np.abs(runs[c].y[-1] - runs[c].r[-1]).max() for c in runs}
    # LQR keeps a constant offset; LQI's integral action drives it to zero (slowly: its
    # integral mode is the slowest pole with the default weights).
    assert errs[60.0]["lqr"] == pytest.approx(errs[18.0]["lqr"], rel=1e-3)
    assert errs[60.0]["lqi"] < 0.3 * errs[18.0]["lqi"] < 0.03 * errs[18.0]["lqr"]
