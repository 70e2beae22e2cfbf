"""``dobc init``: starter scenarios that validate, fly as written, and never overwrite a file."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.runner import simulate_scenario
from dobc_cli.scenario import load_scenario, validate_data
from dobc_cli.scenario.schema_export import HINT_PREFIX, SCHEMA_FILE, schema_text
from dobc_cli.scenario.starter import (
    PLANTS,
    TRAJECTORIES,
    StarterOptions,
    find_schema,
    starter_text,
)

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
COMBOS = list(itertools.product(TRAJECTORIES, PLANTS, (False, True), (False, True)))


@pytest.mark.parametrize("trajectory,plant,wind,baselines", COMBOS,
                         ids=[f"{t}-{p}{'-wind' if w else ''}{'-baselines' if b else ''}"
                              for t, p, w, b in COMBOS])
def test_every_starter_validates_and_flies(trajectory, plant, wind, baselines):
    text = starter_text(StarterOptions("s", trajectory, plant, wind, baselines))
    data = yaml.safe_load(text)
    validator = jsonschema.Draft202012Validator(json.loads(schema_text()))
    assert list(validator.iter_errors(data)) == []
    sc = validate_data(data)
    assert (sc.trajectory.type, sc.plant.model, sc.wind.enabled) == (trajectory, plant, wind)
    assert sc.controllers == (("dobc", "pid", "lqr") if baselines else ("dobc",))
    _, runs, metrics = simulate_scenario(sc)
    for c, r in runs.items():
        assert r.status == "ok", f"{c}: {r.diverged_reason}"
    # DOBC tracks: within 5 cm RMS of the reference on every starter (at most 2.2 cm
    # as written, 2.3 cm over seeds 1-20).
    assert metrics["dobc"]["rmse_xyz"] < 0.05


def _init(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from dobc_cli.cli import main; main()",
                           "init", *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_init_writes_a_file_that_validates_and_runs(tmp_path):
    r = _init(tmp_path, "demo", "--trajectory", "spiral", "--plant", "nonlinear", "--wind",
              "--baselines")
    assert r.returncode == 0, r.stderr
    path = tmp_path / "demo.yaml"
    text = path.read_text(encoding="utf-8")
    assert text.count("#") > 20  # commented
    assert load_scenario(path).name == "demo"
    v = runner.invoke(app, ["validate", str(path)])
    assert v.exit_code == 0, v.output
    out = tmp_path / "out"
    run = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert run.exit_code == 0, run.output
    assert (out / "result.h5").is_file() and (out / "tracking.png").is_file()
    ctrls = json.loads((out / "metrics.json").read_text(encoding="utf-8"))["controllers"]
    assert {c: m["status"] for c, m in ctrls.items()} == {"dobc": "ok", "pid": "ok", "lqr": "ok"}


def test_init_refuses_to_overwrite(tmp_path):
    path = tmp_path / "demo.yaml"
    path.write_text("name: mine\n", encoding="utf-8")
    r = _init(tmp_path, "demo")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: demo.yaml: already exists")
    assert path.read_text(encoding="utf-8") == "name: mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.yaml"]  # no temporary left


@pytest.mark.parametrize("args,problem", [
    (["x", "--trajectory", "circle"], "--trajectory: unknown value 'circle'"),
    (["x", "--plant", "quantum"], "--plant: unknown value 'quantum'"),
    (["a b"], "a scenario name is"),
    (["missing/dir/x"], "does not exist"),
])
def test_init_bad_arguments_are_one_line(tmp_path, args, problem):
    r = _init(tmp_path, *args)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and problem in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_init_points_editors_at_the_nearest_schema(tmp_path):
    (tmp_path / SCHEMA_FILE).write_text(schema_text(), encoding="utf-8")
    (tmp_path / "runs").mkdir()
    r = _init(tmp_path, "runs/flight.yml")
    assert r.returncode == 0, r.stderr
    first = (tmp_path / "runs" / "flight.yml").read_text(encoding="utf-8").splitlines()[0]
    assert first == f"{HINT_PREFIX}../{SCHEMA_FILE}"
    assert load_scenario(tmp_path / "runs" / "flight.yml").name == "flight"


def test_init_without_a_schema_says_how_to_get_one(tmp_path):
    if find_schema(tmp_path, SCHEMA_FILE) is not None:
        pytest.skip("a dobc.schema.json above the temporary directory")
    r = runner.invoke(app, ["init", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    text = (tmp_path / "a.yaml").read_text(encoding="utf-8")
    assert not text.startswith(HINT_PREFIX) and "dobc schema --out dobc.schema.json" in text
