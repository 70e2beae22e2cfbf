"""The bad-input corpus: every case gives one clear line, exit code 2, no traceback, no files.

Each ``bad_inputs/*.yaml`` starts with ``# expect: <text the message must contain>`` (an empty
file carries its expectation in ``<name>.expect``). Cases that are not files (binary, missing,
a directory, unwritable or clashing output paths) are built here. A hypothesis test feeds random
scenario mappings to the validator: it returns a Scenario or raises ConfigError, nothing else.
"""

from __future__ import annotations

import os
import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from dobc_cli.cli import app
from dobc_cli.errors import ConfigError
from dobc_cli.scenario import Scenario, validate_data

CORPUS = Path(__file__).parent / "bad_inputs"
runner = CliRunner()


def _expectation(path: Path) -> str:
    side = path.with_suffix(".expect")
    if side.exists():
        return side.read_text().strip()
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    return first[len("# expect: "):].strip()


def _assert_rejected(args: list[str], needle: str, out: Path) -> str:
    r = runner.invoke(app, args)
    text = r.output.strip()
    assert r.exit_code == 2, (r.exit_code, text)
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    assert text.startswith("error: ")
    assert needle in text, text
    assert not out.exists()
    return text


CASES = sorted(CORPUS.glob("*.yaml"))


def test_corpus_size():
    assert len(CASES) + 5 >= 30


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_bad_input_file(case, tmp_path):
    out = tmp_path / "out"
    text = _assert_rejected(["run", str(case), "--out", str(out)], _expectation(case), out)
    assert str(case) in text  # the message names the file...
    if case.stat().st_size and "YAML error" not in text and "empty" not in text:
        assert f"{case}:" in text  # ...and, where it can, the line
    # `dobc validate` rejects what `dobc run` rejects, with the same line.
    assert _assert_rejected(["validate", str(case)], _expectation(case), out) == text


def test_binary_file(tmp_path):
    p = tmp_path / "b.yaml"
    p.write_bytes(bytes(range(256)))
    _assert_rejected(["run", str(p), "--out", str(tmp_path / "o")], "binary file", tmp_path / "o")


def test_not_utf8(tmp_path):
    p = tmp_path / "latin.yaml"
    p.write_bytes(b"name: caf\xe9\n")
    _assert_rejected(["run", str(p), "--out", str(tmp_path / "o")], "not UTF-8", tmp_path / "o")


def test_missing_file_and_directory(tmp_path):
    _assert_rejected(["run", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")],
                     "no such file", tmp_path / "o")
    _assert_rejected(["run", str(tmp_path), "--out", str(tmp_path / "o")], "is a directory",
                     tmp_path / "o")


def test_clashing_output_path(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\n")
    clash = tmp_path / "clash"
    clash.write_text("keep me")
    r = runner.invoke(app, ["run", str(cfg), "--out", str(clash)])
    assert r.exit_code == 2 and "not a directory" in r.output
    assert clash.read_text() == "keep me"


def test_unwritable_output_path(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\n")
    if os.geteuid() == 0:
        # Root may write anywhere on disk, but not into /proc (and CI runs as root).
        target = Path("/proc/self/dobc_out")
    else:  # pragma: no cover - CI runs as root
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        target = ro / "x"
    _assert_rejected(["run", str(cfg), "--out", str(target)], "not writable", target)


def test_output_under_a_file(tmp_path):
    # Writable-looking path whose parent is a file: rejected before simulating.
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\n")
    f = tmp_path / "file"
    f.write_text("x")
    r = runner.invoke(app, ["run", str(cfg), "--out", str(f / "sub")])
    assert r.exit_code == 2 and "not writable" in r.output


def test_bad_override(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\n")
    _assert_rejected(["run", str(cfg), "--out", str(tmp_path / "o"), "--set", "plant.mass_scale"],
                     "KEY=VALUE", tmp_path / "o")
    _assert_rejected(["run", str(cfg), "--out", str(tmp_path / "o"), "--set",
                      "plant.mass_scale=[1"], "not valid YAML", tmp_path / "o")


KEYS = ["name", "plant", "design", "controller", "trajectory", "disturbance", "wind", "metrics",
        "expect", "output", "sweep", "model", "mass", "mass_scale", "inertia", "Ts", "steps",
        "type", "radius", "omega_d", "disturbance_model", "intensity", "seed", "Q", "R", "dobc",
        "max", "min", "conic", "spiral", "line", "hover", "enabled", "altitude", "w20"]
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.text(string.printable, max_size=12), st.sampled_from(KEYS))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5),
    st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)), inner, max_size=5)),
    max_leaves=25)


@pytest.mark.parametrize("data", [
    {"plant": {"\n": None}},  # found by the fuzz test below: a key holding a newline
    {"a\tb": 1},
    {"plant": {"inertia": [0.1, "x\ny", 0.1]}},
])
def test_control_characters_stay_on_one_line(data):
    with pytest.raises(ConfigError) as info:
        validate_data(data, source="f")
    assert "\n" not in str(info.value) and "\t" not in str(info.value)


@settings(max_examples=300, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(KEYS), values, max_size=6))
def test_validator_returns_a_scenario_or_raises_config_error(data):
    try:
        sc = validate_data(data, source="fuzz")
    except ConfigError as e:
        msg = str(e)
        assert msg.startswith("fuzz") and "\n" not in msg
    else:
        assert isinstance(sc, Scenario)


def test_override_with_a_repeated_key(tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\n")
    _assert_rejected(["run", str(cfg), "--out", str(tmp_path / "o"), "--set",
                      "plant={mass: 1, mass: 2}"], "plant.mass: duplicate key", tmp_path / "o")


@pytest.mark.parametrize(("text", "needle"), [
    ("name: true\n", "name: Input should be a valid string"),
    ("plant: true\n", "plant: Input should be a valid dictionary"),
    ("controllers: [true]\n", "controllers.0: Input should be 'dobc', 'pid' or 'lqr'"),
])
def test_booleans_in_non_numeric_fields_keep_their_own_message(tmp_path, text, needle):
    cfg = tmp_path / "s.yaml"
    cfg.write_text(text)
    _assert_rejected(["validate", str(cfg)], needle, tmp_path / "o")
