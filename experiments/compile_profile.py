"""Where the numba compile time of one command goes (docs/compile.md).

Runs a ``dobc`` command in this process with a listener on numba's ``numba:compile`` events
(numba.core.event) and prints, per compiled function and signature, the inclusive and the
exclusive compile time (a callee compiled while its caller is typed is nested in it), and at
the end every dispatcher's cache hits and misses (``dispatcher.stats``)::

    NUMBA_CACHE_DIR=$(mktemp -d) python experiments/compile_profile.py run configs/conic.yaml \
        --out $(mktemp -d)/o --no-plots

``--json FILE`` writes the rows too. The command's own exit code is ignored.
"""

from __future__ import annotations

import json
import sys
import time

import numba.core.event as ev


class Listener(ev.Listener):
    """Nested compile events: (name, signature, depth, inclusive s, exclusive s)."""

    def __init__(self) -> None:
        self.stack: list[list] = []
        self.rows: list[dict] = []

    def on_start(self, event: ev.Event) -> None:
        d = event.data["dispatcher"]
        name = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
        self.stack.append([name, str(event.data["args"]), time.perf_counter(), 0.0])

    def on_end(self, event: ev.Event) -> None:
        name, sig, t0, child = self.stack.pop()
        dur = time.perf_counter() - t0
        if self.stack:
            self.stack[-1][3] += dur
        self.rows.append({"function": name, "signature": sig, "depth": len(self.stack),
                          "inclusive_s": round(dur, 3), "exclusive_s": round(dur - child, 3)})


def dispatchers() -> list:
    import gc

    from numba.core.registry import CPUDispatcher

    # gc.get_objects() skips frozen objects, and the command line freezes what its start-up
    # made (dobc_cli.cli.common.start_up_done): list them too, then freeze them again.
    frozen = gc.get_freeze_count()
    gc.unfreeze()
    try:
        return [o for o in gc.get_objects() if isinstance(o, CPUDispatcher)]
    finally:
        if frozen:
            gc.freeze()


def main(argv: list[str]) -> None:
    out = None
    if "--json" in argv:
        k = argv.index("--json")
        out = argv[k + 1]
        argv = argv[:k] + argv[k + 2:]
    lis = Listener()
    ev.register("numba:compile", lis)
    from dobc_cli.cli import app

    t0 = time.perf_counter()
    try:
        app(argv, standalone_mode=False)
    except SystemExit:
        pass
    wall = time.perf_counter() - t0
    total = sum(r["exclusive_s"] for r in lis.rows)
    print(f"\n{'function':58s} {'depth':>5s} {'incl s':>7s} {'excl s':>7s}  signature")
    for r in sorted(lis.rows, key=lambda r: -r["exclusive_s"]):
        print(f"{r['function'][-58:]:58s} {r['depth']:5d} {r['inclusive_s']:7.2f} "
              f"{r['exclusive_s']:7.2f}  {r['signature'][:90]}")
    print(f"compiled {len(lis.rows)} (function, signature) pairs, {total:.1f} s of "
          f"{wall:.1f} s wall")
    stats = []
    for d in dispatchers():
        s = d.stats
        hits, misses = sum(s.cache_hits.values()), sum(s.cache_misses.values())
        if hits or misses:
            stats.append({"function": f"{d.py_func.__module__}.{d.py_func.__qualname__}",
                          "cache_hits": hits, "cache_misses": misses,
                          "signatures": len(d.signatures)})
    for s in sorted(stats, key=lambda s: s["function"]):
        print(f"cache {s['function'][-58:]:58s} hits {s['cache_hits']:3d} misses "
              f"{s['cache_misses']:3d} signatures {s['signatures']}")
    if out:
        with open(out, "w") as f:
            json.dump({"wall_s": wall, "compile_s": total, "rows": lis.rows, "cache": stats},
                      f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1:])
