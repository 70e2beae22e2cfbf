"""Compile every kernel of the package ahead (``dobc warmup``): fly what the commands fly.

A numba function is compiled per argument types (array dtype, layout, read-only flag), so the
kernels are warmed by flying the same kinds of arrays the commands pass: a short flight of each
controller through :func:`~dobc_cli.core.simulation.simulate` (the one-at-a-time loop body),
the compiled metrics of batches (:func:`~dobc_cli.core.batch.batch_metrics`) and a batch of
four seeds (the lane body), which is what ``dobc run --seeds``, ``dobc check`` and the sweep
worker fly; the wind and disturbance generators compile on the way.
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
    return compile_flight() + compile_metrics() + compile_batch()


def compile_flight() -> list[str]:
    """The single flight's kernels (the loop body and its helpers)."""
    from ..design import design_for
    from .simulation import simulate

    sc = _scenario()
    d = design_for(sc)
    for c in sc.controllers:
        simulate(sc, d, c)
    return ["flight"]


def compile_metrics() -> list[str]:
    """The compiled metrics of batches, on a batch of two seeds (flown one at a time by the
    single flight's body, so this needs no lane code: it may run beside :func:`compile_batch`
    in another process, as tests/conftest.py does)."""
    from .batch import batch_metrics, fly_batch

    sc = _scenario()
    # A batch's outputs are views of its sample-first arrays whatever its size: the metrics
    # kernel gets the array types of every batch.
    batch_metrics(fly_batch(sc, [1, 2]), 0.5 * sc.duration, sc.metrics.convergence_band)
    return ["metrics"]


def compile_batch() -> list[str]:
    """The batches' loop body (independent of :func:`compile_flight` and
    :func:`compile_metrics`: they may compile at the same time in other processes)."""
    from .batch import fly_batch

    # Four seeds fly in lanes (core.lanes.flight_lanes, from core.loop.LANE_MIN on); fewer fly
    # one at a time by core.loop.flights with the single flight's argument types (one
    # signature, tests/test_compile.py), which compile_flight compiles.
    fly_batch(_scenario(), [1, 2, 3, 4])
    return ["batch"]
