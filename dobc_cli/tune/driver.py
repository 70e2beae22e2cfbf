"""``run_tune``: the search loop (ask, evaluate on an executor, tell), then validation and the
files.

The parent process is optuna's only client: it asks the sampler for a trial, hands the trial's
values to a worker (in-process with one worker, a local process pool, or a Dask cluster -- the
same executors as ``dobc sweep``), and tells the study the outcome, keeping at most ``workers``
trials in flight. The trial count is therefore exact: it stops asking once the finished trials
and those in flight reach the requested number.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError, DesignError, ResultError
from ..scenario import Scenario, SourceMap
from .evaluate import COMPLETE, FAILED, PRUNED, TrialOutcome, TrialTask, evaluate

__all__ = ["TuneOutcome", "default_out_dir", "run_tune"]


@dataclass
class TuneOutcome:
    """What a tuning run did.

    Attributes
    ----------
    out_dir : Path
    n_trials : int
        Trials that count (finished), after this run [-].
    n_resumed : int
        Of those, finished by earlier runs [-].
    n_interrupted : int
        Trials a killed run left unfinished, queued again [-].
    counts : dict of str to int
        ``complete``, ``pruned``, ``failed`` [-].
    best : list of dict
        The best trial (two objectives: the Pareto front), each ``number``, ``params``,
        ``values``.
    validation : dict of str to dict
        Statistics on the validation seeds per label (``tuned dobc``, ``dobc (untuned)``, ...).
    optuna_s, evaluate_s : float
        Wall time in optuna (ask, suggest, tell, storage) and in the evaluations of this run
        [s].
    files : list of Path
    """

    out_dir: Path
    n_trials: int = 0
    n_resumed: int = 0
    n_interrupted: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    best: list[dict] = field(default_factory=list)
    validation: dict[str, dict[str, float]] = field(default_factory=dict)
    optuna_s: float = 0.0
    evaluate_s: float = 0.0
    executor: str = ""
    files: list[Path] = field(default_factory=list)

    @property
    def overhead(self) -> float:
        """optuna's time over the evaluations' [-] (NaN when nothing was evaluated)."""
        return self.optuna_s / self.evaluate_s if self.evaluate_s > 0 else float("nan")


def default_out_dir(scenario: Scenario) -> Path:
    """``output.directory`` when given, else ``results/<name>_tune/``."""
    d = scenario.output.directory
    return Path(d) if d is not None else Path("results") / f"{scenario.name}_tune"


def _lock(out: Path) -> Any:
    from ..sweep.lock import SweepLock

    class TuneLock(SweepLock):
        """The sweep's directory lock (the same file: a sweep and a tune exclude each other),
        its message naming both commands."""

        def acquire(self, *, create: bool) -> None:
            try:
                super().acquire(create=create)
            except ConfigError as e:
                raise ConfigError(str(e).replace("another dobc sweep",
                                                 "another dobc sweep or tune")) from None

    return TuneLock(out)


def _task(number: int, base_json: str, scenario: Scenario, values: dict) -> TrialTask:
    tn = scenario.tune
    objectives = tuple(o for o in (tn.objective, tn.second_objective) if o is not None)
    return TrialTask(number=number, base_json=base_json, params=tn.parameters,
                     values=values, seeds=tn.seed_list(scenario.disturbance.seed),
                     objectives=objectives, constraints=tn.constraints, batch=tn.batch)


def _tell(study: Any, trial: Any, res: TrialOutcome, single: bool) -> None:
    """Record a trial's outcome in the study (user attributes, then its state)."""
    from optuna.trial import TrialState

    attrs = {"outcome": res.state, "reason": res.reason, "n_flown": res.n_flown,
             "n_diverged": res.n_diverged, "divergence_rate": res.divergence_rate,
             "divergence_high": res.divergence_high, "disk_margin": res.disk_margin,
             "predicted_tilt": res.predicted_tilt, "duration_s": res.duration_s,
             "stats": res.stats}
    trial.set_user_attr("dobc", attrs)  # one journal record, not ten
    if res.state == COMPLETE:
        study.tell(trial, list(res.values) if not single else res.values[0])
    elif res.state == PRUNED:
        if single and res.n_flown:
            v = next(iter(res.stats.values()), float("nan"))
            if v == v:  # an intermediate value optuna's samplers may rank the trial by
                trial.report(v, res.n_flown)
        study.tell(trial, state=TrialState.PRUNED)
    else:
        study.tell(trial, state=TrialState.FAIL)


def _executor(workers: int, scheduler: str | None) -> tuple[Any, Any, str, int]:
    """``(client, executor, description, slots)``; executor None: evaluate in-process."""
    if scheduler:
        from ..sweep.executors import dask_executor

        client, ex, n = dask_executor(scheduler)
        return client, ex, f"dask {scheduler}", n
    if workers <= 1:
        return None, None, "in-process", 1
    from ..sweep.executors import local_pool

    return None, local_pool(workers), "local processes", workers


def run_tune(scenario: Scenario, source: SourceMap | None = None, *,
             out_dir: str | Path | None = None, trials: int | None = None,
             workers: int | None = None, scheduler: str | None = None, fresh: bool = False,
             plots: bool = True, progress: Callable[[int, int], None] | None = None
             ) -> TuneOutcome:
    """Tune a scenario's ``tune.controller`` (its ``tune`` section); resumable.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario with a ``tune`` section.
    source : SourceMap, optional
        Where its keys came from (errors then name ``file:line``).
    out_dir : path, optional
        Output directory (default :func:`default_out_dir`).
    trials : int, optional
        Trials in all (default ``tune.trials``); finished ones of an earlier run count.
    workers : int, optional
        Trials evaluated at once by local processes (default 1: in this process).
    scheduler : str, optional
        A Dask scheduler address; trials run on its workers.
    fresh : bool
        Discard a study already in ``out_dir``.
    plots : bool
        Write the figures.
    progress : callable, optional
        ``progress(done, total)`` after each finished trial.

    Returns
    -------
    TuneOutcome

    Raises
    ------
    ConfigError
        A bad tune section (nothing run or written), optuna missing, another sweep or tune in
        ``out_dir``, or a study there of a different tune section (and not ``fresh``).
    """
    from ..design import design_for
    from ..outpaths import check_output_dir
    from .space import base_data, check_space
    from .study import counted, open_study, recover, require_optuna

    require_optuna()
    check_space(scenario, source)
    where = source.source if source is not None else "<scenario>"
    try:
        design_for(scenario)
    except DesignError as e:
        raise ConfigError(f"{where}: the untuned design fails: {e}") from None
    tn = scenario.tune
    n_total = trials if trials is not None else tn.trials
    if n_total < 1:
        raise ConfigError(f"--trials: at least 1 (got {n_total})")
    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario)
    lock = _lock(out)
    lock.acquire(create=False)  # a study running here is refused at once, nothing written
    client = executor = None
    try:
        check_output_dir(out)
        # Connect before writing anything: a bad scheduler address is invalid input.
        client, executor, desc, slots = _executor(workers or 1, scheduler)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"output directory {out}: cannot create ({e.strerror or e})"
                              ) from None
        lock.acquire(create=True)
        outcome = TuneOutcome(out_dir=out, executor=desc)
        try:
            study, journal, resumed = open_study(out, scenario, n_total, fresh=fresh)
            outcome.n_interrupted = recover(study, journal) if resumed else 0
            done = sum(counted(t) for t in study.get_trials(deepcopy=False))
            outcome.n_resumed = done
            base_json = json.dumps(base_data(scenario))
            try:
                _search(study, scenario, base_json, n_total, done, executor, slots, outcome,
                        progress, journal.flush)
            finally:
                journal.flush()
            from .outputs import write_outputs

            write_outputs(out, scenario, study, outcome, plots=plots)
        except OSError as e:
            raise ResultError(f"tune in {out}: {e.strerror or e}"
                              + (f" ({e.filename})" if e.filename else "")
                              + "; every finished trial is kept in the journal: fix the cause "
                              "and re-run the same command to resume") from None
        return outcome
    finally:
        if executor is not None:
            from ..sweep.executors import shutdown

            shutdown(executor, wait=False)
        if client is not None:
            client.close()
        lock.release()


def _search(study: Any, scenario: Scenario, base_json: str, n_total: int, done: int,
            executor: Any, slots: int, outcome: TuneOutcome,
            progress: Callable[[int, int], None] | None, flush: Callable[[], None]) -> None:
    """Ask, evaluate (in-process when ``executor`` is None) and tell until ``n_total`` trials
    have finished."""
    from .space import suggest

    single = scenario.tune.second_objective is None
    params = scenario.tune.parameters
    in_flight: dict[Future, Any] = {}

    def ask() -> tuple[Any, TrialTask]:
        t0 = time.perf_counter()
        trial = study.ask()
        values = suggest(trial, params)
        outcome.optuna_s += time.perf_counter() - t0
        return trial, _task(trial.number, base_json, scenario, values)

    def finish(trial: Any, res: TrialOutcome) -> None:
        nonlocal done
        t0 = time.perf_counter()
        _tell(study, trial, res, single)
        flush()  # the trial's records, written together
        outcome.optuna_s += time.perf_counter() - t0
        outcome.evaluate_s += res.duration_s
        done += 1
        if progress is not None:
            progress(done, n_total)

    while done < n_total:
        if executor is None:
            trial, task = ask()
            finish(trial, evaluate(task))
            continue
        while done + len(in_flight) < n_total and len(in_flight) < slots:
            trial, task = ask()
            in_flight[executor.submit(evaluate, task)] = trial
        finished, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
        for fut in finished:
            trial = in_flight.pop(fut)
            try:
                res = fut.result()
            except Exception as e:  # noqa: BLE001 - a lost worker: the trial failed
                res = TrialOutcome(number=trial.number, state=FAILED,
                                   values=(float("nan"),), reason=f"worker lost: {e}")
            finish(trial, res)
    outcome.n_trials = done
