"""One OpenBLAS thread for dobc's tiny matrices, unless the user asked for more (core.blas)."""

from __future__ import annotations

import pytest

from dobc_cli.core import blas


def _counts() -> list[int]:
    """Every loaded OpenBLAS's thread count (read by setting and restoring it)."""
    prev = blas.set_blas_threads(1)
    for setter, n in prev:
        setter(n)
    return [n for _, n in prev]


@pytest.fixture
def two_threads(monkeypatch):
    """Both OpenBLAS builds loaded and at two threads; the counts restored afterwards; no
    thread variable in the environment (each test sets its own)."""
    import scipy.linalg  # noqa: F401 - scipy's OpenBLAS too

    for var in blas.THREAD_VARS:
        monkeypatch.delenv(var, raising=False)
    prev = blas.set_blas_threads(2)
    if not prev:
        pytest.skip("no OpenBLAS found in /proc/self/maps")
    if set(_counts()) != {2}:
        pytest.skip("this OpenBLAS cannot run two threads")
    monkeypatch.setattr(blas, "_BLAS_LIMITED", False)
    yield
    for setter, n in prev:
        setter(n)


@pytest.mark.parametrize(("env", "expected"), [
    ({}, None),
    ({"OPENBLAS_NUM_THREADS": "4"}, 4),
    ({"OMP_NUM_THREADS": "3"}, 3),
    ({"OMP_NUM_THREADS": "4,2"}, 4),  # nested levels: OpenBLAS reads the first
    ({"OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "8"}, 2),  # OpenBLAS's own first
    ({"OPENBLAS_NUM_THREADS": "0", "OMP_NUM_THREADS": "8"}, 8),  # 0: unset, to OpenBLAS
    ({"GOTO_NUM_THREADS": "5", "OMP_NUM_THREADS": "8"}, 5),
    ({"OPENBLAS_NUM_THREADS": "", "OMP_NUM_THREADS": "many"}, None),
])
def test_user_blas_threads_reads_the_environment_as_openblas_does(monkeypatch, env, expected):
    for var in blas.THREAD_VARS:
        monkeypatch.delenv(var, raising=False)
    for var, value in env.items():
        monkeypatch.setenv(var, value)
    assert blas.user_blas_threads() == expected


def test_single_threaded_blas_limits_and_restores_by_default(two_threads):
    with blas.single_threaded_blas():
        assert set(_counts()) == {1}
    assert set(_counts()) == {2}


@pytest.mark.parametrize("var", ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"])
def test_single_threaded_blas_honours_a_users_thread_count(two_threads, monkeypatch, var):
    monkeypatch.setenv(var, "2")
    with blas.single_threaded_blas():
        assert set(_counts()) == {2}
    assert set(_counts()) == {2}


def test_an_explicit_one_thread_is_one_thread(two_threads, monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")  # what the command line sets by default
    with blas.single_threaded_blas():
        assert set(_counts()) == {1}


def test_limit_blas_once_honours_a_users_thread_count(two_threads, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    blas.limit_blas_once()
    assert set(_counts()) == {2}
    monkeypatch.delenv("OMP_NUM_THREADS")
    blas.limit_blas_once()  # not limited yet: limits now
    assert set(_counts()) == {1}
    blas.set_blas_threads(2)
    blas.limit_blas_once()  # once: not again
    assert set(_counts()) == {2}
