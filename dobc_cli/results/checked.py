"""Validated reading of the HDF5 files dobc writes (result.h5, sweep.h5, robustness.h5).

Every reader goes through these helpers, so a forged or foreign file is refused with one
:class:`~dobc_cli.errors.ResultError` naming the file and the item (``/runs/dobc/t``,
``attribute seed``) instead of a traceback or an allocation of what a header claims:

- a dataset's size is checked in its header (:data:`MAX_DATASET_VALUES`) before it is read,
  and its dtype (numbers or text) and rank against what dobc writes;
- numbers that must be finite (times, seeds, counts) are checked for it;
- JSON in an attribute is at most :data:`MAX_JSON_DEPTH` levels deep and
  :data:`MAX_TEXT_BYTES` long (a 10^5-deep list is refused before the parser recurses).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ResultError

#: Most values one dataset may hold when read: (10^6 steps + 1) x 12 states is 1.2e7; a
#: 10^7-point sweep's per-point tables 1e7.
MAX_DATASET_VALUES = 50_000_000
#: Longest text attribute read (the resolved scenario, JSON tables) [bytes].
MAX_TEXT_BYTES = 50_000_000
#: Deepest nesting accepted in a JSON attribute (dobc writes at most 3 levels).
MAX_JSON_DEPTH = 64
#: Largest integer a seed or count may be (int64).
MAX_INT = 2**63 - 1


def fail(path: Path | str, item: str, problem: str) -> ResultError:
    """The one error of a reader: ``file: item: problem``."""
    return ResultError(f"{path}: {item}: {problem} (not a file in dobc's layout)")


def dataset(f: Any, name: str, path: Path | str, *, text: bool = False, ndim: tuple = (),
            finite: bool = False, optional: bool = False) -> np.ndarray | None:
    """The dataset ``name`` of the open group ``f``, checked before it is read.

    ``text``: a string dataset (returned as ``str`` objects); else real numbers. ``ndim``: the
    ranks allowed (empty: any). ``finite``: every value finite. ``optional``: None if absent.
    """
    import h5py

    d = f.get(name)
    item = f"{f.name.rstrip('/')}/{name}"
    if d is None:
        if optional:
            return None
        raise fail(path, item, "missing")
    if not isinstance(d, h5py.Dataset):
        raise fail(path, item, "is a group, not a dataset")
    return read(d, path, item, text=text, ndim=ndim, finite=finite)


def read(d: Any, path: Path | str, item: str, *, text: bool = False, ndim: tuple = (),
         finite: bool = False) -> np.ndarray:
    """Read the open dataset ``d`` after checking its size, dtype and rank (see
    :func:`dataset`); ``text`` None accepts either kind."""
    import h5py

    shape = d.shape
    if shape is None:
        raise fail(path, item, "an empty (null) dataset")
    if ndim and len(shape) not in ndim:
        raise fail(path, item, f"has shape {shape}; expected {' or '.join(map(str, ndim))} "
                   "dimension(s)")
    n = int(np.prod(shape, dtype=np.float64)) if shape else 1
    if n > MAX_DATASET_VALUES:
        raise fail(path, item, f"declares {n:.3g} values; at most {MAX_DATASET_VALUES:,}")
    is_text = h5py.check_string_dtype(d.dtype) is not None
    if text is not None and is_text != text:
        raise fail(path, item, "holds text where numbers belong" if is_text else
                   f"holds {d.dtype} where text belongs")
    try:
        if is_text:
            return np.asarray(d.asstr()[()], dtype=object)
        if d.dtype.kind not in "fiub" or d.dtype.names is not None:
            raise fail(path, item, f"holds {d.dtype}; real numbers are needed")
        a = np.asarray(d[()])
    except ResultError:
        raise
    except (OSError, ValueError, TypeError, UnicodeDecodeError) as e:
        raise fail(path, item, f"unreadable ({type(e).__name__}: {e})") from None
    if finite and a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise fail(path, item, "holds a non-finite value (NaN or inf)")
    return a


def _absent(path: Path | str, item: str, default: Any) -> Any:
    """An absent attribute: its ``default``, or (None) the one-line refusal."""
    if default is not None:
        return default
    raise fail(path, item, "missing")


def attr_text(attrs: Any, key: str, path: Path | str, *, where: str = "",
              default: str | None = None) -> str:
    """A text attribute (bytes decoded); ``default`` when absent (None: required)."""
    item = f"{where}attribute {key}"
    if key not in attrs:
        return _absent(path, item, default)
    v = attrs[key]
    if isinstance(v, np.ndarray) and v.shape == ():
        v = v[()]
    if isinstance(v, bytes):
        try:
            v = v.decode()
        except UnicodeDecodeError:
            raise fail(path, item, "is not UTF-8 text") from None
    if isinstance(v, np.generic):
        v = v.item()
    if not isinstance(v, str):
        raise fail(path, item, f"is {type(v).__name__}, not text")
    if len(v) > MAX_TEXT_BYTES:
        raise fail(path, item, f"is {len(v)} characters long; at most {MAX_TEXT_BYTES:,}")
    return v


def attr_number(attrs: Any, key: str, path: Path | str, *, where: str = "",
                integer: bool = False, finite: bool = True, nan_ok: bool = False,
                default: float | None = None) -> float | int:
    """A numeric attribute: a real number (``integer``: an integer within int64), finite
    unless ``finite`` is false (``nan_ok``: NaN allowed, not inf)."""
    item = f"{where}attribute {key}"
    if key not in attrs:
        return _absent(path, item, default)
    v = attrs[key]
    if isinstance(v, np.ndarray):
        if v.size != 1:
            raise fail(path, item, f"has shape {v.shape}; one number is needed")
        v = v.reshape(())[()]
    if isinstance(v, (bytes, str, bool, np.bool_, complex, np.complexfloating)):
        # complex: float() would drop the imaginary part (with a ComplexWarning)
        raise fail(path, item, f"is {type(v).__name__}, not a real number")
    try:
        x = float(v)
    except (TypeError, ValueError, OverflowError):
        raise fail(path, item, f"is {type(v).__name__}, not a number") from None
    if integer:
        if not np.isfinite(x) or x != int(x) or abs(int(v)) > MAX_INT:
            raise fail(path, item, f"is {v!r}; an integer within int64 is needed")
        return int(v)
    if np.isnan(x) and (nan_ok or not finite):
        return x
    if finite and not np.isfinite(x):
        raise fail(path, item, f"is {x}; a finite number is needed")
    return x


def json_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in JSON text (strings skipped), without parsing."""
    depth = best = 0
    in_str = esc = False
    for c in text:
        if in_str:
            if esc:
                esc = False
            elif c == "\\":
                esc = True
            elif c == '"':
                in_str = False
        elif c == '"':
            in_str = True
        elif c in "[{":
            depth += 1
            best = max(best, depth)
        elif c in "]}":
            depth -= 1
    return best


def attr_json(attrs: Any, key: str, path: Path | str, *, where: str = "",
              default: Any = None) -> Any:
    """A JSON attribute, parsed after its depth is checked (``default`` when absent)."""
    if key not in attrs and default is not None:
        return default
    text = attr_text(attrs, key, path, where=where)
    item = f"{where}attribute {key}"
    if json_depth(text) > MAX_JSON_DEPTH:
        raise fail(path, item, f"JSON nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as e:
        raise fail(path, item, f"not JSON ({type(e).__name__})") from None
