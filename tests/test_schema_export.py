"""The JSON Schema and the Markdown reference of scenario files (scenario/schema_export.py).

The schema is checked with a real JSON-Schema validator (``jsonschema``, draft 2020-12) against
every shipped scenario, against what the pydantic validator accepts, and against misspelt keys
and wrong types; the committed files must be what the models give today.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.errors import ConfigError
from dobc_cli.scenario import load_scenario, validate_data
from dobc_cli.scenario.schema_export import (
    HINT_PREFIX,
    REFERENCE_FILE,
    REGENERATE,
    SCENARIO_DIRS,
    SCHEMA_FILE,
    SCHEMA_ID,
    editor_hint,
    reference_markdown,
    scenario_schema,
    schema_text,
    stale_files,
    with_hint,
)

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(f for d in SCENARIO_DIRS for f in (ROOT / d).rglob("*.yaml"))
runner = CliRunner()


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    schema = json.loads((ROOT / SCHEMA_FILE).read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _errors(validator, data) -> list[str]:
    return [f"{'.'.join(map(str, e.absolute_path))}: {e.message}"
            for e in validator.iter_errors(data)]


def _accepted_by_dobc(data) -> bool:
    try:
        validate_data(data)
    except ConfigError:
        return False
    return True


def test_committed_files_are_up_to_date():
    stale = [str(p.relative_to(ROOT)) for p in stale_files(ROOT)]
    assert not stale, f"stale generated files {stale}: run {REGENERATE}"


def test_schema_head_and_stable_text():
    s = scenario_schema()
    assert list(s)[:5] == ["$schema", "$id", "title", "$comment", "description"]
    assert s["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert s["$id"] == SCHEMA_ID and s["title"] == "dobc scenario"
    assert list(s["$defs"]) == sorted(s["$defs"])
    # Properties in field order (the order of the reference and of a stored config.yaml).
    assert list(s["properties"])[:3] == ["name", "description", "plant"]
    assert schema_text() == schema_text()  # the same bytes every time
    # Everything the models declare is there: units in descriptions, defaults, enums, and the
    # discriminated union of trajectories.
    plant = s["$defs"]["Plant"]["properties"]
    assert "[kg]" in plant["mass"]["description"] and plant["mass_scale"]["default"] == 1.0
    assert plant["model"]["enum"] == ["linear", "nonlinear"]
    traj = s["properties"]["trajectory"]
    assert traj["discriminator"]["propertyName"] == "type"
    assert set(traj["discriminator"]["mapping"]) == {"hover", "line", "spiral", "conic",
                                                     "figure8", "waypoints", "file"}
    assert s["additionalProperties"] is False
    assert all(d.get("additionalProperties") is False for d in s["$defs"].values()
               if d.get("type") == "object" and "properties" in d)


def test_every_key_is_described():
    # The reference is only as complete as the models: every key says what it is.
    s = scenario_schema()
    missing = []
    for owner, obj in [("<top level>", s), *s["$defs"].items()]:
        for key, prop in obj.get("properties", {}).items():
            ref = prop.get("$ref", "").rsplit("/", 1)[-1]
            if not (prop.get("description") or s["$defs"].get(ref, {}).get("description")):
                missing.append(f"{owner}.{key}")
    assert not missing, f"add Field(description=...) to {missing}"


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_shipped_scenario_validates_against_schema(validator, path):
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == editor_hint(path, ROOT / SCHEMA_FILE)
    hinted = (path.parent / text.splitlines()[0][len(HINT_PREFIX):]).resolve()
    assert hinted == (ROOT / SCHEMA_FILE).resolve()
    assert _errors(validator, yaml.safe_load(text)) == []
    # The resolved scenario dobc stores (every key, nulls included) validates too.
    assert _errors(validator, load_scenario(path).model_dump(mode="json")) == []


# Files the pydantic validator accepts, written in each of the forms it admits: the schema
# must accept every one of them.
ADMITTED = [
    {},
    {"design": {"Q": 2.0, "R": [1, 2, 3, 4], "Ro": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
                                                     [0, 0, 0, 1]], "duration": 5.0}},
    {"design": {"Q": [1.0] * 12, "steps": 100, "model": {"mass": 0.6}}},
    {"plant": {"mass": 0.35, "inertia": [0.007, 0.007, 0.012], "drag": [0, 0, 0], "g": 9.81}},
    {"plant": {"mass_scale": 0.7, "inertia_scale": 0.85, "model": "nonlinear", "substeps": 8,
               "limits": {"max_tilt": 1.0}, "rotors": {"enabled": True}}},
    {"plant": {"initial_state": {"position": [0, 0, 1], "attitude": [0.1, 0, 0]}}},
    {"controller": {"disturbance_model": [1.0, -1.0]}},
    {"controller": {"disturbance_model": "double_integrator", "omega_d": 0.1}},
    {"disturbance": {"intensity": 1.0e-5, "constant": 0.1, "model": "integrator",
                     "step": {"time": 2, "value": [0.1, 0, 0, 0]}, "seed": 7}},
    {"wind": {"enabled": True, "intensities": [0, 0, 0], "mean": [1, 0, 0]}},
    {"wind": {"enabled": True, "altitude": 10, "w20": 3, "form": "mil-hdbk-1797", "seed": 2}},
    {"wind": {"enabled": True, "scale_lengths": [200, 200, 50], "intensities": [1, 1, 0.5]}},
    {"trajectory": {"type": "hover", "position": [1, 2, 3]}},
    {"trajectory": {"type": "line", "velocity": [0.2, 0, 0], "ramp_time": 1.0}},
    {"trajectory": {"type": "spiral", "radius": 0.3, "yaw_rate": 0.1}},
    {"controllers": ["dobc", "pid", "lqr"],
     "expect": {"dobc": {"rmse_xyz": {"max": 0.1}}, "pid": {"max_tilt": {"min": 0, "max": 1}},
                "status": {"lqr": "diverged"}}},
    {"sweep": {"parameters": [{"path": "plant.mass_scale", "values": [0.7, 1.0]},
                              {"path": "trajectory.radius",
                               "range": {"start": 0.1, "stop": 0.5, "num": 3}}],
               "seeds": [1, 2], "metrics": ["rmse_xyz"], "mode": "grid", "plant": "linear",
               "chunk_size": 10}, "trajectory": {"type": "spiral"}},
    {"sweep": {"parameters": [{"path": "wind.enabled", "values": [True, False]}], "seeds": 3}},
    {"metrics": {"tail_start": 3.0, "convergence_band": 0.1}, "output": {"directory": "out"},
     "name": "x-1.2_b", "description": "text", "pid": {"kp_xy": 10}},
]


@pytest.mark.parametrize("data", ADMITTED, ids=lambda d: ",".join(d) or "empty")
def test_schema_admits_what_dobc_admits(validator, data):
    assert _accepted_by_dobc(data), "the case itself must be a valid scenario"
    assert _errors(validator, data) == []
    assert _errors(validator, validate_data(data).model_dump(mode="json")) == []


def _conic() -> dict:
    return yaml.safe_load((ROOT / "configs" / "conic.yaml").read_text(encoding="utf-8"))


def _set(data: dict, dotted: str, value) -> dict:
    out = copy.deepcopy(data)
    *head, last = dotted.split(".")
    node = out
    for k in head:
        node = node.setdefault(k, {})
    node[last] = value
    return out


def _rename(data: dict, dotted: str, new: str) -> dict:
    out = copy.deepcopy(data)
    *head, last = dotted.split(".")
    node = out
    for k in head:
        node = node[k]
    node[new] = node.pop(last)
    return out


MISSPELT = [
    ("trajectory", "trajectroy"),          # a section
    ("plant.model", "modle"),              # a key of a section
    ("trajectory.initial_radius", "initial_raduis"),  # a key of one trajectory type
    ("expect.dobc.rmse_xyz", "rmse_xzy"),  # a metric name
    ("expect.dobc.rmse_xyz.max", "maximum"),  # a key of a bound
]


@pytest.mark.parametrize("dotted,new", MISSPELT, ids=[n for _, n in MISSPELT])
def test_misspelt_key_is_rejected(validator, dotted, new):
    data = _rename(_conic(), dotted, new)
    errs = _errors(validator, data)
    assert errs and any(new in e for e in errs), errs
    assert not _accepted_by_dobc(data)


WRONG_TYPE = [
    ("plant.mass", "heavy"),
    ("design.Ts", [0.02]),
    ("design.steps", 90.5),
    ("controllers", "dobc"),
    ("trajectory.centre", [0, 0]),          # a 3-vector with two entries
    ("trajectory.type", "circle"),          # not a trajectory kind
    ("disturbance.intensity", [0, 1e-5, 1e-5]),
    ("wind.enabled", "maybe"),
    ("plant.mass_scale", True),             # a boolean where a number belongs
    ("plant.mass_scale", -0.7),             # out of range
    ("controller.disturbance_model", "quadratic"),
    ("expect.status", {"dobc": "fine"}),
]


@pytest.mark.parametrize("dotted,value", WRONG_TYPE, ids=[f"{k}={v!r}" for k, v in WRONG_TYPE])
def test_wrong_type_is_rejected(validator, dotted, value):
    data = _set(_conic(), dotted, value)
    assert _errors(validator, data)
    assert not _accepted_by_dobc(data)


def test_reference_covers_every_key():
    text = (ROOT / REFERENCE_FILE).read_text(encoding="utf-8")
    s = scenario_schema()
    for obj in [s, *s["$defs"].values()]:
        for key in obj.get("properties", {}):
            assert f"| `{key}` |" in text, key
    for kind in ("hover", "line", "spiral", "conic", "figure8", "waypoints", "file"):
        assert f"## `trajectory` (type: {kind})" in text
        assert f"  type: {kind}\n" in text or f"{{type: {kind}," in text  # its example
    assert "| `mass` | number or null | `null` | kg | > 0 |" in text


def test_reference_examples_are_valid_scenarios():
    blocks = reference_markdown().split("```yaml\n")[1:]
    assert len(blocks) == 8  # seven trajectory examples and the complete preset
    for block in blocks:
        data = yaml.safe_load(block.split("```", 1)[0])
        if data.get("trajectory", {}).get("type") == "file":
            # Valid but for the file, which the example only names.
            with pytest.raises(ConfigError, match="cannot read reference.csv"):
                validate_data(data)
            continue
        validate_data(data)


def test_with_hint_replaces_an_old_hint():
    hint = HINT_PREFIX + "../dobc.schema.json"
    assert with_hint("name: a\n", hint) == f"{hint}\nname: a\n"
    assert with_hint(f"{HINT_PREFIX}old.json\nname: a\n", hint) == f"{hint}\nname: a\n"
    assert with_hint("", hint) == f"{hint}\n"


def test_cli_schema_prints_and_writes(tmp_path):
    r = runner.invoke(app, ["schema"])
    assert r.exit_code == 0 and r.stdout == (ROOT / SCHEMA_FILE).read_text(encoding="utf-8")
    target = tmp_path / "sub" / "s.json"
    r = runner.invoke(app, ["schema", "--out", str(target)])
    assert r.exit_code == 0, r.output
    assert target.read_text(encoding="utf-8") == schema_text()
    r = runner.invoke(app, ["schema", "--markdown"])
    assert r.exit_code == 0 and r.output == reference_markdown()
    r = runner.invoke(app, ["schema", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "is a directory" in r.output


def test_regenerate_script_check_passes():
    r = subprocess.run([sys.executable, str(ROOT / "experiments" / "make_scenario_reference.py"),
                        "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
