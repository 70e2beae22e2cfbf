"""Sweep plans: expansion of a scenario's sweep section into points, and each point's scenario."""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError, DesignError
from ..scenario import Scenario, metric_names, validate_data

JOURNAL_FORMAT = 1


def _json_value(v: Any) -> Any:
    """A swept value as plain JSON data (tuples become lists)."""
    return json.loads(json.dumps(v))


def _set_path(data: dict, path: str, value: Any) -> None:
    keys = path.split(".")
    node = data
    for i, k in enumerate(keys[:-1]):
        nxt = node.get(k)
        if not isinstance(nxt, dict):
            raise ConfigError(f"sweep parameter '{path}': '{'.'.join(keys[: i + 1])}' is not a "
                              f"section (it is {nxt!r})")
        node = nxt
    node[keys[-1]] = copy.deepcopy(value)


def config_hash(scenario: Scenario) -> str:
    """SHA-256 (hex) of what determines a sweep's numbers (see the module docstring)."""
    data = scenario.model_dump(mode="json")
    for k in ("name", "description", "output", "expect"):
        data.pop(k, None)
    if data.get("sweep"):
        data["sweep"].pop("metrics", None)
        data["sweep"].pop("chunk_size", None)
    doc = {"format": JOURNAL_FORMAT, "scenario": data, "metrics": list(metric_names())}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class SweepPlan:
    """The expanded sweep: everything a worker needs to rebuild any point's scenario.

    Attributes
    ----------
    base_json : str
        The resolved base scenario as JSON (``sweep: null``, ``plant.model`` applied).
    paths : tuple of str
        Dotted paths of the swept parameters.
    values : tuple of tuple
        Values of each parameter (plain JSON data).
    mode : {"grid", "zip"}
    seeds : tuple of int
        Disturbance seeds of the repetitions.
    key : str
        :func:`config_hash` of the scenario.
    """

    base_json: str
    paths: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    mode: str
    seeds: tuple[int, ...]
    key: str

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Shape of the grid (C order; ``(n,)`` for zip)."""
        if self.mode == "zip":
            return (len(self.values[0]),)
        return tuple(len(v) for v in self.values)

    @property
    def n_grid(self) -> int:
        """Number of grid points."""
        return math.prod(self.grid_shape)

    @property
    def n_seeds(self) -> int:
        """Repetitions per grid point."""
        return len(self.seeds)

    @property
    def n_points(self) -> int:
        """Grid points times seeds."""
        return self.n_grid * self.n_seeds

    def coords(self, g: int) -> tuple[int, ...]:
        """Index into each parameter's value list of grid point ``g``."""
        if self.mode == "zip":
            return (g,) * len(self.paths)
        out = []
        for n in reversed(self.grid_shape):
            g, k = divmod(g, n)
            out.append(k)
        return tuple(reversed(out))

    def grid_values(self, g: int) -> tuple[Any, ...]:
        """Parameter values of grid point ``g``."""
        return tuple(v[k] for v, k in zip(self.values, self.coords(g), strict=True))

    def describe(self, g: int) -> str:
        """``path=value, ...`` of grid point ``g`` (for messages)."""
        return ", ".join(f"{p}={json.dumps(v)}" for p, v in zip(self.paths, self.grid_values(g),
                                                                strict=True))

    def point_data(self, p: int) -> dict:
        """The raw (unvalidated) scenario mapping of point ``p``."""
        g, k = divmod(p, self.n_seeds)
        data = json.loads(self.base_json)
        for path, v in zip(self.paths, self.grid_values(g), strict=True):
            _set_path(data, path, v)
        data["disturbance"]["seed"] = self.seeds[k]
        return data


def expand(scenario: Scenario, source: str = "<scenario>") -> tuple[SweepPlan, int]:
    """Expand and validate a scenario's sweep; compute each distinct design once.

    Parameters
    ----------
    scenario : Scenario
        Resolved scenario with a ``sweep`` section.
    source : str
        Name of the scenario file, for messages.

    Returns
    -------
    plan : SweepPlan
    n_steps_max : int
        Largest number of samples N of any point [-].

    Raises
    ------
    ConfigError
        No sweep section, a path that cannot be swept, or a point that does not validate or
        whose design fails (the message names the point's values, the path and the reason).
    """
    from ..design import design_for

    sw = scenario.sweep
    if sw is None:
        raise ConfigError(f"{source}: no 'sweep' section; add e.g. sweep: {{parameters: "
                          "[{path: plant.mass, values: [0.4, 0.5]}]}")
    paths = tuple(p.path for p in sw.parameters)
    if len(set(paths)) != len(paths):
        dup = next(p for p in paths if paths.count(p) > 1)
        raise ConfigError(f"{source}: sweep.parameters: '{dup}' is swept twice")
    for i, p in enumerate(paths):
        where = f"{source}: sweep.parameters.{i}.path"
        if p == "disturbance.seed":
            raise ConfigError(f"{where}: 'disturbance.seed' is set by sweep.seeds (a count or an "
                              "explicit list of seeds); do not sweep it as a parameter")
        if p == "plant.model" and sw.plant is not None:
            raise ConfigError(f"{where}: 'plant.model' is swept and also fixed by sweep.plant "
                              f"({sw.plant!r}); give one of them")
    base = scenario.model_dump(mode="json")
    base["sweep"] = None
    if sw.plant is not None:
        base["plant"]["model"] = sw.plant
    plan = SweepPlan(base_json=json.dumps(base), paths=paths,
                     values=tuple(tuple(_json_value(v) for v in p.resolved())
                                  for p in sw.parameters),
                     mode=sw.mode, seeds=tuple(sw.seed_list(scenario.disturbance.seed)),
                     key=config_hash(scenario))
    n_max = 0
    for g in range(plan.n_grid):
        desc = plan.describe(g)
        try:
            sc = validate_data(plan.point_data(g * plan.n_seeds),
                               source=f"{source}: sweep point {desc}")
            design_for(sc)
        except DesignError as e:
            raise ConfigError(f"{source}: sweep point {desc}: design failed: {e}") from None
        n_max = max(n_max, sc.design.n_steps)
    return plan, n_max


_GRID_MEMO: dict[str, tuple[int, Scenario]] = {}


_BASE_MEMO: dict[str, Scenario] = {}


def _grid_scenario(plan: SweepPlan, g: int) -> Scenario:
    """Grid point ``g`` (first seed): the base scenario with only the swept sections validated.

    :func:`expand` has validated the whole mapping of every grid point already, so the worker
    revalidates just the top-level sections the parameters touch and swaps them into the
    validated base scenario (the sections are the same objects full validation builds; the
    weight-matrix checks of an untouched ``design`` are not repeated). A swept trajectory type
    falls back to validating everything.
    """
    from pydantic import BaseModel

    base = _BASE_MEMO.get(plan.key)
    if base is None:
        _BASE_MEMO.clear()
        base = _BASE_MEMO[plan.key] = Scenario.model_validate(json.loads(plan.base_json))
    data = plan.point_data(g * plan.n_seeds)
    update = {}
    for head in dict.fromkeys(p.split(".")[0] for p in plan.paths):
        section = getattr(base, head)
        same_kind = isinstance(section, BaseModel) and (
            head != "trajectory" or data[head].get("type") == section.type)
        if not same_kind:
            return Scenario.model_validate(data)
        update[head] = type(section).model_validate(data[head])
    return base.model_copy(update=update)


def point_scenario(plan: SweepPlan, p: int) -> Scenario:
    """The validated scenario of point ``p`` (memoised per grid point within a process).

    The grid point is built with its first seed (:func:`_grid_scenario`); the other seeds
    replace ``disturbance.seed`` by ``model_copy``. Both give a scenario equal, and hash-equal
    section by section, to validating the point's full mapping (tested).
    """
    g, k = divmod(p, plan.n_seeds)
    memo = _GRID_MEMO.get(plan.key)
    if memo is None or memo[0] != g:
        _GRID_MEMO.clear()
        memo = (g, _grid_scenario(plan, g))
        _GRID_MEMO[plan.key] = memo
    sc = memo[1]
    seed = plan.seeds[k]
    if sc.disturbance.seed == seed:
        return sc
    return sc.model_copy(update={"disturbance": sc.disturbance.model_copy(update={"seed": seed})})
