"""The append-only journal of finished points and the time-series store."""

from __future__ import annotations

import json
import os
import zlib
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import ConfigError
from ..outpaths import fsync_dir
from ..scenario import metric_names
from .plan import JOURNAL_FORMAT, SweepPlan
from .worker import (
    DIVERGED,
    FAILED,
    OK,
    SERIES,
    SERIES_HEAD,
    SERIES_MAGIC,
    ChunkResult,
    series_payload_len,
)

JOURNAL_NAME, SERIES_NAME, H5_NAME, CSV_NAME = ("journal.jsonl", "series.bin", "sweep.h5",
                                                "summary.csv")












def write_all(f: Any, data: bytes) -> None:
    """Write all of ``data`` to an unbuffered binary file (raw writes may be partial)."""
    view = memoryview(data)
    while view:
        n = f.write(view)
        view = view[n:]


def _header(plan: SweepPlan) -> dict:
    return {"dobc_sweep_journal": JOURNAL_FORMAT, "config_hash": plan.key,
            "n_points": plan.n_points, "metrics": list(metric_names()),
            "dobc_version": __version__,
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds")}


def _parse_record(line: bytes, n_points: int, n_metrics: int, n_controllers: int = 1
                  ) -> dict | None:
    """A journal record, or None if the line is torn or not a valid record.

    One controller: ``{"i", "s", "t", "r", "m": [M]}``; C > 1: ``"s"`` the point's status
    over its controllers, ``"c"`` each controller's, and ``"t"``, ``"r"``, ``"m"`` lists of C.
    """
    if not line.endswith(b"\n"):
        return None
    try:
        rec = json.loads(line)
    except ValueError:
        return None
    if not (isinstance(rec, dict) and isinstance(rec.get("i"), int) and 0 <= rec["i"] < n_points
            and rec.get("s") in (OK, DIVERGED, FAILED) and isinstance(rec.get("m"), list)):
        return None
    if n_controllers == 1:
        return rec if len(rec["m"]) == n_metrics else None
    c, m = rec.get("c"), rec["m"]
    if not (isinstance(c, list) and len(c) == n_controllers and all(x in (OK, DIVERGED, FAILED)
                                                                    for x in c)
            and len(m) == n_controllers and all(isinstance(r, list) and len(r) == n_metrics
                                                for r in m)
            and isinstance(rec.get("t"), list) and len(rec["t"]) == n_controllers
            and isinstance(rec.get("r"), list) and len(rec["r"]) == n_controllers):
        return None
    return rec


def record_arrays(rec: dict) -> tuple[list[int], list[float], list[str], list[list[float]]]:
    """``(status, diverged_at, reason, metrics)`` of a record, one entry per controller."""
    if "c" not in rec:
        return [rec["s"]], [rec["t"]], [rec["r"]], [rec["m"]]
    return rec["c"], rec["t"], rec["r"], rec["m"]


class Journal:
    """The append-only journal of finished points and its in-memory index.

    Attributes
    ----------
    offset : (n_points,) int64 ndarray
        Byte offset of each point's record (-1: none).
    state : (n_points,) int8 ndarray
        Status code of the recorded point (-1: none). A finished record (ok, diverged) is never
        replaced; a failed one is replaced by a later finished one.
    """

    def __init__(self, path: Path, plan: SweepPlan) -> None:
        self.path = Path(path)
        self.plan = plan
        self.offset = np.full(plan.n_points, -1, dtype=np.int64)
        self.state = np.full(plan.n_points, -1, dtype=np.int8)
        self.end = 0  # byte offset after the last valid line
        self.duplicates = 0
        self.skipped_lines = 0
        self._f = None

    def inspect(self) -> bool:
        """Read an existing journal (no writes); True if one exists.

        Raises
        ------
        ConfigError
            The file is not a dobc sweep journal, or it belongs to a different configuration.
        """
        if not self.path.exists():
            return False
        n, nm = self.plan.n_points, len(metric_names())
        with open(self.path, "rb") as f:
            first = f.readline()
            try:
                head = json.loads(first)
            except ValueError:
                head = None
            if not first.endswith(b"\n"):
                return False  # killed while writing the header: no record can follow it
            if not isinstance(head, dict) or head.get("dobc_sweep_journal") != JOURNAL_FORMAT:
                raise ConfigError(f"{self.path}: not a dobc sweep journal (format "
                                  f"{JOURNAL_FORMAT}); use --fresh to overwrite it or --out to "
                                  "choose another directory")
            if head.get("config_hash") != self.plan.key or head.get("n_points") != n:
                raise ConfigError(
                    f"{self.path.parent}: holds a sweep of a different configuration (config "
                    f"hash {str(head.get('config_hash'))[:12]}, {head.get('n_points')} points; "
                    f"this one {self.plan.key[:12]}, {n} points); use --fresh to discard it, or "
                    "--out to choose another directory")
            pos = self.end = len(first)
            for line in f:
                rec = _parse_record(line, n, nm, self.plan.n_controllers)
                if rec is None:
                    self.skipped_lines += 1
                else:
                    self._index(rec["i"], rec["s"], pos)
                    self.end = pos + len(line)
                pos += len(line)
        return True

    def _index(self, i: int, s: int, off: int) -> None:
        st = self.state[i]
        if st in (OK, DIVERGED):
            self.duplicates += 1 if s != FAILED else 0
            return
        if s == FAILED and st == FAILED:
            return
        self.state[i] = s
        self.offset[i] = off

    def open_for_append(self, existing: bool) -> None:
        """Truncate a torn tail (existing journal) or create the file with its header."""
        if existing:
            self._f = open(self.path, "r+b", buffering=0)  # noqa: SIM115 - closed by close()
            self._f.truncate(self.end)
            self._f.seek(self.end)
        else:
            self._f = open(self.path, "wb", buffering=0)  # noqa: SIM115
            head = (json.dumps(_header(self.plan)) + "\n").encode()
            write_all(self._f, head)
            self.end = len(head)
            self._sync()
            fsync_dir(self.path.parent)

    def _sync(self) -> None:
        os.fsync(self._f.fileno())

    def append(self, res: ChunkResult) -> None:
        """Append one line per point of a chunk result; flush and fsync."""
        lines = []
        point_status = res.point_status
        nc = res.status.shape[1]
        for j, i in enumerate(res.indices.tolist()):
            if nc == 1:
                rec = {"i": i, "s": int(res.status[j, 0]), "t": float(res.diverged_at[j, 0]),
                       "r": res.reasons.get((j, 0), ""), "m": res.metrics[j, 0].tolist()}
            else:
                rec = {"i": i, "s": int(point_status[j]), "c": res.status[j].tolist(),
                       "t": res.diverged_at[j].tolist(),
                       "r": [res.reasons.get((j, c), "") for c in range(nc)],
                       "m": res.metrics[j].tolist()}
            lines.append((json.dumps(rec, separators=(",", ":")) + "\n").encode())
        # Unbuffered: a failed write (a full disk) leaves at most a torn last line, which the
        # next run drops, and nothing queued to be written again at close.
        write_all(self._f, b"".join(lines))
        self._sync()
        pos = self.end
        for j, (i, line) in enumerate(zip(res.indices.tolist(), lines, strict=True)):
            self._index(i, int(point_status[j]), pos)
            pos += len(line)
        self.end = pos

    def close(self) -> None:
        """Close the file (after a final fsync; a failing fsync is left to the caller's error,
        which the write that failed first has raised already)."""
        if self._f is not None:
            try:
                self._sync()
            except OSError:
                pass
            self._f.close()
            self._f = None

    def counts(self) -> dict[str, int]:
        """Number of recorded points per status, and missing."""
        st = self.state
        return {"ok": int(np.sum(st == OK)), "diverged": int(np.sum(st == DIVERGED)),
                "failed": int(np.sum(st == FAILED)), "missing": int(np.sum(st < 0))}


class SeriesStore:
    """The append-only ``series.bin`` and its index (offset of each flight's last record;
    flight ``p C + c`` is point ``p`` flown by controller ``c`` of C)."""

    def __init__(self, path: Path, n_points: int) -> None:
        self.path = Path(path)
        self.offset = np.full(n_points, -1, dtype=np.int64)
        self.end = 0
        self._f = None

    def scan(self) -> None:
        """Index an existing file, stopping at the first record that fails its checks."""
        if not self.path.exists():
            return
        n_points = self.offset.size
        with open(self.path, "rb") as f:
            pos = 0
            while True:
                head = f.read(SERIES_HEAD.size)
                if len(head) < SERIES_HEAD.size:
                    break
                magic, p, n, _ts, crc = SERIES_HEAD.unpack(head)
                if magic != SERIES_MAGIC or not 0 <= p < n_points or not 0 < n <= 10_000_000:
                    break
                payload = f.read(series_payload_len(n))
                if len(payload) < series_payload_len(n) or zlib.crc32(payload) != crc:
                    break
                self.offset[p] = pos
                pos += SERIES_HEAD.size + len(payload)
        self.end = pos

    def open_for_append(self) -> None:
        """Open for appending after the last valid record (truncating a torn tail)."""
        mode = "r+b" if self.path.exists() else "wb"
        self._f = open(self.path, mode, buffering=0)  # noqa: SIM115 - closed by close()
        self._f.truncate(self.end)
        self._f.seek(self.end)

    def append(self, res: ChunkResult) -> None:
        """Append the chunk's records; flush and fsync (before its journal lines)."""
        if self._f is None or not res.series:
            return
        pos = self.end
        nc = res.status.shape[1]
        flights = [p * nc + c for p in res.indices.tolist() for c in range(nc)]
        for i, rec in zip(flights, res.series, strict=True):
            if rec:
                write_all(self._f, rec)
                self.offset[i] = pos
                pos += len(rec)
        os.fsync(self._f.fileno())
        self.end = pos

    def read(self, p: int, f: Any) -> tuple[int, float, dict[str, np.ndarray]] | None:
        """``(N, Ts, arrays)`` of flight ``p`` read from the open file ``f``, or None."""
        off = int(self.offset[p])
        if off < 0:
            return None
        f.seek(off)
        _, _, n, ts, _ = SERIES_HEAD.unpack(f.read(SERIES_HEAD.size))
        flat = np.frombuffer(f.read(series_payload_len(n)), dtype="<f8")
        out, k0 = {}, 0
        for name, k, full in SERIES:
            rows = n + 1 if full else n
            out[name] = flat[k0:k0 + rows * k].reshape(rows, k)
            k0 += rows * k
        return n, ts, out

    def close(self) -> None:
        """Close the file."""
        if self._f is not None:
            self._f.close()
            self._f = None
