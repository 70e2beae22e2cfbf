"""The result files' datasets and float attributes, written through h5py's low-level calls.

The same file bytes as ``create_dataset`` and ``attrs[k] = v`` (tests/test_run_overheads.py)
at a fraction of their Python cost: a 1000-seed ``result.h5`` (:mod:`dobc_cli.results.layout`)
has some 150 datasets and 600 float attributes.

May import: NumPy and h5py (imported on first use).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np

__all__ = ["dataset", "float_attrs"]


def dataset(group, name: str, data: np.ndarray, units: str, columns=None) -> None:
    # Every array is gzip'd (the contract); a scalar cannot be chunked, so it is stored plain.
    data = np.asarray(data)
    if data.ndim >= 1 and data.size > 0 and data.dtype.kind in "fiu":
        _numeric_ds(group, name, data, units, columns)
        return
    kw = {"compression": "gzip", "compression_opts": 4, "shuffle": True} \
        if data.ndim >= 1 and data.size > 0 else {}
    d = group.create_dataset(name, data=data, **kw)
    d.attrs["units"] = units
    if columns is not None:
        d.attrs["columns"] = ", ".join(columns)


#: Dataset creation property lists by (shape, dtype): what h5py's ``create_dataset(...,
#: compression="gzip", compression_opts=4, shuffle=True)`` builds for them (its chunk guess
#: depends on nothing else), made once.
_DCPL: dict = {}


def _numeric_ds(group, name: str, data: np.ndarray, units: str, columns) -> None:
    """:func:`dataset` of a non-empty numeric array through h5py's low-level calls: the dataset and
    its text attributes h5py's ``create_dataset`` and ``attrs[k] = v`` make (the same chunks,
    filters, types and no times), at a fifth of the cost (a 1000-seed result has some 150
    datasets: 0.2 s of writing)."""
    from h5py import filters, h5, h5a, h5d, h5p, h5s, h5t

    data = np.ascontiguousarray(data)
    key = (data.shape, data.dtype.str)
    made = _DCPL.get(key)
    if made is None:
        dcpl = filters.fill_dcpl(h5p.create(h5p.DATASET_CREATE), data.shape, data.dtype, None,
                                 "gzip", 4, True, None, None, None, None)
        dcpl.set_obj_track_times(False)
        if h5.get_config().track_order:
            dcpl.set_attr_creation_order(h5p.CRT_ORDER_TRACKED | h5p.CRT_ORDER_INDEXED)
        else:
            dcpl.set_attr_creation_order(0)
        made = _DCPL[key] = (dcpl, h5t.py_create(data.dtype, logical=1))
    dcpl, tid = made
    dset = h5d.create(group.id, name.encode("utf-8"), tid, h5s.create_simple(data.shape),
                      dcpl=dcpl)
    try:
        dset.write(h5s.ALL, h5s.ALL, data)
        texts = {"units": units} if columns is None else {
            "units": units, "columns": ", ".join(columns)}
        dt, ftype, mtype = _text_types()
        for k, text in texts.items():
            attr = h5a.create(dset, k.encode("utf-8"), ftype, h5s.create_simple(()))
            try:
                attr.write(np.asarray(text, dtype=dt), mtype=mtype)
            finally:
                attr.close()
    finally:
        dset.close()


@functools.cache
def _text_types() -> tuple:
    """``(numpy dtype, file type, memory type)`` of a ``str`` attribute as h5py makes it
    (``attrs[k] = "text"``: variable-length UTF-8, a scalar), made once."""
    import h5py
    from h5py import h5t

    dt = h5py.string_dtype()
    return dt, h5t.py_create(dt, logical=True), h5t.py_create(dt)


@functools.cache
def _float_types() -> tuple:
    """``(file type, memory type)`` of a float64 scalar attribute, made once."""
    from h5py import h5t

    f64 = np.dtype("float64")
    return h5t.py_create(f64, logical=True), h5t.py_create(f64)


def float_attrs(obj, values: Mapping[str, float]) -> None:
    """``obj.attrs[k] = v`` for each item, a float through h5py's low-level calls: the same
    attribute (a float64 scalar, what ``attrs[k] = v`` makes), at half the cost (a multi-seed
    result has some 600 of them: the statistics and the metrics); other values as usual."""
    from h5py import h5a, h5s

    f64 = np.dtype("float64")
    htype, mtype = _float_types()
    for k, v in values.items():
        if not isinstance(v, float):
            obj.attrs[k] = v
            continue
        name = k.encode("utf-8")
        if h5a.exists(obj.id, name):
            h5a.delete(obj.id, name)
        attr = h5a.create(obj.id, name, htype, h5s.create_simple(()))
        try:
            attr.write(np.asarray(v, dtype=f64), mtype=mtype)
        finally:
            attr.close()
