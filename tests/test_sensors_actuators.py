"""Sensors (noise, bias, rate, delay) and actuators (rotor-speed lag): the measurement model
and the motor model against their definitions, and the controllers at a heading."""

from __future__ import annotations

import dataclasses
import math

import h5py
import numpy as np
import pytest

from dobc_cli.core.oracle import run_loop_reference
from dobc_cli.core.simulation import allocate_extra, prepare, run_loop_full, simulate
from dobc_cli.design import design_for
from dobc_cli.runner import run_scenario, simulate_scenario
from dobc_cli.scenario import Scenario

SIGMA = (0.01, 0.02, 0.005)
SIGMA_YAW = 0.003
HOVER = {"type": "hover", "position": [0.0, 0.0, 1.0], "ramp_time": 1.0}


def scenario(**sections) -> Scenario:
    return Scenario.model_validate({"trajectory": HOVER, **sections})


def noisy(delay: int = 0, rate_divider: int = 1, steps: int = 900, **extra) -> Scenario:
    return scenario(design={"steps": steps}, controllers=["dobc", "pid", "lqr"],
                    sensors={"noise": {"position": list(SIGMA), "yaw": SIGMA_YAW},
                             "delay": delay, "rate_divider": rate_divider}, **extra)


def test_noise_std_equals_sigma_over_a_long_flight():
    # 20001 samples: the relative standard error of a sample std is 1/sqrt(2n) = 0.5 %.
    sc = noisy(steps=20_000)
    res = simulate(sc, design_for(sc))
    assert res.status == "ok"
    err = res.y_meas - res.y
    np.testing.assert_allclose(err.std(axis=0), [*SIGMA, SIGMA_YAW], rtol=0.03)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * np.array([*SIGMA, SIGMA_YAW]) / math.sqrt(
        err.shape[0]))


@pytest.mark.parametrize("delay", [1, 3])
def test_delay_shifts_the_measurement_exactly(delay):
    # 2 s: the paper's DOBC does not survive a delay for long (configs/noise_delay.yaml).
    sc = noisy(delay=delay, steps=100)
    d = design_for(sc)
    for ctrl in sc.controllers:
        inp = prepare(sc, d, ctrl)
        res = simulate(sc, d, ctrl)
        assert res.status == "ok"
        noise = inp.meas_noise[:, [0, 1, 2, 8]]
        # y_meas(i) = y(i - d) + n(i - d), bit for bit; before the first delayed sample the
        # controller holds the first measurement.
        np.testing.assert_array_equal(res.y_meas[delay:], res.y[:-delay] + noise[:-delay])
        np.testing.assert_array_equal(res.y_meas[:delay], np.tile(res.y[0] + noise[0],
                                                                   (delay, 1)))


def test_rate_divider_holds_each_measurement():
    sc = noisy(rate_divider=4, delay=1, steps=100)
    res = simulate(sc, design_for(sc))
    assert res.status == "ok"
    noise = prepare(sc, design_for(sc)).meas_noise[:, [0, 1, 2, 8]]
    i = np.arange(res.y.shape[0])
    j = np.maximum(0, (i - 1) // 4 * 4)
    np.testing.assert_array_equal(res.y_meas, res.y[j] + noise[j])


def test_every_controller_sees_the_same_noise_and_a_new_seed_redraws_it():
    sc = noisy()
    d = design_for(sc)
    noise = [prepare(sc, d, c).meas_noise for c in sc.controllers]
    np.testing.assert_array_equal(noise[0], noise[1])
    np.testing.assert_array_equal(noise[0], noise[2])
    other = sc.with_values({"disturbance.seed": 1})
    assert not np.array_equal(prepare(other, d).meas_noise, noise[0])
    # The derivation: SeedSequence([disturbance.seed, "SENS"]), one (N+1, 12) normal block.
    z = np.random.default_rng(np.random.SeedSequence([0, 0x53454E53])).standard_normal(
        (sc.design.n_steps + 1, 12))
    np.testing.assert_array_equal(noise[0][:, 0], z[:, 0] * SIGMA[0])
    pinned = sc.with_values({"sensors.seed": 7})
    np.testing.assert_array_equal(
        prepare(pinned, d).meas_noise,
        prepare(pinned.with_values({"disturbance.seed": 5}), d).meas_noise)


def test_pid_noise_on_the_other_states_leaves_the_output_noise_alone():
    sc = noisy()
    more = sc.with_values({"sensors.noise.velocity": 0.05, "sensors.noise.rates": 0.01})
    d = design_for(sc)
    a, b = prepare(sc, d, "pid").meas_noise, prepare(more, d, "pid").meas_noise
    np.testing.assert_array_equal(a[:, [0, 1, 2, 8]], b[:, [0, 1, 2, 8]])
    np.testing.assert_allclose(b[:, 3:6].std(axis=0), 0.05, rtol=0.1)


def test_bias_shifts_the_measurement():
    sc = scenario(sensors={"bias": {"position": [0.1, 0.0, -0.05], "yaw": 0.01}})
    res = simulate(sc, design_for(sc))
    np.testing.assert_allclose(res.y_meas - res.y, np.tile([0.1, 0.0, -0.05, 0.01],
                                                           (res.y.shape[0], 1)), atol=1e-12)
    # The controller drives the *measured* position to the reference: the true one is off
    # by the bias at the end of the flight.
    assert abs(res.y[-1, 0] - (res.r[-1, 0] - 0.1)) < 0.01


def test_perfect_sensors_measure_the_true_output():
    sc = scenario(controllers=["dobc", "pid"])
    d = design_for(sc)
    for c in sc.controllers:
        res = simulate(sc, d, c)
        np.testing.assert_array_equal(res.y_meas, res.y)


def test_y_meas_and_wrench_are_stored(tmp_path):
    sc = noisy(delay=1, steps=200)
    run_scenario(sc, tmp_path, plots=False)
    with h5py.File(tmp_path / "result.h5") as f:
        for c in sc.controllers:
            g = f[f"runs/{c}"]
            assert g["y_meas"].shape == (201, 4) and g["wrench"].shape == (200, 4)
            assert not np.array_equal(g["y_meas"][()], g["y"][()])
            # Without rotor limits or motors the applied wrench is hover + u + v.
            hover = sc.design.model.mass * sc.design.model.g
            np.testing.assert_allclose(g["wrench"][()], g["u"][()] + g["v"][()]
                                       + [hover, 0, 0, 0], atol=1e-12)


# --------------------------------------------------------------------------------------------
# Motors
# --------------------------------------------------------------------------------------------


def _open_loop_step(tau: float, step: float, model: str = "nonlinear", rate: float | None = None,
                    substeps: int = 4):
    """Fly the DOBC with its gains zeroed (u = 0) and a thrust step in v at t = 0.2 s;
    returns (wrench, commanded total thrust, Ts)."""
    sc = scenario(plant={"model": model, "substeps": substeps,
                         "motors": {"time_constant": tau, "rate_limit": rate}},
                  design={"steps": 60},
                  disturbance={"intensity": 0.0, "step": {"time": 0.2, "value": [step, 0, 0, 0]}})
    inp = prepare(sc, design_for(sc))

    def zero(a):
        z = np.zeros_like(a)
        z.setflags(write=False)
        return z

    inp = dataclasses.replace(inp, K=zero(inp.K), Kob=zero(inp.Kob), A=zero(inp.A),
                              B=zero(inp.B))
    out = run_loop_full(inp)
    assert out[5] == 0
    return out[9], inp.hover_thrust + inp.v[:, 0], sc.design.Ts


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_thrust_step_has_the_motor_time_constant(model):
    tau = 0.03
    wr, cmd, Ts = _open_loop_step(tau, 0.005 * 4.9, model)
    k0 = 10  # the step's sample
    np.testing.assert_allclose(wr[:k0, 0], cmd[0], rtol=1e-12)  # at rest before the step
    gap = cmd[k0:k0 + 8] - wr[k0:k0 + 8, 0]
    ratio = gap[1:] / gap[:-1]
    tau_est = -Ts / np.log(ratio)
    np.testing.assert_allclose(tau_est, tau, rtol=0.01)
    assert abs(wr[-1, 0] - cmd[-1]) < 1e-9


def test_rate_limit_caps_the_rotor_acceleration():
    rate = 200.0  # rad/s^2
    wr, cmd, Ts = _open_loop_step(0.03, 1.0, rate=rate)
    b = 3.13e-5
    omega = np.sqrt(wr[:, 0] / (4 * b))
    assert np.all(np.diff(omega) <= rate * Ts * (1 + 1e-9))
    assert np.max(np.diff(omega)) > 0.99 * rate * Ts  # the limit is reached


def test_motor_lag_does_not_depend_much_on_the_substeps():
    a, _, _ = _open_loop_step(0.03, 0.5, substeps=4)
    b, _, _ = _open_loop_step(0.03, 0.5, substeps=40)
    np.testing.assert_allclose(a, b, rtol=1e-3)


# --------------------------------------------------------------------------------------------
# The oracle agrees with every new option on
# --------------------------------------------------------------------------------------------


NOISE = {"position": 0.001, "yaw": 0.001, "velocity": 0.005, "attitude": [0.001, 0.001],
         "rates": 0.002}
OPTIONS = {
    # Motors (with a rate limit and the rotor limits), noise and bias, heading frame.
    "motors": ({"motors": {"time_constant": 0.01, "rate_limit": 5000.0},
                "rotors": {"enabled": True}},
               {"noise": NOISE, "bias": {"position": [0.001, 0.0, 0.0]}}),
    # Latency and a slower sensor.
    "delay": ({}, {"noise": NOISE, "delay": 1, "rate_divider": 2}),
}


@pytest.mark.parametrize("controller", ["dobc", "lqr", "pid"])
@pytest.mark.parametrize("model", ["linear", "nonlinear"])
@pytest.mark.parametrize("option", list(OPTIONS))
def test_oracle_agrees_with_sensors_heading_and_motors(controller, model, option):
    plant, sensors = OPTIONS[option]
    sc = Scenario.model_validate({
        "plant": {"model": model, **plant},
        "design": {"steps": 300},
        "controller": {"frame": "heading" if model == "nonlinear" else "world"},
        "trajectory": {"type": "spiral", "radius": 0.3, "angular_rate": 1.0, "ramp_time": 2.0,
                       "yaw": {"mode": "rate", "value": 0.2, "initial": 0.1}},
        "sensors": sensors,
        "disturbance": {"intensity": [1e-3, 1e-5, 1e-5, 1e-6], "seed": 3},
    })
    inp = prepare(sc, design_for(sc), controller)
    a = run_loop_full(inp)
    b = run_loop_reference(inp)
    # Same status and step (a divergence, e.g. the DOBC's with a delay, included).
    assert (a[5], a[6]) == (b[5], b[6])
    assert a[6] == -1 or a[6] > 50
    for fa, fb in ((a[0], b[0]), (a[1], b[1]), (a[3], b[3]), (a[8], b[7]), (a[9], b[8])):
        np.testing.assert_array_equal(np.isnan(fa), np.isnan(fb))
        ok = ~np.isnan(fb)
        scale = max(1.0, np.abs(fb[ok]).max())
        assert np.abs(fa[ok] - fb[ok]).max() / scale < 1e-9


def test_new_outputs_have_the_documented_shapes():
    sc = scenario(design={"steps": 50})
    inp = prepare(sc, design_for(sc))
    sat, ym, wr = allocate_extra(inp)
    assert sat.shape == (50,) and ym.shape == (51, 4) and wr.shape == (50, 4)


# --------------------------------------------------------------------------------------------
# Heading
# --------------------------------------------------------------------------------------------

NONLINEAR_CONIC = {"plant": {"model": "nonlinear"},
                   "trajectory": {"type": "conic", "ramp_time": 2.0}}


def _fly(yaw: dict, frame: str) -> tuple[str, float, float]:
    data = {**NONLINEAR_CONIC, "trajectory": {**NONLINEAR_CONIC["trajectory"], **yaw},
            "controller": {"frame": frame}}
    _, runs, metrics = simulate_scenario(Scenario.model_validate(data))
    r = runs["dobc"]
    return r.status, r.diverged_at, metrics["dobc"]["tail_rmse_xyz"]


@pytest.mark.parametrize("yaw", [{"yaw": math.pi / 2}, {"yaw_rate": 0.2},
                                 {"yaw": {"mode": "fixed", "value": math.pi / 2}},
                                 {"yaw": {"mode": "rate", "value": 0.2}}])
def test_heading_frame_tracks_where_the_world_frame_diverges(yaw):
    status, at, _ = _fly(yaw, "world")
    assert status == "diverged" and at < 5.0
    status, _, tail = _fly(yaw, "heading")
    _, _, tail0 = _fly({}, "world")
    assert status == "ok"
    assert tail <= 2.0 * tail0


def test_heading_frame_on_the_linear_plant_is_refused():
    from dobc_cli.errors import ConfigError

    with pytest.raises(ConfigError, match="controller.frame: 'heading' needs plant.model"):
        Scenario().with_values({"controller.frame": "heading"})


def test_heading_frame_at_zero_yaw_is_the_paper_design():
    a = _fly({}, "world")
    b = _fly({}, "heading")
    assert a[0] == b[0] == "ok"
    assert abs(a[2] - b[2]) < 1e-3 * a[2]


# --------------------------------------------------------------------------------------------
# Every option flows through a sweep and into the resolved config
# --------------------------------------------------------------------------------------------


def test_new_options_sweep_and_are_stored(tmp_path):
    import csv

    import yaml
    from typer.testing import CliRunner

    from dobc_cli.cli import app

    cfg = tmp_path / "s.yaml"
    cfg.write_text(
        "plant: {model: nonlinear}\ndesign: {steps: 100}\ncontroller: {frame: heading}\n"
        "trajectory: {type: figure8, ramp_time: 1.0, yaw: {mode: face_velocity}}\n"
        "sweep:\n  parameters:\n"
        "    - {path: sensors.noise.position, values: [0.0, 0.001]}\n"
        "    - {path: plant.motors.time_constant, values: [0.0, 0.005]}\n  seeds: 2\n")
    r = CliRunner().invoke(app, ["sweep", str(cfg), "--out", str(tmp_path / "sw")])
    assert r.exit_code == 0, r.output
    with open(tmp_path / "sw" / "summary.csv", newline="") as f:
        # Column names carry their unit ("sensors.noise.position [m]"): key by the name.
        rows = [{k.split(" [")[0]: v for k, v in row.items()} for row in csv.DictReader(f)]
    assert len(rows) == 8
    assert {(row["sensors.noise.position"], row["plant.motors.time_constant"]) for row in rows} \
        == {("0.0", "0.0"), ("0.0", "0.005"), ("0.001", "0.0"), ("0.001", "0.005")}
    # Noise and lag change the flight; the seed redraws the noise.
    by = {(row["sensors.noise.position"], row["plant.motors.time_constant"], row["seed"]):
          float(row["rmse_xyz"]) for row in rows}
    assert by[("0.0", "0.0", "0")] != by[("0.001", "0.0", "0")] != by[("0.001", "0.0", "1")]
    assert by[("0.0", "0.0", "0")] != by[("0.0", "0.005", "0")]
    out = tmp_path / "run"
    r = CliRunner().invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots",
                                 "--set", "sensors.delay=1", "--set", "sensors.noise.yaw=0.01",
                                 "--set", "plant.motors.time_constant=0.02"])
    assert r.exit_code in (0, 3), r.output
    stored = yaml.safe_load((out / "config.yaml").read_text())
    assert stored["sensors"]["delay"] == 1 and stored["sensors"]["noise"]["yaw"] == 0.01
    assert stored["plant"]["motors"]["time_constant"] == 0.02
    assert stored["controller"]["frame"] == "heading"
    assert stored["trajectory"]["yaw"]["mode"] == "face_velocity"
    with h5py.File(out / "result.h5") as f:
        assert yaml.safe_load(f.attrs["config_yaml"]) == stored
