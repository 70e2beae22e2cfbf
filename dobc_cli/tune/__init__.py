"""``dobc tune``: each controller tuned with optuna over Monte Carlo statistics, under the
same uncertainty, judged on unseen seeds.

Modules (one concept each)
    :mod:`~dobc_cli.tune.space` the parameters checked against the scenario, optuna's
    distributions, a trial's values applied;
    :mod:`~dobc_cli.tune.evaluate` one trial: advisor constraints before flying, the flights
    in batches with the divergence cap, the objective values (no optuna);
    :mod:`~dobc_cli.tune.study` the journal storage, the sampler, resumption;
    :mod:`~dobc_cli.tune.driver` :func:`run_tune`, the ask / evaluate / tell loop;
    :mod:`~dobc_cli.tune.validation` the best trial and the baselines on the validation seeds,
    ``best.yaml``;
    :mod:`~dobc_cli.tune.outputs` ``tune.h5``, ``summary.csv``;
    :mod:`~dobc_cli.tune.figures` history, Pareto front, importances, parallel coordinates.
    The file layout of ``tune.h5`` and its reader :func:`open_tune` live with the other result
    files, in :mod:`dobc_cli.results.tune_file` (``dobc show`` reads it there).

May import: the orchestration layer and everything below it (``runner``, ``montecarlo``,
``sweep.executors`` and ``sweep.lock`` for the executors and the directory lock, the
numerics, ``results``, ``plots``, ``scenario``); optuna only inside functions (an optional
extra, ``pip install 'dobc[tune]'``). Nothing below the front (CLI, API) imports this package.
"""

from __future__ import annotations

from ..results.tune_file import StoredTune, open_tune
from .driver import TuneOutcome, default_out_dir, run_tune

__all__ = ["StoredTune", "TuneOutcome", "default_out_dir", "open_tune", "run_tune"]
