"""Regenerate the scenario language's committed files from dobc's pydantic models.

    python experiments/make_scenario_reference.py           # rewrite what is stale
    python experiments/make_scenario_reference.py --check   # exit 1 if anything is stale

Rewrites ``dobc.schema.json`` (the JSON Schema, as ``dobc schema`` prints it),
``docs/scenario-reference.md`` (as ``dobc schema --markdown`` prints it) and the first line of
every shipped scenario under ``configs/`` and ``experiments/`` (the
``# yaml-language-server: $schema=...`` editor hint, a path relative to the scenario). Run it
after changing a scenario model or adding a shipped scenario; ``tests/test_schema_export.py``
fails until it has been run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or, with ``--check``, list) the stale generated files; the exit code."""
    sys.path.insert(0, str(ROOT))  # this checkout's dobc_cli, whatever is installed
    from dobc_cli.results.layout import atomic_write_text
    from dobc_cli.scenario.schema_export import expected_files, stale_files

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    args = parser.parse_args(argv)
    stale = stale_files(ROOT)
    if args.check:
        for p in stale:
            print(f"stale: {p.relative_to(ROOT)}")
        if stale:
            print(f"run: python {Path(__file__).relative_to(ROOT)}")
        return 1 if stale else 0
    expected = expected_files(ROOT)
    for p in stale:
        atomic_write_text(p, expected[p])
        print(f"wrote {p.relative_to(ROOT)}")
    if not stale:
        print("up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
