"""``dobc sweep``: expansion, validation, determinism, divergence, resumption, worker deaths, Dask.

The sweeps here are small and short (a few hundred samples per flight); the local pool forks,
so each run costs little more than its flights. The Dask tests are last: they leave threads in
the test process, after which the pool falls back to spawn (marked leaves_threads: under xdist
they run after the other tests of their worker, tests/conftest.py).
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.errors import ConfigError
from dobc_cli.scenario import Scenario, load_scenario, metric_names
from dobc_cli.sweep import (
    CRASH_ENV,
    DIVERGED,
    FAILED,
    OK,
    auto_chunk_size,
    expand,
    point_scenario,
)

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

#: A short conic flight on the linear plant (about 1 ms per point).
BASE = {
    "name": "sw",
    "design": {"steps": 200},
    "trajectory": {"type": "conic"},
    "disturbance": {"seed": 3},
}


def cfg(tmp_path: Path, sweep: dict, name: str = "s.yaml", **extra) -> Path:
    data = {**BASE, **extra, "sweep": sweep}
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def sweep(*args: str | Path, env: dict | None = None):
    return runner.invoke(app, ["sweep", *map(str, args)], env=env)


def journal_records(out: Path) -> list[dict]:
    lines = (out / "journal.jsonl").read_bytes().split(b"\n")
    recs = []
    for line in lines[1:]:
        try:
            recs.append(json.loads(line))
        except ValueError:
            pass
    return recs


def points(out: Path) -> dict[str, np.ndarray]:
    with h5py.File(out / "sweep.h5", "r") as f:
        return {k: f["points"][k][()] for k in f["points"]}


GRID = {"parameters": [{"path": "plant.mass", "values": [0.45, 0.5, 0.55]},
                       {"path": "plant.inertia_scale", "range": {"start": 0.9, "stop": 1.1,
                                                                 "num": 2}}],
        "seeds": 2, "chunk_size": 2}


# --------------------------------------------------------------------------------------------
# Expansion
# --------------------------------------------------------------------------------------------


def test_grid_expansion_c_order_and_seeds():
    sc = Scenario.model_validate({**BASE, "sweep": GRID})
    plan, n_max = expand(sc)
    assert (plan.grid_shape, plan.n_grid, plan.n_points, n_max) == ((3, 2), 6, 12, 200)
    assert plan.seeds == (3, 4)  # base disturbance.seed 3, two repetitions
    got = [(plan.point_data(p)["plant"]["mass"], plan.point_data(p)["plant"]["inertia_scale"],
            plan.point_data(p)["disturbance"]["seed"]) for p in range(plan.n_points)]
    want = [(m, i, s) for m in (0.45, 0.5, 0.55) for i in (0.9, 1.1) for s in (3, 4)]
    assert got == want
    assert plan.point_data(0)["sweep"] is None


def test_zip_expansion_explicit_seeds_and_plant_override():
    sw = {"mode": "zip", "seeds": [7, 11], "plant": "nonlinear",
          "parameters": [{"path": "plant.mass", "values": [0.4, 0.5, 0.6]},
                         {"path": "trajectory.angular_rate", "values": [1.0, 2.0, 3.0]}]}
    plan, _ = expand(Scenario.model_validate({**BASE, "sweep": sw}))
    assert (plan.grid_shape, plan.n_points) == ((3,), 6)
    d = plan.point_data(5)
    assert (d["plant"]["mass"], d["trajectory"]["angular_rate"], d["disturbance"]["seed"],
            d["plant"]["model"]) == (0.6, 3.0, 11, "nonlinear")


def test_a_sweep_over_any_design_input_checks_each_points_design():
    # dobc_cli.design.DESIGN_INPUTS: the sensors' delay is the design model's when it is auto;
    # the heading frame cannot carry a delay state, so the delayed point's design fails, and
    # is refused before anything flies (it used to fail at run time, point by point).
    from dobc_cli.design import DESIGN_INPUTS
    from dobc_cli.sweep.plan import affects_design

    assert all(affects_design(p) for p in DESIGN_INPUTS)
    assert affects_design("sensors") and affects_design("lqi.Q") and affects_design("design.Ts")
    assert not any(affects_design(p) for p in ("design.steps", "plant.mass_scale",
                                                 "sensors.noise.position", "wind.w20"))
    sw = {"parameters": [{"path": "sensors.delay", "values": [0, 1]}]}
    data = json.loads(json.dumps(BASE))
    data.setdefault("plant", {})["model"] = "nonlinear"
    data.setdefault("design", {}).setdefault("model", {})["delay"] = "auto"
    data.setdefault("controller", {})["frame"] = "heading"
    sc = Scenario.model_validate({**data, "sweep": sw})
    with pytest.raises(ConfigError, match=r"sweep point sensors.delay=1: design failed"):
        expand(sc)


def test_shipped_mass_inertia_sweep_expands():
    sc = load_scenario(ROOT / "configs" / "mass_inertia_sweep.yaml")
    plan, n_max = expand(sc)
    assert plan.grid_shape == (24, 7) and plan.n_points == 336 and n_max == 900
    assert plan.values[0][0] == 0.35 and plan.values[0][-1] == 1.5
    assert plan.values[1] == (0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15)
    assert sc.sweep.metrics == ("rmse_xyz", "tail_max_xyz", "tail_rmse_xyz")


@pytest.mark.parametrize("sweep_", [
    GRID,
    {"parameters": [{"path": "trajectory.angular_rate", "values": [1, 2.5]},
                    {"path": "design.Q", "values": [1.0, [1, 1, 2, 1, 1, 1, 1, 1, 1, 1, 1, 1]]},
                    {"path": "wind.mean", "values": [[1, 0, 0]]}], "seeds": [0, 5]},
    {"mode": "zip", "parameters": [{"path": "trajectory.radius", "values": [0.2, 0.3]},
                                   {"path": "disturbance.intensity", "values": [0.0, 1e-4]}]},
])
def test_point_scenario_equals_full_validation(sweep_):
    data = {**BASE, "sweep": sweep_}
    if sweep_.get("mode") == "zip":
        data["trajectory"] = {"type": "spiral"}
    plan, _ = expand(Scenario.model_validate(data))
    for p in range(plan.n_points):
        sc = point_scenario(plan, p)
        full = Scenario.model_validate(plan.point_data(p))
        assert sc == full
        for name in ("plant", "design", "trajectory", "disturbance", "wind"):
            assert hash(getattr(sc, name)) == hash(getattr(full, name))


def test_a_sweep_over_the_metrics_window_scores_each_point_by_its_own():
    # The points of one batch differ in their tail window and band: each point's metrics are
    # those of its own flight under its own metrics section, bit for bit, for each controller.
    from dobc_cli.core.simulation import simulate
    from dobc_cli.design import design_for
    from dobc_cli.metrics import metrics_of
    from dobc_cli.sweep.worker import run_chunk

    data = {**BASE, "controllers": ["dobc", "pid"], "sweep": {"parameters": [
        {"path": "metrics.tail_start", "values": [0.5, 2.0, 3.5]},
        {"path": "metrics.convergence_band", "values": [0.01, 0.2]}]}}
    plan, _ = expand(Scenario.model_validate(data))
    res = run_chunk(plan, range(plan.n_points), False, crash_hook=False)
    assert (res.status == OK).all()
    for p in range(plan.n_points):
        sc = point_scenario(plan, p)
        for c, controller in enumerate(plan.controllers):
            m = metrics_of(simulate(sc, design_for(sc), controller), sc.metrics, sc.duration)
            np.testing.assert_array_equal(res.metrics[p, c], [m[k] for k in metric_names()])


def test_point_scenario_with_nested_sections_equals_full_validation():
    # The swept plant section keeps its untouched nested sections as the base's validated
    # models (plan._grid_scenario); a swept nested value is validated with its section. Equal,
    # hash-equal and with the same fields set as validating the point's mapping.
    data = {**BASE, "plant": {"model": "nonlinear", "motors": {"time_constant": 0.02},
                              "rotors": {"enabled": True}, "limits": {"max_tilt": 1.0}},
            "sweep": {"parameters": [
                {"path": "plant.mass_scale", "values": [0.9, 1.1]},
                {"path": "plant.motors.time_constant", "values": [0.01, 0.03]}]}}
    plan, _ = expand(Scenario.model_validate(data))
    for p in range(plan.n_points):
        sc = point_scenario(plan, p)
        full = Scenario.model_validate(plan.point_data(p))
        assert sc == full
        assert hash(sc.plant) == hash(full.plant)
        assert sc.plant.model_fields_set == full.plant.model_fields_set
        for name in ("motors", "rotors", "limits", "initial_state"):
            assert getattr(sc.plant, name) == getattr(full.plant, name)
            assert (getattr(sc.plant, name).model_fields_set
                    == getattr(full.plant, name).model_fields_set)
    assert {point_scenario(plan, p).plant.motors.time_constant
            for p in range(plan.n_points)} == {0.01, 0.03}


def test_design_cache_hits_for_scenarios_sent_through_pickle():
    from dobc_cli.design import compute_design, design_for

    plan, _ = expand(Scenario.model_validate({**BASE, "sweep": GRID}))
    d0 = design_for(point_scenario(plan, 0))
    hits = compute_design.cache_info().hits
    shipped = pickle.loads(pickle.dumps(point_scenario(plan, 7)))  # as a worker receives it
    assert design_for(shipped) is d0  # one design model: a cache hit by value
    assert compute_design.cache_info().hits == hits + 1


def test_auto_chunk_size_is_a_multiple_of_eight_from_32():
    # The lanes of a batch run eight flights an iteration (core.lanes): 1600 points on 2
    # workers give chunks of 56, not 50; small chunks and the cap stay as they were.
    assert auto_chunk_size(1600, 2) == 56
    assert auto_chunk_size(32 * 32, 1) == 64
    for n in range(1, 20000, 37):
        c = auto_chunk_size(n, 2)
        raw = min(500, max(1, -(-n // 32)))
        assert c == (raw if raw < 32 else min(500, -(-raw // 8) * 8)), n


def test_auto_chunk_size():
    assert auto_chunk_size(336, 2) == 11
    assert auto_chunk_size(5, 8) == 1
    assert auto_chunk_size(10**7, 2) == 500
    assert 20 <= auto_chunk_size(10**6, 2, n_steps=900, series=True) <= 40  # ~8 MB


def test_set_blas_threads_sets_and_restores():
    import scipy.linalg  # noqa: F401 - both OpenBLAS builds loaded

    from dobc_cli.sweep import set_blas_threads

    prev = set_blas_threads(1)
    if not prev:
        pytest.skip("no OpenBLAS found in /proc/self/maps")
    try:
        assert all(n == 1 for _, n in set_blas_threads(1))
    finally:
        for setter, n in prev:
            setter(n)


@pytest.fixture
def validations(monkeypatch) -> list[int]:
    """``[n]``: how many times the planner validates a scenario (sweep.plan.validate_data)."""
    import dobc_cli.sweep.plan as plan_mod

    calls = [0]
    real = plan_mod.validate_data

    def counting(*a, **kw):
        calls[0] += 1
        return real(*a, **kw)

    monkeypatch.setattr(plan_mod, "validate_data", counting)
    return calls


def test_a_million_point_grid_validates_each_distinct_value_once(validations):
    calls = validations
    sc = Scenario.model_validate({**BASE, "sweep": {"parameters": [
        {"path": "plant.mass_scale", "range": {"start": 0.8, "stop": 1.2, "num": 1000}},
        {"path": "plant.inertia_scale", "range": {"start": 0.8, "stop": 1.2, "num": 500}}],
        "seeds": 2}})
    plan, n_max = expand(sc)
    assert plan.n_points == 1_000_000 and n_max == 200
    assert calls[0] == 1500  # one per distinct value, none per point


@pytest.mark.parametrize(("params", "n_checks", "match"), [
    # mass and mass_scale are one cross-field check: every combination is validated.
    ([{"path": "plant.mass", "values": [0.5, 0.6]},
      {"path": "plant.mass_scale", "values": [1.0, 2.0]}], None,
     r"sweep point plant.mass=0.5, plant.mass_scale=2.0: .*give mass or mass_scale"),
    ([{"path": "plant.rotors.omega_min", "values": [0.0, 300.0]},
      {"path": "plant.rotors.omega_max", "values": [400.0, 250.0]}], None,
     r"sweep point plant.rotors.omega_min=300.0, plant.rotors.omega_max=250.0: .*below "
     r"omega_max"),
    ([{"path": "metrics.tail_start", "values": [1.0, 3.5]},
      {"path": "design.steps", "values": [300, 100]}], None,
     r"sweep point metrics.tail_start=3.5, design.steps=100: .*tail_start"),
    # independent sections: value by value (2 + 3 checks, not 6)
    ([{"path": "plant.mass_scale", "values": [0.9, 1.1]},
      {"path": "trajectory.growth_rate", "values": [0.05, 0.1, 0.15]}], 5, None),
])
def test_coupled_values_are_validated_on_their_combinations(validations, params, n_checks,
                                                            match):
    calls = validations
    sc = Scenario.model_validate({**BASE, "sweep": {"parameters": params}})
    if match is None:
        expand(sc)
        assert calls[0] == n_checks
    else:
        with pytest.raises(ConfigError, match=match):
            expand(sc)


def test_validate_reports_the_points_and_an_estimated_time(tmp_path):
    c = cfg(tmp_path, {"parameters": [
        {"path": "plant.mass_scale", "range": {"start": 0.8, "stop": 1.2, "num": 1000}},
        {"path": "plant.inertia_scale", "range": {"start": 0.8, "stop": 1.2, "num": 1000}}]})
    r = runner.invoke(app, ["validate", str(c)])
    assert r.exit_code == 0, r.output
    assert "sweep: 1,000,000 points valid" in r.output and "estimated" in r.output
    assert "ms a flight" in r.output


@pytest.mark.parametrize(("sweep_", "match"), [
    ({"parameters": [{"path": "plant.mass", "values": [0.5, -1.0]}]},
     r"sweep point plant.mass=-1.0: plant.mass: Input should be greater than 0 \(got -1.0\)"),
    ({"parameters": [{"path": "plant.mas", "values": [0.5]}]},
     r"plant.mas: unknown key 'mas'; did you mean 'mass'\?"),
    ({"parameters": [{"path": "trajectory.radius", "values": [1.0]}]},
     r"trajectory.radius=1.0: trajectory.conic.radius: unknown key|trajectory.radius"),
    ({"parameters": [{"path": "plant.mass.x", "values": [1.0]}]},
     r"sweep point plant.mass.x=1.0: plant.mass: Input should be a valid number"),
    ({"parameters": [{"path": "disturbance.seed", "values": [1, 2]}]}, r"set by sweep.seeds"),
    ({"parameters": [{"path": "plant.mass", "values": [0.5]}], "metrics": ["rmse_xzy"]},
     r"unknown metric 'rmse_xzy'"),
    ({"parameters": [{"path": "design.Ts", "values": [0.02, 0.0]}]},
     r"design.Ts=0.0: design.Ts: Input should be greater than 0"),
])
def test_bad_sweep_input_exit_2_nothing_written(tmp_path, sweep_, match):
    import re

    out = tmp_path / "out"
    r = sweep(cfg(tmp_path, sweep_), "--out", out, "--workers", "1")
    assert r.exit_code == 2, r.output
    assert re.search(match, r.output), r.output
    assert not out.exists()
    # `dobc validate` expands the sweep too and rejects it with the same message.
    v = runner.invoke(app, ["validate", str(tmp_path / "s.yaml")])
    assert v.exit_code == 2 and v.output.strip() == r.output.strip(), (v.output, r.output)


def test_no_sweep_section_exit_2(tmp_path):
    p = tmp_path / "n.yaml"
    p.write_text("name: n\n")
    r = sweep(p, "--out", tmp_path / "o")
    assert r.exit_code == 2 and "no 'sweep' section" in r.output
    assert not (tmp_path / "o").exists()


def test_expand_raises_config_error_naming_the_point():
    sc = Scenario.model_validate({**BASE, "sweep": {"parameters": [
        {"path": "plant.inertia_scale", "values": [1.0, -0.5]}]}})
    with pytest.raises(ConfigError, match=r"inertia_scale=-0.5.*greater than 0"):
        expand(sc, "x.yaml")


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


def test_workers_1_and_2_identical_tables_files_and_resume_noop(tmp_path):
    c = cfg(tmp_path, GRID)
    o1, o2 = tmp_path / "w1", tmp_path / "w2"
    r1 = sweep(c, "--out", o1, "--workers", "1")
    assert r1.exit_code == 0, r1.output
    r2 = sweep(c, "--out", o2, "--workers", "2", "--no-plots")
    assert r2.exit_code == 0, r2.output
    p1, p2 = points(o1), points(o2)
    assert p1.keys() == p2.keys()
    assert set(metric_names()) <= set(p1)
    for k in p1:
        if p1[k].dtype.kind == "f":
            np.testing.assert_array_equal(p1[k], p2[k])
        else:
            assert list(p1[k]) == list(p2[k]), k
    assert (o1 / "summary.csv").read_bytes() == (o2 / "summary.csv").read_bytes()
    np.testing.assert_array_equal(p1["point"], np.arange(12))
    np.testing.assert_array_equal(p1["grid"], np.arange(12) // 2)
    np.testing.assert_array_equal(p1["seed"], np.tile([3, 4], 6))
    np.testing.assert_array_equal(p1["plant.mass"], np.repeat([0.45, 0.5, 0.55], 4))
    assert np.all(p1["status"] == OK)
    with h5py.File(o1 / "sweep.h5", "r") as f:
        assert f.attrs["complete"] and f.attrs["n_ok"] == 12
        assert "sweep:" in f.attrs["config_yaml"] and f.attrs["dobc_version"]
        assert f.attrs["created_utc"]
        assert list(f.attrs["grid_shape"]) == [3, 2]
        mean = f["stats/mean/rmse_xyz"][()]
        assert mean.shape == (6,)
        np.testing.assert_allclose(mean, p1["rmse_xyz"].reshape(6, 2).mean(axis=1), rtol=1e-12)
        np.testing.assert_array_equal(f["stats/max/tail_max_xyz"][()],
                                      p1["tail_max_xyz"].reshape(6, 2).max(axis=1))
        assert list(f["stats/n_ok"][()]) == [2] * 6
        assert f["points/rmse_xyz"].maxshape == (None,)
        assert f["points/rmse_xyz"].compression == "gzip"
        assert "series" not in f
    # the flights are those of the single-scenario runner
    from dobc_cli.runner import simulate_scenario

    plan, _ = expand(Scenario.model_validate({**BASE, "sweep": GRID}))
    _, _, m = simulate_scenario(Scenario.model_validate(plan.point_data(9)))
    assert p1["rmse_xyz"][9] == m["dobc"]["rmse_xyz"]
    assert {p.name for p in o1.glob("*.png")} == {"heatmap_rmse_xyz.png",
                                                  "heatmap_tail_max_xyz.png"}
    assert not list(o2.glob("*.png"))
    # re-running a finished sweep computes nothing
    lines = (o1 / "journal.jsonl").read_bytes()
    r3 = sweep(c, "--out", o1, "--workers", "2", "--no-plots")
    assert r3.exit_code == 0 and "resumed 12 of 12 points" in r3.output
    assert (o1 / "journal.jsonl").read_bytes() == lines


def tipping_spiral(tmp_path: Path, parameters: list[dict]) -> Path:
    """A nonlinear spiral sweep in which a 3 m radius tips the vehicle over (diverges)."""
    sw = {"parameters": parameters, "chunk_size": 1, "metrics": ["rmse_xyz"]}
    return cfg(tmp_path, sw, plant={"model": "nonlinear"},
               controller={"disturbance_model": "integrator_sinusoidal"},
               trajectory={"type": "spiral", "radius": 0.1, "ramp_time": 1.0},
               design={"steps": 300})


def test_diverged_point_is_recorded_and_the_sweep_continues(tmp_path):
    c = tipping_spiral(tmp_path, [{"path": "trajectory.radius", "values": [0.05, 3.0, 0.1]}])
    out = tmp_path / "o"
    r = sweep(c, "--out", out, "--workers", "2")
    assert r.exit_code == 0, r.output
    p = points(out)
    assert list(p["status"]) == [OK, DIVERGED, OK]
    assert np.isnan(p["diverged_at"][0]) and 0 < p["diverged_at"][1] < 6.0
    assert "tilt" in p["reason"][1].decode()
    assert (out / "line_rmse_xyz.png").is_file()
    with h5py.File(out / "sweep.h5", "r") as f:
        assert f.attrs["n_diverged"] == 1
        assert list(f["stats/n_diverged"][()]) == [0, 1, 0]
    assert "diverged" in (out / "summary.csv").read_text().splitlines()[2]


def test_changed_config_refused_unless_fresh(tmp_path):
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.5, 0.6]}]})
    out = tmp_path / "o"
    assert sweep(c, "--out", out, "--workers", "1", "--no-plots").exit_code == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    r = sweep(c, "--out", out, "--workers", "1", "--set", "trajectory.angular_rate=2.0")
    assert r.exit_code == 2 and "different configuration" in r.output and "--fresh" in r.output
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots", "--fresh",
              "--set", "trajectory.angular_rate=2.0")
    assert r.exit_code == 0, r.output
    assert " of 2 points from" not in r.output and len(journal_records(out)) == 2
    # metrics to plot and the chunk size do not change the numbers: still the same sweep
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots", "--set",
              "trajectory.angular_rate=2.0", "--set", "sweep.chunk_size=1", "--set",
              "sweep.metrics=[max_z]")
    assert r.exit_code == 0 and "resumed 2 of 2" in r.output


def test_save_series_matches_the_flights(tmp_path):
    from dobc_cli.runner import simulate_scenario

    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.45, 0.55]}],
                       "seeds": 2})
    out = tmp_path / "o"
    r = sweep(c, "--out", out, "--workers", "2", "--no-plots", "--save-series")
    assert r.exit_code == 0, r.output
    plan, _ = expand(load_scenario(c))
    with h5py.File(out / "sweep.h5", "r") as f:
        s = f["series"]
        assert s["y"].shape == (4, 201, 4) and s["u"].shape == (4, 200, 4)
        assert s["x"].shape == (4, 201, 12) and s["y"].compression == "gzip"
        assert list(s["n_steps"][()]) == [200] * 4 and s.attrs["n_saved"] == 4
        _, runs, _ = simulate_scenario(Scenario.model_validate(plan.point_data(3)))
        for k in ("r", "y", "x", "u", "v", "v_hat"):
            np.testing.assert_array_equal(s[k][3], getattr(runs["dobc"], k))


def test_worker_death_is_retried_once(tmp_path):
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.4, 0.45, 0.5, 0.55,
                                                                      0.6, 0.65]}],
                       "chunk_size": 2})
    out = tmp_path / "o"
    marker = tmp_path / "crashed-once"
    r = sweep(c, "--out", out, "--workers", "2", "--no-plots",
              env={CRASH_ENV: f"3:{marker}"})
    assert r.exit_code == 0, r.output
    assert marker.exists()  # the worker did die
    assert "chunks retried" in r.output
    p = points(out)
    assert list(p["status"]) == [OK] * 6
    recs = journal_records(out)
    assert sorted(x["i"] for x in recs) == list(range(6))  # each point once


def test_worker_that_keeps_dying_loses_only_its_chunk(tmp_path):
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.4, 0.45, 0.5, 0.55,
                                                                      0.6, 0.65, 0.7, 0.75]}],
                       "chunk_size": 2})
    out = tmp_path / "o"
    r = sweep(c, "--out", out, "--workers", "2", "--no-plots", env={CRASH_ENV: "3"})
    assert r.exit_code == 4, r.output
    p = points(out)
    assert list(p["status"]) == [OK, OK, FAILED, FAILED, OK, OK, OK, OK]
    assert "worker process died twice" in p["reason"][3].decode()
    # the next run retries the failed points only
    r = sweep(c, "--out", out, "--workers", "2", "--no-plots", env={CRASH_ENV: ""})
    assert r.exit_code == 0, r.output
    assert "resumed 6 of 8 points" in r.output
    assert list(points(out)["status"]) == [OK] * 8
    assert sorted(x["i"] for x in journal_records(out) if x["s"] != FAILED) == list(range(8))


def test_submit_to_an_already_broken_pool_requeues_without_charging(tmp_path, monkeypatch):
    from concurrent.futures import Executor, Future
    from concurrent.futures.process import BrokenProcessPool

    import dobc_cli.sweep.driver as sw

    made, refused = [], [0]

    class InlineExecutor(Executor):
        """Runs tasks in this process; the first pool refuses its second submit (broken)."""

        def __init__(self):
            self.n = 0
            made.append(self)

        def submit(self, fn, *args, **kwargs):
            self.n += 1
            if len(made) == 1 and self.n == 2:
                refused[0] += 1
                raise BrokenProcessPool("a worker died")
            f = Future()
            f.set_result(fn(*args, **kwargs))
            return f

    monkeypatch.setattr(sw, "local_pool", lambda n: InlineExecutor())
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.4, 0.5, 0.6]}],
                       "chunk_size": 1})
    r = sweep(c, "--out", tmp_path / "o", "--workers", "2", "--no-plots")
    assert r.exit_code == 0, r.output
    assert refused == [1] and len(made) == 2  # the pool was rebuilt once
    assert list(points(tmp_path / "o")["status"]) == [OK] * 3
    assert sorted(x["i"] for x in journal_records(tmp_path / "o")) == [0, 1, 2]


@pytest.mark.usefixtures("design_cache")  # its dobc processes load the design (conftest)
def test_resume_after_sigkill(tmp_path):
    n = 800
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "range": {"start": 0.4, "stop": 0.6,
                                                                       "num": n}}],
                       "chunk_size": 10})
    out = tmp_path / "o"
    args = ["sweep", str(c), "--out", str(out), "--workers", "1", "--no-plots"]
    proc = subprocess.Popen([sys.executable, "-c", "from dobc_cli.cli import main; main()",
                             *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    journal = out / "journal.jsonl"
    deadline = time.monotonic() + 40
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_bytes().count(b"\n") > 1 + 3 * 10:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done = journal_records(out)
    assert 30 <= len(done) < n
    assert len({x["i"] for x in done}) == len(done)
    with open(journal, "ab") as f:  # a torn last line, as a kill during a write leaves it
        f.write(b'{"i": 799, "s": 0, "t": Na')
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert f"resumed {len(done)} of {n} points" in r.output
    recs = journal_records(out)
    assert sorted(x["i"] for x in recs) == list(range(n))  # every point exactly once
    assert recs[: len(done)] == done  # the finished ones were kept, not recomputed
    np.testing.assert_array_equal(points(out)["point"], np.arange(n))


def test_periodic_rebuilds_are_partial_and_the_last_is_final(tmp_path, monkeypatch):
    import dobc_cli.sweep.driver as sw

    monkeypatch.setattr(sw, "REBUILD_INTERVAL", 0.0)
    calls = []
    real = sw.build_outputs

    def spy(*args, **kw):
        calls.append(kw["final"])
        return real(*args, **kw)

    monkeypatch.setattr(sw, "build_outputs", spy)
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.4, 0.5, 0.6, 0.7]}],
                       "chunk_size": 1})
    r = sweep(c, "--out", tmp_path / "o", "--workers", "1", "--no-plots")
    assert r.exit_code == 0, r.output
    assert calls[0] is False and calls[-1] is True and calls.count(True) == 1
    with h5py.File(tmp_path / "o" / "sweep.h5", "r") as f:
        assert f.attrs["complete"] and f.attrs["n_missing"] == 0


def test_ctrl_c_writes_partial_files_exit_130_and_resumes(tmp_path, monkeypatch):
    import dobc_cli.sweep.driver as sw

    real, n_calls = sw.wait, [0]

    def interrupted_wait(*args, **kw):
        n_calls[0] += 1
        if n_calls[0] == 4:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(sw, "wait", interrupted_wait)
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "range": {"start": 0.4, "stop": 0.6,
                                                                       "num": 40}}],
                       "chunk_size": 1})
    out = tmp_path / "o"
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots")
    assert r.exit_code == 130, r.output
    with h5py.File(out / "sweep.h5", "r") as f:
        n_done = int(f.attrs["n_ok"])
        assert not f.attrs["complete"] and n_done + f.attrs["n_missing"] == 40
    monkeypatch.setattr(sw, "wait", real)
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots")
    assert r.exit_code == 0 and f"resumed {n_done} of 40" in r.output
    assert sorted(x["i"] for x in journal_records(out)) == list(range(40))


def test_journal_torn_header_is_a_fresh_start(tmp_path):
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.5]}]})
    out = tmp_path / "o"
    out.mkdir()
    (out / "journal.jsonl").write_bytes(b'{"dobc_sweep_journal": 1, "config_ha')
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots")
    assert r.exit_code == 0, r.output
    assert len(journal_records(out)) == 1
    (out / "journal.jsonl").write_text("this is not a journal\n")
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots")
    assert r.exit_code == 2 and "not a dobc sweep journal" in r.output


def _tree(d: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(d.rglob("*"))}


def test_a_held_lock_refuses_a_second_sweep_at_once_touching_nothing(tmp_path):
    from dobc_cli.sweep.lock import SweepLock

    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.45, 0.5]}]})
    out = tmp_path / "o"
    assert sweep(c, "--out", out, "--workers", "1", "--no-plots").exit_code == 0
    before = _tree(out)
    held = SweepLock(out)
    held.acquire(create=True)  # this process plays the running sweep
    before = _tree(out)
    try:
        for extra in ((), ("--fresh",)):
            t = time.perf_counter()
            r = sweep(c, "--out", out, "--workers", "1", "--no-plots", *extra)
            assert r.exit_code == 2, r.output
            assert time.perf_counter() - t < 5
            line = r.output.strip()
            assert "\n" not in line and f"another dobc sweep (pid {os.getpid()}) is running" \
                in line
            assert _tree(out) == before  # nothing touched, not even with --fresh
    finally:
        held.release()
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots")
    assert r.exit_code == 0 and "resumed 2 of 2" in r.output


@pytest.mark.usefixtures("design_cache")  # its dobc processes load the design (conftest)
def test_two_concurrent_sweeps_the_second_exits_2_at_once(tmp_path):
    n = 600
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "range": {"start": 0.4, "stop": 0.6,
                                                                       "num": n}}],
                       "chunk_size": 5})
    out = tmp_path / "o"
    args = ["sweep", str(c), "--out", str(out), "--workers", "1", "--no-plots"]
    cmd = [sys.executable, "-c", "from dobc_cli.cli import main; main()", *args]
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    try:
        deadline = time.monotonic() + 40
        journal = out / "journal.jsonl"
        while time.monotonic() < deadline and first.poll() is None:
            if journal.exists() and journal.read_bytes().count(b"\n") > 2:
                break
            time.sleep(0.01)
        # The first sweep (and its worker) stopped, not finished, while the second starts:
        # however slow the machine, the second meets a running sweep that holds the lock
        # (instead of thousands of points to outlast the second's start-up).
        os.killpg(first.pid, signal.SIGSTOP)
        assert first.poll() is None, "the first sweep finished before the second started"
        t = time.perf_counter()
        try:
            second = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        finally:
            os.killpg(first.pid, signal.SIGCONT)
        took = time.perf_counter() - t
        assert second.returncode == 2, second.stderr
        assert f"another dobc sweep (pid {first.pid}) is running" in second.stderr
        assert second.stderr.count("\n") == 1 and took < 30  # start-up on a loaded machine
        assert first.wait(timeout=120) == 0
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)
            first.wait()
    recs = journal_records(out)
    assert sorted(x["i"] for x in recs) == list(range(n))  # one writer: each point once


def test_a_write_error_is_one_line_and_the_journal_survives(tmp_path, monkeypatch):
    import errno

    import dobc_cli.sweep.journal as jmod

    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "range": {"start": 0.4, "stop": 0.6,
                                                                       "num": 6}}],
                       "chunk_size": 1})
    out = tmp_path / "o"
    real, calls = jmod.write_all, [0]

    def full_after_three(f, data):
        calls[0] += 1
        if calls[0] > 4:  # the header and three chunks get through
            real(f, data[: len(data) // 2])  # a torn line, as a full disk leaves it
            raise OSError(errno.ENOSPC, "No space left on device")
        real(f, data)

    monkeypatch.setattr(jmod, "write_all", full_after_three)
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots")
    assert r.exit_code == 2, r.output
    err = r.output.strip().splitlines()[-1]  # after the progress bar
    assert err.startswith("error: ") and "No space left on device" in err
    assert r.output.count("error: ") == 1 and "Traceback" not in r.output
    assert len(journal_records(out)) == 3
    monkeypatch.setattr(jmod, "write_all", real)
    r = sweep(c, "--out", out, "--workers", "1", "--no-plots")
    assert r.exit_code == 0 and "resumed 3 of 6" in r.output
    assert sorted(x["i"] for x in journal_records(out)) == list(range(6))


@pytest.mark.usefixtures("design_cache")  # its dobc processes load the design (conftest)
@pytest.mark.skipif(os.geteuid() != 0 or not sys.platform.startswith("linux"),
                    reason="mounting a small tmpfs needs root on Linux")
def test_full_disk_on_a_small_tmpfs(tmp_path):
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        c = cfg(tmp_path, {"parameters": [{"path": "plant.mass",
                                           "range": {"start": 0.4, "stop": 0.6, "num": 400}}],
                           "chunk_size": 20})
        out = mnt / "o"
        cmd = [sys.executable, "-c", "from dobc_cli.cli import main; main()", "sweep", str(c),
               "--out", str(out), "--workers", "1", "--no-plots"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        err = proc.stderr.strip()
        assert err.startswith("error: ") and "\n" not in err and "No space left" in err, err
        recs = journal_records(out)  # every whole line parses; a torn tail is dropped
        assert recs and len({x["i"] for x in recs}) == len(recs)
        assert not list(out.glob(".*.tmp"))
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


@pytest.mark.leaves_threads
def test_bad_scheduler_address_exit_2_nothing_written(tmp_path):
    pytest.importorskip("distributed")
    c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.5]}]})
    r = sweep(c, "--out", tmp_path / "o", "--scheduler", "nonsense://nowhere")
    assert r.exit_code == 2 and "--scheduler nonsense://nowhere: cannot connect" in r.output
    assert not (tmp_path / "o").exists()


@pytest.mark.leaves_threads
@pytest.mark.xdist_group("dask")
def test_dask_local_cluster_same_table(tmp_path, dask_cluster):
    c = cfg(tmp_path, GRID)
    ref, out = tmp_path / "ref", tmp_path / "dask"
    assert sweep(c, "--out", ref, "--workers", "1", "--no-plots").exit_code == 0
    r = sweep(c, "--out", out, "--scheduler", dask_cluster.scheduler_address, "--no-plots")
    assert r.exit_code == 0, r.output
    assert "dask" in r.output
    assert (out / "summary.csv").read_bytes() == (ref / "summary.csv").read_bytes()


def test_workers_are_capped_by_cores_and_pending_points(tmp_path):
    # --workers far above the machine would start that many processes at once.
    sw = {"parameters": [{"path": "plant.mass_scale", "values": [0.9, 1.1]}],
          "metrics": ["rmse_xyz"]}
    out = tmp_path / "o"
    r = sweep(cfg(tmp_path, sw), "--out", out, "--workers", "100000", "--no-plots")
    assert r.exit_code == 0, r.output
    assert "--workers 100000: using 2" in r.output  # 2 points pending
    with h5py.File(out / "sweep.h5", "r") as f:
        assert len(f["points/status"][()]) == 2


def test_worker_started_after_its_parent_died_exits():
    # The orphan guard compares with the sweep's pid handed over by the parent, not with
    # whatever parent the worker finds when it starts (init, if the sweep is already gone).
    import subprocess
    import sys

    code = ("import os; from dobc_cli.sweep import worker_init; "
            "worker_init(os.getppid() + 10**7); print('still running')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 1 and "still running" not in proc.stdout
    ok = ("import os; from dobc_cli.sweep import worker_init; "
          "worker_init(os.getppid()); print('still running')")
    proc = subprocess.run([sys.executable, "-c", ok], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "still running" in proc.stdout


def test_heatmap_marks_the_diverged_cell(tmp_path, monkeypatch):
    from dobc_cli.plots import sweep as sweep_plots

    seen = {}
    real = sweep_plots.heatmap

    def spy(path, **kw):
        seen[Path(path).name] = kw
        return real(path, **kw)

    monkeypatch.setattr(sweep_plots, "heatmap", spy)
    c = tipping_spiral(tmp_path, [{"path": "trajectory.radius", "values": [0.05, 3.0]},
                                  {"path": "plant.inertia_scale", "values": [0.95, 1.05]}])
    out = tmp_path / "o"
    r = sweep(c, "--out", out, "--workers", "1")
    assert r.exit_code == 0, r.output
    kw = seen["heatmap_rmse_xyz.png"]
    # Rows: radius 0.05 (flies), 3.0 (tips over) at both inertias.
    assert kw["diverged"].tolist() == [[False, False], [True, True]]
    assert np.isfinite(kw["z"][0]).all()
    assert (out / "heatmap_rmse_xyz.png").stat().st_size > 0


def _synthetic_sweep(tmp_path: Path, n: int):
    """A journal of ``n`` finished points (made-up metrics, no flights) and its plan."""
    from dobc_cli.sweep import ChunkResult, Journal, SweepPlan, config_hash

    sc = Scenario.model_validate({**BASE, "sweep": {"parameters": [
        {"path": "plant.mass_scale", "range": {"start": 0.5, "stop": 1.5, "num": n}}]}})
    base = sc.model_dump(mode="json")
    base["sweep"] = None
    values = tuple(float(v) for v in np.linspace(0.5, 1.5, n))
    plan = SweepPlan(base_json=json.dumps(base), paths=("plant.mass_scale",), values=(values,),
                     mode="grid", seeds=(3,), key=config_hash(sc))
    out = tmp_path / f"s{n}"
    out.mkdir()
    j = Journal(out / "journal.jsonl", plan)
    j.inspect()
    j.open_for_append(False)
    rng = np.random.default_rng(0)
    for a in range(0, n, 1000):
        idx = np.arange(a, min(n, a + 1000))
        j.append(ChunkResult(indices=idx, status=np.zeros(idx.size, dtype=np.int8),
                             diverged_at=np.full(idx.size, np.nan), reasons={},
                             metrics=rng.random((idx.size, len(metric_names()))), series=None,
                             designs_computed=0, pid=0))
    j.close()
    return sc, plan, j, out


def _build_peaks(tmp_path: Path) -> dict[int, int]:
    """tracemalloc's peak [bytes] of the sweep's output build for 512 and 2,048 points (the
    journal streamed in blocks of 256): each size built once untraced (its one-time
    allocations), then traced."""
    import gc
    import tracemalloc

    from dobc_cli.sweep import build_outputs
    from dobc_cli.sweep import tables as sweep_mod

    sweep_mod.BLOCK_POINTS = 256
    peaks = {}
    for n in (512, 2_048):
        sc, plan, j, out = _synthetic_sweep(tmp_path, n)
        for traced in (False, True):
            gc.collect()
            if traced:
                tracemalloc.start()
            build_outputs(out, plan=plan, scenario=sc, journal=j, series=None, final=True,
                          n_steps_max=200, plots=False)
            if traced:
                peaks[n] = tracemalloc.get_traced_memory()[1]
                tracemalloc.stop()
        with h5py.File(out / "sweep.h5", "r") as f:
            assert f["points/rmse_xyz"].shape == (n,) and f.attrs["complete"]
    return peaks


def test_output_build_memory_is_flat_in_the_number_of_points(tmp_path):
    # Issue 5: "memory stays flat in the number of points". The build streams the journal in
    # blocks (256 points here, 2,048 in use); its Python-level peak must not grow from 2 to 8
    # blocks' worth of points. Measured in a process of its own: tracemalloc counts every
    # thread's allocations, and an xdist worker may hold other tests' threads (the session's
    # Dask cluster: its allocations raised the 2,048-point peak in CI, 65 kB over the 61).
    code = ("import json, sys; from pathlib import Path; sys.path.insert(0, sys.argv[1]); "
            "import test_sweep as t; print(json.dumps(t._build_peaks(Path(sys.argv[2]))))")
    proc = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent),
                           str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    peaks = {int(k): v for k, v in json.loads(proc.stdout.splitlines()[-1]).items()}
    # 4x the points; the per-point index arrays (a few bytes a point) may grow, nothing else.
    assert peaks[2_048] < peaks[512] + 40 * 1_536, peaks


class _FakeScheduler:
    """A TCP listener on 127.0.0.1 that is not a Dask scheduler (asyncio, in a thread):
    ``silent`` accepts and says nothing, ``garbage`` sends a huge length prefix, ``stall``
    sends a plausible greeting of junk and then nothing."""

    def __init__(self, kind: str):
        import asyncio
        import threading

        self.kind, self.loop, self.writers = kind, asyncio.new_event_loop(), []
        self.stop = asyncio.Event()
        ready = threading.Event()

        async def handle(reader, writer):
            self.writers.append(writer)
            if self.kind == "garbage":
                writer.write(b"\xff" * 64)
            elif self.kind == "stall":
                writer.write(struct.pack("Q", 16) + b"not msgpack junk")
            await writer.drain()

        async def main():
            server = await asyncio.start_server(handle, "127.0.0.1", 0)
            self.port = server.sockets[0].getsockname()[1]
            ready.set()
            await self.stop.wait()
            server.close()
            await server.wait_closed()
            for w in self.writers:
                w.close()
                try:
                    await w.wait_closed()
                except OSError:
                    pass

        self.thread = threading.Thread(target=lambda: self.loop.run_until_complete(main()),
                                       daemon=True)
        self.thread.start()
        ready.wait(10)

    def close(self):
        self.loop.call_soon_threadsafe(self.stop.set)
        self.thread.join(10)
        self.loop.close()


@pytest.mark.leaves_threads
@pytest.mark.parametrize("kind,why", [("silent", "no answer within 1 s"),
                                      ("garbage", "not a Dask scheduler"),
                                      ("stall", "cannot connect")])
def test_a_listener_that_is_not_a_scheduler_is_refused_in_bounded_time(tmp_path, monkeypatch,
                                                                        kind, why):
    pytest.importorskip("distributed")
    import dobc_cli.sweep.executors as ex

    monkeypatch.setattr(ex, "SCHEDULER_TIMEOUT", 1.0)
    fake = _FakeScheduler(kind)
    try:
        c = cfg(tmp_path, {"parameters": [{"path": "plant.mass", "values": [0.5]}]})
        t = time.perf_counter()
        r = sweep(c, "--out", tmp_path / "o", "--scheduler", f"tcp://127.0.0.1:{fake.port}")
        took = time.perf_counter() - t
    finally:
        fake.close()
        # A stalled handshake leaves a half-made Client behind; what of it is garbage once
        # its connecting thread is done is collected here, not by a collection inside a later
        # test's Client start, where Client.__del__ waits for a lock that start holds (a hang
        # seen once in the session cluster's teardown; docs in the stop-30 closing note).
        import gc
        import threading

        for th in threading.enumerate():
            if th.name == "dobc-dask-connect":
                th.join(15)
        gc.collect()
    assert r.exit_code == 2, r.output
    assert r.output.count("\n") == 1 and why in r.output and "Traceback" not in r.output
    assert took < 15, took  # probe 1 s, client backstop 2 s, plus the plan
    assert not (tmp_path / "o").exists()


def test_a_long_seed_list_is_stored_as_a_dataset(tmp_path):
    # An HDF5 attribute must fit its object header (64 kB): 100,000 seeds do not.
    from dobc_cli.sweep import ChunkResult, Journal, SweepPlan, build_outputs, config_hash

    n_seeds = 10_000
    sc = Scenario.model_validate({**BASE, "sweep": {"seeds": n_seeds, "parameters": [
        {"path": "plant.mass_scale", "values": [1.0]}]}})
    base = sc.model_dump(mode="json")
    base["sweep"] = None
    plan = SweepPlan(base_json=json.dumps(base), paths=("plant.mass_scale",), values=((1.0,),),
                     mode="grid", seeds=tuple(range(3, 3 + n_seeds)), key=config_hash(sc))
    out = tmp_path / "o"
    out.mkdir()
    j = Journal(out / "journal.jsonl", plan)
    j.inspect()
    j.open_for_append(False)
    idx = np.arange(n_seeds)
    j.append(ChunkResult(indices=idx, status=np.zeros(n_seeds, dtype=np.int8),
                         diverged_at=np.full(n_seeds, np.nan), reasons={},
                         metrics=np.ones((n_seeds, len(metric_names()))), series=None,
                         designs_computed=0, pid=0))
    j.close()
    build_outputs(out, plan=plan, scenario=sc, journal=j, series=None, final=True,
                  n_steps_max=200, plots=False)
    with h5py.File(out / "sweep.h5", "r") as f:
        np.testing.assert_array_equal(f["seeds"][()], np.arange(3, 3 + n_seeds))
        assert "seeds" not in f.attrs and f.attrs["complete"]
        assert f["stats/n_ok"][()].tolist() == [n_seeds]
