"""The advisor's disk cache: the findings it gives back are exactly the computed ones; any change
of the scenario or the design is another entry; a damaged entry is recomputed."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from dobc_cli.advise import _advise, advise, cache
from dobc_cli.design import design_for
from dobc_cli.scenario import load_scenario


def _same(a, b) -> bool:
    """Equal values, bit for bit (NaN equal to NaN), in equal types."""
    if isinstance(a, dict) or hasattr(a, "keys"):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float):
        return type(b) is float and (a == b or (a != a and b != b))
    return type(a) is type(b) and a == b


@pytest.fixture
def cached(monkeypatch, tmp_path):
    monkeypatch.setenv("DOBC_DESIGN_CACHE", "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    return tmp_path / "dobc" / "advice"


def test_cached_findings_are_the_computed_ones(cached):
    sc = load_scenario("configs/wind.yaml")
    d = design_for(sc)
    fresh = _advise(sc, d)
    first = advise(sc, d)  # computed, stored
    assert len(list(cached.glob("*.pkl"))) == 1
    second = advise(sc, d)  # read back
    for a, b, c in zip(fresh, first, second, strict=True):
        assert (a.code, a.severity, a.message) == (b.code, b.severity, b.message)
        assert (a.code, a.severity, a.message) == (c.code, c.severity, c.message)
        assert _same(dict(a.predicted), dict(c.predicted)), a.code
        assert a.as_dict() == c.as_dict()
    # Another scenario, another design: other entries.
    other = sc.with_values({"wind.w20": 2.0})
    advise(other, d)
    d2 = dataclasses.replace(d, K=d.K * 1.01)
    advise(sc, d2)
    assert len(list(cached.glob("*.pkl"))) == 3
    assert cache.advice_file(sc, d) != cache.advice_file(sc, d2)


def test_damaged_entry_is_recomputed_and_off_switch(cached, monkeypatch):
    sc = load_scenario("configs/wind.yaml")
    d = design_for(sc)
    want = [f.as_dict() for f in advise(sc, d)]
    path = cache.advice_file(sc, d)
    for junk in (b"", b"garbage", pickle.dumps(("another-format", []))):
        path.write_bytes(junk)
        assert [f.as_dict() for f in advise(sc, d)] == want
        assert cache.load(path) is not None  # stored again, whole
    monkeypatch.setenv("DOBC_DESIGN_CACHE", "0")
    assert cache.advice_file(sc, d) is None
