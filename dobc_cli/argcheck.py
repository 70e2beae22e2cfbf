"""The Python API's type checks at the door.

A wrong argument type (``run_scenario("file.yaml")``, ``with_values(None)``,
``open_result(5)``) is a :class:`~dobc_cli.errors.ConfigError` naming the function, the
argument, what was given and what is expected -- never a bare AttributeError or TypeError from
deep inside, nor a RecursionError on a deeply nested value. (The check that an argument is a
Scenario lives with the schema: :func:`dobc_cli.scenario.door.need_scenario`.)
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

from .errors import ConfigError

#: Deepest nesting of lists/dicts accepted in a value given to the API (a scenario file's
#: limit, dobc_cli.safe_yaml).
MAX_VALUE_DEPTH = 64
#: Most items (list entries, mapping keys, over the whole value) accepted in one such value.
MAX_VALUE_ITEMS = 1_000_000


def _kind(v: Any) -> str:
    return "None" if v is None else type(v).__name__


def need_path(fn: str, arg: str, v: Any) -> None:
    """``v`` is a str or os.PathLike (not bytes, not a bool) without NUL bytes."""
    if isinstance(v, bool) or not isinstance(v, (str, os.PathLike)):
        raise ConfigError(f"{fn}: {arg} must be a path (str or pathlib.Path), got {_kind(v)}")
    if "\x00" in os.fspath(v):
        raise ConfigError(f"{fn}: {arg} {os.fspath(v)!r} contains a NUL byte")


def need_strings(fn: str, arg: str, v: Any) -> None:
    """``v`` is a sequence of str (a single str is refused: it would be read per character)."""
    if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) and not isinstance(
            v, (set, frozenset)):
        raise ConfigError(f"{fn}: {arg} must be a list of str, got {_kind(v)}")
    for k, item in enumerate(v):
        if not isinstance(item, str):
            raise ConfigError(f"{fn}: {arg}[{k}] must be a str, got {_kind(item)}")


def need_bool(fn: str, arg: str, v: Any) -> None:
    """``v`` is a bool (``write=1`` works, ``write="no"`` would be true)."""
    if not isinstance(v, bool):
        raise ConfigError(f"{fn}: {arg} must be True or False, got {_kind(v)}")


def need_mapping(fn: str, arg: str, v: Any) -> None:
    """``v`` is a mapping with non-empty str keys, and its values are of bounded depth."""
    if not isinstance(v, Mapping):
        raise ConfigError(f"{fn}: {arg} must be a mapping of dotted paths to values, e.g. "
                          f"{{'plant.mass': 0.6}}, got {_kind(v)}")
    for k in v:
        if not isinstance(k, str) or not k or any(not p for p in k.split(".")):
            raise ConfigError(f"{fn}: {arg}: the key {k!r} ({_kind(k)}) is not a dotted path "
                              "such as 'plant.mass'")
        need_shallow(fn, f"{arg}[{k!r}]", v[k])


def need_shallow(fn: str, arg: str, v: Any) -> None:
    """``v`` nests lists/tuples/dicts at most :data:`MAX_VALUE_DEPTH` deep (a cycle too) and
    holds at most :data:`MAX_VALUE_ITEMS` items; checked without recursion."""
    stack = [(v, 1)]
    seen = 0
    while stack:
        x, depth = stack.pop()
        if not isinstance(x, (list, tuple, dict)):
            continue
        if depth > MAX_VALUE_DEPTH:
            raise ConfigError(f"{fn}: {arg} is nested deeper than {MAX_VALUE_DEPTH} levels")
        items = list(x.keys()) + list(x.values()) if isinstance(x, dict) else list(x)
        seen += len(items)
        if seen > MAX_VALUE_ITEMS:
            raise ConfigError(f"{fn}: {arg} holds more than {MAX_VALUE_ITEMS:,} items")
        stack.extend((i, depth + 1) for i in items)
