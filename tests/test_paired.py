"""The paired comparisons' sign test and Wilson interval against scipy.stats (bit for bit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dobc_cli.results import paired as pm

stats = pytest.importorskip("scipy.stats")


def _cases() -> list[tuple[int, int]]:
    out = [(k, n) for n in range(1, 41) for k in range(n + 1)]
    rng = np.random.default_rng(25)
    for n in (99, 100, 101, 999, 1000, 1001, 4999, 5000, 100_000):
        ks = {0, 1, 2, n // 2 - 1, n // 2, n // 2 + 1, (n + 1) // 2, n - 2, n - 1, n}
        ks |= {int(k) for k in rng.integers(0, n + 1, 12)}
        out += [(k, n) for k in sorted(ks) if 0 <= k <= n]
    return out


def test_equal_to_scipy_binomtest_bit_for_bit():
    cases = _cases()
    assert len(cases) > 1000
    for k, n in cases:
        test = stats.binomtest(k, n, 0.5)
        ci = test.proportion_ci(confidence_level=pm.CONFIDENCE, method="wilson")
        assert pm.sign_test_p(k, n) == float(test.pvalue), (k, n)
        assert pm.wilson_ci(k, n) == (float(ci.low), float(ci.high)), (k, n)


def test_z_literal_and_closed_forms():
    from scipy.special import ndtri

    assert pm.Z_CONFIDENCE == float(ndtri(0.5 + 0.5 * pm.CONFIDENCE))
    # n = 1: both outcomes as likely as the other; all-or-nothing p = 2 / 2^n.
    assert pm.sign_test_p(0, 1) == pm.sign_test_p(1, 1) == 1.0
    for n in (5, 10, 20):
        assert pm.sign_test_p(0, n) == pytest.approx(2.0 / 2**n, rel=1e-12)
        assert pm.sign_test_p(n, n) == pytest.approx(2.0 / 2**n, rel=1e-12)
    # Direct sum over the outcomes at most as likely as k (10 of 30 vs 1/2).
    pk = [math.comb(30, i) / 2**30 for i in range(31)]
    assert pm.sign_test_p(10, 30) == pytest.approx(
        sum(p for p in pk if p <= pk[10] * (1 + 1e-7)), rel=1e-12)
    assert pm.wilson_ci(0, 7)[0] == 0.0 and pm.wilson_ci(7, 7)[1] == 1.0


def test_paired_uses_them():
    st = ("ok",) * 6
    p = pm.paired("a", "b", st, [1, 2, 3, 4, 5, 6], st, [2, 3, 4, 5, 6, 0], "m")
    test = stats.binomtest(5, 6, 0.5)
    ci = test.proportion_ci(confidence_level=0.95, method="wilson")
    assert (p.wins, p.losses, p.sign_test_p) == (5, 1, float(test.pvalue))
    assert (p.win_low, p.win_high) == (float(ci.low), float(ci.high))
