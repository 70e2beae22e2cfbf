"""Shared fixtures: scenarios built from plain dicts (no files unless a test needs one).

The suite runs on every core (``-n auto`` in pyproject.toml, pytest-xdist): before the workers
start, the controller compiles the simulation kernels into the numba cache once (what ``dobc
warmup`` does), so that on a fresh clone the workers load them instead of compiling the same
kernels twice at the same time. ``pytest -n 0`` runs in one process (for a few tests, or
``--pdb``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

# One OpenBLAS thread in the test processes (and the processes they start), as in every dobc
# command (dobc_cli/cli/common.py): set before NumPy loads OpenBLAS. The tests do thousands of
# factorisations of matrices of a few dozen rows (designs, the advisor, the oracles), where a
# second thread only spins, on the core the other xdist worker needs.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import matplotlib  # noqa: E402
import pytest  # noqa: E402

matplotlib.use("Agg")
# Tests write nothing outside tmp_path: the on-disk design cache is off (subprocesses inherit
# this); tests/test_design.py turns it on in a temporary directory.
os.environ["DOBC_DESIGN_CACHE"] = "0"

from dobc_cli.scenario import Scenario  # noqa: E402

#: At most this many workers for ``-n auto``: each worker holds the compiled kernels and
#: some tests start processes of their own (Dask clusters, sweeps), so more cost memory for
#: little gain.
MAX_WORKERS = 8
#: Files whose tests start processes that compile, fly long flights or start clusters: their
#: tests are handed out first, so that no worker is left with one of them at the end.
SLOW_FIRST = ("test_compile.py", "test_faults.py", "test_tune.py", "test_sweep.py")


def make(data: dict | None = None) -> Scenario:
    """Validate a scenario dict (the paper preset when empty)."""
    return Scenario.model_validate(data or {})


@pytest.fixture
def paper() -> Scenario:
    return make()


@pytest.fixture(scope="session")
def _session_cache_home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An XDG cache home kept for the session (one per worker): its ``dobc/numba`` and
    ``matplotlib`` link to the caches in use, so that a process pointed at it loads the
    compiled kernels and the font list instead of building them again."""
    import matplotlib

    from dobc_cli.core.compiled import cache_root

    home = tmp_path_factory.mktemp("cache-home")
    root = cache_root()
    root.mkdir(parents=True, exist_ok=True)
    (home / "dobc").mkdir()
    (home / "dobc" / "numba").symlink_to(root, target_is_directory=True)
    (home / "matplotlib").symlink_to(matplotlib.get_cachedir(), target_is_directory=True)
    return home


@pytest.fixture
def design_cache(_session_cache_home: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The on-disk design cache on (the default outside the tests), in a directory kept for the
    session: for tests of something else that start many ``dobc`` processes on the same few
    scenarios; each design is computed once per session instead of once per process, and a
    process that loads its design does not import python-control (about 3 s of each short
    ``dobc run``). The processes inherit it; returns the cache home."""
    monkeypatch.setenv("DOBC_DESIGN_CACHE", "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(_session_cache_home))
    seed_design(make())
    return _session_cache_home


def seed_design(scenario: Scenario) -> None:
    """Put a scenario's design in the on-disk design cache that :func:`design_cache` turned on,
    computed in this process (where it is most often in memory already), so that not even the
    first ``dobc`` process of the session imports python-control to design it."""
    from dobc_cli.design import _cache_file, _store, design_for, design_key

    path = _cache_file(*design_key(scenario))
    if path is not None and not path.exists():
        _store(path, design_for(scenario))


@pytest.fixture(scope="session")
def dask_cluster(tmp_path_factory: pytest.TempPathFactory):
    """One local Dask cluster (two worker processes, one thread each) for the session: the
    tests that send work to a scheduler share it instead of starting two processes each (a few
    seconds of imports per process). Tests that use it are marked ``xdist_group("dask")`` and
    ``leaves_threads`` (the client's threads), so that they run in one worker, last."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address="127.0.0.1:0", host="127.0.0.1",
                                  local_directory=str(tmp_path_factory.mktemp("dask-scratch"))
                                  ) as cluster:
        yield cluster


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto``: the cores this process may run on (its CPU affinity, i.e. what a CI
    container grants), not xdist's default of physical cores (one on a 2-vCPU machine whose
    vCPUs are the two threads of one core, which would run the suite in one worker)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(n, MAX_WORKERS))


def _distributed(config: pytest.Config) -> bool:
    """Whether this is the controller of an xdist run (workers are about to start)."""
    if hasattr(config, "workerinput") or config.getoption("collectonly"):
        return False
    try:
        return config.getoption("dist") != "no" and bool(config.getoption("tx"))
    except ValueError:  # pytest-xdist not installed (or -p no:xdist)
        return False


def pytest_configure(config: pytest.Config) -> None:
    """In the controller of an xdist run on a cold cache: start compiling every kernel into
    the numba cache in two child processes (:func:`_start_warm_up`); the workers start and
    collect meanwhile, and no test is handed out before the kernels are in the cache
    (:func:`pytest_xdist_node_collection_finished`), so that the workers load them instead of
    compiling the same kernels at the same time."""
    if not _distributed(config) or _warm():
        return
    config._dobc_warming = (time.perf_counter(), _start_warm_up(config))  # noqa: SLF001


def _start_warm_up(config: pytest.Config) -> list:
    """``dobc warmup`` on two cores: the single flight's kernels and the batch metrics in
    one child process, the batches' loop body in another (core.warm); the package
    byte-compiled here; the notice now."""
    import subprocess
    import sys

    from dobc_cli.core.compiled import expected_seconds

    secs = max(expected_seconds("flight") + expected_seconds("metrics"),
               expected_seconds("batch"))
    _say(config, f"compiling the simulation kernels once in two processes while the test workers "
         f"start (about {secs:.0f} s on this machine; later runs load them from the cache)")
    from dobc_cli.cli.warmup import byte_compile

    byte_compile()  # as dobc warmup: each dobc process of the tests imports the package
    return [subprocess.Popen([sys.executable, "-c", f"import dobc_cli.core.warm as w; {c}"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            for c in ("w.compile_flight(); w.compile_metrics()", "w.compile_batch()")]


def _say(config: pytest.Config, line: str) -> None:
    """A line on the controller's terminal (stderr), past pytest's capture."""
    import sys

    capman = config.pluginmanager.getplugin("capturemanager")
    if capman is None:  # pragma: no cover - run with -p no:capture
        sys.stderr.write(line + "\n")
        return
    with capman.global_and_fixture_disabled():
        sys.stderr.write(line + "\n")
        sys.stderr.flush()


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_node_collection_finished(node: object, ids: list) -> None:
    """The controller, when a worker has collected: wait for the warm-up's children (once),
    then compile here what they left (a child that failed: its error is shown)."""
    config = node.config
    started = getattr(config, "_dobc_warming", None)
    if started is None:
        return
    config._dobc_warming = None  # noqa: SLF001
    t0, children = started
    for child in children:
        _, err = child.communicate()
        if child.returncode:
            _say(config, err)
    if not _warm():
        from dobc_cli.core.warm import compile_all

        compile_all()
    _say(config, f"dobc kernels compiled in {time.perf_counter() - t0:.1f} s, while the "
         "workers started and collected")


#: The kernels ``dobc warmup`` compiles, as ``module:function`` (when all are in the cache the
#: controller does not fly the warm-up flights: a few seconds of each ``pytest``).
KERNELS = ("dobc_cli.core.loop:flights", "dobc_cli.core.lanes:flight_lanes",
           "dobc_cli.core.batch:metrics_kernel",
           "dobc_cli.dryden:_propagate", "dobc_cli.disturbance:_recursion")


def _warm() -> bool:
    """Whether every kernel of :data:`KERNELS` has an entry in the cache (a name not found:
    not warm, the warm-up decides)."""
    import importlib

    from dobc_cli.core.compiled import is_cached

    try:
        for spec in KERNELS:
            mod, name = spec.split(":")
            if not is_cached(getattr(importlib.import_module(mod), name)):
                return False
    except (ImportError, AttributeError):
        return False
    return True


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """For xdist: a test that uses a module-scoped fixture (computed once per file) is put in
    its file's ``xdist_group``, so that ``--dist loadgroup`` runs the whole file on one worker
    and the fixture is not computed on both; the order: see :func:`_order`.
    Every process collects the same order."""
    grouped = config.pluginmanager.hasplugin("xdist")
    for item in items if grouped else ():
        info = getattr(item, "_fixtureinfo", None)
        defs = getattr(info, "name2fixturedefs", {})
        if any(d and d[-1].scope in ("module", "package", "class") for d in defs.values()):
            item.add_marker(pytest.mark.xdist_group(item.path.name))
    items.sort(key=_order)


def _order(item: pytest.Item) -> int:
    """Slow files first, then the rest, then the tests that leave threads in their process
    (``leaves_threads``: a Dask client's), after which the local sweep pool of a later test in
    the same process would start its workers with spawn instead of fork (sweep.executors):
    slower, and not what a test of the pool checks."""
    if item.get_closest_marker("leaves_threads"):
        return 2
    return 0 if item.path.name in SLOW_FIRST else 1
