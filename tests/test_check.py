"""``dobc check``: the regression gate passes on the shipped scenarios and fails when broken."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import dobc_cli.design as design_mod
from dobc_cli.check import check_files, exit_code, scenario_files
from dobc_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
PAPER = ROOT / "experiments" / "paper"
runner = CliRunner()


def test_shipped_scenarios_pass_and_every_one_has_bounds():
    files = scenario_files([CONFIGS])
    assert len(files) >= 6
    reports = check_files(files)
    for rep in reports:
        assert not rep.error, rep.error
        assert sum(r.kind != "status" for r in rep.rows) >= 3, rep.path
        assert all(r.passed for r in rep.rows), [r for r in rep.rows if not r.passed]
    assert exit_code(reports) == 0


def _with_upper_bounds(reports) -> set[str]:
    return {r.scenario for rep in reports for r in rep.rows
            if r.kind == "max" and r.controller == "dobc"}


def _broken(monkeypatch, mutate):
    real = design_mod.design_for

    def fake(scenario):
        d = real(scenario)
        kob = np.array(d.Kob)
        mutate(kob)
        return dataclasses.replace(d, Kob=kob)

    monkeypatch.setattr(design_mod, "design_for", fake)


def _no_vhat(kob):
    # Zero the disturbance rows of K_ob: h_hat never moves, so v_hat = 0 (a plain observer).
    kob[12:] = 0.0


def _detune(kob):
    # Halve the disturbance-estimation rows of K_ob: a slower, still stable estimate.
    # (Scaling the whole K_ob by 0.7 or 1.5 keeps the loop within its bounds: the design has
    # that much robustness, which is fine.)
    kob[12:] *= 0.5


@pytest.mark.parametrize("mutate", [_no_vhat, _detune], ids=["no-vhat", "halved-gain"])
def test_gate_fails_with_a_broken_observer(monkeypatch, mutate):
    _broken(monkeypatch, mutate)
    reports = check_files(scenario_files([CONFIGS, PAPER]))
    assert exit_code(reports) == 1
    failed = {r.scenario for rep in reports for r in rep.rows
              if not r.passed and r.controller == "dobc"}
    # Every shipped scenario with upper bounds notices (a "must fail" scenario with lower
    # bounds only, like conic_mismatch, keeps failing to track).
    assert _with_upper_bounds(reports) <= failed


def test_cli_exit_codes_and_junit(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text("trajectory: {type: hover}\nexpect:\n  dobc:\n    max_xyz: {max: 0.1}\n")
    must_fail = tmp_path / "fail.yaml"
    must_fail.write_text("trajectory: {type: hover}\nexpect:\n  dobc:\n"
                         "    max_xyz: {min: 1.0}\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: {mass_scale: -1}\n")
    junit = tmp_path / "j.xml"
    r = runner.invoke(app, ["check", str(good), "--junit", str(junit)])
    assert r.exit_code == 0, r.output
    assert "<testcase" in junit.read_text()
    r = runner.invoke(app, ["check", str(good), str(must_fail)])
    assert r.exit_code == 1
    assert "FAIL" in r.output
    r = runner.invoke(app, ["check", str(good), str(bad), str(must_fail)])
    assert r.exit_code == 2
    assert "mass_scale" in r.output
    r = runner.invoke(app, ["check", str(tmp_path / "nope")])
    assert r.exit_code == 2


def test_expected_divergence(tmp_path):
    spec = ("plant: {model: nonlinear}\ntrajectory: {type: spiral, radius: 0.5}\n"
            "expect:\n  status: {dobc: diverged}\n")
    p = tmp_path / "div.yaml"
    p.write_text(spec)
    assert exit_code(check_files([p])) == 0
    q = tmp_path / "div2.yaml"
    q.write_text(spec.replace("  status: {dobc: diverged}\n", "  dobc:\n    rmse_xyz: {max: 10}\n"))
    reports = check_files([q])
    assert exit_code(reports) == 1  # diverged, not expected: status and bound both fail
    assert all(not r.passed for r in reports[0].rows)


@pytest.mark.parametrize("jobs", ["2"])
def test_parallel_matches_serial(tmp_path, jobs):
    files = [str(CONFIGS / "line.yaml"), str(CONFIGS / "spiral.yaml")]
    r = runner.invoke(app, ["check", *files, "-j", jobs])
    assert r.exit_code == 0, r.output
    assert "10 of 10 bounds held" in r.output


def test_require_bounds(tmp_path):
    p = tmp_path / "nobounds.yaml"
    p.write_text("trajectory: {type: hover}\n")
    assert runner.invoke(app, ["check", str(p)]).exit_code == 0
    r = runner.invoke(app, ["check", str(p), "--require-bounds"])
    assert r.exit_code == 1 and "without metric bounds" in r.output
