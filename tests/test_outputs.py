"""Units, provenance, the lumped disturbance, flat axes, export, compare and show."""

from __future__ import annotations

import csv
import json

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
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(tmp_path / "sw"), "--workers", "1",
                            "--no-plots"])
    assert r.exit_code == 0, r.output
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
    # The shown flight of the multi-seed run is its representative realisation (the median
    # over ALL seeds, diverged ranked worst): its status is that seed's in the table.
    from dobc_cli.results.compare import status_text
    from dobc_cli.results.stored import open_result

    rep = open_result(many / "result.h5").runs["dobc"]
    at = list(rep.seeds["seed"]).index(rep.attrs["seed"])
    assert cmp.flights[1].status == rep.seeds["status"][at]
    assert rows["status (shown flight)"][1:] == [want, status_text(cmp.flights[1])]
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


# --- multi-seed runs that cannot mislead ------------------------------------------------------

STRONG = __import__("pathlib").Path(__file__).resolve().parents[1] / "configs" / \
    "wind_strong.yaml"


@pytest.fixture(scope="module")
def seeds_run(tmp_path_factory):
    """wind_strong (DOBC diverges in most realisations, PID and LQR in none) over 6 seeds,
    three controllers, with figures."""
    out = tmp_path_factory.mktemp("mc") / "wind_strong"
    r = runner.invoke(app, ["run", str(STRONG), "--seeds", "6", "-o", str(out),
                            "--set", "expect={}"])
    assert r.exit_code == 3, r.output
    return out, r.output


def _tables(path):
    """Per controller, the per-seed table read straight from result.h5."""
    with h5py.File(path, "r") as f:
        return {c: {k: f["runs"][c]["seeds"][k][()] for k in f["runs"][c]["seeds"]
                    if isinstance(f["runs"][c]["seeds"][k], h5py.Dataset)}
                for c in ("dobc", "pid", "lqr")}


def test_every_series_of_a_multi_seed_run_is_one_named_realisation(seeds_run):
    out, output = seeds_run
    tabs = _tables(out / "result.h5")
    d = tabs["dobc"]
    bad = np.array([s == b"diverged" for s in d["status"]])
    assert 0 < bad.sum() < 6
    # Independent ranking: survivors by rmse_xyz, then the diverged, the earliest worst.
    order = sorted(range(6), key=lambda i: (bad[i], -d["diverged_at"][i] if bad[i]
                                            else d["rmse_xyz"][i]))
    want = int(d["seed"][order[2]])  # the lower median of 6
    doc = json.loads((out / "metrics.json").read_text())
    with h5py.File(out / "result.h5", "r") as f:
        assert int(f.attrs["representative_seed"]) == want == doc["representative_seed"]
        for c in ("dobc", "pid", "lqr"):
            assert int(f["runs"][c].attrs["seed"]) == want
            assert f"seed {want}" in str(f["runs"][c].attrs["series"])
            # The stored series IS that realisation's flight: its metrics are the table's.
            at = list(tabs[c]["seed"]).index(want)
            if tabs[c]["status"][at] == b"ok":
                assert f["runs"][c]["metrics"].attrs["rmse_xyz"] == tabs[c]["rmse_xyz"][at]
            else:
                assert f["runs"][c].attrs["status"] == "diverged"
    assert f"seed {want}" in output
    for name in ("seeds.png", "paired.png", "paired.csv"):
        assert (out / name).is_file(), name


def test_multi_seed_figures_name_the_seed_and_the_divergence(monkeypatch, tmp_path):
    """Every figure's title names the representative seed; every legend of a controller says
    what fraction diverged; error.png draws the diverged realisations faintly."""
    import dobc_cli.plots.factory as factory
    from dobc_cli.montecarlo import run_seeds
    from dobc_cli.plots.flight import plot_all
    from dobc_cli.scenario import load_scenario

    sc = load_scenario(STRONG, ["seeds=4", "controllers=[dobc, pid]", "expect={}"])
    mc = run_seeds(sc, workers=1)
    drawn = {}
    monkeypatch.setattr(factory, "atomic_write", None, raising=False)

    def capture(fig, path, **kw):
        drawn[path.name] = fig
        return path

    for mod in ("dobc_cli.plots.flight", "dobc_cli.plots.seeds"):
        monkeypatch.setattr(f"{mod}.save_figure", capture)
    plot_all(mc.runs, tmp_path, sc.name, scenario=sc, design=mc.design, seed_tables=mc.tables)
    seed = mc.tables["dobc"].series_seed
    k = mc.tables["dobc"].n_diverged
    assert 0 < k < 4
    assert {"tracking.png", "error.png", "control.png", "path3d.png", "disturbance.png",
            "wind.png", "seeds.png", "paired.png"} <= set(drawn)
    for name in ("tracking.png", "error.png", "control.png", "path3d.png", "disturbance.png",
                 "wind.png"):
        assert f"seed {seed}" in drawn[name]._suptitle.get_text(), name
    for name in ("tracking.png", "error.png", "control.png", "path3d.png", "seeds.png"):
        texts = [t.get_text() for lg in drawn[name].legends for t in lg.get_texts()]
        assert any(f"dobc (diverged {k}/4)" in t for t in texts), (name, texts)
        assert any("pid (diverged 0/4)" in t for t in texts), (name, texts)
    faint = [ln for ln in drawn["error.png"].axes[0].get_lines() if ln.get_alpha() == 0.3]
    assert len(faint) == k  # one faint |e_xyz| per diverged realisation


def _sign_test_p(wins: int, n: int) -> float:
    """Two-sided exact binomial (sign) test p-value, summed directly."""
    import math

    pk = [math.comb(n, i) / 2 ** n for i in range(n + 1)]
    return min(1.0, sum(p for p in pk if p <= pk[wins] * (1 + 1e-7)))


def test_paired_table_agrees_with_an_independent_recomputation(seeds_run):
    from dobc_cli.montecarlo import wilson_interval

    out, _ = seeds_run
    tabs = _tables(out / "result.h5")
    doc = json.loads((out / "metrics.json").read_text())
    rows = list(csv.DictReader((out / "paired.csv").read_text().splitlines()))
    assert [(p["a"], p["b"]) for p in doc["paired"]] == [("dobc", "pid"), ("dobc", "lqr"),
                                                         ("pid", "lqr")]
    for p, row in zip(doc["paired"], rows, strict=True):
        a, b = tabs[p["a"]], tabs[p["b"]]
        wins = losses = ties = 0
        diffs = []
        for i in range(6):
            xa = a["rmse_xyz"][i] if a["status"][i] == b"ok" else float("inf")
            xb = b["rmse_xyz"][i] if b["status"][i] == b"ok" else float("inf")
            if xa < xb:
                wins += 1
            elif xa > xb:
                losses += 1
            else:
                ties += 1
            if np.isfinite(xa) and np.isfinite(xb):
                diffs.append(xa - xb)
        assert (p["wins"], p["losses"], p["ties"], p["n"]) == (wins, losses, ties, 6)
        lo, hi = wilson_interval(wins, wins + losses)
        assert p["win_rate"] == pytest.approx(wins / (wins + losses))
        assert (p["win_low"], p["win_high"]) == pytest.approx((lo, hi), abs=1e-12)
        assert p["sign_test_p"] == pytest.approx(_sign_test_p(wins, wins + losses), rel=1e-9)
        assert p["p50_difference"] == pytest.approx(float(np.median(diffs)), rel=1e-12)
        assert p["both_ok"] == len(diffs)
        assert int(row["wins"]) == wins and float(row["sign_test_p"]) == p["sign_test_p"]
    r = runner.invoke(app, ["show", str(out / "result.h5")])
    assert r.exit_code == 0 and "paired per seed" in r.output and "dobc vs pid" in r.output


def test_rates_print_their_precision():
    from dobc_cli.montecarlo import wilson_interval
    from dobc_cli.results.tables import rate_text

    def text(k, n):
        lo, hi = wilson_interval(k, n)
        return rate_text({"n_seeds": n, "divergence_rate": k / n, "divergence_rate_low": lo,
                          "divergence_rate_high": hi})

    assert text(2, 5000) == "2/5000 = 0.04 % [0.01 %, 0.15 %]"
    assert text(0, 1000) == "0/1000 = 0 % [0 %, 0.38 %]"  # the Wilson upper bound
    assert text(15, 20) == "15/20 = 75 % [53 %, 89 %]"
    for n in (20, 1000, 5000, 100_000):
        for k in (1, 2, 3, n - 1):
            rate, _, rest = text(k, n).partition(" = ")[2].partition(" [")
            lo, hi = rest.rstrip("]").split(", ")
            for shown in (rate, lo, hi):
                assert float(shown.rstrip(" %")) > 0, (k, n, shown)  # never "0 %"
            assert float(rate.rstrip(" %")) < 100 and float(lo.rstrip(" %")) < 100


def test_export_keeps_the_monte_carlo(seeds_run, tmp_path):
    import shutil

    from scipy.io import loadmat

    # A copy of the module's run: the later run below replaces it, the module's stays.
    original = seeds_run[0] / "result.h5"
    out = tmp_path / "wind_strong"
    shutil.copytree(seeds_run[0], out)
    tabs = _tables(out / "result.h5")
    r = runner.invoke(app, ["export", str(out / "result.h5")])
    assert r.exit_code == 0, r.output
    exp = out.parent / "wind_strong-export" / "csv"  # beside the run directory, not in it
    assert (exp / "seeds_dobc.csv").is_file() and not list(out.glob("seeds_*.csv"))
    with h5py.File(out / "result.h5", "r") as f:
        rep = int(f.attrs["representative_seed"])
        for c in ("dobc", "pid", "lqr"):
            rows = list(csv.DictReader((exp / f"seeds_{c}.csv").read_text().splitlines()))
            assert [int(x["seed"]) for x in rows] == list(tabs[c]["seed"])
            assert [x["status"] for x in rows] == [s.decode() for s in tabs[c]["status"]]
            for m in metric_names():
                got = np.array([float(x[f"{m} [{metric_unit(m)}]"]) for x in rows])
                np.testing.assert_array_equal(got, tabs[c][m], err_msg=m)
            assert [x["representative"] for x in rows].count("1") == 1
            assert rows[list(tabs[c]["seed"]).index(rep)]["representative"] == "1"
        stats = {x["statistic"]: x for x in csv.DictReader(
            (exp / "statistics.csv").read_text().splitlines())}
        assert int(stats["representative_seed"]["dobc"]) == rep
        for k, v in f["runs"]["pid"]["statistics"].attrs.items():
            assert float(stats[k]["pid"]) == pytest.approx(float(v), rel=0, abs=0) or \
                (np.isnan(v) and stats[k]["pid"] == "nan"), k
    # A later run into the run directory replaces it whole; the export beside it stays.
    before = (exp / "seeds_dobc.csv").read_bytes()
    r = runner.invoke(app, ["run", str(STRONG), "--seeds", "2", "-o", str(out), "--set",
                            "expect={}", "--set", "controllers=[dobc]", "--no-plots"])
    assert r.exit_code in (0, 3) and (exp / "seeds_dobc.csv").read_bytes() == before
    r = runner.invoke(app, ["export", str(original), "-f", "mat", "-o", str(tmp_path / "m")])
    assert r.exit_code == 0, r.output
    m = loadmat(tmp_path / "m" / "result.mat")
    for c in ("dobc", "pid"):
        s = m[c]["seeds"][0, 0]
        np.testing.assert_array_equal(s["seed"][0, 0].ravel(), tabs[c]["seed"])
        np.testing.assert_array_equal(s["rmse_xyz"][0, 0].ravel(), tabs[c]["rmse_xyz"])
        assert int(m[c]["seed"][0, 0][0, 0]) == rep
    xr = pytest.importorskip("xarray")
    pytest.importorskip("netCDF4")
    r = runner.invoke(app, ["export", str(original), "-f", "netcdf", "-o", str(tmp_path / "n")])
    assert r.exit_code == 0, r.output
    with xr.open_dataset(tmp_path / "n" / "result.nc", group="lqr") as ds:
        assert ds.sizes["seed"] == 6 and ds.attrs["representative_seed"] == rep
        np.testing.assert_array_equal(ds["seed_tail_max_xyz"].values, tabs["lqr"]["tail_max_xyz"])
        assert list(ds["status"].values) == [s.decode() for s in tabs["lqr"]["status"]]


def test_export_is_all_or_nothing_and_refuses_forged_files(two_runs, tmp_path, monkeypatch):
    import shutil

    import dobc_cli.results.layout as layout

    base, *_ = two_runs
    out = tmp_path / "exp"
    r = runner.invoke(app, ["export", str(base / "a" / "result.h5"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real, calls = layout.atomic_write, []

    def fail_second(path, write, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(path, write, **kw)

    monkeypatch.setattr(layout, "atomic_write", fail_second)
    r = runner.invoke(app, ["export", str(base / "a" / "result.h5"), "-o", str(out)])
    assert r.exit_code == 2 and r.output.startswith("error: ") and r.output.count("\n") == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # byte for byte
    calls.clear()
    r = runner.invoke(app, ["export", str(base / "a" / "result.h5"), "-o", str(tmp_path / "new")])
    assert r.exit_code == 2 and not (tmp_path / "new").exists()  # no partial directory
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    monkeypatch.setattr(layout, "atomic_write", real)
    forged = tmp_path / "forged.h5"
    shutil.copyfile(base / "a" / "result.h5", forged)
    with h5py.File(forged, "a") as f:
        del f["runs/pid/t"]
        f["runs/pid"].create_dataset("t", data=np.zeros(3))  # a foreign length
    for fmt in ("csv", "mat"):
        dest = tmp_path / f"forged-{fmt}"
        r = runner.invoke(app, ["export", str(forged), "-f", fmt, "-o", str(dest)])
        assert r.exit_code == 2 and r.output.startswith("error: "), r.output
        assert r.output.count("\n") == 1 and not dest.exists(), r.output


def test_compare_labels_runs_by_what_distinguishes_them(tmp_path):
    from dobc_cli.plots.colours import CTRL_COLOURS
    from dobc_cli.results.compare import load_compared, run_colours

    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\ndesign: {steps: 150}\ncontrollers: [dobc, pid]\n")
    for k, ro in enumerate(("1e-4", "1e-3")):
        r = runner.invoke(app, ["run", str(cfg), "--set", f"design.Ro={ro}", "-o",
                                str(tmp_path / f"r{k}"), "--no-plots"])
        assert r.exit_code == 0, r.output
    files = [tmp_path / "r0" / "result.h5", tmp_path / "r1" / "result.h5"]
    cmp = load_compared(files)
    assert cmp.labels == ("s dobc (design.Ro=1e-4)", "s dobc (design.Ro=1e-3)")
    (tmp_path / "r1" / "config.yaml").unlink()  # no header: the stored scenarios differ
    assert "design.Ro=" in load_compared(files).labels[1]
    assert load_compared(files, labels=["a", "b"]).labels == ("a", "b")  # --label wins
    cols = run_colours(("dobc", "dobc", "pid"))
    assert cols[0] == CTRL_COLOURS["dobc"] and cols[2] == CTRL_COLOURS["pid"]
    assert cols[1] not in CTRL_COLOURS.values()


def test_compare_is_all_or_nothing(two_runs, tmp_path, monkeypatch):
    import dobc_cli.plots.flight as flight

    base, *_ = two_runs
    out = tmp_path / "cmp"
    args = ["compare", str(base / "a" / "result.h5"), str(base / "b" / "result.h5"),
            "-o", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(*a, **kw):
        raise ValueError("shapes (3,) and (151,) differ")

    monkeypatch.setattr(flight, "error_figure", broken)
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and r.output.startswith("error: ") and r.output.count("\n") == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_margin_crossings_match_python_control():
    """The GM/PM marks of margins.png are the crossings python-control finds."""
    import control as ct

    from dobc_cli.plots.advice import crossings

    sys = ct.tf([4.0], [1.0, 3.0, 2.0, 0.0])  # 4 / (s (s+1)(s+2))
    omega = np.logspace(-2, 2, 20000)
    L = ct.frequency_response(sys, omega).complex.ravel()
    gm, pm, wpc, wgc = ct.margin(sys)
    (w_g, pm_got), = crossings(omega, L)[0]
    (w_p, gm_got), = crossings(omega, L)[1]
    assert w_g == pytest.approx(wgc, rel=1e-3) and pm_got == pytest.approx(pm, abs=0.05)
    assert w_p == pytest.approx(wpc, rel=1e-3)
    assert gm_got == pytest.approx(20 * np.log10(gm), abs=0.01)


def test_robustness_map_uses_the_sweep_axis_order_and_marks_rho_one(monkeypatch, tmp_path):
    import dobc_cli.plots.robustness as rob
    from dobc_cli.robustness import RobustnessMap

    x, y = np.linspace(0.5, 1.5, 5), np.linspace(0.8, 1.2, 3)
    rho = 0.9 + 0.15 * (x[:, None] - 0.5) + 0.0 * y[None, :]  # crosses 1 along x
    drawn = []
    monkeypatch.setattr(rob, "save_figure", lambda fig, path, **kw: drawn.append(fig))
    rob.plot_map(tmp_path / "r.png", RobustnessMap(paths=("plant.mass", "plant.inertia_scale"),
                                                   axes=(x, y), rho=rho), "t")
    ax = drawn[0].axes[0]
    assert ax.get_xlabel() == parameter_label("plant.mass")  # the first path on x, as sweeps
    assert ax.get_ylabel() == parameter_label("plant.inertia_scale")
    assert ax.collections[0].get_array().shape == (3, 5)
    assert "1 - rho" in drawn[0].axes[1].get_ylabel()
    assert any(t.get_text() == "rho = 1" for t in ax.texts)


def test_sweep_heatmap_labels_are_legible_or_absent(monkeypatch, tmp_path):
    import dobc_cli.plots.sweep as sw

    drawn = []
    monkeypatch.setattr(sw, "save_figure", lambda fig, path, **kw: drawn.append(fig))
    for n in (4, 30):
        z = np.arange(n * n, dtype=float).reshape(n, n) + 1.0
        sw.heatmap(tmp_path / "h.png", x_label="plant.mass", x_values=list(range(n)),
                   y_label="plant.inertia_scale", y_values=list(range(n)), z=z,
                   diverged=np.zeros((n, n), bool), missing=np.zeros((n, n), bool),
                   metric="rmse_xyz", title="t")
    small, big = (fig.axes[0].texts for fig in drawn)
    assert len(small) == 16 and min(t.get_fontsize() for t in small) >= 8
    assert len(big) == 0  # 900 cells: no label rather than an illegible one


def test_output_representative_worst_or_a_named_seed(tmp_path):
    from dobc_cli.montecarlo import run_seeds
    from dobc_cli.scenario import load_scenario

    base = ["seeds=4", "controllers=[dobc, pid]", "expect={}"]
    median = run_seeds(load_scenario(STRONG, base), workers=1)
    t = median.tables["dobc"]
    bad = np.array([s != "ok" for s in t.status])
    order = sorted(range(4), key=lambda i: (bad[i], -t.diverged_at[i] if bad[i]
                                            else t.metrics["rmse_xyz"][i]))
    assert t.series_seed == int(t.seeds[order[1]])
    worst = run_seeds(load_scenario(STRONG, [*base, "output.representative=worst"]), workers=1)
    assert {tab.series_seed for tab in worst.tables.values()} == {int(t.seeds[order[-1]])}
    named = run_seeds(load_scenario(STRONG, [*base, "output.representative=seed 6"]),
                      workers=1)
    assert named.tables["pid"].series_seed == 6 and named.runs["pid"].status == "ok"
    at = list(t.seeds).index(6)
    assert named.metrics["dobc"]["rmse_xyz"] == t.metrics["rmse_xyz"][at] or bad[at]
    out = tmp_path / "never"
    r = runner.invoke(app, ["run", str(STRONG), "--seeds", "3", "-o", str(out), "--set",
                            "output.representative=seed 99"])
    assert r.exit_code == 2  # one error line (after the advisor's notes), nothing flown
    assert r.output.strip().splitlines()[-1].startswith("error: output.representative: seed 99")
    assert not out.exists()
    r = runner.invoke(app, ["validate", str(STRONG), "--set", "output.representative=mean"])
    assert r.exit_code == 2 and "output.representative" in r.output
