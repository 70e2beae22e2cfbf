"""Benchmark of the fast simulation core (issue 3): one flight, compile time, a sweep, the CLI.

Usage::

    python experiments/benchmark.py [--json FILE] [--quick] [--skip monte-carlo tune plugins]

Everything is measured in one run and printed; ``--json`` also writes the figures to FILE.
``--quick`` uses fewer repetitions and a smaller sweep (for a smoke test, not for the record).

Figures (wall-clock, ``time.perf_counter``):

* ``flight_ms``: one flight, simulation only (``prepare`` + kernel via ``run_loop``), median of
  several runs after a warm-up (``min_ms`` has the minima). ``prepare`` memoises what does not
  change between runs of the same scenario (ZOH of the true plant, gusts, disturbance,
  reference), so this is the cost of a repeated flight; ``flight_fresh_seed_ms`` is the same
  flight with a new disturbance seed each run (new gusts and disturbance: the price of a
  Monte-Carlo over seeds). ``kernel_ms`` is ``run_loop`` on prepared inputs (output allocation
  + the numba kernel), ``closed_loop_ms`` the bare kernel, ``prepare_ms`` the rest,
  ``simulate_ms`` the whole of ``simulate`` (with the ``SimResult``).
* ``reference_flight_ms``: the same flight with the per-step NumPy loop of
  ``dobc_cli.core.oracle`` (``prepare`` + ``run_loop_reference``); ``ratio`` = reference / fast.
* ``compile_s``: first call of the kernel in a fresh interpreter (imports excluded), with the
  on-disk numba cache (``cached``) and with an empty ``NUMBA_CACHE_DIR`` (``cold``, a compile).
* ``sweep_vehicle_s_per_s_{1,2}w``: simulated vehicle-seconds per wall-second over a
  mass x inertia grid of the flight scenario, run by a ``ProcessPoolExecutor`` of 1 and 2
  workers, flights shipped in chunks, the design computed once per distinct design model (in
  the parent, shipped to each worker once). Timed as ``dobc sweep``'s parallel phase
  (``dobc_sweep_vehicle_s_per_s_{1,2}w``, run_sweep's ``compute_seconds``): the kernels loaded
  in the parent before the pool forks, the clock from the pool's creation to its shut-down.
  Diverged flights count only the seconds flown.
  Median of 5 runs, alternating 1 and 2 workers (``best`` in ``sweep_{1,2}w``), on a 60 x 60
  grid (3,600 flights, a parallel phase of 1.5-3 s; until 2026-12-17 a 40 x 40 one, whose
  0.6-0.9 s phase spread by half within one run: 31,800-50,500 vehicle-s/s for the same
  2-worker sweep).
* ``batch_flight_ms`` (batch of 64), ``batch1_flight_ms`` (batches of one, the 64 flights one
  after the other, the mean) per flight beside ``single_kernel_ms`` (``run_loop`` of the same
  64 flights one at a time, the mean), and
  ``batch_full_flight_ms`` / ``full_single_kernel_ms`` with sensors + motors + heading
  (:data:`FULL`); their ratios ``batch_over_single``, ``batch1_over_single``,
  ``batch_full_over_single`` are measured in the same run; ``batch_diverged`` and
  ``batch_full_diverged`` count the diverged flights of the two sets (0: every flight flown).
* ``help_s``: ``dobc --help`` (median of 5); ``run_s``: ``dobc run configs/conic.yaml --out DIR``
  end to end with plots (median of 5); ``cold_run_s``: the same with an empty
  ``NUMBA_CACHE_DIR`` and design cache (one run); ``seeds1000_run_s``: ``dobc run
  configs/wind.yaml --seeds 1000 --no-plots`` (median of 5); a temporary ``name: conic`` file
  stands in when ``configs/conic.yaml`` does not exist (reported in ``run_config``). The
  cold run comes first; then the package's bytecode is compiled (``compileall``) before the
  others: the state of an installed dobc after its first command. Where
  ``PYTHONDONTWRITEBYTECODE`` is set (the development VM) the interpreter would otherwise
  compile every module whose ``.pyc`` is stale or missing again on each run (measured on
  2026-12-17: about 0.1 s of the 1000 seeds with no ``.pyc`` of the package at all; the
  parent imports some 40 % of its 25,000 lines). ``seeds1000_runs_s``: the five runs.
* ``machine`` (CPU, cores, versions, load average before and after, the shares of CPU time
  stolen by the hypervisor and used by other processes during the run) and ``date``.

The machine is shared: other processes inflate wall-clock times, so the load average is
recorded with the figures. Parallelism is by processes, so each process gets one BLAS thread
(``OPENBLAS_NUM_THREADS=1`` etc., set before NumPy is imported, unless already set): with the
default, OpenBLAS' spinning helper threads oversubscribe the cores and two sweep workers are
slower than one.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The flight of the per-flight figures: nonlinear plant, RK4 with the default substeps (4),
#: 900 steps, D = integrator x sinusoid, Dryden wind, a conic spiral with a smooth start.
FLIGHT = {
    "name": "benchmark",
    "plant": {"model": "nonlinear"},
    "design": {"steps": 900},
    "controller": {"disturbance_model": "integrator_sinusoidal"},
    "trajectory": {"type": "conic", "initial_radius": 0.1, "growth_rate": 0.05,
                   "angular_rate": 1.0, "ramp_time": 3.0},
    "wind": {"enabled": True, "altitude": 10, "w20": 3},
}
#: What the full-model batch figure (batch_full_flight_ms) switches on: sensors (noise on
#: position and yaw), motors and the heading frame, with a yaw rate. No sensor delay: one
#: sample of it diverges 63 of these 64 flights (the paper's design; the heading frame cannot
#: model it, design.model.delay), and a figure over flights that stop at 6-15 s of 18 measures
#: when they diverge, not what a flight costs (bench_batch counts the diverged: 0 here).
FULL = {
    "plant": {"model": "nonlinear", "motors": {"time_constant": 0.02}},
    "controller": {"disturbance_model": "integrator", "frame": "heading"},
    "sensors": {"noise": {"position": 0.0005, "yaw": 0.002}},
    "trajectory": {**FLIGHT["trajectory"], "yaw": {"mode": "rate", "value": 0.1}},
}
#: The sweep grid (true plant / design model); every point of it flies the conic without
#: diverging.
SWEEP_MASS = (0.9, 1.3)
SWEEP_INERTIA = (0.9, 1.1)

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

#: Runs of each noisy wall-clock figure (the sweep pools, the CLI runs); their median is the
#: figure. Five since 2026-12-18: with three, one slow burst of the VM moved a median of the
#: 2-worker sweep ratio by 0.3 (1.42-1.88 over eleven runs of the same code, docs/performance.md).
REPEATS = 5

#: Sections ``--skip`` may leave out (the long ones: minutes each in a full run).
SKIPPABLE = ("monte-carlo", "tune", "plugins")

TARGETS = {"flight_ms": 1.8, "sweep_vehicle_s_per_s_2w": 20_000.0, "help_s": 0.3, "run_s": 5.0,
           "sweep_plan_points_per_s": 50_000.0, "batch_flight_ms": 0.25,
           "dobc_over_lean_1w": 0.85, "dobc_over_lean_2w": 1.5, "cold_run_s": 45.0,
           "seeds1000_run_s": 3.0, "batch_over_single": 0.5, "batch1_over_single": 1.1,
           "batch_full_over_single": 0.65}


def flight_scenario(**plant: float):
    """The benchmark scenario, optionally with plant overrides."""
    from dobc_cli.scenario import Scenario

    data = json.loads(json.dumps(FLIGHT))
    data["plant"].update(plant)
    return Scenario.model_validate(data)


def timed(fn, repeat: int, warmup: int = 1) -> list[float]:
    """Wall times [s] of ``repeat`` calls of ``fn`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def ms(times: list[float]) -> float:
    return 1e3 * statistics.median(times)


# --------------------------------------------------------------------------------------------
# One flight
# --------------------------------------------------------------------------------------------


def bench_flight(rounds: int, repeat: int, ref_repeat: int) -> dict:
    """Per-flight figures [ms]: median (and minimum) over ``rounds`` x ``repeat`` calls.

    The figures are measured round-robin (each round times every figure ``repeat`` times), so
    that a burst of load from other processes inflates all of them alike.
    """
    import numpy as np

    from dobc_cli.core.oracle import run_loop_reference
    from dobc_cli.core.simulation import (
        allocate_extra,
        closed_loop,
        kernel_args,
        prepare,
        run_loop,
        simulate,
    )
    from dobc_cli.design import design_for

    sc = flight_scenario()
    design = design_for(sc)
    res = simulate(sc, design)
    print(f"flight scenario: nonlinear, substeps {sc.plant.substeps}, {sc.design.n_steps} steps,"
          f" D = {sc.controller.disturbance_model}, wind on, {sc.trajectory.type} "
          f"(ramp {sc.trajectory.ramp_time:g} s): status {res.status}"
          + (f" ({res.diverged_reason})" if res.status != "ok" else ""))
    if res.status != "ok":
        raise SystemExit("the benchmark flight diverged; fix FLIGHT")
    inp = prepare(sc, design)
    # The bare kernel on preallocated outputs (rewritten in place each call).
    n, nx = inp.v.shape[0], inp.A.shape[0]
    bufs = [np.full((n + 1, 12), np.nan), np.full((n + 1, nx), np.nan),
            np.full((n + 1, 4), np.nan), np.full((n, 4), np.nan), np.full((n, 4), np.nan)]
    bufs[0][0], bufs[1][0] = inp.x0, inp.xhat0
    args = kernel_args(inp, *bufs, *allocate_extra(inp))
    # New gusts and disturbance each run: the memoised parts of prepare() miss.
    seeds = iter(range(1000, 1_000_000))

    def fresh() -> None:
        s = sc.model_copy(update={"disturbance": sc.disturbance.model_copy(
            update={"seed": next(seeds)})})
        run_loop(prepare(s, design))

    figures = {
        "flight_ms": lambda: run_loop(prepare(sc, design)),
        "prepare_ms": lambda: prepare(sc, design),
        "kernel_ms": lambda: run_loop(inp),
        "closed_loop_ms": lambda: closed_loop(*args),
        "simulate_ms": lambda: simulate(sc, design),
        "flight_fresh_seed_ms": fresh,
    }
    times: dict[str, list[float]] = {k: [] for k in figures}
    for _ in range(rounds):
        for name, fn in figures.items():
            times[name] += timed(fn, repeat)
    out: dict = {"flight_status": res.status}
    for name, t in times.items():
        out[name] = ms(t)
    out["min_ms"] = {name: 1e3 * min(t) for name, t in times.items()}
    out["reference_flight_ms"] = ms(timed(lambda: run_loop_reference(prepare(sc, design)),
                                          ref_repeat, warmup=0))
    out["ratio"] = out["reference_flight_ms"] / out["flight_ms"]
    out["flight_repeats"] = rounds * repeat
    out["reference_repeats"] = ref_repeat
    return out


# --------------------------------------------------------------------------------------------
# Compile / cache load in a fresh interpreter
# --------------------------------------------------------------------------------------------

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from dobc_cli.design import design_for
from dobc_cli.scenario import Scenario
from dobc_cli.core.simulation import prepare, run_loop
t1 = time.perf_counter()
sc = Scenario.model_validate(json.loads(sys.argv[1]))
inp = prepare(sc, design_for(sc))
t2 = time.perf_counter()
run_loop(inp)
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_call_s": t3 - t2}))
"""


def _child(env: dict) -> dict:
    """Time the first kernel call in a fresh interpreter (the benchmark flight)."""
    proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(FLIGHT)], env=env,
                          capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def bench_compile(repeat: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    _child(env)  # make sure the on-disk cache is there
    cached = [_child(env) for _ in range(repeat)]
    cold = []
    for _ in range(max(1, repeat // 2)):
        with tempfile.TemporaryDirectory() as d:
            cold.append(_child({**env, "NUMBA_CACHE_DIR": d}))
    return {
        "compile_s": {
            "cached": statistics.median(c["first_call_s"] for c in cached),
            "cold": statistics.median(c["first_call_s"] for c in cold),
        },
        "import_simulate_s": statistics.median(c["import_s"] for c in cached),
    }


# --------------------------------------------------------------------------------------------
# Lean sweep: the core alone in a process pool (dobc_sweep below times the product's own)
# --------------------------------------------------------------------------------------------

_WORKER: dict = {}


def _init_worker(base, designs: dict) -> None:
    _WORKER["base"] = base
    _WORKER["designs"] = designs


def _run_chunk(chunk: tuple) -> list[tuple[str, float, float]]:
    """Fly one chunk: (design key, [(mass_scale, inertia_scale), ...]) -> per-flight summary."""
    import numpy as np

    from dobc_cli.core.simulation import simulate

    key, points = chunk
    base, design = _WORKER["base"], _WORKER["designs"][key]
    out = []
    for mass, inertia in points:
        plant = base.plant.model_copy(update={"mass_scale": mass, "inertia_scale": inertia})
        res = simulate(base.model_copy(update={"plant": plant}), design)
        flown = base.duration if res.status == "ok" else res.diverged_at
        e = res.y[:, :3] - res.r[:, :3]
        rmse = float(np.sqrt(np.nanmean(np.sum(e * e, axis=1))))
        out.append((res.status, flown, rmse))
    return out


def sweep(workers: int, n_flights: int, chunk: int) -> dict:
    import numpy as np

    from dobc_cli.design import design_for, design_key

    base = flight_scenario()
    side = int(round(n_flights ** 0.5))
    grid = [(float(m), float(i)) for m in np.linspace(*SWEEP_MASS, side)
            for i in np.linspace(*SWEEP_INERTIA, side)]
    # One design per distinct design model: here the grid varies the true plant only.
    designs = {}
    for m, i in grid[:1]:
        sc = base.model_copy(update={"plant": base.plant.model_copy(
            update={"mass_scale": m, "inertia_scale": i})})
        designs.setdefault(design_key(sc), design_for(sc))
    key = next(iter(designs))
    chunks = [(key, grid[k:k + chunk]) for k in range(0, len(grid), chunk)]
    # Timed as dobc_sweep's compute_seconds is: the kernels loaded in the parent before the
    # pool forks (dobc's sweep.driver.warm_up does the same; the forked workers inherit them),
    # then the clock runs from the pool's creation through every chunk to its shut-down.
    # (It used to start after two warm-up chunks per worker and stop before the shut-down:
    # the lean pool's start-up, its first chunks' cold caches and its shut-down were not
    # counted, dobc's were.)
    import multiprocessing as mp

    _init_worker(base, designs)
    _run_chunk((key, grid[:1]))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork"),
                             initializer=_init_worker, initargs=(base, designs)) as pool:
        results = [r for part in pool.map(_run_chunk, chunks) for r in part]
    t2 = time.perf_counter()
    flown = sum(r[1] for r in results)
    return {
        "workers": workers,
        "flights": len(results),
        "chunk": chunk,
        "diverged": sum(r[0] != "ok" for r in results),
        "vehicle_s": flown,
        "wall_s": t2 - t0,
        "vehicle_s_per_s": flown / (t2 - t0),
        "ms_per_flight_per_worker": 1e3 * (t2 - t0) * workers / len(results),
        "designs": len(designs),
    }


def dobc_sweep(workers: int, side: int) -> dict:
    """The product's own ``dobc sweep`` path (dobc_cli.sweep.run_sweep) on a side x side grid
    of true mass x inertia around the benchmark flight: journal, HDF5 and CSV written, no
    plots. The rate counts the parallel phase (pool start-up, chunks, shut-down)."""
    from dobc_cli.sweep import run_sweep

    sc = _grid_scenario(side, side)
    with tempfile.TemporaryDirectory() as tmp:
        o = run_sweep(sc, out_dir=Path(tmp) / "sw", workers=workers, plots=False)
    flown = o.counts.get("ok", 0) * sc.duration
    return {"workers": workers, "points": o.n_points, "diverged": o.counts.get("diverged", 0),
            "compute_s": o.compute_seconds, "total_s": o.total_seconds,
            "vehicle_s_per_s": flown / o.compute_seconds,
            "points_per_s": o.n_points / o.compute_seconds}


# --------------------------------------------------------------------------------------------
# Planning, the batched core, a Monte Carlo on Dask and on the local pool (issue 11)
# --------------------------------------------------------------------------------------------


def _grid_scenario(side_a: int, side_b: int, seeds: int = 1):
    from dobc_cli.scenario import Scenario

    data = json.loads(json.dumps(FLIGHT))
    data["sweep"] = {"seeds": seeds, "parameters": [
        {"path": "plant.mass_scale", "range": {"start": SWEEP_MASS[0], "stop": SWEEP_MASS[1],
                                               "num": side_a}},
        {"path": "plant.inertia_scale", "range": {"start": SWEEP_INERTIA[0],
                                                  "stop": SWEEP_INERTIA[1], "num": side_b}}]}
    return Scenario.model_validate(data)


def bench_plan(side: int) -> dict:
    """Expansion and validation of a side x side grid (``dobc validate``'s plan step)."""
    from dobc_cli.sweep import expand

    sc = _grid_scenario(side, side)
    expand(sc)  # the design is computed (and cached) once
    t = time.perf_counter()
    plan, _ = expand(sc)
    dt = time.perf_counter() - t
    return {"plan_points": plan.n_points, "plan_s": dt,
            "sweep_plan_points_per_s": plan.n_points / dt}


def bench_batch(sizes: tuple[int, ...], repeat: int) -> dict:
    """The batched kernel (dobc_cli.core.batch.run_batch) on prepared flights of new seeds, per
    flight [ms], beside the single-flight kernel (run_loop) on the same inputs; and the largest
    difference between the two (every array of every flight)."""
    import numpy as np

    from dobc_cli.core.batch import batch_metrics, run_batch
    from dobc_cli.core.simulation import prepare, run_loop
    from dobc_cli.design import design_for

    sc = flight_scenario()
    design = design_for(sc)
    n = max(sizes)
    inputs = [prepare(sc.model_copy(update={"disturbance": sc.disturbance.model_copy(
        update={"seed": 5000 + k})}), design) for k in range(n)]
    out: dict = {"batch_ms_per_flight": {}, "batch_stages_ms_per_flight": {}}
    best: dict[int, dict[str, float]] = {}
    single: list[float] = []
    for b in sizes:
        run_batch(inputs[:b])
    run_loop(inputs[0])
    # Round-robin (every batch size, then single flights, per round; the least of each):
    # a burst of load from the other processes on the machine hits all of them alike.
    for _ in range(repeat):
        for b in sizes:
            st: dict[str, float] = {}
            if b == 1:
                # Batches of one are measured as the single flight is: the same flights one
                # after the other, the mean (one call right after a batch of 64 meets caches
                # that batch's 25 MB has flushed, which the single flight's loop does not).
                for inp in inputs:
                    s1: dict[str, float] = {}
                    run_batch([inp], timings=s1)
                    for k, v in s1.items():
                        st[k] = st.get(k, 0.0) + v / n
            else:
                run_batch(inputs[:b], timings=st)
            if b not in best or sum(st.values()) < sum(best[b].values()):
                best[b] = st
        # The same flights one at a time (a mean over the batch's own flights).
        t = time.perf_counter()
        for inp in inputs:
            run_loop(inp)
        single.append((time.perf_counter() - t) / n)
    for b in sizes:
        out["batch_ms_per_flight"][str(b)] = 1e3 * sum(best[b].values()) / b
        out["batch_stages_ms_per_flight"][str(b)] = {k: 1e3 * v / b for k, v in best[b].items()}
    out["single_kernel_ms"] = 1e3 * min(single)
    res = run_batch(inputs)
    worst = 0.0
    for k, inp in enumerate(inputs):
        x, xh, y, u, vh, _, _ = run_loop(inp)
        for a, c in ((x, res.x[k]), (xh, res.x_hat[k]), (y, res.y[k]), (u, res.u[k]),
                     (vh, res.v_hat[k])):
            worst = max(worst, float(np.nanmax(np.abs(a - c))))
    out["batch_max_abs_diff"] = worst
    tail = 0.5 * sc.duration
    out["batch_metrics_ms_per_flight"] = 1e3 * min(timed(
        lambda: batch_metrics(res, tail, sc.metrics.convergence_band), repeat)) / n
    out["batch_flight_ms"] = out["batch_ms_per_flight"][str(n)]
    out["batch1_flight_ms"] = out["batch_ms_per_flight"]["1"]
    # Sensors (noise, one sample of delay), motors and the heading frame on, batch of n.
    full = flight_scenario()
    full = full.model_validate({**full.model_dump(mode="json", exclude_none=True), **FULL})
    fdesign = design_for(full)
    finputs = [prepare(full.model_copy(update={"disturbance": full.disturbance.model_copy(
        update={"seed": 6000 + k})}), fdesign) for k in range(n)]
    out["batch_full_diverged"] = int(run_batch(finputs).status.sum())
    out["batch_diverged"] = int(res.status.sum())
    run_loop(finputs[0])
    fb, fs = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        run_batch(finputs)
        fb.append((time.perf_counter() - t) / n)
        t = time.perf_counter()
        for inp in finputs:
            run_loop(inp)
        fs.append((time.perf_counter() - t) / n)
    out["batch_full_flight_ms"] = 1e3 * min(fb)
    out["full_single_kernel_ms"] = 1e3 * min(fs)
    # The ratios of issue 25, measured in this run (the single flight: the kernel alone).
    out["batch_over_single"] = out["batch_flight_ms"] / out["single_kernel_ms"]
    out["batch1_over_single"] = out["batch1_flight_ms"] / out["single_kernel_ms"]
    out["batch_full_over_single"] = out["batch_full_flight_ms"] / out["full_single_kernel_ms"]
    return out


def monte_carlo(n_points: int, workers: int, dask: bool) -> dict:
    """``dobc sweep`` of a Monte Carlo: the benchmark flight over ``n_points`` seeds (new gusts
    and disturbance per point), on the local pool or on a local Dask cluster (``workers``
    single-threaded worker processes, started before the clock)."""
    from dobc_cli.scenario import Scenario
    from dobc_cli.sweep import run_sweep

    data = json.loads(json.dumps(FLIGHT))
    data["sweep"] = {"seeds": n_points, "parameters": [
        {"path": "plant.mass_scale", "values": [1.0]}]}
    sc = Scenario.model_validate(data)
    with tempfile.TemporaryDirectory() as tmp:
        if dask:
            from distributed import LocalCluster

            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None, host="127.0.0.1",
                              local_directory=str(Path(tmp) / "scratch")) as cluster:
                o = run_sweep(sc, out_dir=Path(tmp) / "mc", scheduler=cluster.scheduler_address,
                              plots=False)
        else:
            o = run_sweep(sc, out_dir=Path(tmp) / "mc", workers=workers, plots=False)
    flown = o.counts.get("ok", 0) * sc.duration
    return {"points": o.n_points, "workers": o.workers, "executor": o.executor,
            "diverged": o.counts.get("diverged", 0), "failed": o.counts.get("failed", 0),
            "compute_s": o.compute_seconds, "total_s": o.total_seconds,
            "vehicle_s_per_s": flown / o.compute_seconds,
            "points_per_s": o.n_points / o.compute_seconds}


# --------------------------------------------------------------------------------------------
# The command line
# --------------------------------------------------------------------------------------------


def _dobc() -> str:
    exe = Path(sys.executable).with_name("dobc")
    return str(exe) if exe.exists() else (shutil.which("dobc") or "dobc")


def bench_cli(help_repeat: int, run_repeat: int) -> dict:
    import compileall

    dobc = _dobc()
    config = ROOT / "configs" / "conic.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        note = str(config.relative_to(ROOT))
        if not config.exists():
            config = Path(tmp) / "conic.yaml"
            config.write_text("name: conic\n")
            note = "temporary file 'name: conic' (configs/conic.yaml does not exist)"

        def run(args: list[str], out: str, env: dict | None = None) -> float:
            t = time.perf_counter()
            proc = subprocess.run([dobc, "run", *args, "--out", str(Path(tmp) / out)],
                                  capture_output=True, text=True, cwd=ROOT, env=env)
            dt = time.perf_counter() - t
            if proc.returncode not in (0, 3):
                raise SystemExit(f"dobc run {' '.join(args)} failed ({proc.returncode}): "
                                 f"{proc.stderr}")
            return dt

        # The first run after an install, first: an empty numba cache and design cache, and
        # the package's bytecode as the checkout has it (none in a fresh clone).
        cold = run([str(config)], "cold", {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "nb"),
                                           "XDG_CACHE_HOME": str(Path(tmp) / "xdg")})
        compileall.compile_dir(str(ROOT / "dobc_cli"), quiet=1)  # see the module docstring
        help_times = []
        for _ in range(help_repeat):
            t = time.perf_counter()
            subprocess.run([dobc, "--help"], check=True, capture_output=True, cwd=ROOT)
            help_times.append(time.perf_counter() - t)
        run_times = [run([str(config)], f"o{k}") for k in range(run_repeat)]
        wind = str(ROOT / "configs" / "wind.yaml")
        seeds = [run([wind, "--seeds", "1000", "--no-plots"], f"s{k}")
                 for k in range(run_repeat)]
    return {"help_s": statistics.median(help_times), "run_s": statistics.median(run_times),
            "cold_run_s": cold, "seeds1000_run_s": statistics.median(seeds),
            "seeds1000_runs_s": seeds, "run_config": note, "help_repeats": help_repeat,
            "run_repeats": run_repeat}


def _cpu_jiffies() -> list[int] | None:
    """CPU time counters of /proc/stat: user nice system idle iowait irq softirq steal."""
    try:
        return [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    except (OSError, ValueError):
        return None


def machine() -> dict:
    import numba
    import numpy as np
    import scipy

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = os.cpu_count()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else cores
    return {"cpu": cpu, "cores": cores, "usable_cores": usable,
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "scipy": scipy.__version__,
            "platform": platform.platform()}


def bench_tune(trials: int) -> dict:
    """``tune_trials_per_s``: trials of configs/tune_dobc_wind.yaml (20 wind realisations each,
    with its plant and wind draws) per second of ``run_tune`` in one process, and optuna's own
    share: its time (ask, sample, tell, journal) over the trials' flight time (target <= 5 %)."""
    from dobc_cli.scenario import load_with_source
    from dobc_cli.tune import run_tune

    sc, src = load_with_source(ROOT / "configs" / "tune_dobc_wind.yaml")
    sc = sc.with_values({"tune.validation_seeds": None})
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = run_tune(sc, src, out_dir=Path(d) / "tune", trials=trials, plots=False)
        wall = time.perf_counter() - t0
    n = res.n_trials
    out = {"tune_trials": n, "tune_trials_per_s": n / (res.optuna_s + res.evaluate_s),
           "tune_wall_s": wall, "tune_trial_ms": 1e3 * res.evaluate_s / n,
           "tune_optuna_ms_per_trial": 1e3 * res.optuna_s / n,
           "tune_optuna_overhead": res.overhead, "tune_counts": res.counts}
    print(f"  dobc tune (tune_dobc_wind, 20 seeds a trial): {out['tune_trials_per_s']:.2f} "
          f"trials/s; a trial {out['tune_trial_ms']:.0f} ms of flights, optuna "
          f"{out['tune_optuna_ms_per_trial']:.1f} ms = {res.overhead:.1%} ({n} trials: "
          f"{res.counts})")
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="also write the figures to this file")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, smaller sweep")
    ap.add_argument("--skip", nargs="+", default=[], choices=SKIPPABLE,
                    help="leave out these sections (their keys are null in the JSON)")
    a = ap.parse_args(argv)
    if "numpy" not in sys.modules:
        for var in BLAS_THREAD_VARS:
            os.environ.setdefault(var, "1")
    q = a.quick
    load0, jiffies0 = os.getloadavg(), _cpu_jiffies()
    t0 = os.times()
    cpu0 = t0.user + t0.system + t0.children_user + t0.children_system
    out: dict = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                 "quick": q}
    out.update(bench_flight(rounds=2 if q else 6, repeat=3 if q else 8,
                            ref_repeat=1 if q else 3))
    mins = out["min_ms"]
    print(f"  flight (prepare + kernel) {out['flight_ms']:.3f} ms (min {mins['flight_ms']:.3f})"
          f"   kernel {out['kernel_ms']:.3f} ms (bare closed_loop {out['closed_loop_ms']:.3f})"
          f"   prepare {out['prepare_ms']:.3f} ms   simulate {out['simulate_ms']:.3f} ms"
          f"   fresh seed {out['flight_fresh_seed_ms']:.3f} ms   [medians]")
    print(f"  reference (NumPy loop) {out['reference_flight_ms']:.1f} ms   ratio "
          f"{out['ratio']:.0f}x")
    out.update(bench_compile(repeat=1 if q else 3))
    print(f"  first call: cached {out['compile_s']['cached']:.2f} s, cold compile "
          f"{out['compile_s']['cold']:.2f} s (import of dobc_cli.core.simulation "
          f"{out['import_simulate_s']:.2f} s)")
    out.update(bench_plan(side=100 if q else 1000))
    print(f"  plan of a {out['plan_points']:,}-point grid: {out['plan_s']:.2f} s = "
          f"{out['sweep_plan_points_per_s']:,.0f} points/s")
    out.update(bench_batch(sizes=(1, 8, 64) if not q else (1, 8), repeat=2 if q else 9))
    bm = out["batch_ms_per_flight"]
    print("  batched kernel, ms per flight by batch size: "
          + ", ".join(f"{k}: {v:.3f}" for k, v in bm.items())
          + f" (kernel alone at {max(bm, key=int)}: "
          f"{out['batch_stages_ms_per_flight'][max(bm, key=int)]['kernel']:.3f} ms;"
          f" single-flight kernel {out['single_kernel_ms']:.3f} ms; largest difference "
          f"{out['batch_max_abs_diff']:.1e}; batch metrics {out['batch_metrics_ms_per_flight']:.3f}"
          " ms a flight)")
    print(f"  ratios to the single flight: batch {out['batch_over_single']:.2f}, batch 1 "
          f"{out['batch1_over_single']:.2f}, sensors + motors + heading batch "
          f"{out['batch_full_over_single']:.2f} ({out['batch_full_flight_ms']:.3f} / "
          f"{out['full_single_kernel_ms']:.3f} ms)")
    side = 12 if q else 60
    n_flights = side * side
    runs: dict[int, list[dict]] = {1: [], 2: []}
    real: dict[int, list[dict]] = {1: [], 2: []}
    # Alternate lean pool and dobc sweep, 1 and 2 workers, within each repetition: load bursts
    # from the other processes hit all four alike (their ratio is the figure).
    for _ in range(1 if q else REPEATS):
        for w in runs:
            runs[w].append(sweep(w, n_flights, chunk=10 if q else 20))
            real[w].append(dobc_sweep(w, side=side))
    for w, rs in runs.items():
        rates = [r["vehicle_s_per_s"] for r in rs]
        s = rs[rates.index(statistics.median_low(rates))]
        out[f"sweep_vehicle_s_per_s_{w}w"] = statistics.median(rates)
        out[f"sweep_{w}w"] = {**s, "vehicle_s_per_s_runs": rates, "best": max(rates)}
        print(f"  sweep {w} worker(s): {s['flights']} flights ({s['diverged']} diverged), "
              f"{out[f'sweep_vehicle_s_per_s_{w}w']:,.0f} vehicle-s/s median of {len(rs)} "
              f"(best {max(rates):,.0f}; {s['ms_per_flight_per_worker']:.2f} ms/flight/worker;"
              " pool start-up and shut-down counted, as dobc sweep's)")
    for w, rs in real.items():
        rates = [r["vehicle_s_per_s"] for r in rs]
        s = rs[rates.index(statistics.median_low(rates))]
        out[f"dobc_sweep_vehicle_s_per_s_{w}w"] = statistics.median(rates)
        out[f"dobc_sweep_{w}w"] = {**s, "vehicle_s_per_s_runs": rates}
        print(f"  dobc sweep {w} worker(s): {s['points']} points, "
              f"{out[f'dobc_sweep_vehicle_s_per_s_{w}w']:,.0f} vehicle-s/s median of {len(rs)}"
              f" ({s['points_per_s']:,.0f} points/s; parallel phase {s['compute_s']:.2f} s, "
              f"whole command {s['total_s']:.2f} s)")
    out["lean_pool_vehicle_s_per_s_1w"] = out["sweep_vehicle_s_per_s_1w"]
    out["lean_pool_vehicle_s_per_s_2w"] = out["sweep_vehicle_s_per_s_2w"]
    for w in (1, 2):  # the median of the ratios of adjacent runs
        out[f"dobc_over_lean_{w}w"] = statistics.median(
            d["vehicle_s_per_s"] / lean["vehicle_s_per_s"]
            for d, lean in zip(real[w], runs[w], strict=True))
    print(f"  dobc sweep / lean pool: {out['dobc_over_lean_1w']:.2f} (1 worker), "
          f"{out['dobc_over_lean_2w']:.2f} (2 workers)")
    n_mc = 2_000 if q else 100_000
    try:
        if "monte-carlo" in a.skip:
            raise ImportError
        import distributed  # noqa: F401
    except ImportError:
        out["monte_carlo_dask_2w"] = None
        out["dask_vehicle_s_per_s_2w"] = None
    else:
        out["monte_carlo_dask_2w"] = monte_carlo(n_mc, 2, dask=True)
        out["dask_vehicle_s_per_s_2w"] = out["monte_carlo_dask_2w"]["vehicle_s_per_s"]
    out["monte_carlo_local_2w"] = (None if "monte-carlo" in a.skip
                                   else monte_carlo(n_mc, 2, dask=False))
    out["local_mc_vehicle_s_per_s_2w"] = (out["monte_carlo_local_2w"] or {}).get(
        "vehicle_s_per_s")
    for k in ("monte_carlo_local_2w", "monte_carlo_dask_2w"):
        r = out[k]
        if r:
            print(f"  Monte Carlo {r['points']:,} seeds, {r['executor']}, {r['workers']} "
                  f"worker(s): {r['vehicle_s_per_s']:,.0f} vehicle-s/s ({r['points_per_s']:,.0f}"
                  f" points/s; {r['compute_s']:.1f} s; {r['failed']} failed)")
    out.update(bench_cli(help_repeat=3 if q else 5, run_repeat=1 if q else REPEATS))
    print(f"  dobc --help {out['help_s']:.3f} s   dobc run {out['run_s']:.2f} s "
          f"({out['run_config']}; cold cache {out['cold_run_s']:.1f} s)   dobc run "
          f"configs/wind.yaml --seeds 1000 --no-plots {out['seeds1000_run_s']:.2f} s")
    if "tune" not in a.skip:
        out.update(bench_tune(trials=5 if q else 40))
    out["machine"] = machine()
    out["machine"]["loadavg_before"] = load0
    out["machine"]["loadavg_after"] = os.getloadavg()
    out["machine"]["blas_threads"] = {v: os.environ.get(v) for v in BLAS_THREAD_VARS}
    jiffies1 = _cpu_jiffies()
    if jiffies0 and jiffies1:
        d = [b - a for a, b in zip(jiffies0, jiffies1, strict=True)]
        total = max(1, sum(d))
        # Share of CPU time the hypervisor gave to other guests while this ran (a VM's 'steal'),
        # and the share used by processes other than this benchmark and its children.
        out["machine"]["steal_fraction"] = d[7] / total
        tick = os.sysconf("SC_CLK_TCK")
        t = os.times()
        ours = (t.user + t.system + t.children_user + t.children_system - cpu0) * tick
        busy = total - d[3] - d[4] - d[7]
        out["machine"]["other_processes_cpu_fraction"] = max(0.0, busy - ours) / total
    if "plugins" not in a.skip:
        out.update(bench_plugins(repeat=3 if q else 15))
    out["skipped"] = list(a.skip)
    at_least = ("sweep", "dobc_over")  # rates and their ratios; the rest at most
    out["targets"] = {k: {"target": v, "value": out[k],
                          "met": out[k] >= v if k.startswith(at_least) else out[k] <= v}
                      for k, v in TARGETS.items()}
    print(json.dumps(out, indent=2))
    if a.json:
        a.json.write_text(json.dumps(out, indent=2) + "\n")
    return out


def bench_plugins(repeat: int) -> dict:
    """The plug-in harness (docs/plugins.md), on the benchmark flight at hover (900 steps, no
    input disturbance, the wind on), flown by ``dobc_cli.plugins.fly``:

    * ``plugin_trivial_flight_ms``: experiments/plugins/hover_thrust.py (wall clock, median;
      ``_min_ms`` the fastest run; ``_cpu_ms`` the median CPU time of this process,
      ``time.process_time``, blind to the other processes of a shared machine);
    * ``plugin_harness_us_per_step``: that flight's CPU time less its ``step`` calls', per
      step -- the harness's own overhead (observation, wrench checks, the compiled plant
      step); ``plugin_harness_wall_us_per_step`` the same by the wall clock;
    * ``plugin_se3_flight_ms``: the SE(3) plug-in on the benchmark flight, and
      ``plugin_pid_flight_ms`` the built-in PID's beside it;
    * ``plugin_compiled_flight_ms``: the compiled path (experiments/plugins/pid_jit.py, the
      PID's law as a numba-jitted step), ``plugin_compiled_over_pid`` its ratio to the
      built-in PID's flight in CPU time (target <= 2). Medians.
    """
    import importlib.util

    from dobc_cli.design import design_for
    from dobc_cli.plugins import Observation, fly
    from dobc_cli.scenario import Scenario

    path = ROOT / "experiments" / "plugins" / "hover_thrust.py"
    data = json.loads(json.dumps(FLIGHT))
    data.update(trajectory={"type": "hover"}, disturbance={"intensity": [0, 0, 0, 0]},
                controllers=[{"plugin": f"{path}:HoverThrust", "name": "trivial"}])
    sc = Scenario.model_validate(data)
    design = design_for(sc)
    n = sc.design.n_steps
    flight = timed(lambda: fly(sc, design, "trivial"), repeat)
    status = fly(sc, design, "trivial").status

    def cpu(fn, k: int) -> float:  # median CPU time of this process [ms]: blind to the load
        out = []
        for _ in range(k):
            t = time.process_time()
            fn()
            out.append(time.process_time() - t)
        return 1e3 * statistics.median(out)
    spec = importlib.util.spec_from_file_location("bench_hover_thrust", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ctrl = mod.HoverThrust()
    ctrl.reset(type("Ctx", (), {"mass": 0.5, "g": 9.81})())
    import numpy as np

    row = np.zeros(4)

    def steps() -> None:
        for k in range(n):
            ctrl.step(Observation(0.0, k, row, row, row, row, row))

    bare = timed(steps, repeat)
    flight_cpu = cpu(lambda: fly(sc, design, "trivial"), 3 * repeat)
    bare_cpu = cpu(steps, 3 * repeat)
    base = json.loads(json.dumps(FLIGHT))
    base["controllers"] = ["pid", {"plugin": "se3", "name": "se3"}]
    sc3 = Scenario.model_validate(base)
    d3 = design_for(sc3)
    base["controllers"] = ["pid", {"plugin": f"{path.parent / 'pid_jit.py'}:CompiledPID",
                                   "name": "pid_jit"}]
    scj = Scenario.model_validate(base)
    fly(scj, d3, "pid_jit")  # compiles the compiled path (once per process)
    compiled = ms(timed(lambda: fly(scj, d3, "pid_jit"), repeat))
    pid_ms = ms(timed(lambda: fly(sc3, d3, "pid"), repeat))
    ratio = (cpu(lambda: fly(scj, d3, "pid_jit"), 3 * repeat)
             / cpu(lambda: fly(sc3, d3, "pid"), 3 * repeat))
    return {"plugin_compiled_flight_ms": compiled, "plugin_compiled_over_pid": ratio,
            "plugin_trivial_flight_ms": ms(flight), "plugin_trivial_status": status,
            "plugin_trivial_flight_min_ms": 1e3 * min(flight),
            "plugin_trivial_flight_cpu_ms": flight_cpu,
            "plugin_harness_us_per_step": 1e3 * (flight_cpu - bare_cpu) / n,
            "plugin_harness_wall_us_per_step": 1e3 * (ms(flight) - ms(bare)) / n,
            "plugin_se3_flight_ms": ms(timed(lambda: fly(sc3, d3, "se3"), max(1, repeat // 3))),
            "plugin_pid_flight_ms": pid_ms}


if __name__ == "__main__":
    main()
