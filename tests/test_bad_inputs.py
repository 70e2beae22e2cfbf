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
    ("controllers: [true]\n", "controllers.0: Input should be 'dobc', 'pid', 'lqr' or 'lqi'"),
])
def test_booleans_in_non_numeric_fields_keep_their_own_message(tmp_path, text, needle):
    cfg = tmp_path / "s.yaml"
    cfg.write_text(text)
    _assert_rejected(["validate", str(cfg)], needle, tmp_path / "o")


# ---- round two (issue 13): recursion, non-regular CONFIG, output paths, markup, YAML 1.1 ------

def _cfg(tmp_path: Path, text: str = "name: s\n") -> Path:
    cfg = tmp_path / "s.yaml"
    cfg.write_text(text)
    return cfg


_BOMB = "[" + ", ".join(f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" if i else
                        "&a0 [x, x, x, x, x, x, x, x, x, x]" for i in range(7)) + "]"


@pytest.mark.parametrize(("item", "needle"), [
    ("plant.inertia=" + "[" * 5000 + "]" * 5000, "nested more than 64 levels deep"),
    ("plant=" + "{a: " * 3000 + "1" + "}" * 3000, "nested more than 64 levels deep"),
    ("plant=" + "[" * 3000, "nested more than 64 levels deep"),  # unclosed, and deep
    ("plant.inertia=&a [1, *a]", "a recursive alias"),
    ("plant=&p {initial_state: *p}", "a recursive alias"),
    ("plant.inertia=" + _BOMB, "alias bomb"),
    ("design.steps=0144", "design.steps: octal 100 in YAML 1.1 (dobc's loader) but decimal 144"),
    ("design.Ts=1:40", "design.Ts: base-60 100 in YAML 1.1"),
    ("plant.substeps=0b11", "plant.substeps: binary 3 in YAML 1.1"),
    ("disturbance.seed=9223372036854775808", "disturbance.seed: Input should be less than or "
     "equal to 9223372036854775807"),
    ("wind.seed=18446744073709551616", "wind.seed: Input should be less than or equal to"),
    ("name=..", "name: String should match pattern"),
    ("output.directory=''", "output.directory: String should have at least 1 character"),
    ('output.directory="a\\0b"', "output.directory: contains a NUL byte"),
    ("plant={<<: 1}", "a merge key '<<' takes an alias of a mapping"),
    ("plant={<<: [1, 2]}", "a merge key '<<' takes an alias of a mapping"),
    ("plant=!!python/object/apply:os.system [x]", "only plain YAML is allowed: no tags"),
    ("plant=!!python/name:os.system", "only plain YAML is allowed: no tags"),
    ("plant.mass=*nowhere", "not valid YAML (found undefined alias 'nowhere')"),
    ("design.steps=" + "7" * 4400, "design.steps: an integer of 4400 digits; at most 100"),
    ("controllers=!!set {dobc: null}", "controllers: the tag !!set builds no plain data"),
    ('trajectory.type="a\\nb"', "unknown trajectory type 'a\\nb'"),
])
def test_bad_override_round_two(tmp_path, item, needle):
    text = _assert_rejected(["run", str(_cfg(tmp_path)), "--out", str(tmp_path / "o"),
                             "--set", item], needle, tmp_path / "o")
    assert len(text) < 400  # a huge value is shown shortened
    if "YAML 1.1" in needle or "merge key" in needle or "tags" in needle:
        assert "not valid YAML" not in text  # the hint names the real problem


def test_yaml_budget_holds_for_random_nesting():
    """Random nesting up to 200 levels, as flow YAML: a value or a ConfigError, never a
    RecursionError."""
    from dobc_cli.scenario.loading import _parse_yaml

    for depth in (1, 10, 63, 64, 65, 100, 200):
        for opener, closer in (("[", "]"), ("{a: ", "}")):
            text = opener * depth + "1" + closer * depth
            try:
                data, _ = _parse_yaml(text)
            except ConfigError as e:
                assert depth > 63 and "nested more than 64" in str(e)
            else:
                assert depth <= 64 and data is not None


def test_size_cap_counts_bytes_not_st_size(tmp_path):
    from dobc_cli.safe_yaml import read_capped

    # /proc files are regular files whose st_size is 0 whatever they hold.
    status = Path("/proc/self/status")
    if not status.exists() or status.stat().st_size != 0:  # pragma: no cover - not Linux
        pytest.skip("needs a /proc file with st_size 0")
    with pytest.raises(ConfigError, match="more than 10 bytes"):
        read_capped(status, 10)
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * 1_000_001)
    _assert_rejected(["validate", str(big)], "more than 1000000 bytes", tmp_path / "o")


def test_character_device_and_fifo_refused(tmp_path):
    fifo = tmp_path / "f.yaml"
    os.mkfifo(fifo)
    _assert_rejected(["run", str(fifo), "--out", str(tmp_path / "o")], "a FIFO, not a regular "
                     "file", tmp_path / "o")
    _assert_rejected(["run", "/dev/zero", "--out", str(tmp_path / "o")], "a character device",
                     tmp_path / "o")
    _assert_rejected(["validate", "/dev/null"], "a character device", tmp_path / "o")


@pytest.fixture
def no_compute(monkeypatch):
    """Any simulation fails the test: path errors must come before compute."""
    def boom(*a, **k):
        raise AssertionError("simulated before the output path was checked")
    monkeypatch.setattr("dobc_cli.runner.simulate_scenario", boom)


def _out_case(tmp_path: Path, kind: str) -> tuple[Path, str]:
    t = tmp_path / "target"
    if kind == "long_component":
        return tmp_path / ("x" * 300), "is 300 bytes long; a file name is at most 255 bytes"
    if kind == "long_nested":
        return tmp_path / "a" / ("y" * 256) / "b", "is 256 bytes long"
    if kind == "result_h5_is_dir":
        t.mkdir()
        (t / "result.h5").mkdir()
        return t, "holds 'result.h5', which is not a regular file"
    if kind == "metrics_json_is_dir":
        t.mkdir()
        (t / "result.h5").write_bytes(b"")
        (t / "metrics.json").mkdir()
        return t, "holds 'metrics.json', which is not a regular file"
    if kind == "foreign_file":
        t.mkdir()
        (t / "notes.txt").write_text("mine")
        return t, "holds 'notes.txt'; dobc replaces a run directory as a whole"
    if kind == "not_a_run":
        t.mkdir()
        (t / "data.csv").write_text("1,2")
        return t, "holds no result.h5"
    if kind == "symlink_inside":
        t.mkdir()
        (t / "result.h5").write_bytes(b"")
        (t / "plot.png").symlink_to(tmp_path)
        return t, "holds 'plot.png', which is not a regular file"
    if kind == "parent_is_file":
        (tmp_path / "f").write_text("x")
        return tmp_path / "f" / "sub", "is not a directory (not writable)"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["long_component", "long_nested", "result_h5_is_dir",
                                  "metrics_json_is_dir", "foreign_file", "not_a_run",
                                  "symlink_inside", "parent_is_file"])
def test_output_path_refused_before_compute(tmp_path, no_compute, kind):
    target, needle = _out_case(tmp_path, kind)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    r = runner.invoke(app, ["run", str(_cfg(tmp_path)), "--out", str(target)])
    text = r.output.strip()
    assert r.exit_code == 2 and len(text.splitlines()) == 1, text
    assert text.startswith("error: output directory") and needle in text, text
    assert sorted(p.name for p in tmp_path.rglob("*")) == [*before, "s.yaml"] or \
        sorted(p.name for p in tmp_path.rglob("*")) == sorted([*before, "s.yaml"])


def test_working_directory_is_never_a_run_target(tmp_path, monkeypatch, no_compute):
    monkeypatch.chdir(tmp_path)
    _cfg(tmp_path)
    for out in (".", str(tmp_path), str(tmp_path.parent)):
        r = runner.invoke(app, ["run", "s.yaml", "--out", out])
        assert r.exit_code == 2 and "is the working directory or holds it" in r.output, r.output
    r = runner.invoke(app, ["run", "s.yaml", "--set", "output.directory=."])
    assert r.exit_code == 2 and "is the working directory" in r.output, r.output


def test_markup_in_file_names_given_to_check(tmp_path):
    # A '/' is a path separator, so the closing tags '[/]' span a directory and a file name.
    d = tmp_path / "[bold]a["
    d.mkdir()
    bad = d / "]b[red][.yaml"
    bad.write_text("plant: {mass: -1}\n")
    r = runner.invoke(app, ["check", str(bad)])
    assert r.exit_code == 2, r.output
    assert "MarkupError" not in r.output and "[bold]a[/]b[red][" in r.output
    good = d / "]ok[red][.yaml"
    good.write_text("name: ok\ndesign: {steps: 20}\ntrajectory: {type: hover}\n")
    r = runner.invoke(app, ["check", str(good), str(bad)])
    assert r.exit_code == 2 and "MarkupError" not in r.output, r.output


def test_markup_and_control_characters_in_result_names_given_to_show(tmp_path):
    import h5py
    from conftest import make

    from dobc_cli.runner import run_scenario

    sc = make({"name": "s", "design": {"steps": 20}, "trajectory": {"type": "hover"}})
    run_scenario(sc, tmp_path / "r", plots=False)
    path = tmp_path / "r" / "result.h5"
    with h5py.File(path, "a") as f:
        f["runs/dobc/metrics"].attrs["[/]evil[bold"] = 1.0
        f["runs/dobc"].attrs["status"] = "diverged"
        f["runs/dobc"].attrs["diverged_reason"] = "[/red]x\ny"
        f.attrs["name"] = "two\nlines"
    r = runner.invoke(app, ["show", str(path)])
    assert r.exit_code == 0, r.output
    assert "[/]evil[bold" in r.output and "([/red]x\\ny)" in r.output
    assert "two\\nlines" in r.output.splitlines()[0]


@pytest.mark.parametrize("kind", ["junit_is_dir", "junit_long_name", "robustness_h5_is_dir"])
def test_other_output_files_refused_before_compute(tmp_path, monkeypatch, kind):
    def boom(*a, **k):
        raise AssertionError("computed before the output path was checked")
    monkeypatch.setattr("dobc_cli.check.check_files", boom)
    monkeypatch.setattr("dobc_cli.robustness.robustness_map", boom)
    cfg = _cfg(tmp_path)
    if kind == "junit_is_dir":
        (tmp_path / "j.xml").mkdir()
        args, needle = ["check", str(cfg), "--junit", str(tmp_path / "j.xml")], \
            "exists and is not a regular file"
    elif kind == "junit_long_name":
        args, needle = ["check", str(cfg), "--junit", str(tmp_path / ("j" * 256))], \
            "is 256 bytes long"
    else:
        (tmp_path / "rob" / "robustness.h5").mkdir(parents=True)
        # A relative --out: the message shortens a path beyond 80 characters (keeping its
        # start), which a long temporary directory (an xdist worker's) reaches.
        monkeypatch.chdir(tmp_path)
        args, needle = ["robustness", str(cfg), "--out", "rob"], \
            "robustness.h5: exists and is not a regular file"
    r = runner.invoke(app, args)
    text = r.output.strip()
    assert r.exit_code == 2 and len(text.splitlines()) == 1, text
    assert text.startswith("error: output file") and needle in text, text


def test_usage_error_with_a_control_character_is_one_line():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", "from dobc_cli.cli import main; main()", "run",
                        "--x\ny"], capture_output=True, text=True)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "No such option" in r.stderr, r.stderr


def test_reference_file_that_is_a_fifo_or_a_device_is_refused(tmp_path):
    """A trajectory file is an input like CONFIG: a FIFO would block, /dev/zero never end."""
    fifo = tmp_path / "ref.csv"
    os.mkfifo(fifo)
    for path in (fifo, "/dev/zero"):
        cfg = _cfg(tmp_path, f"name: r\ntrajectory: {{type: file, path: '{path}'}}\n")
        _assert_rejected(["validate", str(cfg)], "not a regular file; a reference is read "
                         "only from a regular file", tmp_path / "o")
