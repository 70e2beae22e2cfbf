"""The start-up and bookkeeping shortcuts of ``dobc run --seeds`` and ``dobc sweep``: each gives
what the long way gives (the same design object, the same file bytes, the same tables)."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
from conftest import make

from dobc_cli.scenario import load_scenario, metric_names

ROOT = Path(__file__).resolve().parents[1]
STRONG = ROOT / "configs" / "wind_strong.yaml"


def test_the_local_pool_loads_no_sweep_driver():
    """montecarlo's pool (sweep.executors) without the driver, plan, journal and tables;
    every re-exported name still reachable from dobc_cli.sweep."""
    code = ("import sys, dobc_cli.sweep.executors\n"
            "print(sorted(m for m in sys.modules if m.startswith('dobc_cli.sweep')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "['dobc_cli.sweep', 'dobc_cli.sweep.executors']"
    import dobc_cli.sweep as sweep
    from dobc_cli.sweep import driver, plan, worker

    assert set(sweep.__all__) == set(sweep._WHERE)
    assert sweep.run_sweep is driver.run_sweep and sweep.expand is plan.expand
    assert sweep.OK == worker.OK and "run_chunk" in dir(sweep)


def test_design_for_reuses_the_last_design_only_when_its_inputs_are_the_same():
    from dobc_cli.design import compute_design, design_for

    base = make({})
    d0 = design_for(base)
    # A new true plant, the same design sections: the same design, without design_key.
    point = base.model_copy(update={"plant": base.plant.model_copy(update={"mass_scale": 1.2})})
    assert design_for(point) is d0
    # Sections read by design_key changed: designed for them (equal to a fresh design).
    other = make({"controller": {"omega_d": 0.1}})
    d1 = design_for(other)
    assert d1 is not d0
    assert np.array_equal(d1.K, compute_design.__wrapped__(*__import__(
        "dobc_cli.design", fromlist=["design_key"]).design_key(other)).K)
    assert design_for(base) is d0  # the lru cache by value, as before
    # A cleared cache designs again (the disk-cache tests rely on it).
    compute_design.cache_clear()
    again = design_for(base)
    assert again is not d0 and np.array_equal(again.Kob, d0.Kob)
    assert compute_design.cache_info().misses == 1


def test_numeric_datasets_are_the_bytes_h5py_writes():
    """results.h5low.dataset writes numeric arrays through h5py's low-level calls: the file is
    byte for byte the one create_dataset(gzip 4, shuffle) + attrs gives."""
    from dobc_cli.results import h5low

    def high_level(group, name, data, units, columns=None):
        d = group.create_dataset(name, data=np.asarray(data), compression="gzip",
                                 compression_opts=4, shuffle=True)
        d.attrs["units"] = units
        if columns is not None:
            d.attrs["columns"] = ", ".join(columns)

    rng = np.random.default_rng(3)
    arrays = [("a", rng.normal(size=1000), "m", None),
              ("b", rng.normal(size=(1001, 4)), "m/s", ("x", "y", "z", "w")),
              ("c", np.arange(1000, dtype=np.int64), "-", None),
              ("d", (rng.normal(size=900) > 0).astype(np.int8), "-", None),
              ("e", np.full(17, np.nan), "s", None),
              ("f", rng.normal(size=(40, 3)).T, "m", None),  # not C-contiguous
              ("\u00b5", rng.normal(size=5), "\u00b5m", ("\u00e9",))]

    def build(ds) -> bytes:
        buf = io.BytesIO()
        with h5py.File(buf, "w") as f:
            g = f.create_group("runs")
            for name, data, units, columns in arrays:
                ds(g, name, data, units, columns)
        return buf.getvalue()

    assert build(h5low.dataset) == build(high_level)
    assert build(h5low.dataset) == build(h5low.dataset)  # the cached property lists


def test_while_flying_runs_once_and_leaves_the_tables_unchanged(monkeypatch):
    import dobc_cli.montecarlo as mcm

    sc = load_scenario(STRONG, ["seeds=5", "controllers=[dobc, pid]", "expect={}"])
    calls = []
    here = mcm.run_seeds(sc, workers=1, while_flying=lambda: calls.append("here"))
    monkeypatch.setattr(mcm, "POOL_MIN_SAMPLES", 0)
    pooled = mcm.run_seeds(sc, workers=2, while_flying=lambda: calls.append("pool"))
    assert calls == ["here", "pool"]
    for c in ("dobc", "pid"):
        a, b = here.tables[c], pooled.tables[c]
        assert a.status == b.status and a.series_seed == b.series_seed
        for m in metric_names():
            assert np.array_equal(a.metrics[m], b.metrics[m], equal_nan=True), m
        assert np.array_equal(here.runs[c].y, pooled.runs[c].y, equal_nan=True)


def test_run_collects_no_garbage_during_its_start_up_and_again_once_it_flies(tmp_path):
    """``dobc run``: no cyclic collection while it imports, validates and advises (those
    objects live as long as the command), then what start-up made is frozen and the collector
    is back on before the flights. In a process of its own: the state is process-wide."""
    code = f"""
import gc, sys
import dobc_cli.cli.flying as F
import dobc_cli.runner as R
seen = {{}}
advise, run = F._advise, R.run_scenario
def _advise(*a, **k):
    seen["advice"] = gc.isenabled()
    return advise(*a, **k)
def run_scenario(*a, **k):
    seen["flying"] = (gc.isenabled(), gc.get_freeze_count() > 0)
    return run(*a, **k)
F._advise, R.run_scenario = _advise, run_scenario
sys.argv = ["dobc", "run", {str(ROOT / "configs" / "conic.yaml")!r}, "--no-plots",
            "--set", "design.steps=50", "--out", {str(tmp_path / "r")!r}]
from dobc_cli.cli import main
try:
    main()
except SystemExit as e:
    seen["exit"] = e.code
print(seen)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.strip().splitlines()[-1] == "{'advice': False, 'flying': (True, True), 'exit': 0}"
    assert (tmp_path / "r" / "result.h5").is_file()


def test_a_command_called_in_this_process_leaves_its_collector_alone(tmp_path):
    """Only the command line's own process (cli.main) switches the collector off and freezes
    objects: ``dobc run`` called in a test's (or a notebook's) process leaves both as they
    were, also when it fails before flying."""
    import gc

    from typer.testing import CliRunner

    from dobc_cli.cli import app

    frozen = gc.get_freeze_count()
    cfg = str(ROOT / "configs" / "conic.yaml")
    ok = CliRunner().invoke(app, ["run", cfg, "--no-plots", "--set", "design.steps=50",
                                  "--out", str(tmp_path / "r")])
    assert ok.exit_code == 0, ok.output
    bad = CliRunner().invoke(app, ["run", cfg, "--set", "design.steps=-1"])
    assert bad.exit_code == 2
    assert gc.isenabled() and gc.get_freeze_count() == frozen


def test_the_command_lines_state_ends_with_its_call(tmp_path):
    """What a command sets for its Ctrl-C line, and main()'s own-process flag, are context
    variables: back to their defaults once the call returns (nothing leaks into the next
    command of the same process)."""
    from typer.testing import CliRunner

    from dobc_cli.cli import app, common

    cfg = str(ROOT / "configs" / "conic.yaml")
    r = CliRunner().invoke(app, ["run", cfg, "--no-plots", "--set", "design.steps=50",
                                 "--out", str(tmp_path / "r")])
    assert r.exit_code == 0, r.output
    assert common._KEPT.get() == "nothing was written"  # run set it to name its target
    # main() in a process of its own (it freezes the collector's objects as it ends).
    code = ("import sys\nfrom dobc_cli.cli import common, main\n"
            f"sys.argv = ['dobc', 'validate', {cfg!r}]\n"
            "try:\n    main()\nexcept SystemExit as e:\n"
            "    print(e.code, common._OWN_PROCESS.get())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.splitlines()[-1] == "0 False"
