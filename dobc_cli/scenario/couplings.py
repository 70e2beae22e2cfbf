"""Which fields each cross-field check of the schema reads, read from the checks' own code.

The sweep planner validates each swept value on its own unless a cross-field check joins
parameters (:func:`dobc_cli.sweep.plan.coupled_groups`); the groups of fields a check reads
together come from here, derived from the validator's source, so a new validator needs no
second entry anywhere (issue 25).

How a check is read (statically, over every branch, so it over-approximates and never
forgets): the validator's source is parsed (``inspect.getsource``, ``ast``) and its data flow
followed. A read of the model's data is ``self.a.b`` in an ``after`` validator or a method,
``data.get("a")`` / ``data["a"]`` in a ``before`` validator, ``info.data`` in a field
validator, through local names (``tr = self.trajectory``; a local computed from several fields
depends on all of them), ``getattr(self, name)`` with a literal name, and properties, methods
and module-level helpers of dobc handed the data (``self.duration``,
``numeric_range_problem(self)``), followed into their code. Every place a check can fail (a
``raise``, an ``assert``, a problem a helper returns, the data a ``before`` validator hands on)
gives one group: the fields its conditions read, plus the conditions of every earlier exit
that could have skipped it. So ``if a > b: raise`` then ``if c < 0: raise`` are two groups,
a loop over a literal tuple of names is one group per name, and a loop over the data's own
items whose body reads only the item is a check of each field alone (no group).

Anything it cannot follow is read as the whole model (``self`` handed to a library function,
a ``getattr`` with a computed name, a ``match``, a source that cannot be read). That couples
every field beneath the model: correct, only slower to plan.
"""

from __future__ import annotations

import inspect
import typing
from functools import cache
from typing import Any

from pydantic import BaseModel

from .flow import _Den, _Flow, _function_ast

#: Field groups of one check: dotted paths relative to the model; ``()`` no cross-field read;
#: ``None`` unknown (every field beneath the model is read together).
Groups = tuple[tuple[str, ...], ...] | None

_Path = tuple[str, ...]


def _models(annotation: Any) -> list[type[BaseModel]]:
    """The models a field's annotation admits (through unions, Optional, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in typing.get_args(annotation) for m in _models(a)]


def _classes(cls: type[BaseModel], path: _Path) -> list[type[BaseModel]]:
    """The models the data at ``path`` below ``cls`` can be (empty: not a model)."""
    now = [cls]
    for part in path:
        now = [m for c in now if part in c.model_fields
               for m in _models(c.model_fields[part].annotation)]
    return list(dict.fromkeys(now))


def _member(classes: list[type[BaseModel]], name: str) -> Any:
    """The function behind a property or method ``name`` the schema defines on these models
    (not pydantic's own), or None."""
    for c in classes:
        for k in c.__mro__:
            if k is BaseModel or not (isinstance(k, type) and issubclass(k, BaseModel)):
                continue
            v = vars(k).get(name)
            if isinstance(v, property):
                return v.fget
            if inspect.isfunction(v):
                return v
            if v is not None and hasattr(v, "func") and inspect.isfunction(v.func):
                return v.func  # functools.cached_property
    return None


class _Models:
    """The :class:`~dobc_cli.scenario.flow.Schema` of the models below ``cls``."""

    def __init__(self, cls: type[BaseModel]) -> None:
        self.cls = cls

    def classes(self, path: _Path) -> tuple[type[BaseModel], ...]:
        return tuple(_classes(self.cls, path))

    def member_reads(self, classes: tuple[type[BaseModel], ...], name: str
                     ) -> tuple[_Path, ...] | None:
        return member_reads(classes, name) if _member(list(classes), name) is not None \
            else None


def _start(cls: type[BaseModel], func: Any, mode: str, polarity: str) -> _Flow | None:
    """The flow of a check (or member) of ``cls``, run; None if its source cannot be read."""
    fn = _function_ast(func)
    if fn is None:
        return None
    args = [a.arg for a in fn.args.posonlyargs + fn.args.args]
    env: dict[str, _Den] = {}
    info: set[str] = set()
    if mode == "after":  # def check(self)
        env = {args[0]: {((), False)}} if args else {}
    elif mode == "field":  # def check(cls, v, info)
        info = set(args[2:3])
    else:  # before / wrap: def check(cls, data, ...)
        data = args[1] if len(args) > 1 and args[0] == "cls" else (args[0] if args else None)
        env = {data: {((), True)}} if data else {}
    flow = _Flow(_Models(cls), fn, env, {}, polarity, getattr(func, "__globals__", {}), 0,
                 info, hands_on=mode in ("before", "field"))
    try:
        flow.run()
    except Exception:  # a construct this reader does not know: every field, not a crash
        return None
    return flow


def _reads(cls: type[BaseModel], func: Any, mode: str) -> list[set[_Path]] | None:
    flow = _start(cls, func, mode, "raise")
    return flow.groups() if flow is not None else None


_ACTIVE: set[tuple] = set()


@cache
def member_reads(classes: tuple[type[BaseModel], ...], name: str) -> tuple[_Path, ...] | None:
    """Paths (relative to the model) a property's or method's value depends on; None if it
    cannot be told (or it calls itself back)."""
    key = (classes, name)
    if key in _ACTIVE:
        return None
    _ACTIVE.add(key)
    try:
        out: set[_Path] = set()
        for c in classes:
            func = _member([c], name)
            if func is None:
                continue
            flow = _start(c, func, "after", "value")
            got = flow.flat() if flow is not None else None
            if got is None:
                return None
            out |= got
        return tuple(sorted(out))
    finally:
        _ACTIVE.discard(key)


def _dotted(groups: list[set[_Path]] | None) -> Groups:
    if groups is None:
        return None
    return tuple(tuple(sorted(".".join(p) for p in g)) for g in groups)


@cache
def cross_field_checks(cls: type[BaseModel]) -> tuple[tuple[str, Groups], ...]:
    """Every check of ``cls`` that reads several fields: ``(name, field groups)``.

    Model validators (before, after, wrap) with the groups of fields they read together, and
    field validators that read other fields through ``info.data`` (with the fields they
    validate). A check that reads one field at a time is listed with ``()``.
    """
    decs = cls.__pydantic_decorators__
    out: list[tuple[str, Groups]] = []
    for name, dec in decs.model_validators.items():
        mode = "after" if dec.info.mode == "after" else "before"
        out.append((name, _dotted(_reads(cls, dec.func, mode))))
    for name, dec in decs.field_validators.items():
        groups = _reads(cls, dec.func, "field")
        if groups == []:
            continue  # reads only the value it validates
        fields = {(f,) for f in dec.info.fields}
        out.append((name, None if groups is None else
                    _dotted([fields | g for g in groups])))
    return tuple(out)


def couplings(root: type[BaseModel]) -> dict[tuple[str, str], Groups]:
    """The derived table: ``(model name, check name) -> field groups`` for every model
    reachable from ``root`` (for documentation and tests; the planner asks per model)."""
    seen: list[type[BaseModel]] = []
    stack = [root]
    while stack:
        c = stack.pop()
        if c in seen:
            continue
        seen.append(c)
        for f in c.model_fields.values():
            stack.extend(_models(f.annotation))
    return {(c.__name__, name): groups for c in seen for name, groups in cross_field_checks(c)}
