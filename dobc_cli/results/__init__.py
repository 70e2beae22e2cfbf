"""Result files: what dobc writes and reads back, and the tables printed from them.

``layout`` (the HDF5 layout, a contract; metrics.json; atomic writes; its datasets written by
``h5low``), ``stored`` (reading a
``result.h5`` into typed, read-only objects: :func:`open_result`), ``tables`` and ``show``
(printed summaries), ``compare`` (several result files side by side), ``export`` (CSV, MAT,
NetCDF), ``provenance`` (versions, commit, host) and ``units`` (units read from the schema).
Output paths and their staging live in :mod:`dobc_cli.outpaths` (a foundation: the scenario's
validators check output names with it).

May import: the foundations, the scenario, the numerics and :mod:`dobc_cli.plots`; never the
orchestration (runner, montecarlo, sweep) or the command line.
"""
