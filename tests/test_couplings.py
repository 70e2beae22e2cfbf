"""The sweep planner's cross-field couplings, read from the validators' code
(dobc_cli/scenario/couplings.py): they hold every coupling of the hand-kept table they replace,
and a validator added to a model is coupled without a second entry."""

from __future__ import annotations

from typing import Any

import pytest
from pydantic import BaseModel, ConfigDict, field_validator, model_validator

from dobc_cli.scenario import Scenario
from dobc_cli.scenario.couplings import couplings, cross_field_checks
from dobc_cli.sweep import coupled_groups

#: The table the planner kept by hand until issue 25 (sweep/plan.py COUPLINGS), verbatim:
#: ``()`` a check of each field alone, ``None`` every field beneath the model.
HAND: dict[tuple[str, str], tuple[tuple[str, ...], ...] | None] = {
    ("*", "_no_bool_numbers"): (),
    ("Scenario", "_expect_controllers"): (("expect", "controllers"),),
    ("Scenario", "_tail"): (("metrics.tail_start", "design.steps", "design.duration",
                             "design.Ts"),),
    ("Scenario", "_omega_per_sample"): (("controller.omega_d_rad_s", "controller.omega_d",
                                         "design.Ts"),),
    ("Scenario", "_seeds_or_sweep"): (("seeds", "sweep"),),
    ("Controller", "_one_omega"): (("omega_d_rad_s", "omega_d"),),
    ("Plant", "_value_or_scale"): (("mass", "mass_scale"), ("inertia", "inertia_scale"),
                                   ("drag", "drag_scale")),
    ("Rotors", "_order"): (("omega_min", "omega_max"),),
    ("DesignSpec", "_horizon"): (("steps", "duration", "Ts"),),
    ("Wind", "_complete"): None,
    ("Scenario", "_heading_needs_rotation"): (("controller.frame", "plant.model"),),
    ("Scenario", "_file_long_enough"): (("trajectory.path", "design.steps", "design.duration",
                                         "design.Ts"),),
    ("*", "_yaw_keys"): (("yaw", "yaw_rate"),),
    ("Waypoints", "_timing"): (("times", "speed", "points"),),
    ("Scenario", "_seed_range"): (("seeds", "sweep.seeds", "disturbance.seed"),),
}


def _covers(derived: tuple[str, ...], field: str) -> bool:
    """A derived group reads ``field`` (itself, or a section holding it)."""
    return any(field == d or field.startswith(d + ".") for d in derived)


def _components(derived) -> list[set[str]]:
    """The derived groups joined where they share a field: the planner couples parameters
    through any chain of groups (union-find in sweep.plan.coupled_groups)."""
    comps: list[set[str]] = []
    for g in derived:
        g = set(g)
        touching = [c for c in comps if any(_covers(tuple(c), f) or _covers(tuple(g), h)
                                            for f in g for h in c)]
        for c in touching:
            comps.remove(c)
            g |= c
        comps.append(g)
    return comps


def _holds(derived, hand_group: tuple[str, ...]) -> bool:
    """The planner couples every field of the hand group together: they lie in one chain of
    derived groups. (A derived check may be finer than the hand entry: Waypoints._timing's
    'times or speed' and 'points distinct when timed by speed' are two groups sharing times.)"""
    return derived is None or any(all(_covers(tuple(c), f) for f in hand_group)
                                  for c in _components(derived))


DERIVED = couplings(Scenario)


@pytest.mark.parametrize("key", sorted(HAND, key=str))
def test_the_derived_table_holds_every_entry_of_the_hand_table(key):
    cls, name = key
    rows = {k: v for k, v in DERIVED.items() if k[1] == name and cls in ("*", k[0])}
    assert rows, f"{key}: no such check found"
    for k, derived in rows.items():
        hand = HAND[key]
        if hand is None:  # every field beneath: the derived groups name the fields it reads
            assert derived is None or derived, k
        else:
            for group in hand:
                assert _holds(derived, group), (k, group, derived)


def test_derived_groups_are_no_wider_than_needed_where_the_planner_relies_on_it():
    # Per-field checks stay uncoupled, and the value-or-scale pairs stay separate (a
    # million-point grid of mass_scale x inertia_scale validates 1500 values, not 10^6).
    assert all(DERIVED[k] == () for k in DERIVED if k[1] == "_no_bool_numbers")
    assert DERIVED[("Plant", "_value_or_scale")] == (
        ("mass", "mass_scale"), ("inertia", "inertia_scale"), ("drag", "drag_scale"))
    wind = set().union(*DERIVED[("Wind", "_complete")])
    assert wind == {"altitude", "enabled", "intensities", "scale_lengths", "severity", "w20"}
    # through a property of a property: Scenario.duration -> DesignSpec.n_steps
    assert set().union(*DERIVED[("Scenario", "_tail")]) == {"metrics.tail_start", "design.steps",
                                                    "design.duration", "design.Ts"}


def test_every_model_validator_of_the_schema_is_in_the_derived_table():
    import typing

    seen, missing = set(), []

    def walk(cls):
        if cls in seen:
            return
        seen.add(cls)
        for name in cls.__pydantic_decorators__.model_validators:
            if (cls.__name__, name) not in DERIVED:
                missing.append((cls.__name__, name))
        for f in cls.model_fields.values():
            stack = [f.annotation]
            while stack:
                a = stack.pop()
                if isinstance(a, type) and issubclass(a, BaseModel):
                    walk(a)
                stack.extend(typing.get_args(a))

    walk(Scenario)
    assert not missing, missing


# --- a new validator is picked up without an entry (synthetic models) -------------------------

class _Inner(BaseModel):
    model_config = ConfigDict(frozen=True)
    lo: float = 0.0
    hi: float = 1.0
    gain: float = 1.0

    @property
    def span(self) -> float:
        return self.hi - self.lo


class _Outer(BaseModel):
    model_config = ConfigDict(frozen=True)
    inner: _Inner = _Inner()
    limit: float = 10.0
    scale: float = 1.0
    a: float = 0.0
    b: float = 0.0
    tag: str = "x"

    @model_validator(mode="after")
    def _span_below_limit(self) -> _Outer:
        inner = self.inner  # an alias, then a property of the section
        if inner.span > self.limit:
            raise ValueError("too wide")
        return self

    @model_validator(mode="before")
    @classmethod
    def _raw(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("a", 0) > data["b"]:
            raise ValueError("a > b")
        return data

    @model_validator(mode="after")
    def _pairs(self) -> _Outer:
        for x, y in (("a", "scale"), ("b", "limit")):
            if getattr(self, x) > getattr(self, y):
                raise ValueError(x)
        return self

    @model_validator(mode="after")
    def _opaque(self) -> _Outer:
        if len(repr(self)) > 10**6:  # the model handed to a library: every field beneath
            raise ValueError("huge")
        return self

    @model_validator(mode="after")
    def _checked_by_a_helper(self) -> _Outer:
        _helper(self)  # followed: the helper raises itself
        return self

    @field_validator("tag")
    @classmethod
    def _tag(cls, v, info):
        if info.data.get("scale", 1.0) < 0 and v != "x":
            raise ValueError("tag")
        return v


def _helper(model: Any) -> None:
    if model.scale > model.limit:
        raise ValueError("scale")


def _range_problem(m: Any) -> str:
    """A problem-returning helper: one guard per quantity (the first problem is returned)."""
    lo = m.a if m.a is not None else m.scale * 2.0
    if lo > 5:
        return f"@a: too big ({lo})"
    for k, v in enumerate((m.b, m.limit)):
        if v < 0:
            return f"@b: negative ({k})"
    if m.inner.gain > 3:
        return "@inner.gain: too big"
    return ""


class _Guarded(BaseModel):
    model_config = ConfigDict(frozen=True)
    inner: _Inner = _Inner()
    limit: float = 10.0
    scale: float = 1.0
    a: float | None = None
    b: float = 0.0

    @model_validator(mode="after")
    def _ranges(self) -> _Guarded:
        problem = _range_problem(self)  # followed into the helper, guard by guard
        if problem:
            raise ValueError(problem)
        return self

    @model_validator(mode="after")
    def _early_exit(self) -> _Guarded:
        if self.a is None:
            return self  # skips the check below: it depends on a too
        if self.b > self.limit:
            raise ValueError("b")
        return self


def test_a_new_validator_is_read_without_an_entry():
    checks = dict(cross_field_checks(_Outer))
    assert checks["_span_below_limit"] == (("inner.hi", "inner.lo", "limit"),)
    assert checks["_raw"] == (("a", "b"),)
    assert checks["_pairs"] == (("a", "scale"), ("b", "limit"))
    assert checks["_opaque"] is None
    assert checks["_checked_by_a_helper"] == (("limit", "scale"),)
    assert checks["_tag"] == (("scale", "tag"),)


def test_a_validator_added_to_the_scenario_couples_the_planner(monkeypatch):
    # A new after-validator on a section, seen by the planner with no table to edit.
    import dobc_cli.scenario.couplings as cp
    from dobc_cli.scenario import Scenario as Sc

    sc = Sc.model_validate({"trajectory": {"type": "conic"}})
    paths = ["plant.mass_scale", "trajectory.growth_rate"]
    assert coupled_groups(sc, paths) == []

    real = cp.cross_field_checks

    def with_new_check(cls):
        extra = (("_new", (("plant.mass_scale", "trajectory.growth_rate"),)),) \
            if cls is Sc else ()
        return real(cls) + extra

    monkeypatch.setattr(cp, "cross_field_checks", with_new_check)
    assert coupled_groups(sc, paths) == [[0, 1]]


def test_a_helper_that_returns_the_first_problem_is_read_guard_by_guard():
    checks = dict(cross_field_checks(_Guarded))
    assert checks["_ranges"] == (("a", "scale"), ("b", "limit"), ("inner.gain",))
    # an early success exit joins its condition to what follows it
    assert checks["_early_exit"] == (("a", "b", "limit"),)
