"""Compile every kernel of the package ahead (``dobc warmup``): fly what the commands fly.

A numba function is compiled per argument types (array dtype, layout, read-only flag), so the
kernels are warmed by flying the same kinds of arrays the commands pass: a short flight of each
controller through :func:`~dobc_cli.core.simulation.simulate` (the one-at-a-time loop body),
a batch of four seeds (the lane body) with the compiled metrics
(:func:`~dobc_cli.core.batch.batch_metrics`), which is what ``dobc run --seeds``, ``dobc
check`` and the sweep worker fly; the wind and disturbance generators compile on the way.
"""

from __future__ import annotations


def _scenario():
    from ..scenario import Scenario

    return Scenario.model_validate({
        "name": "warmup", "design": {"steps": 50},
        "plant": {"model": "nonlinear"}, "controllers": ["dobc", "lqr", "pid"],
        "trajectory": {"type": "conic"},
        "controller": {"disturbance_model": "integrator_sinusoidal"},
        "disturbance": {"intensity": [1e-3, 1e-5, 1e-5, 1e-6]},
        "wind": {"enabled": True, "altitude": 10, "w20": 3}})


def compile_all() -> list[str]:
    """Compile (or load) the kernels of a single flight, of a batch and of the metrics;
    returns what was warmed."""
    return compile_flight() + compile_batch()


def compile_flight() -> list[str]:
    """The single flight's kernels (the loop body and its helpers)."""
    from ..design import design_for
    from .simulation import simulate

    sc = _scenario()
    d = design_for(sc)
    for c in sc.controllers:
        simulate(sc, d, c)
    return ["flight"]


def compile_batch() -> list[str]:
    """The batches' kernels and the compiled metrics (independent of :func:`compile_flight`:
    the two may compile at the same time in two processes, as tests/conftest.py does)."""
    from .batch import batch_metrics, fly_batch

    sc = _scenario()
    # Four seeds fly in lanes (core.lanes.flight_lanes, from core.loop.LANE_MIN on); fewer fly
    # one at a time by core.loop.flights with the single flight's argument types (one
    # signature, tests/test_compile.py), which compile_flight compiles.
    res = fly_batch(sc, [1, 2, 3, 4])
    batch_metrics(res, 0.5 * sc.duration, sc.metrics.convergence_band)
    return ["batch", "metrics"]
