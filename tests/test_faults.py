"""Nothing lost: a run killed while writing leaves the previous result intact.

The run is started in a subprocess with a long flight (so writing its HDF5 file takes a while),
killed the moment its temporary file appears, and the previous ``result.h5`` is checked.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dobc_cli.results import read_summary

RUN = [sys.executable, "-c", "from dobc_cli.cli import main; main()", "run"]


def _previous(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    cfg = tmp_path / "small.yaml"
    cfg.write_text("name: previous\ntrajectory: {type: hover}\n")
    subprocess.run([*RUN, str(cfg), "--out", str(out), "--no-plots"], check=True,
                   capture_output=True)
    assert read_summary(out / "result.h5")["name"] == "previous"
    return out


def _kill_while_writing(tmp_path: Path, out: Path, sig: int) -> subprocess.Popen:
    big = tmp_path / "big.yaml"
    big.write_text("name: big\ntrajectory: {type: line}\ndesign: {steps: 250000}\n"
                   "disturbance: {intensity: [1.0e-3, 1.0e-5, 1.0e-5, 1.0e-5]}\n")
    # A background job may inherit SIGINT as ignored; give the child the default disposition
    # so that Python installs its KeyboardInterrupt handler.
    proc = subprocess.Popen([*RUN, str(big), "--out", str(out), "--no-plots"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if list(out.glob(".result.h5.*.tmp")):
            time.sleep(0.05)  # well inside the write
            proc.send_signal(sig)
            break
        if proc.poll() is not None:
            proc.stderr.close()
            pytest.fail("the run finished before its result file was being written")
        time.sleep(0.002)
    else:
        proc.kill()
        proc.wait()
        proc.stderr.close()
        pytest.fail("no temporary result file appeared")
    proc.wait(timeout=60)
    proc.err = proc.stderr.read()
    proc.stderr.close()
    return proc


def test_sigkill_while_writing_keeps_previous_result(tmp_path):
    out = _previous(tmp_path)
    proc = _kill_while_writing(tmp_path, out, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    s = read_summary(out / "result.h5")  # still readable...
    assert s["name"] == "previous"  # ...and still the previous run
    assert not (out / "metrics.json").read_text().count('"big"')


def test_sigint_while_writing_keeps_previous_and_cleans_up(tmp_path):
    out = _previous(tmp_path)
    proc = _kill_while_writing(tmp_path, out, signal.SIGINT)
    assert proc.returncode != 0
    assert b"Traceback" not in proc.err
    assert read_summary(out / "result.h5")["name"] == "previous"
    assert not list(out.glob(".*.tmp"))  # the interrupted writer removed its temporary file
