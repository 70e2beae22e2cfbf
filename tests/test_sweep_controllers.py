"""Sweeps fly every listed controller (issue 23 item 5): per-controller results in the journal,
sweep.h5, summary.csv, the figures and ``dobc show``; older single-controller files still read;
``dobc run`` on a sweep file says it flies the base scenario."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.design import design_for
from dobc_cli.metrics import metrics_of
from dobc_cli.scenario import load_scenario, metric_names
from dobc_cli.sweep import expand, point_scenario

runner = CliRunner()

BASE = {
    "name": "two",
    "design": {"steps": 150},
    "trajectory": {"type": "conic"},
    "disturbance": {"seed": 3},
    "controllers": ["dobc", "pid"],
}
SWEEP = {"parameters": [{"path": "plant.mass_scale", "values": [0.9, 1.1]},
                        {"path": "trajectory.growth_rate", "values": [0.05, 0.1]}],
         "seeds": 2}


def _file(tmp_path: Path, **extra) -> Path:
    p = tmp_path / "two.yaml"
    p.write_text(yaml.safe_dump({**BASE, **extra, "sweep": SWEEP}, sort_keys=False))
    return p


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("two")
    cfg = _file(tmp)
    out = tmp / "out"
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--workers", "1",
                            "--save-series"])
    assert r.exit_code == 0, r.output
    return cfg, out, r.output


def test_both_controllers_are_stored_and_match_their_own_flights(swept):
    from dobc_cli.core.simulation import simulate

    cfg, out, _ = swept
    plan, _ = expand(load_scenario(cfg))
    assert plan.controllers == ("dobc", "pid") and plan.n_points == 8
    with h5py.File(out / "sweep.h5", "r") as f:
        assert json.loads(f.attrs["controllers"]) == ["dobc", "pid"]
        assert "status" not in f["points"] and f["points/point"][()].tolist() == list(range(8))
        for c in ("dobc", "pid"):
            g = f["controllers"][c]
            for p in (0, 5):  # the stored metrics are those of the controller's own flight
                sc = point_scenario(plan, p)
                m = metrics_of(simulate(sc, design_for(sc), c), sc.metrics, sc.duration)
                for name in ("rmse_xyz", "tail_max_xyz"):
                    assert g["points"][name][p] == pytest.approx(m[name], rel=1e-12), (c, p)
            assert g["stats/n_ok"][()].sum() + g["stats/n_diverged"][()].sum() == 8
            assert g["series/x"].shape[0] == 8 and g["series"].attrs["n_saved"] == 8
        # the two controllers are different flights
        assert not np.array_equal(f["controllers/dobc/points/rmse_xyz"][()],
                                  f["controllers/pid/points/rmse_xyz"][()])
        # the per-controller statistics are those of its own points (mean over the ok seeds)
        g = f["controllers/pid"]
        ok = g["points/status"][()] == 0
        vals = np.where(ok, g["points/rmse_xyz"][()], np.nan).reshape(4, 2)
        np.testing.assert_allclose(g["stats/mean/rmse_xyz"][()], np.nanmean(vals, axis=1))


def test_journal_csv_figures_report_and_show_name_each_controller(swept):
    _, out, output = swept
    lines = (out / "journal.jsonl").read_text().splitlines()
    rec = json.loads(lines[1])
    assert len(rec["c"]) == 2 and len(rec["m"]) == 2 and len(rec["m"][0]) == len(metric_names())
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 16 and {r["controller"] for r in rows} == {"dobc", "pid"}
    for m in ("rmse_xyz", "tail_max_xyz"):
        assert (out / f"heatmap_{m}.png").stat().st_size > 0
        assert (out / f"heatmap_{m}_pid.png").stat().st_size > 0
    assert "dobc: rmse_xyz over seeds" in output and "pid: rmse_xyz over seeds" in output
    r = runner.invoke(app, ["show", str(out / "sweep.h5")])
    assert r.exit_code == 0, r.output
    assert "each flown by dobc, pid" in r.output
    assert r.output.count(" pid ") >= 4 and r.output.count(" dobc ") >= 4


def test_resume_is_a_no_op_and_an_old_journal_is_refused(swept, tmp_path):
    cfg, out, _ = swept
    before = (out / "journal.jsonl").read_bytes()
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert (out / "journal.jsonl").read_bytes() == before
    # A journal of the same file written before sweeps flew every controller (DOBC only,
    # the single-controller record) belongs to another configuration: refused, one line.
    from dobc_cli.sweep import config_hash

    sc = load_scenario(cfg)
    old = tmp_path / "old"
    old.mkdir()
    head = json.loads(before.splitlines()[0])
    assert head["config_hash"] == config_hash(sc)
    head["config_hash"] = "0" * 64  # what the older version hashed (no controllers_flown)
    (old / "journal.jsonl").write_text(json.dumps(head) + "\n")
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(old)])
    assert r.exit_code == 2 and "different configuration" in r.output
    assert len(r.output.strip().splitlines()) == 1


def test_a_single_controller_sweep_keeps_its_layout(tmp_path):
    cfg = tmp_path / "one.yaml"
    cfg.write_text(yaml.safe_dump({**BASE, "controllers": ["dobc"], "sweep": {
        "parameters": [{"path": "plant.mass_scale", "values": [0.9, 1.1]}]}}))
    out = tmp_path / "o"
    assert runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--workers", "1"]
                         ).exit_code == 0
    with h5py.File(out / "sweep.h5", "r") as f:
        assert "controllers" not in f and "status" in f["points"] and "stats" in f
        assert json.loads(f.attrs["controllers"]) == ["dobc"]
    rec = json.loads((out / "journal.jsonl").read_text().splitlines()[1])
    assert set(rec) == {"i", "s", "t", "r", "m"} and isinstance(rec["s"], int)
    with open(out / "summary.csv", newline="") as fh:
        assert "controller" not in next(csv.reader(fh))


def test_an_older_sweep_file_without_the_controllers_attribute_still_shows(tmp_path):
    cfg = tmp_path / "one.yaml"
    cfg.write_text(yaml.safe_dump({**BASE, "controllers": ["pid", "dobc"], "sweep": {
        "parameters": [{"path": "plant.mass_scale", "values": [1.0]}]}}))
    out = tmp_path / "o"
    assert runner.invoke(app, ["sweep", str(cfg), "--out", str(out), "--workers", "1",
                               "--no-plots"]).exit_code == 0
    # Rewrite it as the older layout: the first controller's columns at /points and /stats.
    with h5py.File(out / "sweep.h5", "r+") as f:
        for name in ("status", "diverged_at", "reason", *metric_names()):
            f.move(f"controllers/pid/points/{name}", f"points/{name}")
        f.move("controllers/pid/stats", "stats")
        del f["controllers"]
        del f.attrs["controllers"]
    from dobc_cli.results.sweep_file import controller_groups

    with h5py.File(out / "sweep.h5", "r") as f:
        assert [c for c, *_ in controller_groups(f)] == ["pid"]
    r = runner.invoke(app, ["show", str(out / "sweep.h5")])
    assert r.exit_code == 0, r.output
    assert "flown by" not in r.output


def test_run_on_a_sweep_file_says_it_flies_the_base_scenario(tmp_path):
    cfg = _file(tmp_path)
    r = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "run"), "--no-plots"])
    assert r.exit_code in (0, 3), r.output
    said = [ln for ln in r.stderr.splitlines() if "flies the base scenario" in ln]
    assert len(said) == 1 and f"dobc sweep {cfg}" in said[0]
