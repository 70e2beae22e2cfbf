"""Regenerate the example figures the README shows (one of each kind) into docs/figures/.

    python docs/make_figures.py

Runs the shipped scenarios through the ``dobc`` command line in a temporary directory and copies
the PNGs here: every figure of a multi-seed run (``configs/wind.yaml``: three controllers, wind
on, 20 seeds: the representative seed's flights, ``seeds.png``, ``paired.png``), the conic's
figures (``configs/conic.yaml`` on the linear plant: the tail panels of error.png and
control.png, the flat z axis), the advisor's ``margins.png`` and ``sensitivity.png``, the
saturation panel and divergence marker (``configs/wind_strong.yaml`` with rotor limits), a
comparison labelled by its overrides, a sweep heatmap and a robustness map. Takes a few
minutes.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "figures"
SWEEP = """name: docs_sweep
design: {steps: 450}
controllers: [dobc]
sweep:
  parameters:
    - {path: plant.mass, values: [0.4, 0.5, 0.6]}
    - {path: plant.inertia_scale, values: [0.9, 1.0, 1.1]}
  seeds: 1
  metrics: [convergence_time_y]
"""


def dobc(*args: str) -> None:
    """Run the CLI; exit 3 (a diverged flight) is a result here, not a failure."""
    cmd = [sys.executable, "-c", "from dobc_cli.cli import main; main()", *args]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if r.returncode not in (0, 3):
        raise SystemExit(f"{' '.join(args)}: exit {r.returncode}\n{r.stderr}")


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        copies: dict[str, Path] = {}
        dobc("run", "configs/wind.yaml", "--out", str(t / "wind"))
        for name in ("tracking", "path3d", "error", "control", "disturbance", "wind", "seeds",
                     "paired"):
            copies[f"{name}.png"] = t / "wind" / f"{name}.png"
        dobc("run", "configs/conic.yaml", "--out", str(t / "conic"))
        copies["flat_axis_path3d.png"] = t / "conic" / "path3d.png"
        copies["conic_error.png"] = t / "conic" / "error.png"
        copies["conic_control.png"] = t / "conic" / "control.png"
        dobc("advise", "configs/conic.yaml", "--plots", str(t / "adv"))
        copies["margins.png"] = t / "adv" / "margins.png"
        copies["sensitivity.png"] = t / "adv" / "sensitivity.png"
        dobc("run", "configs/wind_strong.yaml", "--set", "plant.rotors.enabled=true",
             "--out", str(t / "strong"))
        copies["saturation_divergence_control.png"] = t / "strong" / "control.png"
        dobc("run", "configs/conic.yaml", "--set", "plant.mass=0.4", "--no-plots",
             "--out", str(t / "light"))
        dobc("compare", str(t / "conic" / "result.h5"), str(t / "light" / "result.h5"),
             "--out", str(t / "cmp"))  # labels from the override: plant.mass=0.4
        copies["compare_tracking.png"] = t / "cmp" / "compare_tracking.png"
        copies["compare_error.png"] = t / "cmp" / "compare_error.png"
        (t / "sweep.yaml").write_text(SWEEP)
        dobc("sweep", str(t / "sweep.yaml"), "--workers", "1", "--out", str(t / "sw"))
        copies["sweep_heatmap.png"] = t / "sw" / "heatmap_convergence_time_y.png"
        dobc("robustness", "configs/conic.yaml", "-a", "plant.mass=0.35:1.5:12", "-a",
             "plant.inertia_scale=0.85:1.15:7", "--out", str(t / "rob"))
        copies["robustness.png"] = t / "rob" / "robustness.png"
        for name, src in copies.items():
            shutil.copyfile(src, OUT / name)
            print(f"wrote {(OUT / name).relative_to(ROOT)}")


if __name__ == "__main__":
    main()
