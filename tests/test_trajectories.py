"""The new reference types and yaw modes: closed forms, continuity, files and their errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.core.simulation import prepare
from dobc_cli.errors import ConfigError
from dobc_cli.scenario import Scenario, load_scenario
from dobc_cli.trajectory import raw_reference, reference, spline_eval


def traj(data: dict, steps: int = 900):
    return Scenario.model_validate({"trajectory": data, "design": {"steps": steps}}).trajectory


def test_figure8_closed_form_and_period():
    tr = traj({"type": "figure8", "size": [2.0, 1.0], "period": 8.0, "centre": [1, 2, 3],
               "climb_rate": 0.1})
    t = np.linspace(0, 16, 801)
    r = raw_reference(tr, t)
    w = 2 * math.pi / 8.0
    np.testing.assert_allclose(r[:, 0], 1 + 2.0 * np.sin(w * t), atol=1e-15)
    np.testing.assert_allclose(r[:, 1], 2 + 0.5 * np.sin(2 * w * t), atol=1e-15)
    np.testing.assert_allclose(r[:, 2], 3 + 0.1 * t, atol=1e-15)
    assert np.abs(r[:, 0] - 1).max() == pytest.approx(2.0, rel=1e-6)
    assert np.abs(r[:, 1] - 2).max() == pytest.approx(0.5, rel=1e-6)


WAYPOINTS = {"type": "waypoints", "points": [[0, 0, 1], [1, 0, 1], [1, 1, 1.5], [0, 1, 1]],
             "times": [0.0, 2.0, 5.0, 7.0]}


@pytest.mark.parametrize("order,k", [("minimum_jerk", 3), ("minimum_snap", 4)])
def test_waypoint_spline_passes_the_points_and_is_smooth(order, k):
    tr = traj({**WAYPOINTS, "order": order})
    knots = np.array(WAYPOINTS["times"])
    np.testing.assert_allclose(spline_eval(tr, knots), WAYPOINTS["points"], atol=1e-12)
    eps = 1e-9
    # Continuous derivatives up to 2k - 2 at the interior points (C4 jerk, C6 snap), so
    # certainly C2 as promised.
    for m in range(1, 2 * k - 1):
        left = spline_eval(tr, knots[1:-1] - eps, m)
        right = spline_eval(tr, knots[1:-1] + eps, m)
        scale = max(1.0, np.abs(left).max())
        assert np.abs(left - right).max() < 1e-5 * scale, m
    # At rest at both ends: the first k - 1 derivatives vanish.
    for m in range(1, k):
        np.testing.assert_allclose(spline_eval(tr, knots[[0, -1]], m), 0.0, atol=1e-9)
    # Holds the last point afterwards.
    np.testing.assert_allclose(spline_eval(tr, np.array([8.0, 30.0])), [[0, 1, 1]] * 2,
                               atol=1e-12)


def test_two_point_minimum_jerk_is_the_quintic_rest_to_rest_profile():
    tr = traj({"type": "waypoints", "points": [[0, 0, 0], [2, -1, 0.5]], "times": [0, 4]})
    t = np.linspace(0, 4, 41)
    s = t / 4
    prof = 10 * s**3 - 15 * s**4 + 6 * s**5
    np.testing.assert_allclose(spline_eval(tr, t), np.outer(prof, [2, -1, 0.5]), atol=1e-12)


def test_waypoints_from_a_speed():
    tr = traj({"type": "waypoints", "points": [[0, 0, 0], [3, 4, 0], [3, 4, 1]], "speed": 0.5})
    assert tr.knot_times() == (0.0, 10.0, 12.0)


def test_sampled_reference_is_c2_by_differences():
    # Second differences of the sampled reference stay bounded as Ts shrinks (no kinks).
    # The largest change of the acceleration between neighbouring samples shrinks like h
    # (a kink would leave a jump that does not shrink).
    tr = traj({**WAYPOINTS, "ramp_time": 1.0})
    jumps = []
    for h in (1e-3, 1e-4):
        t = np.arange(0, 8, h)
        r = reference(tr, t)
        acc = np.diff(r[:, :3], 2, axis=0) / h**2
        jumps.append(np.abs(np.diff(acc, axis=0)).max())
    assert jumps[1] < 0.15 * jumps[0], jumps


def test_yaw_modes():
    t = np.linspace(0, 5, 51)
    fixed = traj({"type": "hover", "yaw": {"mode": "fixed", "value": 0.7}})
    np.testing.assert_allclose(raw_reference(fixed, t)[:, 3], 0.7)
    rate = traj({"type": "hover", "yaw": {"mode": "rate", "value": 0.2, "initial": 0.1}})
    np.testing.assert_allclose(raw_reference(rate, t)[:, 3], 0.1 + 0.2 * t, atol=1e-15)
    old = traj({"type": "hover", "yaw": 0.1, "yaw_rate": 0.2})
    np.testing.assert_array_equal(raw_reference(old, t)[:, 3], raw_reference(rate, t)[:, 3])
    # Facing the velocity on a counter-clockwise circle: psi = w t + pi/2, unwrapped.
    circle = traj({"type": "spiral", "radius": 1.0, "angular_rate": 1.0,
                   "yaw": {"mode": "face_velocity"}})
    t = np.linspace(0, 20, 401)
    np.testing.assert_allclose(raw_reference(circle, t)[:, 3], t + math.pi / 2, atol=1e-6)
    still = traj({"type": "hover", "yaw": {"mode": "face_velocity", "value": 0.3}})
    np.testing.assert_allclose(raw_reference(still, t)[:, 3], 0.3)


def test_yaw_mapping_with_yaw_rate_is_refused():
    with pytest.raises(ConfigError, match="yaw_rate"):
        Scenario.with_values(Scenario(), {"trajectory.yaw": {"mode": "fixed", "value": 1.0},
                                          "trajectory.yaw_rate": 0.1})


def _spiral_scenario() -> Scenario:
    return Scenario.model_validate({"trajectory": {
        "type": "spiral", "radius": 0.4, "angular_rate": 1.3, "climb_rate": 0.05,
        "ramp_time": 2.0, "yaw": 0.2, "yaw_rate": 0.05}, "plant": {"initial_state": {
            "position": [0.1, 0.0, 0.0]}}, "design": {"steps": 500}})


def _write_csv(path, r, t, psi=True):
    cols = ["t", "x", "y", "z"] + (["psi"] if psi else [])
    data = np.column_stack([t, r if psi else r[:, :3]])
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")


def test_file_reference_reproduces_a_spiral(tmp_path):
    sc = _spiral_scenario()
    from dobc_cli.design import design_for

    r = prepare(sc, design_for(sc)).r
    t = np.arange(r.shape[0]) * sc.design.Ts
    _write_csv(tmp_path / "spiral.csv", r, t)
    yaml_text = "trajectory: {type: file, path: spiral.csv}\ndesign: {steps: 500}\n"
    (tmp_path / "s.yaml").write_text(yaml_text)
    sf = load_scenario(tmp_path / "s.yaml")  # relative to the scenario file
    assert sf.trajectory.path == str((tmp_path / "spiral.csv").resolve())
    rf = prepare(sf, design_for(sf)).r
    np.testing.assert_allclose(rf, r, rtol=0, atol=1e-12)
    # NPZ, interpolated between its samples, and without psi (the yaw keys apply).
    np.savez(tmp_path / "spiral.npz", t=t, x=r[:, 0], y=r[:, 1], z=r[:, 2])
    tn = traj({"type": "file", "path": str(tmp_path / "spiral.npz"), "yaw": 0.4}, steps=500)
    mid = (t[:-1] + t[1:]) / 2
    rn = reference(tn, mid)
    np.testing.assert_allclose(rn[:, :3], (r[:-1, :3] + r[1:, :3]) / 2, atol=1e-12)
    np.testing.assert_allclose(rn[:, 3], 0.4)


@pytest.mark.parametrize("content,problem", [
    ("t,x,y,z\n0,0,0,0\n0.2,1,1,1\n0.1,1,1,1\n", "strictly increasing"),
    ("t,x,y,z\n0,0,0,0\n", "at least 2 samples"),
    ("t,x,y\n0,0,0\n1,1,1\n", "no column 'z'"),
    ("t,x,y,z\n0.5,0,0,0\n1,1,1,1\n", "starts at"),
    ("t,x,y,z\n0,0,0,0\n1,1,1,1\n", "before the end of the flight"),
])
def test_bad_reference_files_are_one_line_errors(tmp_path, content, problem):
    (tmp_path / "r.csv").write_text(content)
    cfg = tmp_path / "s.yaml"
    cfg.write_text("trajectory:\n  type: file\n  path: r.csv\n")
    p = CliRunner().invoke(app, ["validate", str(cfg)])
    assert p.exit_code == 2, p.output
    lines = p.output.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0] and "trajectory" in lines[0], lines
    assert f"{cfg}:" in lines[0]


@pytest.mark.parametrize("traj", [
    "{type: waypoints, points: [[0, 0, 0], [1, 1, 1]], speed: 0.5, yaw: {mode: face_velocity}}",
    "{type: file, path: r.csv, yaw: {mode: rate, value: 0.1}}",
    "{type: figure8, yaw: {mode: fixed, value: 0.05}}",
])
def test_new_kinds_validate_with_advice(tmp_path, traj):
    (tmp_path / "r.csv").write_text("t,x,y,z\n0,0,0,0\n20,1,1,1\n")
    cfg = tmp_path / "s.yaml"
    cfg.write_text(f"trajectory: {traj}\n")
    r = CliRunner().invoke(app, ["validate", str(cfg)])
    assert r.exit_code == 0, r.output
    assert "valid" in r.output
