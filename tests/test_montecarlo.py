"""Multi-seed runs: realisations equal single runs bit for bit, statistics over the survivors,
divergence rates with Wilson intervals, statistical bounds in ``dobc check``, and the wind
conventions (turbulence axes along the mean wind, ``airspeed: auto``, ``severity``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import make
from typer.testing import CliRunner

from dobc_cli.check import check_files, exit_code
from dobc_cli.cli import app
from dobc_cli.montecarlo import best_controller, nanpercentile, wilson_interval
from dobc_cli.results.layout import read_run
from dobc_cli.scenario import SEVERITY_W20, load_scenario, metric_names

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

# wind_strong's DOBC diverges in most realisations, its PID in none: both kinds in 6 seeds.
STRONG = ROOT / "configs" / "wind_strong.yaml"
SETS = ["--set", "controllers=[dobc, pid]", "--set", "expect={}", "--no-plots"]


def test_wilson_interval_closed_forms():
    z = 1.959963984540054
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(z * z / (20 + z * z))  # k = 0: n p_hi = z^2 p_hi'
    lo, hi = wilson_interval(15, 20)
    assert (lo, hi) == pytest.approx((0.5313, 0.8881), abs=1e-4)  # textbook values
    lo2, hi2 = wilson_interval(5, 20)
    assert (lo2, hi2) == pytest.approx((1 - hi, 1 - lo))  # symmetric in k <-> n - k
    assert wilson_interval(20, 20)[1] == 1.0


def test_nanpercentile_matches_numpy_and_keeps_inf():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(17, 3))
    for q in (0.0, 50.0, 95.0, 100.0):
        assert np.allclose(nanpercentile(a, q), np.percentile(a, q, axis=0), rtol=0, atol=1e-15)
    b = np.array([[np.inf, np.nan], [np.inf, np.nan], [1.0, np.nan]])
    assert nanpercentile(b, 95.0)[0] == np.inf and math.isnan(nanpercentile(b, 50.0)[1])


def test_best_controller_only_among_the_lowest_divergence_rate():
    stats = {"dobc": {"divergence_rate": 0.5, "p50_rmse_xyz": 0.001},
             "pid": {"divergence_rate": 0.0, "p50_rmse_xyz": 0.07},
             "lqr": {"divergence_rate": 0.0, "p50_rmse_xyz": 2.0}}
    assert best_controller(stats) == "pid"


def _seeds_group(f, c):
    g = f["runs"][c]["seeds"]
    return {k: g[k][()] for k in g}


def test_multi_seed_run_storage_and_bit_identity(tmp_path):
    out = tmp_path / "mc"
    r = runner.invoke(app, ["run", str(STRONG), "--seeds", "6", "-o", str(out), *SETS])
    assert r.exit_code == 3, r.output  # some realisation diverged
    assert "diverged [95% CI]" in r.output and "best by p50 rmse_xyz" in r.output
    doc = json.loads((out / "metrics.json").read_text())
    with h5py.File(out / "result.h5") as f:
        assert f.attrs["n_seeds"] == 6
        for c in ("dobc", "pid"):
            s = _seeds_group(f, c)
            st = dict(f["runs"][c]["statistics"].attrs)
            assert list(s["seed"]) == [4, 5, 6, 7, 8, 9]
            status = [x.decode() for x in s["status"]]
            div = np.array([x == "diverged" for x in status])
            assert st["divergence_rate"] == div.sum() / 6 and st["n_seeds"] == 6
            lo, hi = wilson_interval(int(div.sum()), 6)
            assert (st["divergence_rate_low"], st["divergence_rate_high"]) == (lo, hi)
            for m in metric_names():
                assert np.isnan(s[m][div]).all()
                # rmse_vhat_* does not apply to the PID (no disturbance estimate): NaN.
                assert np.isnan(s[m][~div]).all() if (c == "pid" and "vhat" in m) else \
                    not np.isnan(s[m][~div]).any(), m
            assert np.isnan(s["diverged_at"][~div]).all() and (s["diverged_at"][div] > 0).all()
            if (~div).any():
                ok = s["rmse_xyz"][~div]
                assert st["mean_rmse_xyz"] == pytest.approx(ok.mean(), rel=1e-12)
                assert st["max_rmse_xyz"] == ok.max()
                assert st["p95_rmse_xyz"] == pytest.approx(np.percentile(ok, 95), rel=1e-12)
            assert doc["statistics"][c]["n_seeds"] == 6
            # One representative realisation for every controller (output.representative:
            # median): the lower median of the FIRST controller's rmse_xyz over all seeds,
            # a diverged one ranked worst (the earlier, the worse).
            assert int(f["runs"][c].attrs["seed"]) == int(f.attrs["representative_seed"])
            assert f"seed {int(f.attrs['representative_seed'])}" in f["runs"][c].attrs["series"]
        first = _seeds_group(f, "dobc")
        bad = np.array([x == b"diverged" for x in first["status"]])
        key = sorted(range(6), key=lambda i: (bad[i], -first["diverged_at"][i] if bad[i]
                                              else first["rmse_xyz"][i], i))
        assert int(f.attrs["representative_seed"]) == first["seed"][key[(6 - 1) // 2]]
        dobc = _seeds_group(f, "dobc")
        assert 0 < np.sum(dobc["status"] == b"diverged") < 6  # both kinds present
        kept = int(f["runs"]["dobc"].attrs["seed"])
    assert doc["table"]["rows"]["divergence_rate"][1] == 0.0  # the table is the statistics
    # Realisation k equals the single run with disturbance.seed = s_k, bit for bit.
    for k in (1, 4):
        single = tmp_path / f"s{k}"
        r = runner.invoke(app, ["run", str(STRONG), "-o", str(single), *SETS, "--set",
                                f"disturbance.seed={4 + k}", "--set", "seeds=null"])
        assert r.exit_code in (0, 3), r.output
        sdoc = json.loads((single / "metrics.json").read_text())
        for c in ("dobc", "pid"):
            ref = sdoc["controllers"][c]
            assert ref["status"] == (dobc["status"][k].decode() if c == "dobc" else "ok")
            if ref["status"] == "ok":
                for m, v in ref["metrics"].items():
                    with h5py.File(out / "result.h5") as f:
                        got = f["runs"][c]["seeds"][m][k]
                    assert (got == v) or (v is None and not np.isfinite(got)), m
    single = tmp_path / "kept"
    runner.invoke(app, ["run", str(STRONG), "-o", str(single), *SETS, "--set",
                        f"disturbance.seed={kept}", "--set", "seeds=null"])
    a, b = read_run(out / "result.h5", "dobc"), read_run(single / "result.h5", "dobc")
    for key in ("t", "x", "y", "u", "v_hat", "wind"):
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    r = runner.invoke(app, ["show", str(out / "result.h5")])
    assert r.exit_code == 0 and "diverged [95% CI]" in r.output
    from dobc_cli.results.stored import open_result

    stored = open_result(out / "result.h5")
    assert list(stored.runs) == ["dobc", "pid"]
    assert stored.statistics["pid"]["divergence_rate"] == 0.0
    assert list(stored.runs["dobc"].seeds["seed"]) == [4, 5, 6, 7, 8, 9]


def test_single_diverged_flight_is_not_scored(tmp_path):
    out = tmp_path / "one"
    r = runner.invoke(app, ["run", str(STRONG), "-o", str(out), *SETS, "--set", "seeds=null"])
    assert r.exit_code == 3
    assert "diverged at t = 7.160 s (tilt" in r.output
    assert "among the controllers that did not diverge: pid" in r.output
    doc = json.loads((out / "metrics.json").read_text())
    assert all(row[0] is None for row in doc["table"]["rows"].values())  # dobc column
    assert all(row[1] is not None for k, row in doc["table"]["rows"].items()
               if not k.startswith(("convergence_time", "rmse_vhat_")))
    # The PID has no disturbance estimate: rmse_vhat_* is null (not applicable), "n/a".
    assert all(row[1] is None for k, row in doc["table"]["rows"].items()
               if k.startswith("rmse_vhat_"))
    assert "n/a" in r.output


def _strong(tmp_path, bounds: str) -> Path:
    import hashlib

    text = STRONG.read_text()
    text = text[:text.index("# Bounds")].replace("seeds: 20", "seeds: 6").replace(
        "controllers: [dobc, pid, lqr]", "controllers: [dobc, pid]") + "expect:\n" + bounds
    p = tmp_path / f"strong_{hashlib.sha1(bounds.encode()).hexdigest()[:8]}.yaml"
    p.write_text(text)
    return p


def test_check_divergence_rate_bound(tmp_path):
    sc = load_scenario(_strong(tmp_path, "  pid:\n    rmse_xyz: {max: 1}\n"))
    from dobc_cli.montecarlo import run_seeds

    rate = run_seeds(sc).statistics()["dobc"]["divergence_rate"]
    assert 0 < rate < 1
    fail = _strong(tmp_path, "  dobc:\n    divergence_rate: {max: 0}\n")
    rep = check_files([fail])
    assert exit_code(rep) == 1
    assert [r.value for r in rep[0].rows if r.metric == "divergence_rate"][0].startswith(
        f"{round(rate * 6)}/6")
    ok = _strong(tmp_path, f"  dobc:\n    divergence_rate: {{max: {rate + 0.01}}}\n"
                           "    p95_tail_max_xyz: {max: 1}\n  pid:\n    max_max_xyz: {max: 1}\n"
                           "    tail_max_xyz: {max: 1}\n")
    rep = check_files([ok])
    assert exit_code(rep) == 0, rep[0].rows
    labels = {r.metric for r in rep[0].rows}
    assert "tail_max_xyz (all 6 ok)" in labels and "max_max_xyz" in labels
    # Without a rate bound a multi-seed divergence fails the status row (default: ok).
    rep = check_files([_strong(tmp_path, "  pid:\n    rmse_xyz: {max: 1}\n")])
    assert exit_code(rep) == 1
    r = runner.invoke(app, ["check", str(fail)])
    assert r.exit_code == 1 and "divergence_rate" in r.output


def test_plain_bound_holds_for_every_surviving_seed(tmp_path):
    from dobc_cli.montecarlo import run_seeds

    p = _strong(tmp_path, "  pid:\n    tail_max_xyz: {max: 1}\n")
    worst = float(np.nanmax(run_seeds(load_scenario(p)).tables["pid"].metrics["tail_max_xyz"]))
    rep = check_files([_strong(tmp_path, f"  pid:\n    tail_max_xyz: {{max: {worst * 0.999}}}\n"
                                         f"    mean_tail_max_xyz: {{max: {worst}}}\n")])
    rows = {r.metric.split(" ")[0]: r for r in rep[0].rows if r.controller == "pid"}
    assert not rows["tail_max_xyz"].passed and rows["tail_max_xyz"].value == worst
    assert rows["mean_tail_max_xyz"].passed


@pytest.mark.parametrize("name", ["p96_rmse_xyz", "p95_rmse_xyy", "divergence"])
def test_unknown_statistic_is_one_line(tmp_path, name):
    p = tmp_path / "s.yaml"
    p.write_text(f"trajectory: {{type: hover}}\nexpect:\n  dobc:\n    {name}: {{max: 1}}\n")
    r = runner.invoke(app, ["validate", str(p)])
    assert r.exit_code == 2 and f"expect.dobc.{name}" in r.output and ":4:" in r.output


def test_seeds_key_validation(tmp_path):
    for bad, msg in (("[1, 1]", "distinct"), ("0", "1..100000"), ("[-1]", "non-negative")):
        p = tmp_path / "s.yaml"
        p.write_text(f"seeds: {bad}\n")
        r = runner.invoke(app, ["validate", str(p)])
        assert r.exit_code == 2 and msg in r.output, r.output
    p = tmp_path / "s.yaml"
    p.write_text("seeds: 3\nsweep: {parameters: [{path: plant.mass, values: [0.5]}]}\n")
    r = runner.invoke(app, ["validate", str(p)])
    assert r.exit_code == 2 and "sweep.seeds" in r.output
    assert make({"seeds": [7, 3]}).seed_list() == (7, 3)
    assert make({"seeds": 3, "disturbance": {"seed": 10}}).seed_list() == (10, 11, 12)


# ---- wind -----------------------------------------------------------------------------------

def _wind(mean, **kw):
    from dobc_cli.core.simulation import wind_samples

    w = {"enabled": True, "scale_lengths": [10.0, 10.0, 10.0], "intensities": [1.0, 1.0, 1.0],
         "airspeed": 5.0, "mean": mean, "seed": 3, **kw}
    sc = make({"wind": w, "trajectory": {"type": "hover"}})
    return sc, wind_samples(sc, 400_000, 0.02) - np.asarray(mean)


def _autocorr(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x) * x.size / (x.size - lag))


def test_turbulence_axes_follow_a_45_degree_mean_wind():
    _, g = _wind([2.0, 2.0, 0.0])
    along = g[:, :2] @ np.array([1.0, 1.0]) / math.sqrt(2)
    across = g[:, :2] @ np.array([-1.0, 1.0]) / math.sqrt(2)
    lag = round(10.0 / 5.0 / 0.02)  # L_u / V = 2 s
    # Dryden: R_u(T) / sigma^2 = e^-1; R_v(T) / sigma^2 = (1 - 1/2) e^-1 (MIL-F-8785C, T = L/V).
    assert _autocorr(along, lag) == pytest.approx(math.exp(-1), abs=0.03)
    assert _autocorr(across, lag) == pytest.approx(0.5 * math.exp(-1), abs=0.03)
    # World x alone mixes the two spectra: (e^-1 + e^-1 / 2) / 2.
    assert _autocorr(g[:, 0], lag) == pytest.approx(0.75 * math.exp(-1), abs=0.03)


def test_zero_and_x_mean_wind_keep_the_world_axes():
    from dobc_cli.dryden import DrydenParams, generate

    ref = generate(DrydenParams(form="mil-f-8785c", airspeed=5.0, scale_lengths=(10.0,) * 3,
                                intensities=(1.0,) * 3), 0.02, 400_000,
                   np.random.default_rng(3))
    for mean in ([0.0, 0.0, 0.0], [3.0, 0.0, 1.0]):
        sc, _ = _wind(mean)
        from dobc_cli.core.simulation import wind_samples

        assert np.array_equal(wind_samples(sc, 400_000, 0.02), np.asarray(mean) + ref)
    _, g = _wind([-3.0, 0.0, 0.0])  # u points along -x
    assert np.allclose(g[:, :2], -ref[:, :2], atol=1e-12)


def test_airspeed_auto():
    from dobc_cli.core.inputs import auto_airspeed

    hover = make({"trajectory": {"type": "hover"},
                  "wind": {"enabled": True, "airspeed": "auto", "intensities": [0, 0, 0]}})
    assert auto_airspeed(hover) == 1.0  # the floor: hover has no Dryden airspeed
    line = make({"trajectory": {"type": "line", "velocity": [1.0, 0.0, 0.0], "ramp_time": 0.0},
                 "wind": {"enabled": True, "airspeed": "auto", "mean": [-2.0, 0.0, 0.0],
                          "intensities": [0, 0, 0]}})
    assert auto_airspeed(line) == pytest.approx(3.0, rel=1e-12)


def test_severity_is_w20_in_knots(tmp_path):
    assert SEVERITY_W20["light"] == pytest.approx(15 * 0.514444, rel=1e-5)
    base = {"enabled": True, "altitude": 10.0}
    a = make({"wind": {**base, "severity": "moderate"}}).wind.resolved()
    b = make({"wind": {**base, "w20": 30 * 1852 / 3600}}).wind.resolved()
    assert a == b
    p = tmp_path / "s.yaml"
    p.write_text("wind: {enabled: true, altitude: 10, w20: 3, severity: light}\n")
    r = runner.invoke(app, ["validate", str(p)])
    assert r.exit_code == 2 and "w20 or severity" in r.output


def test_process_pool_gives_the_in_process_tables(monkeypatch):
    import dobc_cli.montecarlo as mcm

    sc = load_scenario(STRONG, ["seeds=5", "controllers=[dobc, pid]", "expect={}"])
    here = mcm.run_seeds(sc, workers=1)
    monkeypatch.setattr(mcm, "POOL_MIN_SAMPLES", 0)
    done = []
    pooled = mcm.run_seeds(sc, workers=2, progress=lambda k, n: done.append((k, n)))
    assert done[-1] == (5, 5)
    for c in ("dobc", "pid"):
        a, b = here.tables[c], pooled.tables[c]
        assert a.status == b.status and a.series_seed == b.series_seed
        for m in metric_names():
            assert np.array_equal(a.metrics[m], b.metrics[m], equal_nan=True), m
        assert np.array_equal(a.exyz_band, b.exyz_band, equal_nan=True)


def test_exyz_band_is_the_percentile_over_single_runs(tmp_path, monkeypatch):
    """/runs/<c>/seeds/exyz_band: per sample, p5/p50/p95 of |e_xyz| over the realisations that
    did not diverge, equal to a direct percentile over the single runs; the kept (median-rmse)
    flight is one of them, so it lies in their envelope; the band is capped at
    BAND_MAX_REALISATIONS (the first in seed order)."""
    import dobc_cli.montecarlo as mcm
    from dobc_cli.core.simulation import simulate
    from dobc_cli.design import design_for
    from dobc_cli.results.layout import write_result

    sc = load_scenario(STRONG, ["seeds=6", "controllers=[dobc, pid]", "expect={}"])
    mc = mcm.run_seeds(sc, workers=1)
    design = design_for(sc)
    n = sc.design.n_steps + 1
    for c in ("dobc", "pid"):
        tab = mc.tables[c]
        flights = [simulate(mcm.realisation(sc, int(s)), design, c) for s in tab.seeds]
        by_seed = {int(s): mcm.error_norm(r) for s, r in zip(tab.seeds, flights, strict=True)
                   if r.status == "ok"}
        ok = list(by_seed.values())
        assert tab.band_realisations == len(ok) == sum(st == "ok" for st in tab.status)
        assert tab.exyz_band.shape == (n, 3)
        if not ok:
            assert np.isnan(tab.exyz_band).all()
            continue
        direct = np.percentile(np.vstack(ok), [5, 50, 95], axis=0).T
        np.testing.assert_allclose(tab.exyz_band, direct, rtol=1e-12, atol=1e-15)
        assert (tab.exyz_band[:, 0] <= tab.exyz_band[:, 1]).all()
        assert (tab.exyz_band[:, 1] <= tab.exyz_band[:, 2]).all()
        kept = mcm.error_norm(mc.runs[c])
        at = int(np.flatnonzero(tab.seeds == tab.series_seed)[0])
        assert np.array_equal(kept, mcm.error_norm(flights[at]), equal_nan=True)
        if tab.series_seed in by_seed:  # the representative flight survived: in the envelope
            assert (np.min(ok, axis=0) <= kept).all() and (kept <= np.max(ok, axis=0)).all()
    assert 0 < mc.tables["dobc"].band_realisations < mc.tables["pid"].band_realisations == 6
    write_result(tmp_path / "r.h5", config_yaml=sc.to_yaml(), seed=0, name=sc.name,
                 design=mc.design, runs=mc.runs, metrics=mc.metrics, seed_tables=mc.tables)
    with h5py.File(tmp_path / "r.h5") as f:
        d = f["runs"]["pid"]["seeds"]["exyz_band"]
        assert d.attrs["units"] == "m" and d.attrs["realisations"] == 6
        assert np.array_equal(d[()], mc.tables["pid"].exyz_band)
    monkeypatch.setattr(mcm, "BAND_MAX_REALISATIONS", 3)
    capped = mcm.run_seeds(sc, workers=1).tables["pid"]
    first = [mcm.error_norm(simulate(mcm.realisation(sc, int(s)), design, "pid"))
             for s in capped.seeds[:3]]
    assert capped.band_realisations == 3
    np.testing.assert_allclose(capped.exyz_band[:, 2], np.percentile(first, 95, axis=0),
                               rtol=1e-12, atol=1e-15)


def test_the_compile_notice_names_what_the_seeds_fly():
    # kernel_kinds follows run_seeds' own plan: few seeds fly one at a time (one flight's
    # kernel), more in calls of several (the batch metrics; the lanes from LANE_MIN on), and a
    # pool's first batch flies the lanes.
    from dobc_cli.montecarlo import kernel_kinds

    def kinds(seeds: int, workers: int) -> tuple[str, ...]:
        return kernel_kinds(make(
            {"plant": {"model": "nonlinear"}, "design": {"steps": 900},
             "controllers": ["dobc", "pid", "lqr"], "seeds": seeds}), workers)

    assert kinds(3, 2) == kinds(50, 2) == ("flight",)
    assert kinds(100, 1) == ("flight", "metrics")
    assert kinds(151, 1) == kinds(1000, 2) == ("flight", "metrics", "batch")
