"""The compiled core: the closed loop of one flight and of a batch of flights.

``dynamics`` (the 6-DOF model, its hover linearisation, the RK4), ``trig`` (branch-free sin and
cos), ``kernel`` (the numba loop body and its per-sample helpers), ``batch`` (many flights per
compiled call), ``simulation`` (scenario -> loop inputs -> :class:`SimResult`), ``inputs`` (the
memoised per-flight arrays: wind, disturbance, reference, noise), ``blas`` (one BLAS thread for
the tiny matrices) and ``oracle`` (the plain NumPy reference loop the kernels are tested
against).

May import: the foundations (``errors``, ``conventions``) and, in ``simulation``, ``inputs`` and
``batch`` only, the scenario and the flat numerics that build the loop's inputs (design,
disturbance, trajectory, baselines, dryden). The jitted functions know nothing of YAML, HDF5,
plots or the command line.
"""

from .cache_heal import heal as _heal_cache

_heal_cache()  # a damaged numba cache entry is removed before any kernel loads it
