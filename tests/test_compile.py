"""The cold start (issue 20): a single `dobc run` in a fresh process with an empty numba cache
says that it compiles, compiles the loop body and its helpers only (nothing that only batches
and sweeps use), and a second process loads every one of them from the cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTICE = "compiling the simulation kernels once (about "
#: Compiled only by batched flights, sweeps and seeds (core.batch; the lanes of core.loop).
BATCH_ONLY = {"dobc_cli.core.batch.metrics_kernel", "dobc_cli.core.batch.pairwise_sum",
              "dobc_cli.core.batch._block_sum", "dobc_cli.core.batch._rms_max_of",
              "dobc_cli.core.batch._convergence", "dobc_cli.core.batch._max_abs",
              "dobc_cli.core.lanes.flight_lanes",
              "dobc_cli.core.lanes._move_lane", "dobc_cli.core.dynamics.rk4_lanes",
              "dobc_cli.core.dynamics._rk4_lane_step", "dobc_cli.core.dynamics._lane_stage"}


def _run(tmp: Path, cache: Path, tag: str, home: Path) -> tuple[subprocess.CompletedProcess,
                                                                  dict]:
    # An empty numba cache; the session's design cache (conftest.design_cache): what is
    # measured is the kernels' compile, not the design's (python-control's import, 3 s).
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "XDG_CACHE_HOME": str(home),
           "PYTHONPATH": str(ROOT)}
    env.pop("NUMBA_DISABLE_JIT", None)
    prof = tmp / f"{tag}.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "compile_profile.py"), "run",
         str(ROOT / "configs" / "conic.yaml"), "--out", str(tmp / tag), "--no-plots",
         "--json", str(prof)], env=env, capture_output=True, text=True, cwd=tmp, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    return proc, json.loads(prof.read_text())


def test_a_cold_run_says_so_compiles_one_flight_and_a_warm_run_compiles_nothing(
        tmp_path, design_cache):
    cache = tmp_path / "numba"
    proc, prof = _run(tmp_path, cache, "cold", design_cache)
    # The notice is the first line on stderr, before the advisor's findings on the scenario
    # (decided before the design: the flight's kernel is not cached), and said once.
    lines = proc.stderr.splitlines()
    assert lines[0].startswith(NOTICE), proc.stderr
    assert lines[0].endswith("later runs load them from the cache)")
    assert any(ln.startswith("warning: ") for ln in lines[1:]), proc.stderr
    assert proc.stderr.count(NOTICE) == 1
    compiled = {r["function"] for r in prof["rows"]}
    assert "dobc_cli.core.loop.flights" in compiled
    assert not compiled & BATCH_ONLY
    # Each function once: no second signature (a literal, a read-only or a layout variant).
    core = [r for r in prof["rows"] if r["function"].startswith("dobc_cli.core.")]
    names = [r["function"] for r in core]
    assert len(names) == len(set(names)), sorted(names)
    # The core's kernels live in the directory of this source version.
    assert len(list(cache.glob("dobc-core-*"))) == 1
    # A new process loads every one of them: nothing compiled, no notice.
    proc, prof = _run(tmp_path, cache, "warm", design_cache)
    assert NOTICE not in proc.stderr
    assert not [r for r in prof["rows"] if r["function"].startswith("dobc_cli.")]
    hits = {c["function"]: c for c in prof["cache"] if c["function"].startswith("dobc_cli.")}
    assert hits["dobc_cli.core.loop.flights"]["cache_hits"] == 1
    assert all(c["cache_misses"] == 0 for c in hits.values()), hits


def test_an_edit_in_a_helper_module_moves_the_cache(tmp_path):
    # The key of the cache directory covers every module compiled into a kernel.
    code = ("import dobc_cli.core.compiled as c, sys; print(c.KEY); "
            "print(c.SOURCES)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout
    key, sources = out.splitlines()
    for name in ("dynamics.py", "trig.py", "kernel.py", "loop.py", "../conventions.py"):
        assert name in sources
    # A copy of the package with one byte changed in trig.py has another key.
    import shutil

    pkg = tmp_path / "dobc_cli"
    shutil.copytree(ROOT / "dobc_cli", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    trig = pkg / "core" / "trig.py"
    trig.write_text(trig.read_text() + "\n# an edit\n")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True, env={**os.environ, "PYTHONPATH": str(tmp_path)},
                           cwd=tmp_path).stdout.splitlines()[0]
    assert other != key
