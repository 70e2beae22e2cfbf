"""Sweep plans: expansion of a scenario's sweep section into points, and each point's scenario."""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import ConfigError, DesignError
from ..scenario import Scenario, metric_names, set_path, validate_data

JOURNAL_FORMAT = 1


def _json_value(v: Any) -> Any:
    """A swept value as plain JSON data (tuples become lists)."""
    return json.loads(json.dumps(v))


def _set_path(data: dict, path: str, value: Any) -> None:
    """:func:`dobc_cli.scenario.set_path` of a copy of ``value``, its error naming the
    parameter."""
    try:
        set_path(data, path, copy.deepcopy(value))
    except ConfigError as e:
        raise ConfigError(f"sweep parameter '{path}': {e}") from None


def config_hash(scenario: Scenario) -> str:
    """SHA-256 (hex) of what determines a sweep's numbers (see the module docstring)."""
    data = scenario.model_dump(mode="json")
    for k in ("name", "description", "output", "expect"):
        data.pop(k, None)
    if data.get("sweep"):
        data["sweep"].pop("metrics", None)
        data["sweep"].pop("chunk_size", None)
    doc = {"format": JOURNAL_FORMAT, "scenario": data, "metrics": list(metric_names())}
    if len(scenario.controllers) > 1:
        # Every listed controller is flown (before, the first only, under the same scenario):
        # a journal of the older, first-controller-only sweep is refused, not mixed in.
        doc["controllers_flown"] = list(scenario.controllers)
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
    controllers : tuple of str
        The controllers each point flies, in the scenario's order (default: the base's
        ``controllers``); the first is the primary one.
    """

    base_json: str
    paths: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    mode: str
    seeds: tuple[int, ...]
    key: str
    controllers: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.controllers:
            object.__setattr__(self, "controllers",
                               tuple(json.loads(self.base_json).get("controllers") or ("dobc",)))

    @property
    def n_controllers(self) -> int:
        """Controllers flown at each point."""
        return len(self.controllers)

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


#: The design section's horizon, which no design reads.
_NOT_DESIGN = ("design.steps", "design.duration")


def _validator_groups(scenario: Scenario) -> list[tuple[tuple[str, ...], tuple | None]]:
    """``(path of a model in the scenario, field groups)`` for each cross-field check in it.

    The groups are read from the checks' own code
    (:func:`dobc_cli.scenario.couplings.cross_field_checks`): a validator added to the schema
    is coupled here without a second entry; ``None`` (a check that cannot be read) couples
    every field beneath its model.
    """
    from pydantic import BaseModel

    from ..scenario.couplings import cross_field_checks

    out: list[tuple[tuple[str, ...], tuple | None]] = []

    def walk(obj: BaseModel, path: tuple[str, ...]) -> None:
        cls = type(obj)
        for _, groups in cross_field_checks(cls):
            if groups != ():
                out.append((path, groups))
        for f in cls.model_fields:
            v = getattr(obj, f)
            if isinstance(v, BaseModel):
                walk(v, (*path, f))

    walk(scenario, ())
    return out


def _involved(p: tuple[str, ...], at: tuple[str, ...], group: tuple[str, ...] | None) -> bool:
    """Whether a parameter at path ``p`` feeds ``group`` of a check on the model at ``at``."""
    if p[: len(at)] != at:
        return len(p) < len(at) and at[: len(p)] == p  # p replaces an ancestor of the model
    if group is None or len(p) == len(at):
        return True
    r = p[len(at):]
    return any(f[: len(r)] == r or r[: len(f)] == f for f in (tuple(g.split(".")) for g in group))


def coupled_groups(scenario: Scenario, paths: Sequence[str]) -> list[list[int]]:
    """Parameters (by index) that must be validated together: connected through a common
    cross-field check (:func:`_validator_groups`), through the design, or by one path
    containing another. Singletons are left out."""
    parent = list(range(len(paths)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(members: list[int]) -> None:
        for j in members[1:]:
            parent[find(j)] = find(members[0])

    keys = [tuple(p.split(".")) for p in paths]
    for at, groups in _validator_groups(scenario):
        for group in (groups if groups is not None else (None,)):
            union([i for i, k in enumerate(keys) if _involved(k, at, group)])
    union([i for i, p in enumerate(paths) if affects_design(p)])
    for i, a in enumerate(keys):
        for j, b in enumerate(keys):
            if i < j and (a[: len(b)] == b or b[: len(a)] == a):
                union([i, j])
    groups: dict[int, list[int]] = {}
    for i in range(len(paths)):
        groups.setdefault(find(i), []).append(i)
    return [g for g in groups.values() if len(g) > 1]


def affects_design(path: str) -> bool:
    """Whether a swept path can change the design: it is, holds or lies in one of
    :data:`dobc_cli.design.DESIGN_INPUTS` (the horizon excepted)."""
    from ..design import DESIGN_INPUTS

    def within(a: str, b: str) -> bool:  # path a is b or lies in it
        return a == b or a.startswith(b + ".")

    if any(within(path, n) for n in _NOT_DESIGN):
        return False
    return any(within(path, d) or within(d, path) for d in DESIGN_INPUTS)


def _distinct(values: Sequence[Any]) -> list[int]:
    """Indices of the first occurrence of each distinct value (by its JSON text)."""
    seen: dict[str, int] = {}
    for k, v in enumerate(values):
        seen.setdefault(json.dumps(v, sort_keys=True), k)
    return list(seen.values())


def _combos(plan: SweepPlan, members: Sequence[int]) -> Iterator[tuple[int, ...]]:
    """Distinct combinations of value indices of the parameters ``members`` over the plan
    (grid: the product of their distinct values; zip: the distinct zipped tuples)."""
    import itertools

    if plan.mode == "zip":
        seen: set[str] = set()
        for g in range(plan.n_grid):
            key = json.dumps([plan.values[i][g] for i in members], sort_keys=True)
            if key not in seen:
                seen.add(key)
                yield (g,) * len(members)
        return
    yield from itertools.product(*(_distinct(plan.values[i]) for i in members))


def expand(scenario: Scenario, source: str = "<scenario>") -> tuple[SweepPlan, int]:
    """Expand and validate a scenario's sweep; compute each distinct design once.

    Validation scales with the distinct values, not the points: each distinct value of each
    parameter is validated once in the base scenario, and only parameters that a cross-field
    check (read from its code, :func:`_validator_groups`) or the design joins are validated on
    every combination of their values (:func:`coupled_groups`); the seeds change only
    ``disturbance.seed``, checked by ``Sweep``. Nothing is held per point (the plan is the
    value lists), so a grid of 10^6 points plans in about the time of its distinct values.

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
        No sweep section, a path that cannot be swept, or a value (or combination of coupled
        values) that does not validate or whose design fails; the message names the swept
        values, the YAML path and the reason.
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
                     key=config_hash(scenario), controllers=tuple(scenario.controllers))
    base_sc = Scenario.model_validate(base)
    # N is set by the horizon fields alone (one coupled group): the largest N of the checks
    # that vary them, else the base's.
    horizon = {i for i, p in enumerate(paths)
               if p == "design" or p in ("design.steps", "design.duration", "design.Ts")}
    n_max = 0 if horizon else base_sc.design.n_steps
    # Value by value (the members of a coupled group are checked together below).
    groups = coupled_groups(base_sc, paths)
    grouped = {i for g in groups for i in g}
    checks: list[tuple[list[int], Iterator[tuple[int, ...]]]] = [
        ([i], ((k,) for k in _distinct(plan.values[i]))) for i in range(len(paths))
        if i not in grouped]
    checks += [(g, _combos(plan, g)) for g in groups]
    design_members = [i for i in range(len(paths)) if affects_design(paths[i])]
    for members, combos in checks:
        designs = any(i in design_members for i in members)
        for ks in combos:
            data = json.loads(plan.base_json)
            for i, k in zip(members, ks, strict=True):
                _set_path(data, paths[i], plan.values[i][k])
            desc = ", ".join(f"{paths[i]}={json.dumps(plan.values[i][k])}"
                             for i, k in zip(members, ks, strict=True))
            sc = validate_data(data, source=f"{source}: sweep point {desc}")
            if horizon.intersection(members):
                n_max = max(n_max, sc.design.n_steps)
            if designs:
                try:
                    design_for(sc)
                except DesignError as e:
                    raise ConfigError(f"{source}: sweep point {desc}: design failed: {e}"
                                      ) from None
    if not design_members:
        try:
            design_for(base_sc)
        except DesignError as e:
            raise ConfigError(f"{source}: sweep: design failed: {e}") from None
    return plan, n_max


_GRID_MEMO: dict[str, tuple[int, Scenario]] = {}


_BASE_MEMO: dict[str, tuple[Scenario, dict]] = {}


def _copy_along(data: dict, raw: dict, parts: list[str]) -> None:
    """Make ``data[parts[0]]`` a copy of ``raw``'s section in which every mapping along
    ``parts`` is its own (shallow copies), so that setting the path changes no part of
    ``raw``. Cheaper than copying the whole section for every grid point, and the same mapping
    once set. Nothing else is copied: the value at the path's end (and a one-part path's
    section) is replaced by :func:`_set_path` at once, and a non-mapping met on the way is
    replaced (None: a new section) or refused by it, never changed."""
    if len(parts) < 2:
        return
    head = parts[0]
    if head not in data:
        sec = raw.get(head)
        data[head] = dict(sec) if isinstance(sec, dict) else sec
    node = data[head]
    for key in parts[1:-1]:
        child = node.get(key) if isinstance(node, dict) else None
        if not isinstance(child, dict):
            return
        node[key] = dict(child)
        node = node[key]


def _grid_scenario(plan: SweepPlan, g: int) -> Scenario:
    """Grid point ``g`` (first seed): the base scenario with only the swept sections validated.

    :func:`expand` has validated the whole mapping of every grid point already, so the worker
    revalidates just the top-level sections the parameters touch and swaps them into the
    validated base scenario (the sections are the same objects full validation builds; the
    weight-matrix checks of an untouched ``design`` are not repeated). A swept trajectory type
    falls back to validating everything.
    """
    from pydantic import BaseModel

    memo = _BASE_MEMO.get(plan.key)
    if memo is None:
        _BASE_MEMO.clear()
        raw = json.loads(plan.base_json)
        memo = _BASE_MEMO[plan.key] = (Scenario.model_validate(raw), raw)
    base, raw = memo
    # Only the touched sections are set, copied along each path (not the whole base mapping).
    data: dict = {}
    for path, v in zip(plan.paths, plan.grid_values(g), strict=True):
        _copy_along(data, raw, path.split("."))
        _set_path(data, path, v)
    update = {}
    for head, sec in data.items():
        section = getattr(base, head)
        same_kind = isinstance(section, BaseModel) and (
            head != "trajectory" or sec.get("type") == section.type)
        if not same_kind:
            return Scenario.model_validate({**raw, **data})
        rawsec = raw.get(head)
        if isinstance(rawsec, dict):
            # A nested mapping no path touches (still the raw mapping's own object) goes in
            # as the base's validated model: pydantic takes an instance of the field's model
            # as it is, so only the swept values and the section's own checks run (the plant
            # section: 25 -> 9 us a point). The keys given stay the same.
            sec = {k: (getattr(section, k) if v is rawsec.get(k) and isinstance(v, dict)
                       and isinstance(getattr(section, k, None), BaseModel) else v)
                   for k, v in sec.items()}
        update[head] = type(section).model_validate(sec)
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
