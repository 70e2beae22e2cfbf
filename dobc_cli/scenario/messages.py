"""One-line messages for scenario errors: the YAML path, the problem, the bad value, file:line.

pydantic reports a list of located errors; :func:`format_validation_error` turns them into the
one line the CLI prints (``file:line: yaml.path: message (got value)``), with did-you-mean hints
for misspelt keys and the allowed values of unions. It reads the model it is given (the keys of
each section, the tags of a tagged union), so it imports nothing of the schema.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel, ValidationError

from .paths import lookup

_UNION_HINTS = {
    "disturbance_model": "one of 'integrator', 'sinusoidal', 'integrator_sinusoidal', "
    "'double_integrator', or coefficients [1, d1, ..., d_gamma]",
    "model@disturbance": "one of 'integrator', 'sinusoidal', 'integrator_sinusoidal', "
    "'double_integrator', or coefficients [1, d1, ..., d_gamma]",
    "Q": "a number (times I), a list of 12 diagonal entries or a 12x12 matrix",
    "R": "a number (times I), a list of 4 diagonal entries or a 4x4 matrix",
    "Ro": "a number (times I), a list of 4 diagonal entries or a 4x4 matrix",
    "Qo": "a number (times I), a list of nx diagonal entries or an nx x nx matrix",
}
_TYPE_ERRORS = ("float_type", "float_parsing", "int_type", "int_parsing", "tuple_type",
                "list_type", "literal_error", "string_type", "bool_type", "bool_parsing",
                "dict_type", "model_type", "model_attributes_type")


def _models(annotation: Any) -> list[type[BaseModel]]:
    """The models a field's annotation admits (through unions and ``Optional``)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in getattr(annotation, "__args__", ()) for m in _models(a)]


def _tags(model: type[BaseModel], key: Any) -> dict[str, type[BaseModel]]:
    """The members of a tagged union field ``key`` of ``model`` by their ``type`` tag (empty
    if the field is not one)."""
    field = model.model_fields.get(key) if isinstance(key, str) else None
    out: dict[str, type[BaseModel]] = {}
    for m in _models(field.annotation) if field is not None else ():
        tag = m.model_fields.get("type")
        for t in getattr(tag.annotation, "__args__", ()) if tag is not None else ():
            if isinstance(t, str):
                out[t] = m
    return out if len(out) > 1 else {}


def _clean_loc(loc: tuple, data: Any, model: type[BaseModel]) -> tuple:
    """YAML path of a pydantic location: drop union-branch labels and discriminator tags."""
    out: list = []
    node = data
    for p in loc:
        # (A key of the data is never a label, even when it holds a '['.)
        if isinstance(p, str) and not (isinstance(node, dict) and p in node) and (
                "[" in p or p in ("float", "int", "str", "bool") or p.startswith("function-")):
            continue
        if isinstance(p, str) and len(out) == 1 and p in _tags(model, out[0]) and not (
                isinstance(node, dict) and p in node):
            continue
        out.append(p)
        if isinstance(node, dict):
            node = node.get(p)
        elif isinstance(node, list) and isinstance(p, int) and p < len(node):
            node = node[p]
        else:
            node = None
    return tuple(out)


def _parent_model(ypath: tuple, data: Any, root: type[BaseModel]) -> type[BaseModel] | None:
    """Model that owns the key at ``ypath`` (for did-you-mean), following the data's tags."""
    model: Any = root
    node = data
    for part in ypath[:-1]:
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        field = model.model_fields.get(part)
        if field is None:
            return None
        node = node.get(part) if isinstance(node, dict) else None
        ann = field.annotation
        tags = _tags(model, part)
        if tags:
            tag = node.get("type") if isinstance(node, dict) else None
            model = tags.get(tag) if isinstance(tag, str) else None
            continue
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else next(
            (a for a in getattr(ann, "__args__", ()) if isinstance(a, type)
             and issubclass(a, BaseModel)), None)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _key(k: Any) -> str:
    """A key for a one-line message: quoted, and escaped if it holds control characters."""
    k = str(k)
    return f"'{k}'" if k.isprintable() else repr(k)


def dotted(path: Sequence[Any]) -> str:
    """A YAML path as ``a.b.0.c`` (a part with control characters is shown escaped)."""
    return ".".join(str(p) if str(p).isprintable() else repr(str(p)) for p in path)


def fmt_value(v: Any) -> str:
    """A value for a one-line message (repr, cut at 60 characters)."""
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _where(ypath: tuple, lines: dict, source: str, overridden: set[tuple]) -> str:
    if any(ypath[: len(o)] == o or o[: len(ypath)] == ypath for o in overridden):
        return f"{source} (--set)"
    for k in range(len(ypath), -1, -1):
        if tuple(ypath[:k]) in lines:
            return f"{source}:{lines[tuple(ypath[:k])]}"
    return source


def _format_group(ypath: tuple, errs: list, data: dict, lines: dict, source: str,
                  overridden: set[tuple], model: type[BaseModel]) -> str:
    # A value error beats the type errors of the other branches of a union.
    informative = [e for e in errs if e["type"] not in _TYPE_ERRORS]
    err = informative[0] if informative else errs[0]
    etype, msg = err["type"], err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if msg == "Keys should be strings" and ypath:
        # A null or a number as a mapping key (``~: 3``): name the mapping, not "None".
        parent = ypath[:-1]
        where = _where(parent, lines, source, overridden) if parent else source
        key = "null (~)" if ypath[-1] in (None, "None") else fmt_value(ypath[-1])
        return (f"{where}: {dotted(parent) or '(top level)'}: a key is {key}"
                ", not a name (a YAML null or number used as a key; keys are names such as "
                "'mass')")
    if msg.startswith("@"):
        # A cross-field check names the key it is about: '@rel.path: message'. The message
        # carries its own 'got'.
        rel, _, msg = msg[1:].partition(": ")
        ypath = (*ypath, *rel.split("."))
        where = _where(ypath, lines, source, overridden)
        return f"{where}: {dotted(ypath)}: {msg}"
    if etype == "missing" and ypath and isinstance(ypath[-1], int):
        # A tuple given too few values: report the whole list, not its first missing index.
        need = max(int(_clean_loc(tuple(e["loc"]), data, model)[-1]) for e in errs) + 1
        ypath = ypath[:-1]
        value = lookup(data, ypath)
        got = len(value) if isinstance(value, list) else 1
        where = _where(ypath, lines, source, overridden)
        return (f"{where}: {dotted(ypath)}: expected {need} values, got "
                f"{got} ({fmt_value(value)})")
    if msg.startswith("unknown metric '"):
        # Point at the offending key itself, not the mapping that holds it.
        ypath = (*ypath, msg.split("'")[1])
        dpath = dotted(ypath)
        return f"{_where(ypath, lines, source, overridden)}: {dpath}: {msg}"
    dpath = dotted(ypath) or "<top level>"
    where = _where(ypath, lines, source, overridden)
    if etype == "extra_forbidden":
        owner = _parent_model(ypath, data, model)
        allowed = sorted(owner.model_fields) if owner is not None else []
        hint = difflib.get_close_matches(str(ypath[-1]), allowed, n=1) if allowed else []
        msg = f"unknown key {_key(ypath[-1])}"
        if hint:
            msg += f"; did you mean '{hint[0]}'?"
        if allowed:
            msg += f" (allowed: {', '.join(allowed)})"
        return f"{where}: {dpath}: {msg}"
    if etype in ("union_tag_invalid", "union_tag_not_found"):
        owner = _parent_model(ypath, data, model)
        tags = _tags(owner, ypath[-1]) if owner is not None and ypath else {}
        kinds = ", ".join(f"'{t}'" for t in tags)
        if etype == "union_tag_not_found":
            return f"{where}: {dpath}: missing 'type'; one of {kinds}"
        where = _where((*ypath, "type"), lines, source, overridden)
        return f"{where}: {dpath}.type: unknown {ypath[-1]} type " \
               f"{fmt_value(err.get('ctx', {}).get('tag'))}; one of {kinds}"
    key = str(ypath[-1]) if ypath else ""
    hint_key = f"{key}@{ypath[0]}" if len(ypath) == 2 and f"{key}@{ypath[0]}" in _UNION_HINTS \
        else key
    if not informative and len(errs) > 1 and hint_key in _UNION_HINTS:
        msg = f"must be {_UNION_HINTS[hint_key]}"
    value = err.get("input")
    # No 'got' for a missing key, nor for a check on the whole file (that would print it).
    shown = "" if etype == "missing" or not ypath else f" (got {fmt_value(value)})"
    return f"{where}: {dpath}: {msg}{shown}"



def format_validation_error(e: ValidationError, data: Any, *, model: type[BaseModel],
                            source: str = "<scenario>", lines: dict | None = None,
                            overridden: Sequence[tuple] = ()) -> str:
    """The one-line message for a pydantic error on the raw mapping ``data``.

    Parameters
    ----------
    e : pydantic.ValidationError
        The error of ``model.model_validate(data)``.
    data : mapping
        The raw mapping that was validated.
    model : pydantic model class
        The model it was validated against (:class:`~dobc_cli.scenario.Scenario`).
    source : str
        File name (or ``<scenario>``) the message starts with.
    lines : dict, optional
        YAML path -> 1-based line, from the loader.
    overridden : sequence of tuple
        YAML paths set by ``--set`` (reported as ``source (--set)``).

    Returns
    -------
    str
        The first problem, and how many more there are.
    """
    groups: dict[tuple, list] = {}
    for er in e.errors(include_url=False):
        ypath = _clean_loc(tuple(er["loc"]), data, model)
        # Errors inside one element of a union collapse onto the union's own path, and
        # the missing items of a short tuple onto the tuple's.
        key = ypath[:-1] + (-1,) if er["type"] == "missing" and ypath and isinstance(
            ypath[-1], int) else ypath
        for k in range(len(ypath)):
            if str(ypath[k]) in _UNION_HINTS and k < len(ypath) - 1:
                key = ypath[: k + 1]
                break
        groups.setdefault(key, []).append(er)
    items = list(groups.items())
    ypath, errs = items[0]
    # A mapping given where a number or a mapping may go (yaw: {mode: spin}): the problem
    # inside the mapping says more than "should be a valid number".
    if all(er["type"] in _TYPE_ERRORS for er in errs) and isinstance(lookup(data, ypath), dict):
        deeper = [(p, g) for p, g in items[1:] if len(p) > len(ypath) and p[:len(ypath)] == ypath]
        if deeper:
            ypath, errs = deeper[0]
            inner = lookup(data, items[0][0])
            k = len(items[0][0])
            if len(ypath) > k and isinstance(ypath[k], str) and ypath[k][:1].isupper() and \
                    ypath[k] not in inner:  # the union member's class name, not a key
                ypath = ypath[:k] + ypath[k + 1:]
    first = _format_group(ypath, errs, data, lines or {}, source, set(overridden), model)
    more = f" [and {len(groups) - 1} more problem(s)]" if len(groups) > 1 else ""
    return first + more
