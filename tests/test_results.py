"""The HDF5 contract, metrics recomputed from stored arrays, atomic writes."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest
from conftest import make

from dobc_cli.metrics import compute_metrics
from dobc_cli.results.layout import atomic_write, read_run, read_summary
from dobc_cli.runner import run_scenario
from dobc_cli.scenario import Scenario, metric_names


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("res")
    sc = make({"name": "layout", "disturbance": {"seed": 5},
               "wind": {"enabled": True, "altitude": 10, "w20": 3}})
    outcome = run_scenario(sc, out, plots=True)
    return out, outcome


def test_layout(result):
    out, outcome = result
    with h5py.File(out / "result.h5", "r") as f:
        for k in ("dobc_version", "created_utc", "config_yaml", "seed"):
            assert k in f.attrs
        assert f.attrs["seed"] == 5
        shapes = {"An": (12, 12), "Bn": (12, 4), "Cn": (4, 12), "A": (20, 20), "B": (20, 4),
                  "C": (4, 20), "K": (4, 12), "Kob": (20, 4), "D": (3,)}
        for k, shp in shapes.items():
            assert f["design"][k].shape == shp, k
            assert "units" in f["design"][k].attrs
        g = f["runs/dobc"]
        n = 900
        shapes = {"t": (n + 1,), "r": (n + 1, 4), "y": (n + 1, 4), "x": (n + 1, 12),
                  "x_hat": (n + 1, 20), "u": (n, 4), "v": (n, 4), "v_hat": (n, 4),
                  "wind": (n + 1, 3)}
        for k, shp in shapes.items():
            assert g[k].shape == shp, k
            assert g[k].attrs["units"], k
        assert g["x"].attrs["columns"].split(", ")[:3] == ["x", "y", "z"]
        assert g["r"].attrs["columns"] == "x, y, z, psi"
        assert g.attrs["status"] == "ok"
        assert set(metric_names()) <= set(g["metrics"].attrs)


def test_stored_config_reproduces_the_run(result):
    import yaml

    out, outcome = result
    s = read_summary(out / "result.h5")
    sc = Scenario.model_validate(yaml.safe_load(s["config_yaml"]))
    assert sc == outcome.scenario
    from dobc_cli.runner import simulate_scenario

    _, runs, _ = simulate_scenario(sc)
    stored = read_run(out / "result.h5")
    np.testing.assert_array_equal(runs["dobc"].x, stored["x"])
    np.testing.assert_array_equal(runs["dobc"].wind, stored["wind"])


def test_metrics_recomputed_from_stored_arrays(result):
    out, outcome = result
    a = read_run(out / "result.h5")
    sc = outcome.scenario
    m = compute_metrics(a["t"], a["r"], a["y"], a["u"], a["v"], a["v_hat"], a["x"],
                        tail_start=0.5 * sc.duration,
                        convergence_band=sc.metrics.convergence_band)
    stored = read_summary(out / "result.h5")["runs"]["dobc"]["metrics"]
    doc = json.loads((out / "metrics.json").read_text())["controllers"]["dobc"]["metrics"]
    for k, v in m.items():
        assert stored[k] == pytest.approx(v, rel=1e-12, abs=0), k
        if math.isfinite(v):
            assert doc[k] == pytest.approx(v, rel=1e-12, abs=0), k
    # Independent arithmetic for one metric.
    e = a["y"][:, :3] - a["r"][:, :3]
    assert stored["rmse_xyz"] == pytest.approx(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def test_plots_written(result):
    out, outcome = result
    pngs = sorted(p.name for p in out.glob("*.png"))
    # The fixture's wind is on, so its figure is drawn too.
    assert pngs == ["control.png", "disturbance.png", "error.png", "path3d.png", "tracking.png",
                    "wind.png"]
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*.tmp"))


def test_metrics_closed_forms():
    t = np.arange(11) * 0.1
    r = np.zeros((11, 4))
    y = np.zeros((11, 4))
    y[:, 0] = 0.3
    y[:, 1] = 0.4  # |e_xyz| = 0.5 everywhere
    y[8:, :2] = 0.0  # converges at t = 0.8
    u = np.ones((10, 4)) * 2.0
    x = np.zeros((11, 12))
    m = compute_metrics(t, r, y, u, u, u, x, tail_start=0.8, convergence_band=0.01)
    assert m["max_xyz"] == pytest.approx(0.5)
    assert m["rmse_xyz"] == pytest.approx(np.sqrt(8 * 0.25 / 11))
    assert m["tail_max_xyz"] == 0.0
    assert m["convergence_time"] == pytest.approx(0.8)
    assert m["rms_u_T"] == pytest.approx(2.0)
    assert m["rmse_vhat_T"] == 0.0
    y[-1, 0] = 1.0
    m = compute_metrics(t, r, y, u, u, u, x, tail_start=0.8, convergence_band=0.01)
    assert m["convergence_time"] == math.inf


def test_atomic_write_keeps_previous_on_failure(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")

    def boom(p):
        p.write_text("partial")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        atomic_write(target, boom)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_read_summary_rejects_non_results(tmp_path):
    from dobc_cli.errors import ResultError

    p = tmp_path / "x.h5"
    p.write_text("not hdf5")
    with pytest.raises(ResultError, match="not a readable HDF5"):
        read_summary(p)
    with pytest.raises(ResultError, match="no such"):
        read_summary(tmp_path / "nope.h5")
