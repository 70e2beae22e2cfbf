"""The Python API, notebook-style: load, vary, fly, compare, store and read back.

Run from the repository root: ``python experiments/api_example.py [OUT_DIR]``. It prints the
tail error of the paper's conic at the nominal and a heavier true mass, then writes one run
and reads it back. (tests/test_api.py executes this file.)
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import dobc_cli as dobc

HERE = Path(__file__).resolve().parent


def main(out_dir: Path) -> dict[str, float]:
    base = dobc.load_scenario(HERE.parent / "configs" / "conic.yaml")

    # Vary parameters by dotted path; every check runs again (a bad value is a ConfigError).
    results = {}
    for mass in (0.5, 0.6):
        sc = base.with_values({"plant.mass": mass})
        out = dobc.run_scenario(sc, write=False)
        results[f"mass {mass} kg"] = out.metrics["dobc"]["tail_max_xyz"]
        print(f"true mass {mass} kg: tail max |e_xyz| = {results[f'mass {mass} kg']:.4f} m, "
              f"status {out.runs['dobc'].status}")
    try:
        base.with_values({"design.Ts": -1})
    except dobc.ConfigError as e:
        print(f"refused: {e}")

    # The pieces one by one: the design, then one flight.
    design = dobc.design_for(base)
    res = dobc.simulate(base, design, "dobc")
    print(f"K is {design.K.shape}, K_ob is {design.Kob.shape}; "
          f"max |eig(A - K_ob C)| = {abs(design.eig_obs).max():.5f}; "
          f"{res.t.size} samples, last y = {res.y[-1].round(4)}")

    # Write a run and read it back into typed objects.
    written = dobc.run_scenario(base, out_dir, plots=False)
    stored = dobc.open_result(out_dir / "result.h5")
    assert stored.metrics["dobc"] == written.metrics["dobc"]
    print(f"read back {stored.path.name}: controllers {list(stored.runs)}, "
          f"y {stored.runs['dobc']['y'].shape}")
    return results


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()) / "conic")
