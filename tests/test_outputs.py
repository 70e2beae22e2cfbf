"""Units, provenance, the lumped disturbance, flat axes, export, compare and show."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import make
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.metrics import METRIC_UNITS, metric_label, metric_unit
from dobc_cli.results.units import parameter_label, parameter_unit
from dobc_cli.runner import run_scenario, simulate_scenario
from dobc_cli.scenario import metric_names

runner = CliRunner()
SHORT = {"design": {"steps": 150}}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """Two runs on the same reference (different mass) and one on another reference."""
    base = tmp_path_factory.mktemp("runs")
    a = run_scenario(make({"name": "a", **SHORT, "controllers": ["dobc", "pid", "lqr"],
                           "wind": {"enabled": True, "altitude": 10, "w20": 3}}), base / "a")
    b = run_scenario(make({"name": "b", **SHORT, "plant": {"mass_scale": 0.8}}), base / "b",
                     plots=False)
    c = run_scenario(make({"name": "c", **SHORT, "trajectory": {"type": "line"}}), base / "c",
                     plots=False)
    return base, a, b, c


# --- units ------------------------------------------------------------------------------------

def test_every_metric_has_a_unit():
    assert set(METRIC_UNITS) == set(metric_names())
    assert all(METRIC_UNITS.values())
    assert metric_unit("convergence_time_y") == "s"  # the sweep heatmap used to say [m]
    assert metric_unit("rms_u_tau_psi") == "N m"  # a torque, though it ends in _psi
    assert metric_unit("tail_max_psi") == "rad"
    assert metric_unit("rmse_vhat_T") == "N"
    assert metric_unit("mean_tail_max_xyz") == "m"  # a statistic of a metric
    assert metric_label("max_tilt") == "max_tilt [rad]"
    with pytest.raises(KeyError):
        metric_unit("bogus")


def test_parameter_units_come_from_the_schema():
    assert parameter_label("plant.mass") == "plant.mass [kg]"
    assert parameter_unit("plant.inertia.0") == "kg m^2"
    assert parameter_unit("design.model.mass") == "kg"
    assert parameter_unit("trajectory.radius") == "m"  # a field of a union member
    assert parameter_unit("plant.inertia_scale") == "-"
    assert parameter_label("no.such.path") == "no.such.path"


def test_units_in_metrics_json_and_hdf5(two_runs):
    base, *_ = two_runs
    doc = json.loads((base / "a" / "metrics.json").read_text())
    for c, entry in doc["controllers"].items():
        assert set(entry["metrics"]) <= set(doc["units"]), c
    assert doc["units"]["convergence_time"] == "s"
    with h5py.File(base / "a" / "result.h5", "r") as f:
        for c in ("dobc", "pid", "lqr"):
            mg = f["runs"][c]["metrics"]
            units = json.loads(mg.attrs["units"])
            assert set(units) == set(mg.attrs) - {"units"}
            assert units == {k: METRIC_UNITS[k] for k in units}


def test_provenance_attrs(two_runs):
    import platform

    import numpy

    base, a, *_ = two_runs
    with h5py.File(base / "a" / "result.h5", "r") as f:
        at = f.attrs
        assert at["python_version"] == platform.python_version()
        assert at["numpy_version"] == numpy.__version__
        assert at["h5py_version"] == h5py.__version__
        for p in ("scipy", "control", "numba"):
            assert at[f"{p}_version"] not in ("", "not installed")
        assert at["host"]
        assert "git_commit" in at
        assert at["tail_start"] == pytest.approx(0.5 * a.scenario.duration)
        assert at["convergence_band"] == a.scenario.metrics.convergence_band
    prov = json.loads((base / "a" / "metrics.json").read_text())["provenance"]
    assert prov["tail_start"] == pytest.approx(0.5 * a.scenario.duration)


# --- the lumped disturbance -------------------------------------------------------------------

def test_lumped_is_v_on_the_nominal_plant_at_hover():
    from dobc_cli.advise.lumped import EDGE, lumped_of

    sc = make({"design": {"steps": 200}, "trajectory": {"type": "hover"},
               "disturbance": {"constant": [0.05, 0.001, -0.002, 0.0005]}})
    design, runs, _ = simulate_scenario(sc)
    d, unmatched = lumped_of(runs["dobc"], design, sc.design.model)
    inner = slice(EDGE, -EDGE)
    np.testing.assert_allclose(d[inner], runs["dobc"].v[inner], rtol=0, atol=1e-10)
    assert np.nanmax(unmatched) < 1e-12
    assert np.isnan(d[:EDGE]).all() and np.isnan(d[-EDGE:]).all()


def test_lumped_thrust_under_a_mass_mismatch_closed_form():
    """True mass m, design m_n, at hover: the thrust channel of the plant moves the state as
    (m_n/m)(u + v + (m_n - m) g) in the nominal model's units, so d_T = that - u (no drag:
    with drag the true -k/m differs from the nominal one too)."""
    from dobc_cli.advise.lumped import EDGE, lumped_of

    sc = make({"design": {"steps": 600, "model": {"drag": [0, 0, 0]}},
               "controller": {"disturbance_model": "integrator"},
               "trajectory": {"type": "hover"}, "plant": {"mass_scale": 0.8}})
    design, runs, _ = simulate_scenario(sc)
    res = runs["dobc"]
    mn = sc.design.model.mass
    m, g = sc.true_vehicle().mass, sc.true_vehicle().g
    d, _ = lumped_of(res, design, sc.design.model)
    expect = (mn / m) * (res.u[:, 0] + res.v[:, 0] + (mn - m) * g) - res.u[:, 0]
    inner = slice(EDGE, -EDGE)
    np.testing.assert_allclose(d[inner, 0], expect[inner], rtol=1e-9, atol=1e-9)
    # ... and what v_hat (integrator D) converges to, not v (= 0 here).
    assert np.all(res.v[:, 0] == 0)
    # Settled (u = -(m_n - m) g), both are the hover-thrust offset.
    offset = (mn - m) * g
    assert d[-EDGE - 1, 0] == pytest.approx(offset, rel=1e-3)
    assert res.v_hat[-1, 0] == pytest.approx(offset, rel=1e-3)


# --- plots ------------------------------------------------------------------------------------

def test_flat_axis_is_labelled_and_not_autoscaled():
    from dobc_cli.plots.factory import new_figure
    from dobc_cli.plots.flight import FLAT_FLOOR, flat_label, flat_span, flatten_if_noise

    noise = 3e-14 * np.sin(np.arange(100))
    assert flat_span(noise) == (True, pytest.approx(np.max(np.abs(noise))))
    assert flat_span(np.linspace(0, 10 * FLAT_FLOOR, 5))[0] is False
    assert flat_label(3.1e-14) == "≡ 0 (|max| = 3.1e-14)"
    fig = new_figure((4, 3))
    ax = fig.add_subplot()
    ax.plot(noise)
    assert flatten_if_noise(ax, noise)
    assert ax.get_ylim() == (-1.0, 1.0)  # not 1e-14 rounding noise filling the panel
    assert [t.get_text() for t in ax.texts] == [flat_label(float(np.max(np.abs(noise))))]
    ax2 = fig.add_subplot(2, 1, 2)
    ax2.plot(np.sin(np.arange(10)))
    assert not flatten_if_noise(ax2, np.sin(np.arange(10)))
    assert not ax2.texts


def test_run_figures(two_runs):
    base, *_ = two_runs
    pngs = sorted(p.name for p in (base / "a").glob("*.png"))
    assert pngs == ["control.png", "disturbance.png", "error.png", "path3d.png",
                    "tracking.png", "wind.png"]


def test_divergence_marker_and_saturation_panel(tmp_path):
    from types import SimpleNamespace

    from dobc_cli.plots.factory import new_figure
    from dobc_cli.plots.flight import control_figure, mark_divergence

    fig = new_figure((4, 3))
    axes = [fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)]
    res = SimpleNamespace(status="diverged", diverged_at=1.25)
    mark_divergence(axes, res, "#d62728", "pid")
    assert all(len(ax.lines) == 1 and ax.lines[0].get_xdata()[0] == 1.25 for ax in axes)
    assert "pid diverged" in axes[0].texts[0].get_text()
    n = 20
    run = SimpleNamespace(t=np.arange(n + 1) * 0.1, u=np.zeros((n, 4)), status="ok",
                          diverged_at=np.nan, saturated=np.r_[np.zeros(10), np.ones(10)])
    control_figure({"dobc": run}, tmp_path / "c.png", "t")
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


# --- export -----------------------------------------------------------------------------------

def test_export_mat_equals_hdf5(two_runs, tmp_path):
    from scipy.io import loadmat

    base, *_ = two_runs
    r = runner.invoke(app, ["export", str(base / "a" / "result.h5"), "--format", "mat",
                            "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    m = loadmat(tmp_path / "result.mat")
    with h5py.File(base / "a" / "result.h5", "r") as f:
        for c in ("dobc", "pid", "lqr"):
            g = f["runs"][c]
            for k, d in g.items():
                if isinstance(d, h5py.Dataset):
                    got = m[c][k][0, 0]
                    np.testing.assert_array_equal(got.reshape(d.shape), d[()], err_msg=k)
            assert m[c]["status"][0, 0][0] == g.attrs["status"]
            assert m[c]["metrics"][0, 0]["rmse_xyz"][0, 0][0, 0] == \
                g["metrics"].attrs["rmse_xyz"]
            assert m[c]["units"][0, 0]["u"][0, 0][0] == g["u"].attrs["units"]


def test_export_csv_columns_equal_hdf5(two_runs, tmp_path):
    from dobc_cli.results.export import csv_header

    base, *_ = two_runs
    r = runner.invoke(app, ["export", str(base / "a" / "result.h5"), "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    with h5py.File(base / "a" / "result.h5", "r") as f:
        for c in ("dobc", "pid", "lqr"):
            with open(tmp_path / f"result_{c}.csv", newline="") as fh:
                rows = list(csv.reader(fh))
            header, body = rows[0], rows[1:]
            cols = {h: [row[j] for row in body] for j, h in enumerate(header)}
            g = f["runs"][c]
            n = g["t"].shape[0]
            assert len(body) == n
            for k, d in g.items():
                if not isinstance(d, h5py.Dataset):
                    continue
                a = d[()].reshape(d.shape[0], -1)
                names = str(d.attrs.get("columns", ""))
                hs = csv_header(k, str(d.attrs["units"]),
                                names.split(", ") if names else [])
                assert len(hs) == a.shape[1]
                for j, h in enumerate(hs):
                    assert "[" in h, h  # every header has its unit
                    vals = cols[h][:a.shape[0]]
                    np.testing.assert_array_equal(np.array(vals, dtype=float), a[:, j],
                                                  err_msg=h)
                    if a.shape[0] == n - 1:
                        assert cols[h][-1] == ""  # held inputs: no value at t_N
    assert header[0] == "t [s]" and "u_T [N]" in header and "x_vx [m/s]" in header


def test_export_netcdf(two_runs, tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("netCDF4")
    base, *_ = two_runs
    r = runner.invoke(app, ["export", str(base / "b" / "result.h5"), "-f", "netcdf",
                            "-o", str(tmp_path)])
    assert r.exit_code == 0, r.output
    with xr.open_dataset(tmp_path / "result.nc", group="dobc") as ds, \
            h5py.File(base / "b" / "result.h5", "r") as f:
        np.testing.assert_array_equal(ds["x"].values, f["runs/dobc/x"][()])
        assert ds["u"].attrs["units"] == f["runs/dobc/u"].attrs["units"]


def test_export_rejects_bad_input(two_runs, tmp_path):
    base, *_ = two_runs
    r = runner.invoke(app, ["export", str(base / "a" / "result.h5"), "-f", "xlsx"])
    assert r.exit_code == 2 and r.output.startswith("error: ") and "csv" in r.output
    r = runner.invoke(app, ["export", str(tmp_path / "none.h5")])
    assert r.exit_code == 2 and "no such" in r.output


# --- compare and show -------------------------------------------------------------------------

def test_compare_writes_figures_and_table(two_runs, tmp_path):
    base, *_ = two_runs
    out = tmp_path / "cmp"
    r = runner.invoke(app, ["compare", str(base / "a" / "result.h5"),
                            str(base / "b" / "result.h5"), "--out", str(out),
                            "--label", "nominal", "--label", "light"])
    assert r.exit_code == 0, r.output
    for name in ("compare_tracking.png", "compare_error.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.reader((out / "compare.csv").read_text().splitlines()))
    assert rows[0] == ["metric", "unit", "nominal", "light"]
    table = {row[0]: row for row in rows}
    assert table["convergence_time"][1] == "s"
    with h5py.File(base / "b" / "result.h5", "r") as f:
        assert float(table["rmse_xyz"][3]) == f["runs/dobc/metrics"].attrs["rmse_xyz"]
    assert "nominal" in r.output and "rmse_xyz" in r.output


def test_compare_refuses_different_references(two_runs, tmp_path):
    base, *_ = two_runs
    args = ["compare", str(base / "a" / "result.h5"), str(base / "c" / "result.h5"),
            "--out", str(tmp_path)]
    r = runner.invoke(app, args)
    assert r.exit_code == 2
    assert r.output.count("\n") == 1 and "--allow-different-references" in r.output
    assert not list(tmp_path.glob("*.png"))
    r = runner.invoke(app, [*args, "--allow-different-references"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["compare", str(base / "a" / "result.h5"),
                            str(base / "b" / "result.h5"), "--controller", "pid",
                            "--out", str(tmp_path)])
    assert r.exit_code == 2 and "no controller 'pid'" in r.output


def test_show_keeps_the_scenario_order(two_runs):
    base, *_ = two_runs
    # The scenario lists dobc, pid, lqr; HDF5 lists groups sorted (dobc, lqr, pid).
    r = runner.invoke(app, ["show", str(base / "a" / "result.h5")])
    assert r.exit_code == 0, r.output
    head = next(line for line in r.output.splitlines() if "metric" in line and "dobc" in line)
    assert head.index("dobc") < head.index("pid") < head.index("lqr")
    assert "│ rmse_x " in r.output and " m " in r.output


def test_show_reads_robustness_and_sweep(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\ndesign: {steps: 60}\ncontrollers: [dobc]\n"
                   "sweep:\n  parameters:\n    - {path: plant.mass, values: [0.4, 0.5]}\n"
                   "  seeds: 1\n  metrics: [rmse_xyz]\n")
    r = runner.invoke(app, ["robustness", str(cfg), "--axis", "plant.mass=0.4:0.6:3",
                            "--out", str(tmp_path / "rob")])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["show", str(tmp_path / "rob" / "robustness.h5")])
    assert r.exit_code == 0, r.output
    assert "plant.mass [kg]" in r.output and "stable" in r.output
    r = subprocess.run([sys.executable, "-c", "from dobc_cli.cli import main; main()",
                        "sweep", str(cfg), "--out",
                        str(tmp_path / "sw"), "--workers", "1", "--no-plots"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    header = (tmp_path / "sw" / "summary.csv").read_text().splitlines()[0]
    assert "plant.mass [kg]" in header and "rmse_xyz [m]" in header
    with h5py.File(tmp_path / "sw" / "sweep.h5", "r") as f:
        assert f["points/rmse_xyz"].attrs["units"] == "m"
        assert f["stats/mean/convergence_time_y"].attrs["units"] == "s"
    r = runner.invoke(app, ["show", str(tmp_path / "sw" / "sweep.h5")])
    assert r.exit_code == 0, r.output
    assert "plant.mass [kg]" in r.output and "mean rmse_xyz [m]" in r.output


def test_compare_lists_monte_carlo_statistics(two_runs, tmp_path):
    import shutil

    from dobc_cli.results.compare import load_compared, metric_rows

    base, *_ = two_runs
    files = []
    for k, val in enumerate((0.25, 0.5)):
        p = tmp_path / f"r{k}.h5"
        shutil.copyfile(base / ("a" if k == 0 else "b") / "result.h5", p)
        with h5py.File(p, "a") as f:
            f["runs/dobc"].create_group("statistics").attrs["rmse_xyz_p95"] = val
        files.append(p)
    rows = {k: (u, v) for k, u, v in metric_rows(load_compared(files))}
    assert rows["rmse_xyz_p95 (seeds)"] == ("m", [0.25, 0.5])


def test_readme_figures_are_shipped():
    """Every image the READMEs show is in the repository (docs/make_figures.py and
    experiments/paper/make_figures.py regenerate them)."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    for readme in (root / "README.md", root / "experiments" / "paper" / "README.md"):
        images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", readme.read_text(encoding="utf-8"))
        assert images, readme
        for img in images:
            assert (readme.parent / img).is_file(), (readme.name, img)


def test_vhat_tracks_the_lumped_disturbance_on_the_conic():
    """On the paper's conic (linear plant) v_hat is far from the injected v but follows d:
    the difference is the reference's feed-forward demand."""
    from dobc_cli.advise.lumped import lumped_of

    sc = make({"design": {"steps": 450}})
    design, runs, _ = simulate_scenario(sc)
    res = runs["dobc"]
    d, _ = lumped_of(res, design, sc.design.model)
    tail = slice(225, None)

    def rms(a):
        return np.sqrt(np.nanmean(a[tail, 1:3] ** 2, axis=0))

    assert np.all(rms(res.v_hat - d) < 0.1 * rms(res.v_hat - res.v))


def test_one_figure_helper_sizes_png_by_the_dpi_policy(tmp_path):
    """Screen figures are written at SCREEN_DPI, paper figures at PAPER_DPI: the PNG's pixel
    size is figsize x dpi; no temporary file is left beside it."""
    import struct

    from dobc_cli.plots.factory import PAPER_DPI, SCREEN_DPI, new_figure, save_figure

    for dpi in (SCREEN_DPI, PAPER_DPI):
        fig = new_figure((4.0, 3.0))
        fig.subplots().plot([0, 1], [0, 1])
        out = save_figure(fig, tmp_path / f"f{dpi}.png", dpi=dpi)
        head = out.read_bytes()[:24]
        assert head[:8] == b"\x89PNG\r\n\x1a\n"
        assert struct.unpack(">II", head[16:24]) == (4 * dpi, 3 * dpi)
    assert {p.name for p in tmp_path.iterdir()} == {f"f{PAPER_DPI}.png", f"f{SCREEN_DPI}.png"}


def test_rmse_vhat_is_not_applicable_without_a_disturbance_estimate():
    """PID and the LQR baseline have no v_hat (it is 0): their rmse_vhat_* would be rms(v), so
    it is NaN, printed "n/a", equal in the compiled sweep metrics, and a bound on it refused."""
    from rich.console import Console

    from dobc_cli.core.batch import flight_metrics
    from dobc_cli.errors import ConfigError
    from dobc_cli.results.tables import metrics_table

    sc = make({**SHORT, "controllers": ["dobc", "pid", "lqr"]})
    _, runs, metrics = simulate_scenario(sc)
    vhat = [k for k in metric_names() if k.startswith("rmse_vhat_")]
    assert len(vhat) == 4
    rms_v = np.sqrt(np.mean(runs["dobc"].v ** 2, axis=0))  # what PID/LQR would have shown
    k = int(np.argmax(rms_v))
    # DOBC's is of its estimate (of the lumped disturbance, so not small on a moving
    # reference), not rms(v).
    assert rms_v[k] > 0 and metrics["dobc"][vhat[k]] != pytest.approx(rms_v[k])
    for c in ("pid", "lqr"):
        assert all(np.isnan(metrics[c][k]) for k in vhat), c
        assert not np.isnan(metrics[c]["rmse_xyz"])
        np.testing.assert_array_equal(flight_metrics(runs[c], sc.metrics, sc.duration),
                                      [metrics[c][k] for k in metric_names()])
    assert all(np.isfinite(metrics["dobc"][k]) for k in vhat)
    con = Console(width=200, record=True)
    con.print(metrics_table(metrics, {c: ("ok", np.nan, "") for c in metrics}))
    row = next(line for line in con.export_text().splitlines() if "rmse_vhat_T" in line)
    assert row.count("n/a") == 2 and "nan" not in row
    for c in ("pid", "lqr"):
        with pytest.raises(ConfigError, match="no disturbance estimate"):
            sc.with_values({f"expect.{c}": {"p95_rmse_vhat_T": {"max": 1.0}}})
    sc.with_values({"expect.dobc": {"rmse_vhat_T": {"max": 1.0}}})


def test_compare_does_not_score_a_diverged_flight_and_uses_seed_statistics(tmp_path):
    """A diverged flight's metric cells read "-" and its status the divergence; a multi-seed run
    is compared by p50 / p95 over its surviving realisations and its divergence rate."""
    from pathlib import Path

    from rich.console import Console

    from dobc_cli.results.compare import comparison_table, load_compared, write_comparison
    from dobc_cli.results.tables import diverged_text, rate_text

    strong = Path(__file__).resolve().parents[1] / "configs" / "wind_strong.yaml"
    sets = ["--set", "controllers=[dobc, pid]", "--set", "expect={}", "--no-plots"]
    one, many = tmp_path / "one", tmp_path / "many"
    r = runner.invoke(app, ["run", str(strong), "-o", str(one), *sets, "--set", "seeds=null"])
    assert r.exit_code == 3, r.output
    r = runner.invoke(app, ["run", str(strong), "-o", str(many), *sets, "--set", "seeds=4"])
    assert r.exit_code in (0, 3), r.output
    cmp = load_compared([one / "result.h5", many / "result.h5"], labels=["single", "seeds"])
    dobc = cmp.flights[0]
    assert dobc.status == "diverged" and not cmp.multi_seed(0) and cmp.multi_seed(1)
    stats = cmp.statistics[1]
    con = Console(width=250, record=True)
    con.print(comparison_table(cmp))
    text = con.export_text()
    rows = {line.split("│")[1].strip(): [c.strip() for c in line.split("│")[2:-1]]
            for line in text.splitlines() if line.count("│") == 5}
    assert rows["rmse_xyz"][1:] == ["-", f"{stats['p50_rmse_xyz']:.4g} / "
                                         f"{stats['p95_rmse_xyz']:.4g}"]
    assert rows["diverged [95% CI]"][1:] == ["1/1", rate_text(stats)]
    want = diverged_text(dobc.diverged_at, dobc.diverged_reason)
    assert want.startswith("diverged at t = 7.160 s (")
    assert rows["status (shown flight)"][1:] == [want, "ok"]
    paths = write_comparison(cmp, tmp_path / "cmp")
    assert all(p.exists() for p in paths)
    lines = (tmp_path / "cmp" / "compare.csv").read_text().splitlines()
    table = {row[0]: row for row in csv.reader(lines)}
    assert table["rmse_xyz"][2] == "-" and table["status"][2] == want
    assert float(table["p50_rmse_xyz (seeds)"][3]) == stats["p50_rmse_xyz"]
    assert cmp.bands[0] is None and cmp.bands[1][0].shape == (dobc.t.size, 3)
    r = runner.invoke(app, ["compare", str(one / "result.h5"), str(many / "result.h5"),
                            "--out", str(tmp_path / "cli")])
    assert r.exit_code == 0, r.output


def test_error_figure_shades_the_seed_band(monkeypatch, tmp_path):
    """error.png of a multi-seed run: the p5-p95 band of each controller is shaded (between
    exactly the stored p5 and p95 series) and named in the legend with its realisation count."""
    import dobc_cli.plots.flight as plots

    sc = make({**SHORT, "controllers": ["dobc", "pid"]})
    _, runs, _ = simulate_scenario(sc)
    n = runs["dobc"].t.size
    band = np.column_stack([np.full(n, 1e-3), np.full(n, 2e-3), np.linspace(3e-3, 4e-3, n)])
    drawn = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path, **kw: drawn.append(fig))
    plots.error_figure(runs, tmp_path / "e.png", "t", {"dobc": (band, 7)})
    ax = drawn[0].axes[0]
    (poly,) = ax.collections  # one band: pid has none
    xy = poly.get_paths()[0].vertices
    assert np.isclose(xy[:, 1].min(), 1e-3) and np.isclose(xy[:, 1].max(), 4e-3)
    labels = [t.get_text() for t in drawn[0].legends[0].get_texts()]
    assert "dobc p5-p95, 7 seeds" in labels and "pid" in labels
