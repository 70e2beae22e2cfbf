"""Reference trajectories read from files: CSV (header ``t,x,y,z[,psi]``) or NPZ.

A file is read once per (path, size, modification time) and checked: at least two samples,
finite values, strictly increasing time from at most 0. Its samples are interpolated linearly
at the controller's sample times (exact at the file's own times), so a file written at the
sample times of a flight reproduces that flight's reference to the digits stored.
"""

from __future__ import annotations

import os
import stat
from functools import lru_cache
from pathlib import Path

import numpy as np

COLUMNS = ("t", "x", "y", "z", "psi")
#: Largest reference file read [bytes] (10^6 samples of five columns as CSV: ~100 MB).
MAX_REFERENCE_BYTES = 200_000_000
#: Most values one NPZ array may hold (checked in its header, before anything is allocated).
MAX_REFERENCE_VALUES = 10_000_000
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_NPY_MAGIC = b"\x93NUMPY"


def load_reference_file(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(t, samples)``: times [s] ``(n,)`` and ``(n, 3)`` or ``(n, 4)`` samples [m, rad].

    Raises
    ------
    ValueError
        One sentence naming the problem (unreadable, missing column, non-monotonic or too short).
    """
    p = Path(path)
    if "\x00" in str(p):
        raise ValueError(f"cannot read {str(p)!r}: the path contains a NUL byte")
    try:
        st = os.stat(p)
    except OSError as e:
        raise ValueError(f"cannot read {p}: {e.strerror or e}") from None
    # A FIFO would block the read, a character device never end it (as for CONFIG).
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{p}: not a regular file; a reference is read only from a regular file")
    if st.st_size > MAX_REFERENCE_BYTES:
        raise ValueError(f"{p}: {st.st_size} bytes; a reference file is at most "
                         f"{MAX_REFERENCE_BYTES} bytes")
    t, r = _load(str(p), st.st_size, st.st_mtime_ns)
    return t, r


@lru_cache(maxsize=16)
def _load(path: str, size: int, mtime: int) -> tuple[np.ndarray, np.ndarray]:
    cols = _read_npz(path) if path.endswith(".npz") else _read_csv(path)
    for c in COLUMNS[:4]:
        if c not in cols:
            raise ValueError(f"{path}: no column '{c}' (need t, x, y, z and optionally psi)")
    t = np.asarray(cols["t"], dtype=float).ravel()
    names = COLUMNS[1:] if "psi" in cols else COLUMNS[1:4]
    r = np.column_stack([np.asarray(cols[c], dtype=float).ravel() for c in names])
    if t.size < 2 or r.shape[0] != t.size:
        raise ValueError(f"{path}: needs at least 2 samples of equal length (got {t.size})")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r))):
        raise ValueError(f"{path}: non-finite value")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"{path}: time must be strictly increasing (t[{k}] = {t[k]:g}, "
                         f"t[{k + 1}] = {t[k + 1]:g})")
    if t[0] > 0:
        raise ValueError(f"{path}: time starts at {t[0]:g} s, after the flight's start 0 s")
    t.setflags(write=False)
    r.setflags(write=False)
    return t, r


def _read_csv(path: str) -> dict[str, np.ndarray]:
    import warnings

    try:
        # utf-8-sig: Excel's "CSV UTF-8" starts with a byte-order mark.
        with open(path, encoding="utf-8-sig") as f:
            header = [h.strip() for h in f.readline().split(",")]
            with warnings.catch_warnings():  # an empty body: reported below, not warned
                warnings.simplefilter("ignore")
                data = np.loadtxt(f, delimiter=",", ndmin=2)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"{path}: not a CSV of numbers with a header t,x,y,z[,psi] "
                         f"({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
    if data.size and data.shape[1] != len(header):
        raise ValueError(f"{path}: {data.shape[1]} columns but {len(header)} header names")
    return {h: data[:, k] for k, h in enumerate(header)} if data.size else {h: np.zeros(0)
                                                                           for h in header}


def _read_npz(path: str) -> dict[str, np.ndarray]:
    """The arrays of an NPZ file, each checked in its header (dtype, shape, size) before it is
    read: a header claiming 10^11 values is refused without allocating them."""
    import zipfile

    with open(path, "rb") as f:
        head = f.read(8)
    if not head:
        raise ValueError(f"{path}: empty file, not an NPZ archive")
    if head.startswith(_NPY_MAGIC):
        raise ValueError(f"{path}: a single .npy array, not an .npz archive of the arrays t, x, "
                         "y, z[, psi] (save it with numpy.savez)")
    if not head.startswith(_ZIP_MAGIC):
        raise ValueError(f"{path}: not an NPZ archive (no zip signature)")
    out = {}
    try:
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                name = info.filename.removesuffix(".npy")
                if name not in COLUMNS:
                    continue
                if info.file_size > 16 * MAX_REFERENCE_VALUES + 4096:
                    raise ValueError(f"array '{name}' unpacks to {info.file_size} bytes")
                with z.open(info) as m:
                    out[name] = _read_member(m, name)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    except Exception as e:  # noqa: BLE001 - BadZipFile, EOFError, zlib.error, OSError, ...
        raise ValueError(f"{path}: not a readable NPZ archive ({type(e).__name__}: "
                         f"{str(e).splitlines()[0] if str(e) else 'damaged'})") from None
    return out


def _read_member(m, name: str) -> np.ndarray:
    fmt = np.lib.format
    version = fmt.read_magic(m)
    shape, fortran, dtype = (fmt.read_array_header_1_0(m) if version == (1, 0)
                             else fmt.read_array_header_2_0(m))
    if dtype.names is not None or dtype.kind not in "fiu":
        what = {"c": "complex (the imaginary part would be dropped)", "b": "boolean",
                "O": "Python objects", "U": "text", "S": "bytes", "V": "structured records",
                "M": "dates", "m": "time deltas"}.get(dtype.kind, str(dtype))
        raise ValueError(f"array '{name}' holds {what}; real numbers are needed")
    n = 1
    for k in shape:
        n *= int(k)
    if n > MAX_REFERENCE_VALUES:
        raise ValueError(f"array '{name}' declares {n} values; at most "
                         f"{MAX_REFERENCE_VALUES:,}")
    if len(shape) > 2 or (len(shape) == 2 and 1 not in shape):
        raise ValueError(f"array '{name}' has shape {tuple(shape)}; one column of samples is "
                         "needed")
    data = m.read(n * dtype.itemsize)
    if len(data) != n * dtype.itemsize:
        raise ValueError(f"array '{name}' is truncated")
    return np.frombuffer(data, dtype=dtype).astype(float)


def file_reference(path: str | Path, t: np.ndarray) -> np.ndarray:
    """The file's reference at times ``t`` [s]: ``(len(t), 3 or 4)``, linear interpolation."""
    tf, rf = load_reference_file(path)
    return np.column_stack([np.interp(t, tf, rf[:, k]) for k in range(rf.shape[1])])
