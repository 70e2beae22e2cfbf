"""Reading ``sweep.h5``: each controller's points and statistics, in new and older files.

A sweep flies every controller of the scenario's ``controllers``. With one controller its
columns (status, diverged_at, reason, metrics) sit in ``/points`` and its statistics in
``/stats``, as in every file written before sweeps flew several controllers; with several,
each controller has ``/controllers/<name>/points`` and ``/controllers/<name>/stats`` (rows
aligned with the shared ``/points`` columns: point, grid, seed, parameters) and
``/controllers/<name>/series`` with ``--save-series``. The root attribute ``controllers``
lists them in order (older files: the first of the stored scenario's ``controllers``, the only
one those sweeps flew).
"""

from __future__ import annotations

import json
from typing import Any


def sweep_controllers(f: Any) -> list[str]:
    """The controllers a sweep file holds, in the scenario's order (the first is the primary)."""
    raw = f.attrs.get("controllers")
    if raw is not None:
        return list(json.loads(raw))
    import yaml

    cfg = yaml.safe_load(f.attrs.get("config_yaml", "")) or {}
    return list(cfg.get("controllers") or ["dobc"])[:1]


def controller_groups(f: Any) -> list[tuple[str, Any, Any]]:
    """``(controller, points group, stats group)`` for each controller of an open sweep file."""
    names = sweep_controllers(f)
    if "controllers" in f:
        return [(c, f["controllers"][c]["points"], f["controllers"][c]["stats"]) for c in names]
    return [(names[0], f["points"], f["stats"])]
