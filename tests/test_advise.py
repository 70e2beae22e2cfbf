"""The advisor: each finding's prediction against a simulation (or an independent computation)."""

from __future__ import annotations

import dataclasses
import json
import math

import h5py
import numpy as np
import pytest
from conftest import make
from typer.testing import CliRunner

from dobc_cli.advise import (
    Finding,
    advise,
    linear_validity,
    margins,
    observer_gain,
    omega_detuned,
    stable_yaw_range,
    steady_error,
    tail_samples,
    yaw_unstable,
)
from dobc_cli.advise.margins import loop_at_input, siso_margins
from dobc_cli.cli import app
from dobc_cli.core.simulation import simulate
from dobc_cli.design import design_for
from dobc_cli.metrics import metrics_of
from dobc_cli.robustness import loop_system
from dobc_cli.scenario import load_scenario

runner = CliRunner()
QUIET = {"intensity": 0.0}  # the deterministic part only: the random part is not predicted

STEADY_CASES = {
    # The spiral's climb (a ramp in z) with the sinusoidal D: the 0.084 m for 0.5 m/s.
    "spiral climb, sinusoidal D": {
        "trajectory": {"type": "spiral", "radius": 0.5, "angular_rate": 2.5, "climb_rate": 0.5},
        "disturbance": QUIET},
    # The mass sweep's extreme points (the paper's conic, sinusoidal D).
    "conic, mass 0.35 kg": {"plant": {"mass": 0.35}, "disturbance": QUIET},
    "conic, mass 1.5 kg": {"plant": {"mass": 1.5}, "disturbance": QUIET},
    "conic, mass 0.55 kg": {"plant": {"mass": 0.55}, "disturbance": QUIET},
    # A constant input disturbance with the integrator D: rejected (about 0).
    "hover, constant disturbance, integrator D": {
        "controller": {"disturbance_model": "integrator"}, "trajectory": {"type": "hover"},
        "disturbance": {"intensity": 0.0, "constant": [0.3, 0.01, -0.01, 0.005]}},
    # The same disturbance with the sinusoidal D (not rejected), and a step on top.
    "hover, constant + step disturbance, sinusoidal D": {
        "trajectory": {"type": "hover"},
        "disturbance": {"intensity": 0.0, "constant": [0.1, 0.0, 0.002, 0.001],
                        "step": {"time": 2.0, "value": [0.05, 0.001, 0.0, 0.0]}}},
    # A line (ramp in x, y, z) and a yaw ramp with the sinusoidal D.
    "line with yaw rate, sinusoidal D": {
        "trajectory": {"type": "line", "velocity": [0.1, -0.05, 0.2], "yaw_rate": 0.01},
        "disturbance": QUIET},
    # A mean wind through drag, and g mismatch, with the integrator x sinusoidal D.
    "mean wind and g mismatch, integrator x sinusoidal D": {
        "controller": {"disturbance_model": "integrator_sinusoidal"},
        "plant": {"g": 9.7},
        "wind": {"enabled": True, "mean": [1.0, -0.5, 0.0], "intensities": [0, 0, 0]},
        "trajectory": {"type": "hover"}, "disturbance": QUIET},
    # A ramp start (ramp_time) and a growing-radius conic with the integrator D.
    "conic with smooth start, integrator D, drag mismatch": {
        "controller": {"disturbance_model": "integrator"},
        "plant": {"drag_scale": 1.3},
        "trajectory": {"type": "conic", "ramp_time": 2.0}, "disturbance": QUIET},
}


def _tail_mean(sc) -> np.ndarray:
    res = simulate(sc, design_for(sc))
    assert res.status == "ok"
    return (res.y - res.r)[tail_samples(sc)].mean(axis=0)


@pytest.mark.parametrize("case", list(STEADY_CASES))
def test_steady_error_matches_linear_simulation(case):
    sc = make(STEADY_CASES[case])
    f = steady_error(sc, design_for(sc))
    pred = np.array([f.predicted[a] for a in ("x", "y", "z", "psi")])
    sim = _tail_mean(sc)
    # The tolerance: 2 % of the simulated value or 1e-4 m (rad).
    assert np.all(np.abs(pred - sim) <= np.maximum(0.02 * np.abs(sim), 1e-4)), (pred, sim)


@pytest.mark.parametrize("config, sets", [
    ("configs/spiral_nonlinear.yaml", ["trajectory.climb_rate=0.5"]),
    ("configs/spiral_nonlinear.yaml", []),
    ("configs/conic_nonlinear.yaml", ["plant.mass=0.55"]),
])
def test_steady_error_on_the_nonlinear_plant(config, sets):
    """On the nonlinear plant the thrust's tilt loss (second order) is part of the prediction:
    without it the circling spiral's z error would be 0 instead of -6 cm."""
    sc = load_scenario(config, [*sets, "controller.disturbance_model=sinusoidal",
                                "disturbance.intensity=0"])
    f = steady_error(sc, design_for(sc))
    sim = _tail_mean(sc)
    assert f.predicted["z"] == pytest.approx(sim[2], rel=0.02)
    assert np.all(np.abs(np.array([f.predicted[a] for a in ("x", "y", "psi")])
                         - sim[[0, 1, 3]]) <= 1e-4)
    assert any("tilt loss" in c for c in f.predicted["contributions"])


def test_random_part_std_matches_monte_carlo():
    """The random input disturbance: the predicted spread of the tail mean over realisations
    (and the deterministic prediction as its mean) against 24 seeds of the linear plant."""
    base = load_scenario("configs/conic_mismatch.yaml")
    d = design_for(base)
    f = steady_error(base, d)
    means = np.array([_tail_mean(base.with_values({"disturbance.seed": seed}))
                      for seed in range(24)])
    std = means.std(axis=0, ddof=1)
    for k, a in enumerate(("x", "y")):
        assert 0.7 < std[k] / f.predicted["random_std"][a] < 1.4
        assert abs(means[:, k].mean() - f.predicted[a]) < 3 * f.predicted["random_std"][a] / 24**0.5


def test_steady_error_named_figures():
    """The issue's numbers: -0.328 m per +0.05 kg, 0.084 m for a 0.5 m/s climb, and 0 with an
    integrator D against a constant disturbance."""
    sc = make(STEADY_CASES["conic, mass 0.55 kg"])
    f = steady_error(sc, design_for(sc))
    assert f.severity == "warning" and f.predicted["z"] == pytest.approx(-0.328, abs=5e-4)
    assert "hover-thrust mismatch" in f.message
    sc = make(STEADY_CASES["spiral climb, sinusoidal D"])
    assert steady_error(sc, design_for(sc)).predicted["z"] == pytest.approx(-0.084, abs=5e-4)
    sc = make(STEADY_CASES["hover, constant disturbance, integrator D"])
    f = steady_error(sc, design_for(sc))
    assert f.severity == "note"
    assert max(abs(f.predicted[a]) for a in ("x", "y", "z", "psi")) < 1e-9


def test_steady_error_spiral_at_omega_d_is_exact():
    # The spiral at omega_d is a mode of the sinusoidal D: no steady error at all.
    sc = load_scenario("configs/spiral.yaml")
    f = steady_error(sc, design_for(sc))
    assert f.severity == "note"
    assert max(abs(f.predicted["amplitude"][a]) for a in ("x", "y", "z", "psi")) < 1e-9


def test_omega_detuned_and_rad_per_second(tmp_path):
    sc = make({"design": {"Ts": 0.01}, "trajectory": {"type": "spiral"}})
    f = omega_detuned(sc, design_for(sc))
    assert f.severity == "warning"
    assert f.predicted["suggested_omega_d"] == pytest.approx(0.025)
    tuned = make({"design": {"Ts": 0.01}, "controller": {"omega_d_rad_s": 2.5},
                  "trajectory": {"type": "spiral"}})
    assert tuned.controller.omega_d == pytest.approx(0.025)
    assert omega_detuned(tuned, design_for(tuned)).severity == "note"
    # The prediction: detuned, the spiral leaves a steady sinusoidal error that the tuned
    # design does not; the steady-error finding predicts both (the simulation agrees).
    for s in (sc, tuned):
        q = s.model_copy(update={"disturbance": s.disturbance.model_copy(
            update={"intensity": (0.0,) * 4})})
        amp = steady_error(q, design_for(q)).predicted["amplitude"]["x"]
        res = simulate(q, design_for(q))
        tail = (res.y - res.r)[tail_samples(q), 0]
        assert np.abs(tail).max() == pytest.approx(amp, rel=0.02, abs=1e-4)
    p = tmp_path / "both.yaml"
    p.write_text("controller:\n  omega_d: 0.05\n  omega_d_rad_s: 2.5\n")
    r = runner.invoke(app, ["advise", str(p)])
    assert r.exit_code == 2 and "controller.omega_d_rad_s" in r.output and "not both" in r.output


def test_d_roots_outside_unit_circle_predicts_divergence():
    sc = make({"controller": {"disturbance_model": [1, -3, 1]}})
    d = design_for(sc)
    found = {f.code: f for f in advise(sc, d)}
    f = found["d-roots"]
    assert f.severity == "warning" and f.predicted["max_abs"] == pytest.approx(2.618034, 1e-6)
    assert simulate(sc, d).status == "diverged"
    # A repeated unit root is a note naming what it models.
    sc = make({"controller": {"disturbance_model": "double_integrator"}})
    f = {f.code: f for f in advise(sc, design_for(sc))}["d-roots"]
    assert f.severity == "note" and "multiplicity 2" in f.message


def test_observer_noise_gain_matches_monte_carlo():
    sc = make()
    d = design_for(sc)
    sys = loop_system(d, sc.true_vehicle())
    f = observer_gain(d, sys)
    assert f.predicted["max_abs_Kob"] == pytest.approx(np.abs(d.Kob).max())
    rng = np.random.default_rng(1)
    n = 60_000
    for j, name in ((0, "x"), (3, "psi")):
        z = np.zeros(sys.M.shape[0])
        noise = rng.standard_normal(n)
        acc = np.zeros(4)
        for i in range(n):
            z = sys.M @ z + sys.Bn[:, j] * noise[i]
            if i >= 2000:
                acc += (sys.Cu @ z) ** 2
        rms = np.sqrt(acc.sum() / (n - 2000))
        assert rms == pytest.approx(f.predicted["noise_gain"][name]["total"], rel=0.05)


@pytest.mark.parametrize("dm, edge", [("integrator", 0.198), ("sinusoidal", 0.137),
                                      ("integrator_sinusoidal", 0.0775)])
def test_stable_yaw_range_thresholds(dm, edge):
    sc = make({"controller": {"disturbance_model": dm}})
    lo, hi = stable_yaw_range(design_for(sc), sc.true_vehicle())
    assert hi == pytest.approx(edge, abs=1.5e-3) and lo == pytest.approx(-hi, abs=1e-3)


@pytest.mark.parametrize("yaw, unstable", [(0.1, False), (0.3, True)])
def test_yaw_unstable_predicts_the_nonlinear_run(yaw, unstable):
    sc = make({"plant": {"model": "nonlinear"}, "disturbance": QUIET,
               "trajectory": {"type": "conic", "yaw": yaw, "ramp_time": 1.0}})
    d = design_for(sc)
    f = yaw_unstable(sc, d)
    assert (f.severity == "warning") is unstable
    assert (f.predicted["max_rho"] >= 1) is unstable
    assert (simulate(sc, d).status == "diverged") is unstable


def test_linear_validity_matches_the_linear_run():
    sc = make({"disturbance": QUIET})  # the paper's conic, abrupt start
    d = design_for(sc)
    f = linear_validity(sc, loop_system(d, sc.true_vehicle()))
    res = simulate(sc, d)
    m = metrics_of(res, sc.metrics, sc.duration)
    assert f.severity == "warning"
    assert f.predicted["max_tilt"] == pytest.approx(m["max_tilt"], rel=1e-6)
    assert f.predicted["max_tilt"] == pytest.approx(2.38, abs=0.01)
    assert f.predicted["at_time"] == pytest.approx(0.3)
    assert f.predicted["max_torque_roll_pitch"] == pytest.approx(
        np.abs(res.u[:, 1:3]).max(), rel=1e-6)
    # A slow line from where the vehicle is stays within the small-angle limit.
    sc = make({"disturbance": QUIET, "trajectory": {"type": "line", "velocity": [0.1, 0, 0],
                                                    "ramp_time": 2.0}})
    d = design_for(sc)
    f = linear_validity(sc, loop_system(d, sc.true_vehicle()))
    assert f.severity == "note" and f.predicted["max_tilt"] < 0.35


def test_margins_agree_with_python_control():
    control = pytest.importorskip("control")
    sc = make()
    d = design_for(sc)
    sys = loop_system(d, sc.true_vehicle())
    resp = loop_at_input(sys, d.Ts)
    f = margins(sc, d, sys, resp)
    om = resp.omega[resp.omega < 0.999 * math.pi / d.Ts]  # python-control: below Nyquist
    for j, name in ((0, "T"), (2, "tau_theta")):
        # The channel loop as a python-control system: input j broken, the others closed.
        S = np.eye(4)
        S[j, j] = 0.0
        Mj = sys.M.copy()
        Mj[:12, 12:] = -sys.Bt @ S @ sys.F
        b = np.zeros((Mj.shape[0], 1))
        b[:12, 0] = sys.Bt[:, j]
        L = control.ss(Mj, b, -sys.Cu[j:j + 1], 0, d.Ts)
        # python-control's own crossing search on its own frequency response of L.
        gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(L, om))
        got = f.predicted[name]
        assert 20 * math.log10(gm) == pytest.approx(got["gm_db"], abs=0.05)
        assert pm == pytest.approx(got["pm_deg"], abs=0.05)
        dm, _, _ = control.disk_margins(L, om)
        assert dm == pytest.approx(got["disk_margin"], rel=1e-3)
        # The grid response is the system's frequency response.
        fr = L.frequency_response(resp.omega[::100]).complex.ravel()
        assert np.allclose(fr, resp.channel[j][::100], rtol=1e-8)
    # siso_margins on a known loop: L = k / (z - 1) with k = 0.5 (GM 2 at z = -1).
    w = np.linspace(1e-3, math.pi, 20001)
    m = siso_margins(w, 0.5 / (np.exp(1j * w) - 1))
    assert m["gm_db"] == pytest.approx(20 * math.log10(4.0), abs=1e-3)


def test_finding_is_frozen_and_json_plain():
    sc = make()
    found = advise(sc, design_for(sc))
    assert [f.code for f in found if f.severity == "warning"] == [
        f.code for f in found[:sum(f.severity == "warning" for f in found)]]
    with pytest.raises(dataclasses.FrozenInstanceError):
        found[0].code = "x"
    with pytest.raises(TypeError):
        found[0].predicted["x"] = 1.0
    doc = json.loads(json.dumps([f.as_dict() for f in found], allow_nan=False))
    assert {d["code"] for d in doc} == {"steady-error", "omega-detuned", "d-roots",
                                        "observer-gain", "yaw-unstable", "linear-validity",
                                        "margins", "stability", "tilt-unstable"}
    assert isinstance(found[0], Finding)


# ---------------------------------------------------------------------------- the CLI

def test_advise_cli_lines_json_and_plots(tmp_path):
    r = runner.invoke(app, ["advise", "configs/conic.yaml", "--set", "plant.mass=0.55"])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.stdout.splitlines() if ln]
    assert lines and all(ln.split(": ")[0] in ("warning", "note") for ln in lines)
    assert any(ln.startswith("warning: configs/conic.yaml: steady-error: ") for ln in lines)
    r = runner.invoke(app, ["advise", "configs/conic.yaml", "--json", "--plots",
                            str(tmp_path / "p")])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert all(set(d) == {"code", "severity", "message", "predicted"} for d in doc)
    for name in ("margins.png", "sensitivity.png"):
        assert (tmp_path / "p" / name).stat().st_size > 10_000


def test_validate_and_run_print_and_store_advice(tmp_path):
    cfg = tmp_path / "m.yaml"
    cfg.write_text("name: m\nplant: {mass: 0.55}\ndesign: {steps: 200}\n")
    r = runner.invoke(app, ["validate", str(cfg)])
    assert r.exit_code == 0 and f"warning: {cfg}: steady-error:" in r.stderr
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots"])
    assert r.exit_code == 0, r.output
    assert f"warning: {cfg}: linear-validity:" in r.stderr
    mj = json.loads((out / "metrics.json").read_text())
    codes = [a["code"] for a in mj["advice"]]
    assert "steady-error" in codes and "margins" in codes
    with h5py.File(out / "result.h5") as f:
        stored = {k: json.loads(v) for k, v in f["advice"].attrs.items()}
    assert stored["steady-error"] == next(a for a in mj["advice"]
                                          if a["code"] == "steady-error")
    from dobc_cli import open_result

    assert {a["code"] for a in open_result(out / "result.h5").advice} == set(codes)
    r = runner.invoke(app, ["show", str(out / "result.h5")])
    assert r.exit_code == 0 and f"warning: {out / 'result.h5'}: steady-error:" in r.stdout
    # After the run the linear-validity finding carries the measured tilt too.
    lv = stored["linear-validity"]["predicted"]
    assert lv["measured_max_tilt"] == pytest.approx(mj["controllers"]["dobc"]["metrics"]
                                                    ["max_tilt"])
    assert lv["measured_max_tilt"] == pytest.approx(lv["max_tilt"], rel=1e-3)


def test_strict_turns_warnings_into_exit_2(tmp_path):
    cfg = tmp_path / "m.yaml"
    cfg.write_text("name: m\nplant: {mass: 0.55}\ndesign: {steps: 100}\nexpect:\n  dobc:\n"
                   "    max_z: {max: 100}\n")
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out), "--strict"])
    assert r.exit_code == 2 and "--strict" in r.stderr
    assert not out.exists()
    r = runner.invoke(app, ["check", str(cfg), "--strict"])
    assert r.exit_code == 2 and f"warning: {cfg}: steady-error" in r.stderr
    r = runner.invoke(app, ["check", str(cfg)])
    assert r.exit_code == 0, r.output


# ---- advisor round two (issue 21) ----

def _fd_linearise(true, phi0, theta0):
    """Finite-difference Jacobian of dobc_cli.core.dynamics' 6-DOF right-hand side at the
    static tilt (thrust m g / (cos phi0 cos theta0)), independent of advise.tilt's algebra."""
    from dobc_cli.core.dynamics import rhs

    f = rhs.py_func
    m, g = true.mass, true.g
    T0 = m * g / (math.cos(phi0) * math.cos(theta0))
    x0 = np.zeros(12)
    x0[6], x0[7] = phi0, theta0
    w0 = np.zeros(4)

    def full(x, w, wind=(0.0, 0.0, 0.0)):
        d = f(x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], T0 + w[0], w[1], w[2],
              w[3], *wind, m, g, *true.drag, *true.inertia)
        return np.concatenate([x[3:6], d])

    h = 1e-6
    A = np.column_stack([(full(x0 + h * e, w0) - full(x0 - h * e, w0)) / (2 * h)
                         for e in np.eye(12)])
    B = np.column_stack([(full(x0, w0 + h * e) - full(x0, w0 - h * e)) / (2 * h)
                         for e in np.eye(4)])
    E = np.column_stack([(full(x0, w0, tuple(h * e)) - full(x0, w0, tuple(-h * e))) / (2 * h)
                         for e in np.eye(3)])
    C = np.zeros((4, 12))
    C[[0, 1, 2, 3], [0, 1, 2, 8]] = 1.0
    return A, B, C, E


@pytest.mark.parametrize("over", [{}, {"controller.observer.ltr": 1e6},
                                  {"controller.disturbance_model": "sinusoidal"},
                                  {"plant.mass_scale": 1.2}])
@pytest.mark.parametrize("direction", ["pitch", "diagonal"])
def test_tilt_limit_agrees_with_a_finite_difference_linearisation(over, direction):
    from dobc_cli.advise import tilt_limit
    from dobc_cli.advise.tilt import DIRECTIONS, linearise_tilted

    sc = load_scenario("configs/wind.yaml").with_values(over)
    d, true = design_for(sc), sc.true_vehicle()
    dirn = DIRECTIONS[direction]
    np.testing.assert_allclose(linearise_tilted(true, 0.1, 0.2)[0],
                               _fd_linearise(true, 0.1, 0.2)[0], atol=1e-6)
    mine = tilt_limit(d, true, dirn)
    fd = tilt_limit(d, true, dirn, linearise=_fd_linearise)
    assert mine == pytest.approx(fd, rel=0.02)
    assert 0 < mine < 1.2


def test_advisor_warns_on_wind_yaml_before_flying():
    sc = load_scenario("configs/wind.yaml")
    f = {x.code: x for x in advise(sc, design_for(sc))}["tilt-unstable"]
    assert f.severity == "warning"
    assert f.predicted["tilt_limit"] == pytest.approx(0.167, abs=0.002)
    assert f.predicted["needed"] > f.predicted["tilt_limit"]
    sc = load_scenario("configs/wind_ltr.yaml")
    f = {x.code: x for x in advise(sc, design_for(sc))}["tilt-unstable"]
    assert f.severity == "note" and f.predicted["tilt_limit"] > f.predicted["needed"]


def test_one_stability_verdict_and_no_nan():
    sc = make({"plant": {"mass": 500}})
    found = advise(sc, design_for(sc))
    codes = {f.code: f for f in found}
    assert codes["stability"].predicted["rho"] >= 1
    assert "UNSTABLE" in codes["stability"].message
    assert codes["plausibility"].severity == "warning"
    for f in found:
        assert "nan" not in f.message.lower(), f.message
    r = runner.invoke(app, ["validate", "configs/conic.yaml", "--set", "plant.mass=500"])
    assert "UNSTABLE (rho 1.0000" in r.output and "closed loop stable" not in r.output


def test_gain_margin_sign_is_explained():
    sc = load_scenario("configs/wind.yaml")
    m = {x.code: x for x in advise(sc, design_for(sc))}["margins"]
    assert "negative: the loop goes unstable if its gain DROPS" in m.message
    assert m.predicted["delay_margin_samples"] > 0


@pytest.mark.parametrize("over, key", [({"trajectory": {"type": "hover", "yaw": 90}}, "yaw"),
                                       ({"plant": {"inertia_scale": 20}}, "inertia_ratio"),
                                       ({"controller": {"omega_d": 2.5}}, "omega_d")])
def test_plausibility_warnings(over, key):
    from dobc_cli.advise import plausibility

    f = plausibility(make(over))
    assert f is not None and key in f.predicted
    assert plausibility(make()) is None


def test_off_by_one_delay_is_reported():
    sc = make({"sensors": {"delay": 1}, "design": {"model": {"delay": "auto"}}})
    f = {x.code: x for x in advise(sc, design_for(sc))}["stability"]
    assert f.predicted["stable"] and set(f.predicted["rho_at_delay"]) == {"0", "2"}
