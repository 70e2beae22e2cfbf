"""Reliability, round three (issue 26): one test (or a parametrised family) per failure class.

Every case asserts the contract: a refusal is one ``error:`` line and exit 2 with no traceback
and no file changed; a file another command wrote survives a run; a damaged cache heals; a
forged file is one ResultError naming the file and the item; the API raises dobc's errors.
"""

from __future__ import annotations

import io
import json
import os
import signal
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import dobc_cli as dobc
from dobc_cli.cli import app
from dobc_cli.errors import ConfigError, DobcError, ResultError

runner = CliRunner()
CONIC = str(Path(__file__).resolve().parents[1] / "configs" / "conic.yaml")
SHORT = "name: s\ndesign: {steps: 60}\ntrajectory: {type: hover, position: [0.1, 0.0, 0.1]}\n"


def _lines(r) -> list[str]:
    """Output lines without the advisor's findings (printed first, by design)."""
    return [ln for ln in r.output.strip().splitlines()
            if not ln.startswith(("warning: ", "note: "))]


def refused(args: list[str], needle: str = "") -> str:
    r = runner.invoke(app, [str(a) for a in args])
    lines = _lines(r)
    assert r.exit_code == 2, (r.exit_code, r.output)
    assert "Traceback" not in r.output, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert needle in lines[0], lines[0]
    return lines[0]


def _tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): (p.read_bytes() if p.is_file() and not p.is_symlink()
                                    else b"<" + str(p.lstat().st_mode).encode() + b">")
            for p in sorted(d.rglob("*"))}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    """One short run's directory (result.h5 for the forged-file cases)."""
    d = tmp_path_factory.mktemp("run")
    cfg = d / "s.yaml"
    cfg.write_text(SHORT)
    r = runner.invoke(app, ["run", str(cfg), "--out", str(d / "out"), "--no-plots"])
    assert r.exit_code == 0, r.output
    return d / "out"


# ---- 1. nothing a user made is lost -------------------------------------------------------


def test_export_then_run_keeps_the_export_and_a_note(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text(SHORT)
    out = tmp_path / "o"
    assert runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots"]).exit_code == 0
    r = runner.invoke(app, ["export", str(out / "result.h5"), "--format", "csv", "--out",
                            str(out)])
    assert r.exit_code == 0, r.output
    exports = {p.name: p.read_bytes() for p in out.glob("*.csv")}
    assert exports
    (out / "notes.csv").write_text("my notes\n")
    assert runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots"]).exit_code == 0
    for name, data in exports.items():
        assert (out / name).read_bytes() == data
    assert (out / "notes.csv").read_text() == "my notes\n"
    # The run's own files are still replaced, and a foreign kind still refused with one line.
    (out / "notes.txt").write_text("x")
    refused(["run", cfg, "--out", out, "--no-plots"], "notes.txt")


@pytest.mark.parametrize("kind", ["fifo", "chardev", "dangling"])
@pytest.mark.parametrize("command", ["schema", "check-junit", "run"])
def test_writers_refuse_special_files(tmp_path, kind, command):
    target = tmp_path / "t"
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "chardev":  # a node of our own: code with the old bug replaces only it
        if os.geteuid() != 0:  # pragma: no cover - CI runs as root
            pytest.skip("creating a device node needs root")
        os.mknod(target, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    else:
        target.symlink_to(tmp_path / "nowhere")
    before = os.lstat(target)
    cfg = tmp_path / "s.yaml"
    cfg.write_text(SHORT)
    args = {"schema": ["schema", "--out", target],
            "check-junit": ["check", cfg, "--junit", target],
            "run": ["run", cfg, "--out", target, "--no-plots"]}[command]
    refused(args)
    after = os.lstat(target)
    assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode)
    assert after.st_ino == before.st_ino
    assert not (tmp_path / "nowhere").exists()


def test_init_refuses_an_existing_fifo(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.mkfifo("x.yaml")
    refused(["init", "x"], "already exists")
    assert stat.S_ISFIFO(os.lstat("x.yaml").st_mode)


@pytest.mark.parametrize("name", ["..", ".hid", "-x", "", ".", "/", "a/..", "a\x01b",
                                  "x" * 101])
def test_init_refuses_names_the_schema_would_refuse(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    refused(["init", "--", name])
    assert list(tmp_path.iterdir()) == []


def test_init_names_that_pass_validate(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("ok", "a.b-c_d", "sub.yaml"):
        assert runner.invoke(app, ["init", name]).exit_code == 0
        f = name if name.endswith(".yaml") else f"{name}.yaml"
        assert dobc.load_scenario(f).name == Path(f).stem


# ---- 2. two runs, one directory; Ctrl-C ------------------------------------------------------


def test_a_second_run_into_a_locked_directory_exits_2_at_once(tmp_path):
    from dobc_cli.dirlock import run_lock

    cfg = tmp_path / "s.yaml"
    cfg.write_text(SHORT)
    out = tmp_path / "o"
    held = run_lock(out)
    held.acquire()  # this process plays the first run
    try:
        t = time.perf_counter()
        line = refused(["run", cfg, "--out", out, "--no-plots"], "another dobc run")
        assert f"pid {os.getpid()}" in line
        assert time.perf_counter() - t < 30
        assert not out.exists()
    finally:
        held.release(remove=True)
    assert runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots"]).exit_code == 0
    assert [p.name for p in tmp_path.iterdir() if "lock" in p.name] == []


@pytest.mark.usefixtures("design_cache")  # its dobc processes load the design (conftest)
def test_ctrl_c_on_run_says_what_was_kept(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text(SHORT.replace("steps: 60", "steps: 1000000"))
    out = tmp_path / "o"
    out.mkdir()
    p = subprocess.Popen([sys.executable, "-c", "from dobc_cli.cli import main; main()", "run",
                          str(cfg), "--out", str(out), "--no-plots"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and not any(  # the run holds its lock: it is computing
            n.name.endswith(".dobc-lock") for n in tmp_path.iterdir()):
        time.sleep(0.1)
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    lines = [ln for ln in err.splitlines() if not ln.startswith(("warning: ", "note: "))]
    assert p.returncode == 130, err
    assert lines == [f"interrupted: nothing was written; the previous results in {out} are "
                     "unchanged"], err
    assert list(out.iterdir()) == []


# ---- 3. caches heal --------------------------------------------------------------------------


@pytest.mark.parametrize("damage", [b"", b"PK\x03\x04" + b"garbage" * 20, b"\x93NUMPY junk"])
def test_a_damaged_design_cache_entry_is_rebuilt(tmp_path, monkeypatch, capfd, damage):
    from dobc_cli.design import compute_design

    monkeypatch.setenv("DOBC_DESIGN_CACHE", "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    compute_design.cache_clear()
    sc = dobc.load_scenario(_write(tmp_path, SHORT))
    good = dobc.design_for(sc)
    (entry,) = (tmp_path / "dobc" / "designs").glob("*.npz")
    entry.write_bytes(damage)
    compute_design.cache_clear()
    capfd.readouterr()
    again = dobc.design_for(sc)
    assert np.array_equal(again.K, good.K)
    err = capfd.readouterr().err
    assert "design cache entry" in err and "rebuilt" in err and len(err.splitlines()) == 1
    compute_design.cache_clear()
    assert np.array_equal(dobc.design_for(sc).Kob, good.Kob)  # the rewritten entry reads
    assert "design cache" not in capfd.readouterr().err
    compute_design.cache_clear()


def _write(d: Path, text: str, name: str = "s.yaml") -> Path:
    p = d / name
    p.write_text(text)
    return p


# ---- 4. reference files ----------------------------------------------------------------------


def _npz_with_header(path: Path, shape: tuple, descr: str = "<f8") -> None:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False,
                                               "shape": shape})
    with zipfile.ZipFile(path, "w") as z:
        for k in "txyz":
            z.writestr(f"{k}.npy", buf.getvalue() + b"\0" * 64)


def _reference_cases(d: Path) -> dict[str, tuple[str, str]]:
    t = np.linspace(0, 20, 201)
    z0 = np.zeros_like(t)
    cases = {}
    (d / "empty.npz").write_bytes(b"")
    cases["empty_npz"] = ("empty.npz", "empty file")
    np.save(d / "arr.npy", t)
    os.replace(d / "arr.npy", d / "npy.npz")
    cases["npy_named_npz"] = ("npy.npz", "not an .npz")
    (d / "garbage.npz").write_bytes(b"PK\x03\x04" + os.urandom(200))
    cases["garbage_zip"] = ("garbage.npz", "not a readable NPZ")
    np.savez(d / "good.npz", t=t, x=z0, y=z0, z=z0)
    data = (d / "good.npz").read_bytes()
    (d / "trunc.npz").write_bytes(data[: len(data) // 2])
    cases["truncated_zip"] = ("trunc.npz", "not a readable NPZ")
    np.savez(d / "cplx.npz", t=t, x=z0 + 1j, y=z0, z=z0)
    cases["complex"] = ("cplx.npz", "complex")
    np.savez(d / "struct.npz", t=t, x=np.zeros(t.size, dtype=[("a", float)]), y=z0, z=z0)
    cases["structured"] = ("struct.npz", "structured")
    _npz_with_header(d / "bomb.npz", (10**11,))
    cases["header_bomb"] = ("bomb.npz", "declares 100000000000 values")
    np.savez(d / "nan.npz", t=t, x=z0 + np.nan, y=z0, z=z0)
    cases["all_nan"] = ("nan.npz", "non-finite")
    os.symlink("loop.npz", d / "loop.npz")
    cases["symlink_loop"] = ("loop.npz", "symbolic links")
    cases["no_such_user"] = ("~nosuchuser_dobc/r.csv", "No such file")
    (d / "empty.csv").write_text("t,x,y,z\n")
    cases["empty_csv"] = ("empty.csv", "at least 2 samples")
    return cases


def test_bad_reference_files_are_one_line(tmp_path):
    for label, (file, needle) in _reference_cases(tmp_path).items():
        cfg = _write(tmp_path, f"name: f\ntrajectory: {{type: file, path: '{file}'}}\n",
                     f"{label}.yaml")
        line = refused(["validate", cfg], needle)
        assert "trajectory" in line, (label, line)


def test_a_nul_in_the_reference_path_is_one_line(tmp_path):
    cfg = _write(tmp_path, 'name: f\ntrajectory: {type: file, path: "a\\0b.csv"}\n')
    refused(["validate", cfg], "NUL")


def test_a_csv_with_a_byte_order_mark_is_read(tmp_path):
    from dobc_cli.reference_file import load_reference_file

    p = tmp_path / "bom.csv"
    p.write_text("t,x,y,z\n0,0,0,0\n1,1,0,1\n", encoding="utf-8-sig")
    t, r = load_reference_file(p)
    assert t.tolist() == [0, 1] and r[1].tolist() == [1, 0, 1]


# ---- 5. memory bombs and numbers at the edges ------------------------------------------------


def test_three_thousand_waypoints_are_refused_by_cost(tmp_path):
    pts = [[0.001 * k, 0, 1] for k in range(3000)]
    cfg = _write(tmp_path, "name: w\ntrajectory: " + json.dumps(
        {"type": "waypoints", "points": pts, "speed": 0.5, "order": "minimum_snap"}) + "\n")
    t = time.perf_counter()
    refused(["validate", cfg], "at most 500 waypoints")
    assert time.perf_counter() - t < 20


def test_a_million_seeds_through_the_api_are_refused():
    sc = dobc.load_scenario(CONIC)
    with pytest.raises(ConfigError, match="at most 100000 seeds"):
        sc.with_values({"seeds": list(range(1_000_000))})


EXTREMES = ["plant.mass=1e-308", "plant.mass=1e308", "design.model.mass=1e-308",
            "design.model.inertia=[1e-308,1e-308,1e-308]", "plant.inertia_scale=1e300",
            "design.Qo=1e308", "design.Q=1e308", "design.R=1e308", "design.duration=1e308",
            "trajectory.angular_rate=1e308", "trajectory.initial_radius=1e308",
            "trajectory.yaw=1e308", "trajectory.yaw=-1e308", "plant.g=1e-308",
            "plant.drag_scale=1e308", "trajectory.growth_rate=1e300",
            "plant.initial_state.position=[1e308,0,0]", "plant.initial_state.attitude=[0,0,1e308]",
            "disturbance.intensity=[1e308,1e308,1e308,1e308]", "wind.mean=[1e9,0,0]"]


@pytest.mark.parametrize("override", EXTREMES)
def test_extreme_numbers_are_one_line(override):
    refused(["validate", CONIC, "--set", override],
            override.split("=")[0].split(".")[0])


def test_check_of_several_files_survives_an_extreme_one(tmp_path):
    good = _write(tmp_path, SHORT, "good.yaml")
    bad = _write(tmp_path, SHORT + "plant: {mass: 1.0e-308}\n", "bad.yaml")
    r = runner.invoke(app, ["check", str(good), str(bad)])
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and "bad.yaml" in r.output
    assert "good.yaml" in r.output


def test_a_huge_weight_is_one_line_without_warnings(tmp_path):
    with _no_warnings():
        refused(["validate", CONIC, "--set", "design.Q=1e13"], "design.Q")


class _no_warnings:
    def __enter__(self):
        import warnings

        self.cm = warnings.catch_warnings(record=True)
        self.log = self.cm.__enter__()
        warnings.simplefilter("always")

    def __exit__(self, *exc):
        self.cm.__exit__(*exc)
        assert not [w for w in self.log if issubclass(w.category, RuntimeWarning)]


def test_an_unknown_yaw_mode_names_the_modes():
    line = refused(["validate", CONIC, "--set", "trajectory.yaw={mode: spin}"])
    assert "trajectory.yaw.mode" in line and "face_velocity" in line


# ---- 6. forged HDF5 files --------------------------------------------------------------------


def _forge(src: Path, dst: Path, edit) -> Path:
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


def _deep_json(n: int) -> str:
    return "[" * n + "]" * n


RESULT_FORGERIES = {
    "no_r": (lambda f: f["runs/dobc"].__delitem__("r"), "/runs/dobc/r: missing"),
    "no_y": (lambda f: f["runs/dobc"].__delitem__("y"), "/runs/dobc/y: missing"),
    "no_t": (lambda f: f["runs/dobc"].__delitem__("t"), "/runs/dobc/t: missing"),
    "t_3_samples": (lambda f: (f["runs/dobc"].__delitem__("t"),
                               f["runs/dobc"].create_dataset("t", data=[0.0, 0.02, 0.04])),
                    "rows of samples"),
    "t_text": (lambda f: (f["runs/dobc"].__delitem__("t"),
                          f["runs/dobc"].create_dataset("t", data=np.array(["a", "b"],
                                                                           dtype=object),
                                                        dtype=h5py.string_dtype())),
               "text where numbers belong"),
    "r_all_nan": (lambda f: f["runs/dobc/r"].__setitem__(slice(None), np.nan),
                  "reference must be finite"),
    "seed_inf": (lambda f: f.attrs.__setitem__("seed", np.inf), "attribute seed"),
    "seed_text": (lambda f: f.attrs.__setitem__("seed", "seven"), "attribute seed"),
    "status_number": (lambda f: f["runs/dobc"].attrs.__setitem__("status", 3.0),
                      "attribute status"),
    "status_empty": (lambda f: f["runs/dobc"].attrs.__setitem__("status", ""),
                     "attribute status"),
    "deep_units_json": (lambda f: f["runs/dobc/metrics"].attrs.__setitem__(
        "units", _deep_json(100_000)), "deeper than 64"),
    "diverged_at_inf": (lambda f: f["runs/dobc"].attrs.__setitem__("diverged_at", np.inf),
                        "diverged_at"),
    "metric_text": (lambda f: f["runs/dobc/metrics"].attrs.__setitem__("rmse_xyz", "bad"),
                    "rmse_xyz"),
    "huge_dataset": (lambda f: f["runs/dobc"].create_dataset(
        "bomb", shape=(10**6, 10**5), dtype="f8", chunks=(1, 1000)), "declares"),
}


@pytest.mark.parametrize("case", sorted(RESULT_FORGERIES))
def test_forged_result_files_are_one_result_error(short_run, tmp_path, case):
    edit, needle = RESULT_FORGERIES[case]
    f = _forge(short_run / "result.h5", tmp_path / "r.h5", edit)
    with pytest.raises(ResultError) as e:
        dobc.open_result(f)
    assert str(f) in str(e.value) and needle in str(e.value), str(e.value)
    refused(["show", f], needle if case != "deep_units_json" else "")


def test_compare_refuses_an_all_nan_reference(short_run, tmp_path):
    f = _forge(short_run / "result.h5", tmp_path / "nan.h5",
               RESULT_FORGERIES["r_all_nan"][0])
    out = tmp_path / "cmp"
    refused(["compare", short_run / "result.h5", f, "--out", out], "reference")
    assert not out.exists()


def _sweep_file(d: Path) -> Path:
    cfg = _write(d, SHORT + "sweep:\n  parameters:\n    - {path: plant.mass, values: [0.45, "
                 "0.5]}\n", "sw.yaml")
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(d / "sw"), "--workers", "1",
                            "--no-plots"])
    assert r.exit_code == 0, r.output
    return d / "sw" / "sweep.h5"


SWEEP_FORGERIES = {
    "parameters_not_json": (lambda f: f.attrs.__setitem__("parameters", "[[["), "parameters"),
    "parameters_deep": (lambda f: f.attrs.__setitem__("parameters", _deep_json(10**5)),
                        "deeper"),
    "no_stats": (lambda f: f.__delitem__("stats"), "not a dobc result file"),
    "n_ok_text": (lambda f: (f["stats"].__delitem__("n_ok"),
                             f["stats"].create_dataset("n_ok", data=np.array(["a"],
                                                                             dtype=object),
                                                       dtype=h5py.string_dtype())), "n_ok"),
    "grid_shape_wrong": (lambda f: f.attrs.__setitem__("grid_shape", np.array([7, 9])),
                         "grid_shape"),
    "mode_number": (lambda f: f.attrs.__setitem__("mode", 3), "mode"),
    "n_points_inf": (lambda f: f.attrs.__setitem__("n_points", np.inf), "n_points"),
}


def test_forged_sweep_and_robustness_files_in_show(tmp_path):
    src = _sweep_file(tmp_path)
    assert runner.invoke(app, ["show", str(src)]).exit_code == 0
    for case, (edit, needle) in SWEEP_FORGERIES.items():
        f = _forge(src, tmp_path / f"{case}.h5", edit)
        line = refused(["show", f], needle)
        assert str(f) in line, (case, line)
    rob = tmp_path / "rob.h5"
    with h5py.File(rob, "w") as f:
        f.attrs["paths"] = "plant.mass"
        f.attrs["config_yaml"] = ""
        f.create_dataset("rho", data=np.ones((3, 3)))
        f.create_group("axes").create_dataset("plant.mass", data=[1.0, 2.0, 3.0])
    refused(["show", rob], "/rho")
    with h5py.File(rob, "r+") as f:
        del f["axes/plant.mass"]
    refused(["show", rob], "plant.mass")


# ---- 7. the API checks its arguments ---------------------------------------------------------


def _api_cases():
    sc = dobc.load_scenario(CONIC)
    deep: list = []
    x = deep
    for _ in range(100_000):
        x.append([])
        x = x[0]
    return {
        "load_scenario(5)": lambda: dobc.load_scenario(5),
        "load_scenario(None)": lambda: dobc.load_scenario(None),
        "load_scenario(overrides=str)": lambda: dobc.load_scenario(CONIC,
                                                                   "plant.mass=1"),
        "with_values(list)": lambda: sc.with_values([("plant.mass", 1)]),
        "with_values(None)": lambda: sc.with_values(None),
        "with_values(int key)": lambda: sc.with_values({1: 2}),
        "with_values(deep)": lambda: sc.with_values({"plant.mass": deep}),
        "run_scenario(str)": lambda: dobc.run_scenario(CONIC),
        "run_scenario(write=str)": lambda: dobc.run_scenario(sc, write="no"),
        "open_result(None)": lambda: dobc.open_result(None),
        "open_result(5)": lambda: dobc.open_result(5),
        "design_for(str)": lambda: dobc.design_for(CONIC),
        "simulate(mpc)": lambda: dobc.simulate(sc, dobc.design_for(sc), "mpc"),
        "simulate(design=None)": lambda: dobc.simulate(sc, None, "dobc"),
        "run_sweep(str)": lambda: dobc.run_sweep(CONIC),
    }


def test_the_api_raises_dobc_errors_for_wrong_types():
    for label, call in _api_cases().items():
        with pytest.raises(DobcError) as e:
            call()
        assert str(e.value), label


# ---- 8. round one's leftovers ----------------------------------------------------------------


def test_a_dangling_symlink_as_out_stays_a_link(tmp_path):
    cfg = _write(tmp_path, SHORT)
    link = tmp_path / "out"
    link.symlink_to(tmp_path / "gone")
    refused(["run", cfg, "--out", link, "--no-plots"], "symbolic link")
    assert link.is_symlink() and not (tmp_path / "gone").exists()


def test_a_refused_sweep_leaves_no_lock_and_runs_nothing(tmp_path):
    cfg = _write(tmp_path, SHORT + "sweep:\n  parameters:\n    - {path: plant.mass, values: "
                 "[0.45, 0.5]}\n")
    out = tmp_path / "o"
    (out / "sweep.h5").mkdir(parents=True)
    before = _tree(out)
    refused(["sweep", cfg, "--out", out, "--workers", "1", "--no-plots"], "sweep.h5")
    assert _tree(out) == before


@pytest.mark.usefixtures("design_cache")  # its dobc processes load the design (conftest)
def test_a_sweep_on_a_nearly_full_disk_is_one_line_with_the_journal_whole(tmp_path):
    if os.geteuid() != 0:  # pragma: no cover - CI runs as root
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(mnt)],
                       capture_output=True)
    if r.returncode:  # pragma: no cover
        pytest.skip("cannot mount a tmpfs")
    try:
        cfg = _write(tmp_path, SHORT + "sweep:\n  parameters:\n    - {path: plant.mass, range: "
                     "{start: 0.4, stop: 0.6, num: 400}}\n")
        p = subprocess.run([sys.executable, "-c", "from dobc_cli.cli import main; main()",
                            "sweep", str(cfg), "--out", str(mnt / "o"), "--workers", "1",
                            "--no-plots"], capture_output=True, text=True, timeout=600)
        assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
        # One error line; on an empty kernel cache the compile notice comes first (a notice,
        # not an error: the wait it announces is the only one).
        err = [ln for ln in p.stderr.strip().splitlines()
               if not ln.startswith("compiling the simulation kernels once")]
        assert len(err) == 1 and "No space left" in err[0] and "journal" in err[0], err
        lines = (mnt / "o" / "journal.jsonl").read_text().splitlines()
        assert all(json.loads(ln) for ln in lines)  # every line whole
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_damaged_numba_cache_index_is_removed_not_fatal(tmp_path, monkeypatch, capfd):
    from dobc_cli.core import cache_heal as numba_cache

    cache = tmp_path / "numba" / "dobc_cli" / "core"
    cache.mkdir(parents=True)
    (cache / "kernel.f-1.py311.nbi").write_bytes(b"")  # empty: numba's EOFError
    (cache / "kernel.f-1.py311.1.nbc").write_bytes(b"x")
    (cache / "kernel.g-2.py311.nbi").write_bytes(b"\x80\x04garbage")  # an UnpicklingError
    import pickle

    with open(cache / "kernel.h-3.py311.nbi", "wb") as f:  # a readable index stays
        pickle.dump("0.68", f)
        f.write(pickle.dumps(("stamp", {})))
    # A whole index of another environment (its pickle names a module this one lacks) stays.
    with open(cache / "kernel.k-4.py311.nbi", "wb") as f:
        pickle.dump("0.68", f)
        f.write(b"\x80\x02cno_such_module_here\nThing\nq\x00.")  # ModuleNotFoundError
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setattr(numba_cache, "_DONE", [])
    removed = numba_cache.heal()
    assert {p.name for p in removed} == {"kernel.f-1.py311.nbi", "kernel.f-1.py311.1.nbc",
                                         "kernel.g-2.py311.nbi"}
    assert (cache / "kernel.h-3.py311.nbi").exists()
    assert (cache / "kernel.k-4.py311.nbi").exists()
    assert "compiled-kernel cache" in capfd.readouterr().err


@pytest.mark.parametrize("text, needle", [("~: 3\n", "(top level): a key is null"),
                                          ("plant: {~: 1}\n", "plant: a key is null"),
                                          ("plant: {3: 1}\n", "plant: a key is 3")])
def test_a_null_or_number_key_is_named_as_a_key(tmp_path, text, needle):
    refused(["validate", _write(tmp_path, "name: n\n" + text)], needle)


def test_robustness_writes_both_files_or_neither(tmp_path, monkeypatch):
    out = tmp_path / "rob"
    args = ["robustness", CONIC, "--axis", "plant.mass=0.45,0.5", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    before = _tree(out)

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("dobc_cli.plots.robustness.plot_map", boom)
    refused(args, "cannot write the robustness map")
    assert _tree(out) == before  # robustness.h5 not replaced alone, no temporary left
