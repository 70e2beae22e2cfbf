"""Where chunks run: the local process pool (BLAS threads: :mod:`dobc_cli.core.blas`; start
method, orphan guard) or a Dask cluster."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

from ..core.blas import set_blas_threads
from ..errors import ConfigError

#: Local worker processes per core at most (``--workers`` above it is reduced, with a note).
MAX_WORKERS_PER_CORE = 4

__all__ = ["MAX_WORKERS_PER_CORE", "dask_executor", "local_pool",
           "probe_scheduler", "set_blas_threads", "shutdown", "start_method", "worker_init"]


def worker_init(parent: int, setup: Callable[..., object] | None = None,
                setup_args: tuple = ()) -> None:
    """Pool initializer: leave Ctrl-C to the parent; exit if the parent dies (a SIGKILLed sweep
    leaves no workers behind); then ``setup(*setup_args)`` if given (once per worker: e.g. the
    job every task of the pool shares, inherited by a forked worker rather than pickled with
    each task).

    ``parent`` is the sweep's pid, passed in rather than read here: a worker started after
    the parent died would otherwise take its new parent (init) for the sweep and never exit.
    """
    import signal
    import threading

    from .lock import close_inherited_locks

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    close_inherited_locks()
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="dobc-orphan-watch", daemon=True).start()
    if setup is not None:
        setup(*setup_args)


def start_method() -> str:
    """``fork`` where available and the process has no other thread, else ``spawn``.

    fork is fast (the workers inherit the imported modules, the compiled kernel and the designs
    the parent computed) but unsafe in a process with other threads.
    """
    import multiprocessing as mp
    import threading

    ok = "fork" in mp.get_all_start_methods() and threading.active_count() == 1
    return "fork" if ok else "spawn"


def local_pool(workers: int, setup: Callable[..., object] | None = None,
               setup_args: tuple = ()) -> Executor:
    """A local process pool of ``workers`` (:func:`start_method`, :func:`worker_init`;
    ``setup(*setup_args)`` runs once in each worker)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(start_method()),
                               initializer=worker_init,
                               initargs=(os.getpid(), setup, setup_args))


#: Bound on connecting to a Dask scheduler [s]: the TCP connect and the scheduler's greeting
#: (probe), then the client's own handshake and the worker query.
SCHEDULER_TIMEOUT = 10.0
#: Largest greeting a Dask scheduler sends first on a new connection [bytes] (its handshake is
#: a few hundred bytes); a larger announced length is not a Dask scheduler.
_MAX_GREETING = 1 << 20


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Check within ``timeout`` that a ``tcp://host:port`` address speaks first like a Dask
    scheduler: it accepts, then sends one length-prefixed frame (8-byte length, native order,
    as ``distributed.comm.tcp`` writes its handshake) of plausible size, within the time.

    A silent listener or one that sends garbage is refused here, before the client library
    (which waits on a silent peer past its own timeout, and would allocate whatever length a
    garbage prefix announces). Other schemes (``tls://``, ``inproc://``) are not probed.

    Raises
    ------
    ConfigError
        Not reachable, silent, or not a Dask scheduler.
    """
    import socket
    import struct
    from urllib.parse import urlsplit

    timeout = SCHEDULER_TIMEOUT if timeout is None else timeout
    scheme, sep, _ = address.partition("://")
    if sep and scheme != "tcp":
        return
    u = urlsplit(address if sep else f"tcp://{address}")
    try:
        host, port = u.hostname, u.port
    except ValueError as e:
        raise ConfigError(f"--scheduler {address}: cannot connect ({e})") from None
    if not host or port is None:
        raise ConfigError(f"--scheduler {address}: cannot connect (give tcp://host:port)")
    deadline = time.monotonic() + timeout

    def left() -> float:
        t = deadline - time.monotonic()
        if t <= 0:
            raise TimeoutError
        return t

    def read(sock: socket.socket, n: int) -> bytes:
        buf = bytearray()
        while len(buf) < n:
            sock.settimeout(left())
            part = sock.recv(min(n - len(buf), 65536))
            if not part:
                raise ConnectionError("the peer closed the connection")
            buf += part
        return bytes(buf)

    what = "a Dask scheduler sends a greeting at once"
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            (n,) = struct.unpack("Q", read(sock, 8))
            if not 0 < n <= _MAX_GREETING:
                raise ConfigError(f"--scheduler {address}: not a Dask scheduler (its first "
                                  f"message announces {n} bytes)")
            read(sock, n)
    except TimeoutError:
        raise ConfigError(f"--scheduler {address}: no answer within {timeout:g} s (not a Dask "
                          f"scheduler? {what})") from None
    except OSError as e:
        raise ConfigError(f"--scheduler {address}: cannot connect "
                          f"({e.strerror or e})") from None


def dask_executor(address: str, timeout: float | None = None) -> tuple[Any, Executor, int]:
    """A Dask client on ``address``, its executor and its number of worker threads.

    The whole connection is bounded in time: :func:`probe_scheduler`, then the client's
    connect and worker query in a daemon thread given ``2 timeout`` at most (a peer that passes
    the probe but stalls the handshake is refused, not waited on).

    Raises
    ------
    ConfigError
        dask.distributed missing, or the address is not a reachable Dask scheduler.
    """
    import threading

    try:
        from dask.distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'dobc[dask]'"
                          ) from None
    timeout = SCHEDULER_TIMEOUT if timeout is None else timeout
    probe_scheduler(address, timeout)
    box: dict[str, Any] = {}

    def connect() -> None:
        try:
            client = Client(address, timeout=f"{timeout}s")
            box["n"] = max(1, sum(client.nthreads().values()))
            box["client"] = client
        except BaseException as e:  # reported by the caller's thread, as text
            # Not the exception itself: its traceback holds this frame, which holds ``box``:
            # a cycle that keeps the half-made Client alive until some later collection runs
            # its __del__ (Client.close, which takes a lock another Client's start may hold).
            box["error"] = f"{type(e).__name__}: {e}"

    th = threading.Thread(target=connect, name="dobc-dask-connect", daemon=True)
    th.start()
    th.join(2 * timeout)
    if "client" in box:
        client = box["client"]
        return client, client.get_executor(pure=False), box["n"]
    why = box.get("error") or f"no handshake within {2 * timeout:g} s"
    raise ConfigError(f"--scheduler {address}: cannot connect ({why})")


def shutdown(executor: Executor, *, wait: bool) -> None:
    """Shut an executor down, cancelling queued tasks where it supports that."""
    try:
        executor.shutdown(wait=wait, cancel_futures=True)
    except TypeError:  # dask's ClientExecutor takes no cancel_futures
        executor.shutdown(wait=wait)
