"""The optuna study of a tune directory: journal storage, the sampler, resumption.

The study lives in ``journal.log`` (optuna's :class:`~optuna.storages.JournalStorage` over a
:class:`~optuna.storages.journal.JournalFileBackend`: an append-only log of every ask, value and
tell, written as it happens), so a killed study loses at most the trials in flight. Its user
attribute ``config_hash`` ties it to the tune section; a different one is refused unless
``--fresh``. On resumption a trial left ``RUNNING`` by a dead process is marked ``FAIL`` with
the user attribute ``interrupted`` and its parameters are queued again (optuna's
``enqueue_trial``): it is flown anew, and it does not count. A trial counts when it finished:
complete, pruned, or failed by its own evaluation.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..scenario import Scenario, Tune

__all__ = ["JOURNAL_NAME", "STUDY_NAME", "Journal", "config_hash", "counted", "make_sampler",
           "open_study", "recover", "require_optuna"]

JOURNAL_NAME = "journal.log"
STUDY_NAME = "dobc-tune"
#: Format of what the journal's trials hold (bumped when it changes).
TUNE_FORMAT = 1


def require_optuna() -> Any:
    """Import optuna (quiet), or say how to install it.

    Raises
    ------
    ConfigError
        optuna is not installed.
    """
    try:
        import optuna
    except ImportError:
        raise ConfigError("dobc tune needs optuna: pip install 'dobc[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def config_hash(scenario: Scenario) -> str:
    """SHA-256 (hex) of what determines the trials' numbers: the resolved scenario without
    ``name``, ``description``, ``output``, ``expect``, ``tune.trials`` (a study may be
    extended) and ``tune.validation_seeds`` (validation is flown after the search)."""
    from ..scenario import metric_names

    data = scenario.model_dump(mode="json")
    for k in ("name", "description", "output", "expect"):
        data.pop(k, None)
    data["tune"].pop("trials", None)
    data["tune"].pop("validation_seeds", None)
    doc = {"format": TUNE_FORMAT, "scenario": data, "metrics": list(metric_names())}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def make_sampler(tune: Tune, n_trials: int) -> Any:
    """The sampler of ``tune.sampler_name``, seeded by ``tune.seed``."""
    optuna = require_optuna()
    name = tune.sampler_name
    with warnings.catch_warnings():  # optuna flags some defaults as experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if name == "tpe":
            return optuna.samplers.TPESampler(
                seed=tune.seed, n_startup_trials=max(1, min(10, n_trials // 5)),
                multivariate=True)  # one joint model: 3x cheaper per trial than per-parameter
        if name == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=tune.seed, warn_independent_sampling=False)
        if name == "nsga2":
            return optuna.samplers.NSGAIISampler(
                seed=tune.seed, population_size=max(4, min(50, n_trials // 4)))
        return optuna.samplers.RandomSampler(seed=tune.seed)


#: Largest time between two fsyncs of the journal [s] (a SIGKILL loses nothing written; a
#: power loss at most the trials of this last second).
FSYNC_INTERVAL = 1.0


def _backend(path: Path) -> Any:
    """optuna's journal file backend, its records held in memory until :meth:`flush`.

    optuna writes (and fsyncs) one record per ask, per parameter, per attribute and per tell:
    ten fsyncs a trial, measured at 7 ms each on a loaded disk -- more than the flights of a
    trial. The parent is the journal's only writer (it holds the directory lock), so the
    records of a trial are written together, once it is told (:func:`flush`): one ``write``
    (a SIGKILL after it loses nothing) and an ``fsync`` at most every :data:`FSYNC_INTERVAL`.
    Reads see the file, then the held records, so optuna's view is always whole.
    """
    import time

    from optuna.storages.journal import JournalFileBackend

    class _Held(JournalFileBackend):
        def __init__(self, file_path: str) -> None:
            super().__init__(file_path)
            self._held: list[dict[str, Any]] = []
            self._n_disk = sum(1 for _ in super().read_logs(0))
            self._synced = time.monotonic()

        def read_logs(self, log_number_from: int) -> Any:
            if log_number_from < self._n_disk:
                yield from super().read_logs(log_number_from)
            yield from self._held[max(0, log_number_from - self._n_disk):]

        def append_logs(self, logs: list[dict[str, Any]]) -> None:
            self._held.extend(logs)

        def flush(self) -> None:
            if not self._held:
                return
            text = "\n".join(json.dumps(log, separators=(",", ":")) for log in self._held)
            with open(self._file_path, "ab") as f:
                f.write((text + "\n").encode("utf-8"))
                f.flush()
                if time.monotonic() - self._synced >= FSYNC_INTERVAL:
                    import os

                    os.fsync(f.fileno())
                    self._synced = time.monotonic()
            self._n_disk += len(self._held)
            self._held = []

    return _Held(str(path))


def _drop_torn_tail(path: Path) -> None:
    """Cut a last line a kill tore (no newline) off the journal: optuna's reader refuses a torn
    line followed by more records."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


@dataclass(frozen=True)
class Journal:
    """optuna's journal storage of a tune directory and its held-records backend."""

    storage: Any
    backend: Any

    def flush(self) -> None:
        """Write the records held since the last flush (see :func:`_backend`)."""
        self.backend.flush()


def _journal(out: Path) -> Journal:
    optuna = require_optuna()
    _drop_torn_tail(out / JOURNAL_NAME)
    backend = _backend(out / JOURNAL_NAME)
    return Journal(optuna.storages.JournalStorage(backend), backend)


def open_study(out: Path, scenario: Scenario, n_trials: int, *, fresh: bool = False
               ) -> tuple[Any, Journal, bool]:
    """Create or load the study in ``out`` (which exists and is locked).

    Returns
    -------
    study, journal, resumed

    Raises
    ------
    ConfigError
        ``out`` holds a study of a different tune section (and not ``fresh``).
    """
    optuna = require_optuna()
    tune = scenario.tune
    key = config_hash(scenario)
    path = out / JOURNAL_NAME
    if fresh and path.exists():
        path.unlink()
    resumed = path.exists() and path.stat().st_size > 0
    journal = _journal(out)
    storage = journal.storage
    directions = ["minimize" if o.direction == "minimize" else "maximize"
                  for o in (tune.objective, tune.second_objective) if o is not None]
    sampler = make_sampler(tune, n_trials)
    if resumed:
        try:
            study = optuna.load_study(study_name=STUDY_NAME, storage=storage, sampler=sampler)
        except KeyError:
            raise ConfigError(f"{path}: not a dobc tune journal; remove it or give --fresh"
                              ) from None
        if study.user_attrs.get("config_hash") != key:
            raise ConfigError(f"{out}: holds a tuning study of a different tune section or "
                              "scenario; give --fresh to discard it, or --out another directory")
        return study, journal, True
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, sampler=sampler,
                                directions=directions)
    study.set_user_attr("config_hash", key)
    study.set_user_attr("paths", [p.path for p in tune.parameters])
    journal.flush()
    return study, journal, False


def recover(study: Any, journal: Journal) -> int:
    """Mark trials left running by a dead process as failed (``interrupted``) and queue their
    parameters again; returns how many."""
    from optuna.trial import TrialState

    storage = journal.storage
    n = 0
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        storage.set_trial_user_attr(t._trial_id, "interrupted", True)
        storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        if t.params:
            study.enqueue_trial(dict(t.params), user_attrs={"retry_of": t.number})
        n += 1
    journal.flush()
    return n


def counted(t: Any) -> bool:
    """Whether a trial counts towards the requested number: finished, not interrupted."""
    from optuna.trial import TrialState

    if t.state in (TrialState.COMPLETE, TrialState.PRUNED):
        return True
    return t.state == TrialState.FAIL and not t.user_attrs.get("interrupted", False)
