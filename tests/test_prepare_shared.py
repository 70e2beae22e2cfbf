"""Inputs prepared once per flight for several controllers: equal to preparing each alone; a
Monte Carlo whose realisations differ in a batch-key field (a drawn sensor delay) flies in
groups, each seed equal to its single run."""

from __future__ import annotations

import dataclasses

import numpy as np
from conftest import make

from dobc_cli.core.simulation import prepare, prepare_controllers
from dobc_cli.design import design_for
from dobc_cli.montecarlo import realisation, run_seeds
from dobc_cli.runner import run_scenario
from dobc_cli.scenario import load_scenario

#: A cheap scenario: linear plant, hover, 1 s.
BASE = {"name": "t", "plant": {"model": "linear"}, "design": {"steps": 50},
        "trajectory": {"type": "hover"}, "disturbance": {"seed": 3}}


def _equal(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


def test_prepare_controllers_equals_prepare_one_by_one():
    sc = load_scenario("configs/wind.yaml", ["controllers=[dobc, pid, lqr, lqi]"])
    d = design_for(sc)
    for seed in (4, 5):
        r = realisation(sc, seed)
        many = prepare_controllers(r, d, r.controllers)
        for c, inp in zip(r.controllers, many, strict=True):
            _equal(inp, prepare(r, d, c))
    # One controller: its arrays are its own (writing them reaches no other input).
    one = prepare_controllers(r, d, ["pid"])[0]
    one.r[...] = 1.0
    one.rdot[...] = 1.0
    _equal(prepare(r, d, "pid"), prepare_controllers(r, d, ["pid"])[0])


def test_seeds_with_drawn_sensor_delays_fly_in_groups():
    sc = make({**BASE, "uncertainty": {"sensor_delay": [0, 3]}, "seeds": 60})
    delays = {realisation(sc, s).sensors.delay for s in sc.seed_list()}
    assert len(delays) > 1  # several batch keys among the realisations
    mc = run_seeds(sc, workers=1)  # 60 seeds: batches of several seeds
    for k in (0, 31, 59):
        s = sc.seed_list()[k]
        single = run_scenario(sc.with_values({"seeds": None, "disturbance.seed": s}),
                              write=False)
        assert mc.tables["dobc"].metrics["rmse_xyz"][k] == single.metrics["dobc"]["rmse_xyz"]


def test_a_damaged_index_of_the_compiled_core_is_healed(tmp_path, monkeypatch):
    from dobc_cli.core import cache_heal
    from dobc_cli.core.compiled import KEY

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    core = tmp_path / f"dobc-core-{KEY}"  # core.compiled.cache_dir() under NUMBA_CACHE_DIR
    core.mkdir()
    (core / "loop.flights-60.py311.nbi").write_bytes(b"")
    (core / "loop.flights-60.py311.1.nbc").write_bytes(b"x")
    monkeypatch.setattr(cache_heal, "_DONE", [])
    removed = {p.name for p in cache_heal.heal()}
    assert removed == {"loop.flights-60.py311.nbi", "loop.flights-60.py311.1.nbc"}
