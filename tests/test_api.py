"""The declared Python API: lazy names, validated variation, typed outcomes, results read back."""

from __future__ import annotations

import json
import math
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dobc_cli as dobc

ROOT = Path(__file__).resolve().parents[1]
CONIC = ROOT / "configs" / "conic.yaml"


def test_every_declared_name_resolves():
    assert set(dobc.__all__) == {"__version__", *dobc._API}
    for name in dobc.__all__:
        assert getattr(dobc, name) is not None, name
    with pytest.raises(AttributeError):
        dobc.no_such_name  # noqa: B018
    assert dir(dobc) == sorted(dobc.__all__)  # the public names, not the package's helpers


def test_import_is_light():
    code = ("import sys, dobc_cli; dobc_cli.load_scenario; "
            "heavy = [m for m in ('scipy', 'control', 'matplotlib', 'numba', 'h5py', 'dask') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_with_values_revalidates_and_leaves_the_original():
    base = dobc.load_scenario(CONIC)
    sc = base.with_values({"plant.mass": 0.6, "trajectory.angular_rate": 2.0})
    assert sc.plant.mass == 0.6 and sc.true_vehicle().mass == 0.6
    assert sc.trajectory.angular_rate == 2.0
    assert base.plant.mass is None  # frozen, unchanged
    with pytest.raises(dobc.ConfigError,
                       match=r"^with_values: design\.Ts: .*greater than 0.*\(got -1\)"):
        base.with_values({"design.Ts": -1})
    with pytest.raises(dobc.ConfigError, match="unknown key 'mas'"):
        base.with_values({"plant.mas": 0.6})
    # A cross-field check runs too: mass beside a scale that is not 1.
    with pytest.raises(dobc.ConfigError, match="give mass or mass_scale"):
        base.with_values({"plant.mass": 0.6, "plant.mass_scale": 2.0})


def test_with_values_equals_a_set_override():
    a = dobc.load_scenario(CONIC, ["plant.mass=0.6"])
    b = dobc.load_scenario(CONIC).with_values({"plant.mass": 0.6})
    assert a == b


def test_run_without_files_is_typed_and_matches_the_pieces():
    sc = dobc.load_scenario(CONIC)
    out = dobc.run_scenario(sc, write=False)
    assert isinstance(out, dobc.RunOutcome) and out.files == ()
    assert isinstance(out.design, dobc.Design)
    res = dobc.simulate(sc, dobc.design_for(sc), "dobc")
    np.testing.assert_array_equal(out.runs["dobc"].y, res.y)
    m = dobc.metrics_of(res, sc.metrics, sc.duration)
    assert out.metrics["dobc"] == m


def test_open_result_returns_the_metrics_of_metrics_json(tmp_path):
    sc = dobc.load_scenario(CONIC, ["controllers=[lqr, dobc]"])
    out = dobc.run_scenario(sc, tmp_path / "run", plots=False)
    stored = dobc.open_result(tmp_path / "run" / "result.h5")
    doc = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert list(stored.runs) == ["lqr", "dobc"]  # the scenario's order, not HDF5's
    for c, run in stored.runs.items():
        js = doc["controllers"][c]["metrics"]
        for k, v in run.metrics.items():
            assert (js[k] is None and not math.isfinite(v)) or js[k] == v, (c, k)
        np.testing.assert_array_equal(run["y"], out.runs[c].y)
        assert run.units["y"] == "m, m, m, rad" and run.columns["y"] == ("x", "y", "z", "psi")
    assert stored.scenario() == sc
    np.testing.assert_array_equal(stored.design["K"], out.design.K)
    with pytest.raises(ValueError):
        stored.runs["dobc"]["y"][0, 0] = 1.0  # read-only


def test_to_xarray(tmp_path):
    xr = pytest.importorskip("xarray")
    sc = dobc.load_scenario(CONIC, ["controllers=[dobc, pid]"])
    dobc.run_scenario(sc, tmp_path / "run", plots=False)
    ds = dobc.open_result(tmp_path / "run" / "result.h5").to_xarray()
    assert isinstance(ds, xr.Dataset)
    assert ds["y"].dims == ("controller", "time", "output")
    assert list(ds["controller"].values) == ["dobc", "pid"]
    assert ds["u"].sizes["time_u"] == sc.design.n_steps
    assert float(ds["metrics"].sel(controller="pid", metric="rmse_xyz")) > 0


def test_open_result_refuses_other_files(tmp_path):
    p = tmp_path / "x.h5"
    p.write_bytes(b"not hdf5")
    with pytest.raises(dobc.ResultError):
        dobc.open_result(p)


def test_api_example_runs(tmp_path, capsys):
    mod = runpy.run_path(str(ROOT / "experiments" / "api_example.py"), run_name="example")
    results = mod["main"](tmp_path / "conic")
    # The sinusoidal D cannot hold a mass error: the heavier vehicle tracks much worse.
    assert results["mass 0.6 kg"] > 10 * results["mass 0.5 kg"]
    assert "refused: " in capsys.readouterr().out


def test_open_result_reads_a_multi_seed_run(tmp_path):
    sc = dobc.load_scenario(CONIC, ["seeds=4", "design.steps=200"])
    dobc.run_scenario(sc, tmp_path / "mc", plots=False)
    stored = dobc.open_result(tmp_path / "mc" / "result.h5")
    run = stored.runs["dobc"]
    base = sc.disturbance.seed  # seeds: N flies disturbance.seed + 0..N-1
    assert run.seeds["seed"].tolist() == [base + k for k in range(4)]
    assert set(run.seeds["status"].tolist()) <= {"ok", "diverged"}  # str, not bytes
    n_div = sum(s == "diverged" for s in run.seeds["status"])
    assert stored.statistics["dobc"]["divergence_rate"] == n_div / 4
    assert stored.statistics["dobc"]["n_seeds"] == 4
