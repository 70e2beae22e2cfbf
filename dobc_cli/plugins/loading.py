"""Finding a plug-in's class: a file, a module, an installed entry point or a built-in.

A scenario names a plug-in by one string (``controllers: [{plugin: ..., name: ...}]``):

- ``"my_law.py:MyLaw"`` -- class ``MyLaw`` of a Python file (a relative path is relative to
  the scenario file; the resolved scenario stores the absolute path);
- ``"package.module:Class"`` -- a class of an importable module;
- ``"name"`` -- an entry point of an installed package in the group ``dobc.controllers``, or
  one of dobc's own (:data:`BUILTINS`, e.g. ``se3``).

Files and modules execute code the scenario names, so the command line refuses them unless
the user consents (``--allow-plugins`` or ``DOBC_ALLOW_PLUGINS=1``; :func:`needs_consent`).
Installed entry points and the built-ins were installed by the user and need no flag.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from ..errors import ConfigError
from ..scenario.schema import PLUGIN_FILE as _FILE
from ..scenario.schema import PLUGIN_MODULE as _MODULE

#: The entry-point group installed packages register their controllers in.
ENTRY_POINT_GROUP = "dobc.controllers"
#: Environment variable that gives consent like ``--allow-plugins``.
CONSENT_ENV = "DOBC_ALLOW_PLUGINS"
#: dobc's own controllers written against the plug-in interface (no consent needed).
BUILTINS = {"se3": "dobc_cli.plugins.se3:SE3"}

Kind = Literal["file", "module", "entry_point", "builtin"]


@dataclass(frozen=True)
class PluginRef:
    """A parsed plug-in string: its kind, the file or module, the class or entry-point name."""

    kind: Kind
    target: str  # the file path, the module, or the entry-point name
    attr: str  # the class name ("" for an entry point)

    @property
    def executes(self) -> str:
        """What loading it runs, for the consent message."""
        return self.target if self.kind == "file" else f"module {self.target}"


def parse(spec: str) -> PluginRef:
    """Parse a plug-in string (valid by the schema's ``plugin_spec_problem``)."""
    m = _FILE.match(spec)
    if m:
        return PluginRef("file", m["path"], m["cls"])
    m = _MODULE.match(spec)
    if m:
        return PluginRef("module", m["mod"], m["cls"])
    if spec in BUILTINS:
        mod, cls = BUILTINS[spec].split(":")
        return PluginRef("builtin", mod, cls)
    return PluginRef("entry_point", spec, "")


def needs_consent(spec: str) -> bool:
    """True for a file or a module plug-in (code the scenario names), False for entry points
    of installed packages and dobc's built-ins."""
    return parse(spec).kind in ("file", "module")


_CACHE: dict[tuple, type] = {}


def load_class(spec: str) -> type:
    """The plug-in's class. Files are imported once per (path, modification time).

    Raises
    ------
    ConfigError
        The file, module, class or entry point does not exist or fails to import (one line).
    """
    ref = parse(spec)
    key: tuple = (spec,)
    if ref.kind == "file":
        path = Path(ref.target).expanduser()
        if not path.is_file():
            raise ConfigError(f"plug-in {spec!r}: no such file {path}")
        path = path.resolve()
        key = (str(path), path.stat().st_mtime_ns, ref.attr)
    if key in _CACHE:
        return _CACHE[key]
    try:
        if ref.kind == "file":
            obj = _from_file(path, ref.attr)
        elif ref.kind == "entry_point":
            obj = _from_entry_point(ref.target)
        else:
            obj = getattr(importlib.import_module(ref.target), ref.attr)
    except ConfigError:
        raise
    except AttributeError:
        raise ConfigError(f"plug-in {spec!r}: {ref.target} has no class {ref.attr!r}"
                          ) from None
    except Exception as e:  # the user's module failed to import: say where, in one line
        raise ConfigError(f"plug-in {spec!r}: cannot import {ref.target}: "
                          f"{type(e).__name__}: {e}") from None
    if not isinstance(obj, type) or not callable(getattr(obj, "step", None)):
        raise ConfigError(f"plug-in {spec!r}: {obj!r} is not a class with a step(obs) method")
    _CACHE[key] = obj
    return obj


def _from_file(path: Path, attr: str) -> object:
    name = "dobc_plugin_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    mspec = importlib.util.spec_from_file_location(name, path)
    if mspec is None or mspec.loader is None:  # pragma: no cover - a .py path always loads
        raise ConfigError(f"plug-in {path}: not a Python file")
    module = importlib.util.module_from_spec(mspec)
    sys.modules[name] = module  # dataclasses and pickling look their module up here
    try:
        mspec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return getattr(module, attr)


def _from_entry_point(name: str) -> object:
    from importlib.metadata import entry_points

    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if not found:
        known = sorted({ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)} | set(BUILTINS))
        raise ConfigError(f"plug-in {name!r}: no installed entry point of that name in the "
                          f"group {ENTRY_POINT_GROUP} (installed: {', '.join(known)})")
    return found[0].load()
