"""Reading scenario files and applying ``--set`` overrides.

Precedence, stated once and implemented in :func:`load_scenario`: built-in defaults (the paper's
preset) < the YAML file < ``--set key=value`` overrides. The overrides are applied to the raw
mapping *before* validation, so the validated, resolved :class:`Scenario` is the single source of
truth and is what gets stored with the results.

YAML is parsed once with the safe loader: the node tree is composed, checked (repeated keys, a
node budget against alias bombs, the line of every path) and only then constructed.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ..errors import ConfigError
from ..safe_yaml import (
    MAX_YAML_DEPTH,
    GuardedLoader,
    YamlLineError,
    depth_message,
    node_problem,
    read_capped,
)
from .messages import dotted, fmt_value, format_validation_error
from .paths import set_path
from .schema import Scenario

MAX_FILE_BYTES = 1_000_000
MAX_YAML_NODES = 100_000

__all__ = ["MAX_FILE_BYTES", "MAX_YAML_NODES", "SourceMap", "apply_overrides", "load_scenario",
           "load_with_source", "locate", "parse_override", "validate_data"]

# A structural problem at a known line of the file (reported as ``file:line: ...``).
_YamlKeyError = YamlLineError


def _node_lines(node: yaml.Node, path: tuple = (), out: dict | None = None,
                budget: list | None = None) -> dict:
    """Map each YAML path (tuple of keys/indices) to its 1-based line, counting nodes.

    Aliases are walked into, so the count and the depth are those of the constructed data:
    both are checked before going deeper (an alias bomb; deep nesting built from aliases).
    """
    out = {} if out is None else out
    budget = [0, len(path)] if budget is None else budget  # [nodes so far, depth of the root]
    budget[0] += 1
    if budget[0] > MAX_YAML_NODES:
        raise ConfigError(f"the YAML document expands to more than {MAX_YAML_NODES} nodes "
                          "(an alias bomb?)")
    if len(path) - budget[1] > MAX_YAML_DEPTH:
        raise _YamlKeyError(node.start_mark.line + 1, depth_message())
    out.setdefault(path, node.start_mark.line + 1)
    problem = node_problem(node)
    if problem:
        got = node.value if isinstance(node, yaml.ScalarNode) else node.tag.rsplit(":", 1)[-1]
        raise _YamlKeyError(node.start_mark.line + 1, f"{dotted(path) or '<top level>'}: "
                            f"{problem} (got {fmt_value(got)})")
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k.value)
            line = k.start_mark.line + 1
            ident = f"{getattr(k, 'tag', '')}:{key}"  # 1 and "1" are different keys
            if ident in seen and key != "<<":
                # YAML loaders keep the last value silently; a repeated key is a mistake.
                raise _YamlKeyError(line, f"{dotted((*path, key))}: duplicate key (first at line "
                                    f"{seen[ident]}); each key may appear once")
            seen[ident] = line
            out[(*path, key)] = line
            _node_lines(v, (*path, key), out, budget)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _node_lines(v, (*path, i), out, budget)
    return out


def _parse_yaml(text: str, root: tuple = ()) -> tuple[Any, dict]:
    """Parse YAML once with the safe loader: ``(data, lines)``.

    The node tree is composed first and checked (:func:`_node_lines`: repeated keys, the
    alias-bomb node budget, the line of every path below ``root``) before any Python object
    is constructed from it. An empty document is ``(None, {})``.
    """
    loader = GuardedLoader(text)  # nesting depth and recursive aliases refused while composing
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines = _node_lines(node, root)
        return loader.construct_document(node), lines
    finally:
        loader.dispose()


def _read_yaml(path: Path) -> tuple[dict, dict]:
    """Read a scenario file safely: size-limited, safe loader, alias-bomb guard."""
    raw = read_capped(path, MAX_FILE_BYTES)  # regular files only; the bytes read are counted
    if b"\x00" in raw:
        raise ConfigError(f"{path}: binary file, expected YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start})") from None
    try:
        data, lines = _parse_yaml(text)
    except _YamlKeyError as e:
        raise ConfigError(f"{path}:{e.line}: {e}") from None
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise ConfigError(f"{where}: YAML error: {_yaml_problem(e)}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: YAML error: {e}") from None
    if data is None:
        raise ConfigError(f"{path}: empty file; write at least 'name: <scenario>' (an almost "
                          "empty file is the paper's preset)")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections (plant, design, "
                          f"controller, trajectory, ...), got a {type(data).__name__}")
    return data, lines


def parse_override(item: str) -> tuple[tuple[str, ...], Any]:
    """Parse one ``--set dotted.key=value``; the value is read as YAML (``0.7``, ``[1, 2]``)."""
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not p for p in key.split(".")):
        raise ConfigError(f"--set {fmt_value(item)}: expected KEY=VALUE with a dotted key, e.g. "
                          "--set plant.mass_scale=0.7")
    try:
        parsed, _ = _parse_yaml(value, tuple(key.split(".")))
    except _YamlKeyError as e:
        raise ConfigError(f"--set {fmt_value(item)}: {e}") from None
    except ConfigError as e:
        raise ConfigError(f"--set {fmt_value(item)}: {e}") from None
    except yaml.constructor.ConstructorError as e:
        raise ConfigError(f"--set {fmt_value(item)}: {_yaml_problem(e)}") from None
    except yaml.MarkedYAMLError as e:
        raise ConfigError(f"--set {fmt_value(item)}: the value is not valid YAML "
                          f"({_yaml_problem(e)})") from None
    except yaml.YAMLError:
        raise ConfigError(f"--set {fmt_value(item)}: the value is not valid YAML") from None
    return tuple(key.split(".")), parsed


def _yaml_problem(e: yaml.MarkedYAMLError) -> str:
    """The problem of a YAML error, with a hint only where it is due to a tag or a merge key."""
    problem = e.problem or e.context or "invalid YAML"
    if isinstance(e, yaml.constructor.ConstructorError):
        if "merging" in (e.context or "") or "merging" in problem:
            return (f"{problem} (a merge key '<<' takes an alias of a mapping or a list of "
                    "them, e.g. '<<: *defaults')")
        if "constructor for the tag" in problem:
            return f"{problem} (only plain YAML is allowed: no tags that build objects)"
    return problem


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """Return a copy of ``data`` with each ``--set`` override applied in order."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        keys, value = parse_override(item)
        try:
            set_path(out, keys, value)
        except ConfigError as e:
            raise ConfigError(f"--set {fmt_value(item)}: {e}") from None
    return out


def validate_data(data: dict, *, source: str = "<scenario>", lines: dict | None = None,
                  overridden: Sequence[tuple] = ()) -> Scenario:
    """Validate a raw mapping into a :class:`Scenario`.

    Raises
    ------
    ConfigError
        One line naming the first problem (and how many more there are).
    """
    try:
        return Scenario.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(e, data, model=Scenario, source=source,
                                                  lines=lines, overridden=overridden)) from None


@dataclass(frozen=True)
class SourceMap:
    """Where each key of a loaded scenario came from: the file, its lines, the ``--set`` keys.

    Kept beside the :class:`Scenario` (not in it: two scenarios with equal values are equal
    wherever they came from), so an error found after validation -- a failed design check --
    can name ``file:line`` without reading the file again.
    """

    source: str = "<scenario>"
    lines: Mapping[tuple, int] = field(default_factory=dict)
    overridden: tuple[tuple, ...] = ()

    def locate(self, dotted: str) -> str:
        """``file:line`` of a dotted key (the deepest part present), ``file (--set)`` for an
        overridden key, or ``file``."""
        keys = tuple(dotted.split(".")) if dotted else ()
        if keys and any(keys[: len(o)] == o or o[: len(keys)] == keys for o in self.overridden):
            return f"{self.source} (--set)"
        for k in range(len(keys), 0, -1):
            if keys[:k] in self.lines:
                return f"{self.source}:{self.lines[keys[:k]]}"
        return self.source


def locate(path: str | Path, dotted: str) -> str:
    """``file:line`` of a dotted key in a scenario file (the deepest part present), or ``file``."""
    try:
        _, lines = _read_yaml(Path(path))
    except ConfigError:
        return str(path)
    return SourceMap(str(path), lines).locate(dotted)


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Load, override and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        YAML scenario file.
    overrides : sequence of str
        ``dotted.key=value`` items, applied in order after the file and before validation.

    Returns
    -------
    Scenario
        Frozen and resolved; ``name`` defaults to the file's stem.
    """
    return load_with_source(path, overrides)[0]


def load_with_source(path: str | Path, overrides: Sequence[str] = ()
                     ) -> tuple[Scenario, SourceMap]:
    """As :func:`load_scenario`, also returning where each key came from."""
    from ..argcheck import need_path, need_strings

    need_path("load_scenario", "path", path)
    need_strings("load_scenario", "overrides", overrides)
    path = Path(path)
    data, lines = _read_yaml(path)
    data = dict(data)
    data.setdefault("name", path.stem)
    data = apply_overrides(data, overrides)
    _anchor_file_paths(data, path.parent)
    overridden = tuple(parse_override(o)[0] for o in overrides)
    sc = validate_data(data, source=str(path), lines=lines, overridden=overridden)
    return sc, SourceMap(str(path), lines, overridden)


def _anchor_file_paths(data: dict, base: Path) -> None:
    """Make a file trajectory's relative ``path`` relative to the scenario file's directory
    (the resolved scenario stores the absolute path, so it flies from anywhere)."""
    _anchor_plugins(data, base)
    traj = data.get("trajectory")
    if isinstance(traj, dict) and traj.get("type") == "file" and isinstance(traj.get("path"),
                                                                             str):
        try:  # a loop, a NUL, an unknown ~user: not resolved, the validator says why
            p = Path(traj["path"]).expanduser()
        except RuntimeError:
            p = Path(traj["path"])
        if not p.is_absolute():
            try:
                traj["path"] = str((base / p).resolve())
            except (OSError, RuntimeError, ValueError):
                traj["path"] = os.path.abspath(base / p) if "\x00" not in str(p) \
                    else traj["path"]


def _anchor_plugins(data: dict, base: Path) -> None:
    """The same for a plug-in's ``file.py:Class`` (in ``controllers`` or ``plugins``)."""
    from .schema import PLUGIN_FILE

    ctrls = data.get("controllers")
    entries = [e for e in ctrls if isinstance(e, dict)] if isinstance(ctrls, list) else []
    plugins = data.get("plugins")
    if isinstance(plugins, dict):
        entries += [e for e in plugins.values() if isinstance(e, dict)]
    for e in entries:
        m = PLUGIN_FILE.match(e["plugin"]) if isinstance(e.get("plugin"), str) else None
        try:  # ~nosuchuser, a loop, a NUL: left as written, the validator says why
            if m and not Path(m["path"]).expanduser().is_absolute():
                e["plugin"] = f"{(base / Path(m['path']).expanduser()).resolve()}:{m['cls']}"
        except (OSError, RuntimeError, ValueError):
            pass
