"""The command line through typer's CliRunner: exit codes, messages, files written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dobc_cli import __version__
from dobc_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_version():
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output


def test_run_writes_everything(tmp_path):
    cfg = write(tmp_path, "name: t\ntrajectory: {type: hover}\n")
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "rmse_xyz" in r.output
    for f in ("result.h5", "metrics.json", "config.yaml", "tracking.png"):
        assert (out / f).is_file(), f


def test_run_no_plots_and_set(tmp_path):
    cfg = write(tmp_path, "name: t\n")
    out = tmp_path / "o"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots",
                            "--set", "plant.mass_scale=0.7", "--set", "trajectory.type=hover"])
    assert r.exit_code == 0, r.output
    assert not list(out.glob("*.png"))
    assert "mass_scale: 0.7" in (out / "config.yaml").read_text()


def test_default_output_dir_is_results_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = write(tmp_path, "trajectory: {type: hover}\n", name="hov.yaml")
    r = runner.invoke(app, ["run", str(cfg), "--no-plots"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "results" / "hov" / "result.h5").is_file()


@pytest.mark.parametrize(("text", "needle"), [
    ("plant:\n  mas_scale: 0.7\n", "did you mean 'mass_scale'"),  # invalid scenario
    ("controller: {disturbance_model: [1, 1]}\n", "not observable"),  # failed design
])
def test_invalid_input_exit_2_nothing_written(tmp_path, text, needle):
    cfg = write(tmp_path, text)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out)])
    assert r.exit_code == 2
    assert needle in r.output
    assert "Traceback" not in r.output
    assert not out.exists()


def test_output_path_clash_exit_2(tmp_path):
    cfg = write(tmp_path, "name: t\n")
    clash = tmp_path / "afile"
    clash.write_text("x")
    r = runner.invoke(app, ["run", str(cfg), "--out", str(clash)])
    assert r.exit_code == 2
    assert "not a directory" in r.output
    assert clash.read_text() == "x"


def test_diverged_exit_3_results_written(tmp_path):
    cfg = write(tmp_path, "plant: {model: nonlinear}\n"
                          "trajectory: {type: spiral, radius: 0.5, angular_rate: 2.5}\n")
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots"])
    assert r.exit_code == 3
    assert "diverged at t =" in r.output
    from dobc_cli.results.layout import read_summary

    s = read_summary(out / "result.h5")
    assert s["runs"]["dobc"]["status"] == "diverged"
    assert "tilt" in s["runs"]["dobc"]["diverged_reason"]


def test_validate_design_show(tmp_path):
    cfg = write(tmp_path, "name: t\n")
    r = runner.invoke(app, ["validate", str(cfg)])
    assert r.exit_code == 0 and "valid" in r.output
    r = runner.invoke(app, ["design", str(cfg)])
    assert r.exit_code == 0, r.output
    assert "275.4516" in r.output  # the paper's largest K_ob entry
    assert "PBH rank 12 of 12" in r.output and "PBH rank 20 of 20" in r.output
    out = tmp_path / "o"
    assert runner.invoke(app, ["run", str(cfg), "-o", str(out), "--no-plots"]).exit_code == 0
    r = runner.invoke(app, ["show", str(out / "result.h5")])
    assert r.exit_code == 0 and "rmse_xyz" in r.output
    r = runner.invoke(app, ["show", str(tmp_path / "missing.h5")])
    assert r.exit_code == 2


@pytest.mark.parametrize("cfg", sorted((ROOT / "configs").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_validate(cfg):
    r = runner.invoke(app, ["validate", str(cfg)])
    assert r.exit_code == 0, r.output


def test_help_imports_no_heavy_modules():
    code = ("import sys, dobc_cli.cli; heavy = [m for m in ('scipy', 'control', 'matplotlib', "
            "'numba', 'h5py', 'dask') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_unwritable_output_fails_before_simulating(tmp_path):
    cfg = write(tmp_path, "name: t\n")
    r = runner.invoke(app, ["run", str(cfg), "--out", "/proc/dobc-not-here"])
    assert r.exit_code == 2, r.output
    assert "not writable" in r.output or "cannot" in r.output
    r = runner.invoke(app, ["check", str(cfg), "--junit", "/proc/nope/j.xml"])
    assert r.exit_code == 2, r.output


def test_show_rejects_malformed_result_files(tmp_path):
    import h5py

    cases = {}
    with h5py.File(tmp_path / "a.h5", "w") as f:
        f.attrs["config_yaml"] = "x"
    cases["a.h5"] = "not a dobc result"
    with h5py.File(tmp_path / "b.h5", "w") as f:
        for k in ("dobc_version", "created_utc", "config_yaml"):
            f.attrs[k] = "x"
        f.attrs["seed"] = 1
        f.create_group("runs")
    cases["b.h5"] = "not a dobc result"
    with h5py.File(tmp_path / "c.h5", "w") as f:
        for k in ("dobc_version", "created_utc", "config_yaml"):
            f.attrs[k] = "x"
        f.attrs["seed"] = 1
        f.create_dataset("runs", data=[1, 2])
    cases["c.h5"] = "not a dobc result"
    for name, needle in cases.items():
        r = runner.invoke(app, ["show", str(tmp_path / name)])
        assert r.exit_code == 2, (name, r.output)
        assert needle in r.output and "Traceback" not in r.output


def test_robustness_rejects_duplicate_axes(tmp_path):
    cfg = write(tmp_path, "name: t\n")
    r = runner.invoke(app, ["robustness", str(cfg), "-o", str(tmp_path / "o"),
                            "-a", "plant.mass=0.5:1:3", "-a", "plant.mass=0.5:1:2"])
    assert r.exit_code == 2 and "at most once" in r.output


@pytest.mark.parametrize(("args", "needle"), [
    (["sweep", "configs/mass_inertia_sweep.yaml", "--workers", "0"], "'--workers'"),
    (["run", "configs/conic.yaml", "--bogus"], "No such option: --bogus"),
    (["nosuch"], "No such command 'nosuch'"),
    (["run"], "Missing argument 'config'"),
])
def test_usage_errors_are_one_line_exit_2(args, needle, tmp_path):
    # Through the console-script entry point (CliRunner would bypass it).
    code = "import sys; from dobc_cli.cli import main; sys.argv = ['dobc', *sys.argv[1:]]; main()"
    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                       cwd=root, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], p.stderr
    assert "Traceback" not in p.stderr and not p.stdout


@pytest.mark.parametrize("cmd", ["validate", "design", "run", "advise"])
def test_design_error_names_file_line_and_key(tmp_path, cmd):
    # Qo's length is checked against nx only at design time: the error is a DesignError, and
    # the message still names the file and line of design.Qo (from the loader's source map).
    cfg = write(tmp_path, "name: t\ndesign:\n  steps: 20\n  Qo: [1, 2, 3]\n")
    args = [cmd, str(cfg)] + (["--out", str(tmp_path / "o")] if cmd == "run" else [])
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert f"{cfg}:4: design.Qo: " in r.output and "Traceback" not in r.output
    r = runner.invoke(app, [cmd, str(cfg), "--set", "design.Qo=[1, 2]", *args[2:]])
    assert r.exit_code == 2 and f"{cfg} (--set): design.Qo: " in r.output, r.output
