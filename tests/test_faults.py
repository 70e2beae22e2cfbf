"""Nothing lost: faults while a run writes leave the previous run directory wholly intact.

Runs are started in a subprocess and killed (SIGKILL, SIGINT) while they write their HDF5 file,
while they plot, and at spread-out moments; the target directory must then be byte for byte the
previous run's, or wholly the new one. A full disk (a small tmpfs, when the tests run as root)
must give one error line and exit 2 with the previous results intact. A FIFO or a character
device given as CONFIG must be refused at once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.results.layout import read_summary

DOBC = [sys.executable, "-c", "from dobc_cli.cli import main; main()"]
RUN = [*DOBC, "run"]
# The runs' designs are not what these tests are about: computed once per session, loaded by
# every later process (conftest.design_cache).
pytestmark = pytest.mark.usefixtures("design_cache")


def _snapshot(d: Path) -> dict[str, str]:
    """Every entry of a directory with its content hash (hidden temporaries included)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(d.iterdir())}


PREVIOUS = "name: previous\ntrajectory: {type: hover}\n"


def _run_here(cfg: Path, out: Path, plots: bool = False) -> None:
    """``dobc run`` in this process (CliRunner): for the run directories that these tests
    fault the next run into; what a fault leaves is a matter of the killed process only."""
    r = CliRunner().invoke(app, ["run", str(cfg), "--out", str(out),
                                 *([] if plots else ["--no-plots"])])
    assert r.exit_code == 0, r.output


@pytest.fixture(scope="session")
def _previous_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[bool, Path]:
    """The previous run directories (without and with figures), each run once per session
    when a test first needs it: every test starts from a copy, byte for byte the same files."""
    return {"home": tmp_path_factory.mktemp("previous")}


@pytest.fixture
def previous(_previous_runs, tmp_path):
    """``previous(plots=False)``: a copy of the previous run directory as ``tmp_path/out``."""
    def copy(plots: bool = False, out: Path | None = None) -> Path:
        if plots not in _previous_runs:
            home = _previous_runs["home"]
            cfg = home / "small.yaml"
            cfg.write_text(PREVIOUS)
            _run_here(cfg, home / f"out-{plots}", plots)
            _previous_runs[plots] = home / f"out-{plots}"
        out = out or tmp_path / "out"
        shutil.copytree(_previous_runs[plots], out)
        assert read_summary(out / "result.h5")["name"] == "previous"
        return out
    return copy


def _staged(tmp_path: Path, pattern: str) -> list[Path]:
    return list(tmp_path.glob(f".dobc-run-*/{pattern}"))


def _kill_when(tmp_path: Path, out: Path, sig: int, pattern: str, cfg_text: str,
               plots: bool = False) -> subprocess.Popen:
    big = tmp_path / "big.yaml"
    big.write_text(cfg_text)
    # A background job may inherit SIGINT as ignored; give the child the default disposition
    # so that Python installs its KeyboardInterrupt handler.
    proc = subprocess.Popen([*RUN, str(big), "--out", str(out),
                             *([] if plots else ["--no-plots"])],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if _staged(tmp_path, pattern):
            time.sleep(0.05)  # well inside the write
            proc.send_signal(sig)
            break
        if proc.poll() is not None:
            proc.stderr.close()
            pytest.fail(f"the run finished before {pattern} was being written")
        time.sleep(0.002)
    else:
        proc.kill()
        proc.wait()
        proc.stderr.close()
        pytest.fail(f"no staged {pattern} appeared")
    proc.wait(timeout=60)
    proc.err = proc.stderr.read()
    proc.stderr.close()
    return proc


BIG = ("name: big\ntrajectory: {type: line}\ndesign: {steps: 60000}\n"
       "disturbance: {intensity: [1.0e-3, 1.0e-5, 1.0e-5, 1.0e-5]}\n")


def test_sigkill_while_writing_keeps_previous_result(tmp_path, previous):
    out = previous()
    before = _snapshot(out)
    proc = _kill_when(tmp_path, out, signal.SIGKILL, ".result.h5.*.tmp", BIG)
    assert proc.returncode == -signal.SIGKILL
    assert _snapshot(out) == before  # the previous directory, byte for byte
    assert read_summary(out / "result.h5")["name"] == "previous"
    # The killed run's staging directory is removed by the next run into the same parent.
    assert list(tmp_path.glob(".dobc-run-*"))
    cfg = tmp_path / "small.yaml"
    cfg.write_text(PREVIOUS)
    _run_here(cfg, out)
    assert read_summary(out / "result.h5")["name"] == "previous"
    assert not list(tmp_path.glob(".dobc-run-*"))


def test_sigint_while_writing_keeps_previous_and_cleans_up(tmp_path, previous):
    out = previous()
    before = _snapshot(out)
    proc = _kill_when(tmp_path, out, signal.SIGINT, ".result.h5.*.tmp", BIG)
    assert proc.returncode != 0
    assert b"Traceback" not in proc.err
    assert _snapshot(out) == before
    assert not list(tmp_path.glob(".dobc-run-*"))  # the interrupted run removed its staging


PLOTTED = "name: plotted\ntrajectory: {type: spiral}\ncontrollers: [dobc, pid]\n"


def test_sigkill_while_plotting_leaves_the_previous_directory_whole(tmp_path, previous):
    out = previous(plots=True)
    before = _snapshot(out)
    assert any(n.endswith(".png") for n in before)
    proc = _kill_when(tmp_path, out, signal.SIGKILL, "*.png", PLOTTED, plots=True)
    assert proc.returncode == -signal.SIGKILL
    assert _snapshot(out) == before  # no new result.h5 beside the old PNGs


def test_sigkill_at_spread_moments_leaves_one_whole_run(tmp_path, previous):
    """Killed at moments spread over a plotted run: the directory is wholly old or new."""
    out = previous(plots=True)
    before = _snapshot(out)
    cfg = tmp_path / "new.yaml"
    cfg.write_text(PLOTTED)
    t0 = time.monotonic()
    subprocess.run([*RUN, str(cfg), "--out", str(tmp_path / "ref")], check=True,
                   capture_output=True)
    full = time.monotonic() - t0
    new_names = set(_snapshot(tmp_path / "ref"))
    outcomes = set()
    for frac in (0.5, 0.8, 0.95):
        proc = subprocess.Popen([*RUN, str(cfg), "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(frac * full)
        proc.kill()
        proc.wait()
        now = _snapshot(out)
        if now == before:
            outcomes.add("old")
        else:  # wholly the new run: its complete file set, its result
            assert set(now) == new_names
            assert read_summary(out / "result.h5")["name"] == "plotted"
            outcomes.add("new")
            before = now
    assert outcomes  # every moment gave one whole run (asserted above)


def test_fifo_and_character_device_as_config_are_refused_at_once(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    for path, kind in ((fifo, "a FIFO"), (Path("/dev/zero"), "a character device")):
        t0 = time.monotonic()
        r = subprocess.run([*DOBC, "validate", str(path)], capture_output=True, text=True,
                           timeout=30)
        assert time.monotonic() - t0 < 30
        assert r.returncode == 2
        assert r.stderr.strip() == f"error: {path}: {kind}, not a regular file; a scenario is " \
            "read only from a regular file"


# ---- a full disk: a small tmpfs (root only) ---------------------------------------------------


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MiB tmpfs mounted in tmp_path (skipped unless root may mount)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0:  # pragma: no cover - CI runs as root
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)],
                       capture_output=True)
    if r.returncode != 0:  # pragma: no cover - a container without CAP_SYS_ADMIN
        pytest.skip(f"cannot mount a tmpfs: {r.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _fill(disk: Path, leave: int) -> None:
    """Fill the disk but ``leave`` bytes."""
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    with open(disk / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - leave))


def _one_error_line(r: subprocess.CompletedProcess, needle: str) -> None:
    # The advisor's findings ('warning: ...', 'note: ...') come first, by design.
    err = "\n".join(ln for ln in r.stderr.strip().splitlines()
                    if not ln.startswith(("warning: ", "note: ")))
    assert r.returncode == 2, (r.returncode, err)
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ") and needle in err, err
    assert "Traceback" not in err and "Exception ignored" not in err


@pytest.mark.parametrize("stage", ["hdf5", "plots"])
def test_full_disk_in_run_is_one_line_and_keeps_previous(small_disk, tmp_path, stage,
                                                        previous):
    cfg = tmp_path / "s.yaml"
    cfg.write_text(PREVIOUS)
    out = previous(out=small_disk / "out")  # the same scenario's run, without figures
    before = _snapshot(out)
    # hdf5: no room for a result file; plots: room for the same result file, not its figures.
    h5 = (out / "result.h5").stat().st_size
    _fill(small_disk, 40_000 if stage == "hdf5" else h5 + 100_000)
    r = subprocess.run([*RUN, str(cfg), "--out", str(out)], capture_output=True, text=True)
    _one_error_line(r, "No space left on device")
    assert "previous results there are unchanged" in r.stderr
    assert _snapshot(out) == before
    assert not list(small_disk.glob(".dobc-run-*"))  # the staging directory is gone


def test_full_disk_in_check_junit_is_one_line_and_keeps_previous(small_disk, tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\ntrajectory: {type: hover}\ndesign: {steps: 100}\n"
                   "expect: {dobc: {rmse_xyz: {max: 10}}}\n")
    junit = small_disk / "junit.xml"
    junit.write_text("<previous/>\n")
    _fill(small_disk, 0)
    r = subprocess.run([*DOBC, "check", str(cfg), "--junit", str(junit)], capture_output=True,
                       text=True)
    _one_error_line(r, "cannot write the JUnit report")
    assert junit.read_text() == "<previous/>\n"


def test_target_filled_with_foreign_files_during_the_run_is_not_replaced(tmp_path):
    """A directory that stops being a run directory while the run computes stays untouched."""
    from dobc_cli.errors import ConfigError
    from dobc_cli.outpaths import RunDirectory

    target = tmp_path / "out"
    staging = RunDirectory(target)
    with staging as stage:
        (stage / "result.h5").write_bytes(b"new")
        target.mkdir()
        (target / "notes.txt").write_text("mine")  # appeared meanwhile
        with pytest.raises(ConfigError, match="holds 'notes.txt'.*changed during the run"):
            staging.commit()
    assert _snapshot(target) == {"notes.txt": hashlib.sha256(b"mine").hexdigest()}
    assert not list(tmp_path.glob(".dobc-run-*"))


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_exchange_replaces_a_previous_run_in_one_step(tmp_path, monkeypatch, exchange):
    """The swap itself (and its fallback where RENAME_EXCHANGE is unsupported): the target
    holds exactly the new files, the old directory is gone."""
    from dobc_cli import outpaths
    from dobc_cli.outpaths import RunDirectory

    if not exchange:
        monkeypatch.setattr(outpaths, "exchange", lambda a, b: False)

    target = tmp_path / "out"
    target.mkdir()
    (target / "result.h5").write_bytes(b"old")
    (target / "old.png").write_bytes(b"old")
    staging = RunDirectory(target)
    with staging as stage:
        (stage / "result.h5").write_bytes(b"new")
        staging.commit()
    assert _snapshot(target) == {"result.h5": hashlib.sha256(b"new").hexdigest()}
    assert not list(tmp_path.glob(".dobc-run-*"))
