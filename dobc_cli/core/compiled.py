"""Where the compiled core is cached, what invalidates it, and the notice before a cold compile.

Every jitted function of the core is decorated with :func:`njit` (numba's ``njit(cache=True)``
with this module's cache): its machine code is cached in one directory per version of the
core's source,

    ``$NUMBA_CACHE_DIR/dobc-core-<key>/`` (default ``$XDG_CACHE_HOME/dobc/numba/``, i.e.
    ``~/.cache/dobc/numba/dobc-core-<key>/``),

``<key>`` a hash over the source of every module compiled into a kernel (:data:`SOURCES`: the
core's modules and the constants they read from ``conventions``), the numba and Python versions.
An edit in any of them (``dynamics.py``, ``trig.py`` ...) moves to a new directory, so every
caller recompiles -- numba's own cache notices edits only in the file of the cached function.
Within a directory an entry is keyed by its file's content hash (not its modification time),
so a fresh clone or a reinstall of the same source finds it. Clearing: delete the directory
(``dobc warmup --clear`` removes every ``dobc-core-*`` of the cache root).

:func:`announce` prints the one-line notice before the kernels of a command compile in a
process that finds no cache for them, with the compile time measured on this machine the last
time (stored beside the caches), and a spinner on a terminal. A command that prints before it
flies (``dobc run``: the advisor's findings) calls :func:`notice_ahead` first, so that on a
cold cache the notice is its first line.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numba
from numba.core.caching import CompileResultCacheImpl, FunctionCache, _CacheLocator

from ..cachefiles import cache_home

_CORE = Path(__file__).resolve().parent
#: The source files whose text is compiled into the kernels (the key of the cache directory).
SOURCES = (*sorted(p.name for p in _CORE.glob("*.py")), "../conventions.py")
#: Compile time [s] assumed when none has been measured here yet: the 2-core AMD EPYC
#: development machine's own measurements of 2026-12-18 (its compile-seconds.json: 11.4, 16.6
#: and 3.3 s), rounded up. (They were 20, 25 and 10 s: a first run said "about 20 s" and took
#: 13 s in all.)
DEFAULT_SECONDS = {"flight": 12.0, "batch": 17.0, "metrics": 4.0}


def _key() -> str:
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode())
        h.update((_CORE / name).read_bytes())
    h.update(f"{numba.__version__} {sys.version_info[:3]}".encode())
    return h.hexdigest()[:16]


KEY = _key()


def cache_root() -> Path:
    """The directory holding the ``dobc-core-*`` caches (``NUMBA_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/dobc/numba``)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env)
    return cache_home() / "dobc" / "numba"


def cache_dir() -> Path:
    """The cache directory of this version of the core's source."""
    return cache_root() / f"dobc-core-{KEY}"


class _Locator(_CacheLocator):
    """numba cache locator: :func:`cache_dir`, entries stamped by their file's content."""

    def __init__(self, py_func: object, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._path = str(cache_dir())
        self._stamp = hashlib.sha256(Path(py_file).read_bytes()).hexdigest()

    def ensure_cache_path(self) -> None:
        os.makedirs(self._path, exist_ok=True)

    def get_cache_path(self) -> str:
        return self._path

    def get_source_stamp(self) -> str:
        return self._stamp

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func: object, py_file: str) -> _Locator:
        return cls(py_func, py_file)


class _Impl(CompileResultCacheImpl):
    _locator_classes = [_Locator]


class _Cache(FunctionCache):
    _impl_class = _Impl


def njit(*args: object, **kwargs: object) -> object:
    """``numba.njit(cache=True, ...)`` with the core's cache (module docstring)."""
    def wrap(func: object) -> object:
        disp = numba.njit(cache=True, **kwargs)(func)
        disp._cache = _Cache(disp.py_func)
        return disp

    if args and callable(args[0]):
        return wrap(args[0])
    return wrap


def is_cached(dispatcher: object) -> bool:
    """Whether ``dispatcher`` is compiled in this process or has an entry in its cache."""
    if dispatcher.overloads:  # not .signatures, which costs 35 us a call (once per flight)
        return True
    try:
        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except AttributeError:  # pragma: no cover - numba internals moved
        return True


_TIMES = "compile-seconds.json"


def _measured() -> dict:
    try:
        return json.loads((cache_root() / _TIMES).read_text())
    except (OSError, ValueError):
        return {}


def _record(what: str, seconds: float) -> None:
    try:
        data = _measured()
        data[what] = round(seconds, 1)
        cache_root().mkdir(parents=True, exist_ok=True)
        (cache_root() / _TIMES).write_text(json.dumps(data, sort_keys=True))
    except OSError:  # pragma: no cover - a read-only cache root: no figure kept
        pass


def expected_seconds(what: str) -> float:
    """The compile time of ``what`` measured here last, else :data:`DEFAULT_SECONDS`."""
    return float(_measured().get(what, DEFAULT_SECONDS[what]))


_said = False  # the notice was printed in this process
_timed: set[str] = set()  # the kinds whose compile was timed in this process

#: The kernel each kind of compile is timed on (module of ``dobc_cli.core``, name): a single
#: flight and a batch fly the same loop body; the metrics of batches are their own kernel.
KERNELS = {"flight": ("loop", "flights"), "batch": ("lanes", "flight_lanes"),
           "metrics": ("batch", "metrics_kernel")}


def _notice(seconds: float) -> str:
    return (f"compiling the simulation kernels once (about {seconds:.0f} s on this machine; "
            "later runs load them from the cache)")


def kernel(what: str) -> object:
    """The dispatcher :data:`KERNELS` names for ``what`` (its module imported, nothing
    compiled)."""
    import importlib

    module, name = KERNELS[what]
    return getattr(importlib.import_module(f"{__package__}.{module}"), name)


def notice_ahead(kinds: tuple[str, ...], stream: object = None) -> bool:
    """Print the notice now, before anything else a command prints, when a kernel of
    ``kinds`` (:data:`KERNELS`) is neither compiled nor cached: a command calls this first,
    so the notice is its first line on a cold cache (the advisor's findings follow) and
    nothing on a warm one. The time said is the sum over the kinds that will compile; the
    spinner and the timing stay with :func:`announce`. Returns whether it printed."""
    if _said:
        return False
    cold = [k for k in dict.fromkeys(kinds) if not is_cached(kernel(k))]
    return bool(cold) and _say(sum(expected_seconds(k) for k in cold), stream or sys.stderr)


def _say(seconds: float, stream: object) -> bool:
    """Print the notice unless this process did (:func:`notice_ahead`, :func:`announce`)."""
    global _said
    if _said:
        return False
    _said = True
    print(_notice(seconds), file=stream, flush=True)
    return True


@contextmanager
def announce(what: str, dispatchers: tuple, stream: object = None):
    """Around the first call of ``dispatchers`` (the kernels of ``what``): when one of them is
    neither compiled nor cached, print the notice on stderr (unless :func:`notice_ahead`
    did) and a spinner on a terminal before the body compiles them, and record how long it
    took. Once per ``what`` and process (an inner ``announce`` of the same kind is silent)."""
    if what in _timed or all(is_cached(d) for d in dispatchers):
        yield
        return
    _timed.add(what)
    out = stream or sys.stderr
    _say(expected_seconds(what), out)
    stop = threading.Event()
    spin = None
    if getattr(out, "isatty", lambda: False)() and os.environ.get("TERM") != "dumb":
        def spinner() -> None:
            t0 = time.monotonic()
            k = 0
            marks = "|/-\\"
            while not stop.wait(0.2):
                out.write(f"\r{marks[k % 4]} compiling ... {time.monotonic() - t0:4.0f} s")
                out.flush()
                k += 1
            out.write("\r" + " " * 30 + "\r")
            out.flush()

        spin = threading.Thread(target=spinner, daemon=True)
        spin.start()
    t0 = time.perf_counter()
    try:
        yield
    finally:
        stop.set()
        if spin is not None:
            spin.join()
    _record(what, time.perf_counter() - t0)
