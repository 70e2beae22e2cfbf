"""The search space: the ``tune.parameters`` checked against the scenario, turned into optuna
distributions, and a trial's values applied to the scenario.

Every check here runs before anything is flown or written: a path that names no scenario value,
or an end of a range (or a choice) that the scenario refuses at that path, is a
:class:`~dobc_cli.errors.ConfigError` of one line, ``file:line: tune.parameters.<i>.<key>:
problem (got ...)``.
"""

from __future__ import annotations

import copy
import difflib
import json
from collections.abc import Mapping
from typing import Any

from ..errors import ConfigError
from ..scenario import Scenario, SourceMap, TuneParameter, set_path, validate_data

__all__ = ["base_data", "check_space", "distributions", "param_value", "scenario_of",
           "suggest", "trial_data"]


def _where(source: SourceMap | None, *keys: Any) -> str:
    """``file:line`` of the deepest of ``keys`` present in the file (``file`` otherwise)."""
    if source is None:
        return "<scenario>"
    for k in range(len(keys), 0, -1):
        if tuple(keys[:k]) in source.lines:
            return f"{source.source}:{source.lines[tuple(keys[:k])]}"
    return source.source


def _walk(scenario: Scenario, path: str) -> tuple[bool, str, Any]:
    """``(found, problem, value)`` of a dotted path in a validated scenario."""
    from pydantic import BaseModel

    obj: Any = scenario
    keys = path.split(".")
    for i, k in enumerate(keys):
        if not isinstance(obj, BaseModel):
            where = ".".join(keys[:i])
            return False, f"'{where}' is a value, not a section", None
        fields = list(type(obj).model_fields)
        if k not in fields:
            hint = difflib.get_close_matches(k, fields, n=1)
            extra = f"; did you mean '{'.'.join([*keys[:i], hint[0]])}'?" if hint else ""
            section = ".".join(keys[:i]) or "the scenario"
            return False, f"unknown key '{k}' in {section}{extra}", None
        obj = getattr(obj, k)
        if obj is None and i < len(keys) - 1:
            return False, (f"'{'.'.join(keys[: i + 1])}' is not set in the scenario; give it "
                           "in the file first"), None
    return True, "", obj


def _plain(v: Any) -> Any:
    """A scenario value as plain JSON data (tuples become lists)."""
    return json.loads(json.dumps(v))


def param_value(p: TuneParameter, sampled: Any, base: Any) -> Any:
    """The scenario value a sampled number gives: itself, a parsed choice, or (``scale``) the
    base value times it (element-wise through lists)."""
    if p.choices is not None:
        return _plain(p.choices[int(sampled)]) if not _scalar_choices(p) else sampled
    if p.scale:
        def times(v: Any) -> Any:
            return [times(x) for x in v] if isinstance(v, list) else v * sampled
        return times(base)
    return int(sampled) if p.integer else float(sampled)


def _scalar_choices(p: TuneParameter) -> bool:
    """Whether optuna can hold the choices themselves (else their indices)."""
    return all(c is None or isinstance(c, (bool, int, float, str)) for c in p.choices or ())


def trial_data(base: dict, params: tuple[TuneParameter, ...], values: Mapping[str, Any]
               ) -> dict:
    """The raw scenario mapping of a trial: ``base`` (a resolved dump) with each parameter's
    value set at its path."""
    from ..scenario import lookup

    data = copy.deepcopy(base)
    for p in params:
        if p.path in values:
            set_path(data, p.path, param_value(p, values[p.path],
                                               _plain(lookup(base, tuple(p.path.split("."))))))
    return data


def scenario_of(base: dict, params: tuple[TuneParameter, ...], values: Mapping[str, Any],
                source: str = "trial") -> Scenario:
    """The validated scenario of a trial (:func:`trial_data`)."""
    return validate_data(trial_data(base, params, values), source=source)


def base_data(scenario: Scenario) -> dict:
    """What every trial starts from: the resolved scenario flying the tuned controller alone,
    without ``tune``, ``seeds`` and ``expect``."""
    data = scenario.model_dump(mode="json")
    data.update(tune=None, seeds=None, expect={},
                controllers=[scenario.tune.controller])
    return data


def check_space(scenario: Scenario, source: SourceMap | None = None) -> None:
    """Check every tune parameter against the scenario before anything runs.

    Each path must name a value of the scenario, and each end of its range (each choice) must
    validate there, alone, in the base scenario.

    Raises
    ------
    ConfigError
        ``file:line: tune.parameters.<i>.<key>: problem (got ...)``.
    """
    tn = scenario.tune
    if tn is None:
        raise ConfigError(f"{source.source if source else '<scenario>'}: no 'tune' section; "
                          "add e.g. tune: {parameters: [{path: controller.omega_d, low: 0.01, "
                          "high: 0.5}]}")
    base = base_data(scenario)
    for i, p in enumerate(tn.parameters):
        found, problem, value = _walk(scenario, p.path)
        if not found:
            raise ConfigError(f"{_where(source, 'tune', 'parameters', i, 'path')}: "
                              f"tune.parameters.{i}.path: {problem} (got {p.path})")
        if p.scale and not _numeric(_plain(value)):
            raise ConfigError(f"{_where(source, 'tune', 'parameters', i, 'scale')}: "
                              f"tune.parameters.{i}.scale: scale multiplies a number or a "
                              f"list of numbers (got {p.path} = {json.dumps(_plain(value))})")
        if p.choices is not None:
            tries = [(f"choices.{k}", k if not _scalar_choices(p) else c)
                     for k, c in enumerate(p.choices)]
        else:
            tries = [("low", p.low), ("high", p.high)]
        for key, v in tries:
            try:
                scenario_of(base, (p,), {p.path: v}, source="tune")
            except ConfigError as e:
                msg = str(e)
                msg = msg.split(": ", 1)[1] if msg.startswith("tune:") else msg
                parts = key.split(".")
                where = _where(source, "tune", "parameters", i, parts[0],
                               *(int(x) for x in parts[1:]))
                raise ConfigError(f"{where}: tune.parameters.{i}.{key}: {p.path} = "
                                  f"{json.dumps(_plain(param_value(p, v, _plain(value))))} "
                                  f"is refused: {msg.strip()}") from None


def _numeric(v: Any) -> bool:
    if isinstance(v, list):
        return bool(v) and all(_numeric(x) for x in v)
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def distributions(params: tuple[TuneParameter, ...]) -> dict[str, Any]:
    """optuna distributions, by path."""
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    out: dict[str, Any] = {}
    for p in params:
        if p.choices is not None:
            out[p.path] = CategoricalDistribution(
                list(p.choices) if _scalar_choices(p) else list(range(len(p.choices))))
        elif p.integer:
            out[p.path] = IntDistribution(int(p.low), int(p.high), log=p.log)
        else:
            out[p.path] = FloatDistribution(p.low, p.high, log=p.log)
    return out


def suggest(trial: Any, params: tuple[TuneParameter, ...]) -> dict[str, Any]:
    """Ask optuna's trial for every parameter: ``{path: sampled}``."""
    return {path: _suggest(trial, path, dist) for path, dist in distributions(params).items()}


def _suggest(trial: Any, path: str, dist: Any) -> Any:
    from optuna.distributions import CategoricalDistribution, IntDistribution

    if isinstance(dist, CategoricalDistribution):
        return trial.suggest_categorical(path, dist.choices)
    if isinstance(dist, IntDistribution):
        return trial.suggest_int(path, dist.low, dist.high, log=dist.log)
    return trial.suggest_float(path, dist.low, dist.high, log=dist.log)
