"""Regenerate the measured tables of docs/ (the ones between ``<!-- make_tables: NAME -->`` and
``<!-- /make_tables -->`` markers) by running dobc, never by hand.

    python docs/make_tables.py            # every table
    python docs/make_tables.py wind       # one: wind | advisor

``wind`` (docs/method.md): ``dobc run`` of configs/wind.yaml and configs/wind_strong.yaml (20
seeds each, every controller): the divergence rate with its Wilson interval and p50 / p95 of
the tail error over the flights that did not diverge. ``advisor`` (docs/advisor.md): per
shipped scenario and ``--set``, ``dobc advise --json``'s predictions against ``dobc run
--no-plots`` (the tail mean of y - r over the metrics' tail window, or the run's status). Each
table is stamped with the date, the git commit and the machine's load average. Takes a few
minutes.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def dobc(*args: str, cwd: Path = ROOT) -> str:
    """Run the CLI; exit 3 (a diverged flight) is a result here, not a failure."""
    cmd = [sys.executable, "-c", "from dobc_cli.cli import main; main()", *args]
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if r.returncode not in (0, 3):
        raise SystemExit(f"dobc {' '.join(args)}: exit {r.returncode}\n{r.stderr}")
    return r.stdout


def stamp(command: str) -> str:
    """The provenance line under a table: when, at which commit, how loaded, and how."""
    try:
        commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = "?"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"Measured {when} at {commit or '?'}, load average {load:.1f} "
            f"(regenerate: `{command}`).")


def replace_block(page: Path, name: str, body: str) -> None:
    """Put ``body`` between the markers of table ``name`` in ``page``."""
    text = page.read_text(encoding="utf-8")
    pat = re.compile(rf"(<!-- make_tables: {name} -->\n).*?(<!-- /make_tables -->)", re.S)
    if not pat.search(text):
        raise SystemExit(f"{page}: no <!-- make_tables: {name} --> block")
    page.write_text(pat.sub(lambda m: m.group(1) + body + m.group(2), text), encoding="utf-8")
    print(f"wrote the {name} table of {page.relative_to(ROOT)}")


def _pct(k: int, n: int, lo: float, hi: float) -> str:
    from dobc_cli.results.tables import rate_text

    return rate_text({"n_seeds": n, "divergence_rate": k / n, "divergence_rate_low": lo,
                      "divergence_rate_high": hi})


def _mm(v: float) -> str:
    """A length [m] in mm: three significant digits, no exponent."""
    mm = 1e3 * v
    return f"{mm:.0f}" if abs(mm) >= 100 else f"{mm:.3g}"


def wind_table(tmp: Path) -> str:
    rows = ["| scenario | controller | diverged [95 % CI] | tail_max_xyz p50 / p95 [mm] | "
            "rmse_xyz p50 [mm] |", "|---|---|---|---|---|"]
    for name in ("wind", "wind_strong"):
        dobc("run", f"configs/{name}.yaml", "--no-plots", "--out", str(tmp / name))
        doc = json.loads((tmp / name / "metrics.json").read_text())
        for c, st in doc["statistics"].items():
            n = int(st["n_seeds"])
            k = round(st["divergence_rate"] * n)
            p50, p95 = st["p50_tail_max_xyz"], st["p95_tail_max_xyz"]
            tail = "-" if p50 is None else f"{_mm(p50)} / {_mm(p95)}"
            rmse = "-" if st["p50_rmse_xyz"] is None else _mm(st["p50_rmse_xyz"])
            rows.append(f"| {name} | {c.upper() if c != 'dobc' else 'DOBC'} | "
                        f"{_pct(k, n, st['divergence_rate_low'], st['divergence_rate_high'])} | "
                        f"{tail} | {rmse} |")
    return "\n".join(rows) + "\n\n" + stamp("python docs/make_tables.py wind") + "\n"


#: (label, scenario file, --set items) of the advisor's predicted-vs-simulated table.
ADVISOR_CASES = (
    ("conic_nonlinear.yaml", "conic_nonlinear", ()),
    ("spiral.yaml", "spiral", ()),
    ("spiral.yaml, climb 0.5 m/s", "spiral", ("trajectory.climb_rate=0.5",)),
    ("conic.yaml", "conic", ()),
    ("conic.yaml, mass 0.35 kg", "conic", ("plant.mass=0.35",)),
    ("conic.yaml, mass 1.5 kg", "conic", ("plant.mass=1.5",)),
    ("conic.yaml, mass 0.55 kg", "conic", ("plant.mass=0.55",)),
    ("conic_mismatch.yaml", "conic_mismatch", ()),
    ("line.yaml", "line", ()),
    ("conic_nonlinear.yaml, yaw 0.3", "conic_nonlinear", ("trajectory.yaw=0.3",)),
    ("conic_nonlinear.yaml, yaw pi/2", "conic_nonlinear", ("trajectory.yaw=1.5707963",)),
    ("conic.yaml, D [1,-3,1]", "conic", ("controller.disturbance_model=[1,-3,1]",)),
    ("spiral_nonlinear.yaml, Ts 0.01", "spiral_nonlinear", ("design.Ts=0.01",
                                                             "design.steps=1800")),
)


def _g(v: float) -> str:
    return f"{v:+.4g}"


def _predicted(f: dict) -> str:
    p = f["predicted"]
    code = f["code"]
    if code == "steady-error":
        rs = p.get("random_std", {})
        parts = [f"{a} {_g(p[a])}" + (f" ± {rs[a]:.2g}" if rs.get(a) else "")
                 for a in ("x", "y", "z")]
        amp = max(abs(v) for v in p.get("amplitude", {}).values()) if p.get("amplitude") \
            else 0.0
        return ", ".join(parts) + f" m; amplitude {amp:.3g}"
    if code == "linear-validity":
        return f"max tilt {p['max_tilt']:.3g} rad at {p['at_time']:.3g} s"
    if code == "yaw-unstable":
        lo, hi = p["stable_psi"]
        return f"max rho {p['max_rho']:.5g}, stable psi {lo:.3g}..{hi:.3g}"
    if code == "d-roots":
        return f"max root {p['max_abs']:.4g}"
    if code == "omega-detuned":
        return f"suggested omega_d {p.get('suggested_omega_d', float('nan')):.3g}"
    return ""


def _simulated(code: str, run_dir: Path) -> str:
    import h5py
    import numpy as np

    with h5py.File(run_dir / "result.h5", "r") as f:
        g = f["runs"]["dobc"]
        t, y, r = g["t"][()], g["y"][()], g["r"][()]
        tail_start = float(f.attrs["tail_start"]) if "tail_start" in f.attrs else t[-1] / 2
        m = {k: float(v) for k, v in g["metrics"].attrs.items() if k != "units"}
        status = str(g.attrs["status"])
        at = float(g.attrs["diverged_at"])
    w = t >= tail_start
    e = np.nanmean(y[w, :3] - r[w, :3], axis=0) if status == "ok" else [np.nan] * 3
    if code == "steady-error":
        return (", ".join(f"{a} {_g(v)}" for a, v in zip("xyz", e, strict=True))
                + f" m; tail_max_xyz {m['tail_max_xyz']:.3g} (status {status})")
    if code == "linear-validity":
        return f"max_tilt {m['max_tilt']:.3g}"
    if code in ("yaw-unstable", "d-roots"):
        return f"status {status}" + (f", diverged_at {at:.3g}" if status != "ok" else "")
    return f"tail_max_xyz {m['tail_max_xyz']:.3g} (status {status})"


def advisor_table(tmp: Path) -> str:
    rows = ["| scenario (`--set`) | finding | predicted | simulated |", "|---|---|---|---|"]
    for k, (label, name, sets) in enumerate(ADVISOR_CASES):
        args = [a for s in sets for a in ("--set", s)]
        found = json.loads(dobc("advise", f"configs/{name}.yaml", *args, "--json"))
        out = tmp / f"adv{k}"
        dobc("run", f"configs/{name}.yaml", *args, "--set", "seeds=null", "--no-plots",
             "--out", str(out))
        first = True
        for f in found:
            keep = f["code"] in ("steady-error", "linear-validity") or (
                f["severity"] == "warning" and f["code"] in ("yaw-unstable", "d-roots",
                                                             "omega-detuned"))
            if not keep:
                continue
            rows.append(f"| {label if first else ''} | {f['code']} ({f['severity']}) | "
                        f"{_predicted(f)} | {_simulated(f['code'], out)} |")
            first = False
    return "\n".join(rows) + "\n\n" + stamp("python docs/make_tables.py advisor") + "\n"


TABLES = {"wind": ("docs/method.md", wind_table), "advisor": ("docs/advisor.md", advisor_table)}


def main(names: list[str]) -> None:
    for name in names or list(TABLES):
        page, build = TABLES[name]
        with tempfile.TemporaryDirectory() as tmp:
            replace_block(ROOT / page, name, build(Path(tmp)))


if __name__ == "__main__":
    main(sys.argv[1:])
