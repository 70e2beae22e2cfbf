"""Compile every kernel of the package ahead (``dobc warmup``): fly what the commands fly.

A numba function is compiled per argument types (array dtype, layout, read-only flag), so the
kernels are warmed by flying the same kinds of arrays the commands pass: a short flight of each
controller through :func:`~dobc_cli.core.simulation.simulate` (the loop body), a batch of
``loop.LANE_MIN`` seeds (the body in lanes) with the compiled metrics
(:func:`~dobc_cli.core.batch.batch_metrics`), which is what ``dobc run --seeds``, ``dobc check``
and the sweep worker fly; the wind and disturbance generators compile on the way.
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
    """The batch's kernels and the compiled metrics (independent of :func:`compile_flight`:
    the two may compile at the same time in two processes)."""
    from .batch import batch_metrics, fly_batch
    from .loop import LANE_MIN

    sc = _scenario()
    # LANE_MIN flights: the batch body that flies them in lanes (loop.flight_lanes), which
    # fewer flights do not compile (they fly one after the other in the single flight's body).
    res = fly_batch(sc, list(range(1, LANE_MIN + 1)))
    batch_metrics(res, 0.5 * sc.duration, sc.metrics.convergence_band)
    return ["batch", "metrics"]
