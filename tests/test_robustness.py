"""Robustness map: the full-loop spectral radius against simulation on the linear plant."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from conftest import make
from typer.testing import CliRunner

from dobc_cli.cli import app, parse_axis
from dobc_cli.core.simulation import simulate
from dobc_cli.design import design_for
from dobc_cli.errors import ConfigError
from dobc_cli.robustness import loop_matrix, robustness_map, spectral_radius


def test_nominal_loop_is_the_separated_design():
    # With the true plant equal to the design model, the loop's eigenvalues are those of
    # An - Bn K together with A - K_ob C (separation principle).
    sc = make()
    d = design_for(sc)
    eig = np.linalg.eigvals(loop_matrix(d, sc.true_vehicle()))
    expect = np.concatenate([d.eig_ctrl, d.eig_obs])
    assert np.max(np.abs(eig)) == pytest.approx(np.max(np.abs(expect)), abs=1e-9)
    got = np.sort_complex(np.round(eig, 6))
    np.testing.assert_allclose(np.sort(np.abs(got)), np.sort(np.abs(expect)), atol=1e-5)


def _envelope_growth(mass_scale: float, inertia_scale: float) -> tuple[float, float]:
    """(rho, measured per-step growth of the error envelope) on a long linear hover flight.

    The envelope is that of the sample-to-sample increments of the state: a mass change is a
    constant thrust disturbance that moves the equilibrium (the sinusoidal D cannot remove it),
    and the increments decay or grow at the loop's rate whatever the equilibrium.
    """
    data = {"plant": {"model": "linear", "mass_scale": mass_scale,
                      "inertia_scale": inertia_scale,
                      "initial_state": {"position": [0.01, -0.01, 0.0]},
                      "limits": {"max_position_error": 1e6}},
            "trajectory": {"type": "hover"}, "disturbance": {"intensity": [0, 0, 0, 0]},
            "design": {"duration": 40.0}}
    sc = make(data)
    d = design_for(sc)
    res = simulate(sc, d)
    # An unstable loop may reach the (huge) position limit: use the samples before it.
    n = int(np.isfinite(res.x[:, 0]).sum())
    assert res.status == "ok" or "position error" in res.diverged_reason
    w = 200
    assert n > 3 * w
    dx = np.abs(np.diff(res.x[:n], axis=0)).max(axis=1)
    # A fast-decaying loop reaches round-off within the flight: stop where it is still 1e-9
    # of the initial transient.
    above = np.flatnonzero(dx > 1e-9 * dx.max())
    m = int(above[-1]) + 1
    assert m > 3 * w
    a = dx[m - 2 * w:m - w].max()
    b = dx[m - w:m].max()
    return spectral_radius(d, sc.true_vehicle()), (b / a) ** (1.0 / w)


@pytest.mark.parametrize(("mass_scale", "inertia_scale"), [
    (1.0, 1.2), (1.0, 1.4), (1.0, 0.7),  # inertia alone: stable, unstable, unstable
    (0.7, 1.0), (3.0, 1.0),  # mass -30 % and 1.5 kg (the paper's cases): stable
    (3.0, 0.7), (0.7, 1.4),  # both: unstable
])
def test_spectral_radius_predicts_simulation(mass_scale, inertia_scale):
    rho, growth = _envelope_growth(mass_scale, inertia_scale)
    assert (rho < 1) == (growth < 1)
    assert growth == pytest.approx(rho, abs=2e-3)


def test_paper_range_is_stable_and_boundary_found():
    m = robustness_map(make(), {"plant.mass": (0.35, 0.9, 1.5),
                                "plant.inertia_scale": (0.85, 1.0, 1.15)})
    assert m.rho.shape == (3, 3)
    assert (m.rho < 1).all()
    wide = robustness_map(make(), {"plant.inertia_scale": (0.7, 1.0, 1.4)})
    assert wide.rho[0] > 1 and wide.rho[1] < 1 and wide.rho[2] > 1


def test_parse_axis_forms_and_errors():
    assert parse_axis("plant.mass=0.5:1.5:3") == ("plant.mass", (0.5, 1.0, 1.5))
    assert parse_axis("plant.inertia_scale=0.9,1.1") == ("plant.inertia_scale", (0.9, 1.1))
    for bad in ("plant.mass", "plant.mass=1:2", "plant.mass=a,b", "plant.mass=0:1:0"):
        with pytest.raises(ConfigError, match="PATH=START:STOP:NUM"):
            parse_axis(bad)


def test_cli_writes_map(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\n")
    out = tmp_path / "rob"
    r = CliRunner().invoke(app, ["robustness", str(cfg), "-o", str(out), "-a",
                                 "plant.mass=0.4:0.6:3", "-a", "plant.inertia_scale=0.7,1.0"])
    assert r.exit_code == 0, r.output
    assert "stable (rho < 1) at 50.0% of 6 points" in r.output
    with h5py.File(out / "robustness.h5", "r") as f:
        assert f["rho"].shape == (3, 2)
        assert (f["rho"][:, 0] > 1).all() and (f["rho"][:, 1] < 1).all()
    assert (out / "robustness.png").read_bytes()[:4] == b"\x89PNG"
    bad = CliRunner().invoke(app, ["robustness", str(cfg), "-o", str(tmp_path / "b"), "-a",
                                   "plant.mass=-1:1:3"])
    assert bad.exit_code == 2 and "plant.mass" in bad.output
    assert not (tmp_path / "b").exists()


def test_loop_with_delay_matches_a_direct_simulation():
    """The loop of loop_system(delay=1) against a step-by-step closed loop built by hand."""
    from dobc_cli.robustness import loop_system
    from dobc_cli.scenario import Vehicle

    d = design_for(make())
    sys = loop_system(d, Vehicle(), delay=1)
    rng = np.random.default_rng(0)
    x = rng.normal(size=12) * 1e-3
    xh = np.zeros(d.nx)
    ym = d.Cn @ x  # y_m(0) = y(0) (the kernel holds sample 0 before the delay has passed)
    z = np.concatenate([x, ym, xh])
    for _ in range(50):
        u = -d.law @ xh
        e = ym - d.C @ xh
        x, xh, ym = d.An @ x + d.Bn @ u, d.A @ xh + d.B @ u + d.Kob @ e, d.Cn @ x
        z = sys.M @ z
        np.testing.assert_allclose(z, np.concatenate([x, ym, xh]), atol=1e-12)


def test_matched_delay_model_is_stable_where_the_paper_design_is_not():
    from dobc_cli.robustness import loop_system

    sc = make({"sensors": {"delay": 1}})
    true = sc.true_vehicle()
    rho = float(np.max(np.abs(np.linalg.eigvals(loop_system(design_for(sc), true,
                                                               delay=1).M))))
    sc2 = make({"sensors": {"delay": 1}, "design": {"model": {"delay": "auto"}}})
    rho2 = float(np.max(np.abs(np.linalg.eigvals(loop_system(design_for(sc2), true,
                                                                delay=1).M))))
    assert rho >= 1.0 > rho2


@pytest.mark.parametrize("over", [
    {"controller": {"observer": {"form": "current"}}},
    {"sensors": {"delay": 2}, "design": {"model": {"delay": "auto"}}},
    {"design": {"model": {"motor_lag": 0.03}}},
    {"controller": {"observer": {"form": "current", "ltr": 1e4}}, "sensors": {"delay": 1},
     "design": {"model": {"delay": 1}}},
])
def test_flown_loop_is_the_analysed_loop(over):
    """The compiled kernel (K_full, Dfb, A_kernel of the design) flies exactly the loop the
    advisor analyses (robustness.loop_system), on the linear plant with a moving reference."""
    from dobc_cli.robustness import loop_system

    sc = make({**over, "plant": {"initial_state": {"position": [0.05, -0.03, 0.02]}},
               "trajectory": {"type": "line", "velocity": [0.1, 0.05, 0.0]},
               "disturbance": {"intensity": 0.0}, "design": {**over.get("design", {}),
                                                             "steps": 200}})
    d = design_for(sc)
    res = simulate(sc, d)
    assert res.status == "ok"
    sys = loop_system(d, sc.true_vehicle(), delay=sc.sensors.delay)
    z = np.zeros(sys.M.shape[0])
    z[:12] = res.x[0]
    z[12:sys.nplant] = np.tile(res.x[0][[0, 1, 2, 8]], (sys.nplant - 12) // 4)  # y(-k) = y(0)
    Dr = sys.Dfb if sys.Dfb is not None else np.zeros((4, 4))  # u = Cu z + Dfb r
    for i in range(200):
        np.testing.assert_allclose(z[:12], res.x[i], atol=1e-9)
        np.testing.assert_allclose(sys.Cu @ z + Dr @ res.r[i], res.u[i], atol=1e-8)
        z = sys.M @ z + sys.Br @ res.r[i]
