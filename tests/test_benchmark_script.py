"""The benchmark script stays runnable (no timings are asserted: speed is measured by
``experiments/benchmark.py`` itself, never by tests)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "benchmark.py"


def _load():
    import sys

    if "dobc_benchmark" in sys.modules:
        return sys.modules["dobc_benchmark"]
    spec = importlib.util.spec_from_file_location("dobc_benchmark", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    # Registered so that the worker processes can unpickle its functions by name.
    sys.modules["dobc_benchmark"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_flight_figures_compute():
    b = _load()
    out = b.bench_flight(rounds=1, repeat=1, ref_repeat=1)
    assert out["flight_status"] == "ok"
    for k in ("flight_ms", "reference_flight_ms", "ratio", "kernel_ms", "closed_loop_ms"):
        assert out[k] > 0, k


def test_sweep_figures_compute():
    b = _load()
    lean = b.sweep(1, 4, chunk=2)
    assert lean["flights"] == 4 and lean["diverged"] == 0
    real = b.dobc_sweep(1, side=2)
    assert real["points"] == 4 and real["diverged"] == 0 and real["vehicle_s_per_s"] > 0


def test_batch_figures_compute():
    # The keys of issue 25 (batch, batch of one, the full model; ratios of one run).
    b = _load()
    out = b.bench_batch(sizes=(1, 4), repeat=1)
    for k in ("batch_flight_ms", "batch1_flight_ms", "batch_full_flight_ms",
              "single_kernel_ms", "batch_over_single", "batch1_over_single",
              "batch_full_over_single"):
        assert out[k] > 0, k
    assert out["batch_max_abs_diff"] == 0.0  # the one loop body: equal bit for bit


def test_tune_figures_compute():
    import pytest

    pytest.importorskip("optuna")
    b = _load()
    out = b.bench_tune(trials=2)
    assert out["tune_trials"] == 2 and out["tune_trials_per_s"] > 0
    assert out["tune_optuna_overhead"] > 0
