"""Raw scenario mappings by dotted path: read a value (:func:`lookup`), write one
(:func:`set_path`). Plain dicts and lists, before validation; nothing here knows the schema."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..errors import ConfigError


def lookup(data: Any, ypath: Sequence[Any]) -> Any:
    """The value at a path (keys, list indices) of a raw mapping; None where it is absent."""
    for p in ypath:
        if isinstance(data, dict):
            data = data.get(p)
        elif isinstance(data, list) and isinstance(p, int) and p < len(data):
            data = data[p]
        else:
            return None
    return data


def set_path(data: dict, path: str | Sequence[str], value: Any) -> None:
    """Set ``value`` at a dotted path of a raw scenario mapping, in place.

    The one way dobc writes a value by path: ``--set`` overrides, sweep points and robustness
    grid points all come through here, so each reports a path into a value that is not a
    section the same way.

    Parameters
    ----------
    data : dict
        Raw (not yet validated) scenario mapping; missing sections are created.
    path : str or sequence of str
        ``"plant.mass"`` or ``("plant", "mass")``.
    value : Any
        The raw value (validated later, with the whole scenario).

    Raises
    ------
    ConfigError
        A part of the path other than the last names a value that is not a section.
    """
    keys = tuple(path.split(".")) if isinstance(path, str) else tuple(path)
    node = data
    for i, k in enumerate(keys[:-1]):
        nxt = node.get(k)
        if nxt is None:
            nxt = node[k] = {}
        elif not isinstance(nxt, dict):
            raise ConfigError(f"'{'.'.join(keys[: i + 1])}' is not a section")
        node = nxt
    node[keys[-1]] = value
