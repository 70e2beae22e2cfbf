"""Property-based tests of the bad-input contract (hypothesis): generated and mutated scenarios,
``--set`` values, API arguments, forged HDF5 files and reference files.

Every property is the contract itself: an input is either accepted (a Scenario, a clean run,
a read file) or refused with one of dobc's errors as one line (exit 2 on the command line); never
a traceback, another exception type, or a file changed. Few examples per test, no simulation
per example (the forged files come from one short run), so the suite stays fast; hypothesis
keeps the failing examples it finds in its database, a corpus that grows on its own.
"""

from __future__ import annotations

import io
import math
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import dobc_cli as dobc
from dobc_cli.cli import app
from dobc_cli.errors import ConfigError, DesignError, DobcError, ResultError
from dobc_cli.scenario import Scenario, validate_data

runner = CliRunner()
CONIC = Path(__file__).resolve().parents[1] / "configs" / "conic.yaml"
FEW = settings(max_examples=15, deadline=None, derandomize=False,
               suppress_health_check=[HealthCheck.too_slow,
                                      HealthCheck.function_scoped_fixture])
SHORT = "name: s\ndesign: {steps: 60}\ntrajectory: {type: hover, position: [0.1, 0.0, 0.1]}\n"

# ---- values ----------------------------------------------------------------------------------

EDGES = [0.0, -0.0, 1e-308, -1e-308, 1e308, -1e308, 5e-324, math.inf, -math.inf, math.nan,
         2**63, -(2**63), 2**64, 10**40, 1e-12, 1e12]
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.sampled_from(EDGES),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.sampled_from(["", "spin", "mpc", "inf", "nan", "1e309", "~",
                                           "\x00", "\x1b[31m", "integrator"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)

#: Dotted paths a mutation may hit (every section of the schema, valid and misspelt keys).
PATHS = ["name", "description", "controllers", "seeds", "plant.model", "plant.mass",
         "plant.mass_scale", "plant.inertia", "plant.inertia_scale", "plant.drag",
         "plant.drag_scale", "plant.g", "plant.initial_state.position",
         "plant.initial_state.attitude", "plant.rotors.enabled", "plant.limits",
         "design.Ts", "design.steps", "design.duration", "design.Q", "design.R",
         "design.Qo", "design.Ro", "design.model.mass", "design.model.inertia",
         "design.model.g", "controller.disturbance_model", "controller.omega_d",
         "controller.omega_d_rad_s", "trajectory", "trajectory.type", "trajectory.yaw",
         "trajectory.yaw.mode", "trajectory.yaw_rate", "trajectory.ramp_time",
         "trajectory.angular_rate", "trajectory.initial_radius", "trajectory.growth_rate",
         "trajectory.points", "trajectory.path", "disturbance.model", "disturbance.intensity",
         "disturbance.seed", "wind.enabled", "wind.w20", "wind.mean", "wind.airspeed",
         "sensors.noise.position", "sensors.delay", "sensors.rate_divider",
         "metrics.tail_start", "expect", "expect.dobc.rmse_xyz.max", "output.directory",
         "sweep", "sweep.parameters", "nosuchsection", "plant.masss"]


def _set(data: dict, path: str, value) -> dict:
    keys = path.split(".")
    d = data
    for k in keys[:-1]:
        if not isinstance(d.get(k), dict):
            d[k] = {}
        d = d[k]
    d[keys[-1]] = value
    return data


def _one_line(text: str) -> None:
    assert text and "\n" not in text and "Traceback" not in text, text


# ---- scenarios -------------------------------------------------------------------------------


@FEW
@given(st.lists(st.tuples(st.sampled_from(PATHS), values), min_size=1, max_size=3))
def test_mutated_scenarios_validate_or_raise_one_config_error(mutations):
    data = {"name": "p", "trajectory": {"type": "conic"}, "design": {"steps": 100}}
    for path, value in mutations:
        _set(data, path, value)
    try:
        sc = validate_data(data, source="generated")
    except ConfigError as e:
        _one_line(str(e))
        return
    assert isinstance(sc, Scenario)
    try:  # an accepted scenario designs, or says why not, in one line
        dobc.design_for(sc)
    except DesignError as e:
        _one_line(str(e))


@FEW
@given(st.sampled_from(PATHS), st.one_of(
    st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=20),
    st.sampled_from(["1e308", "-1e308", "1e-308", ".inf", "-.inf", ".nan", "[]", "{}",
                     "[1e308, 1e308, 1e308]", "{mode: spin}", "!!python/object:x {}",
                     "*a", "&a [*a]", "0144", "1:40", "'" * 3, "[" * 100, "null", "~"])))
def test_set_values_are_accepted_or_one_error_line(path, text):
    if "\x00" in text:
        text = text.replace("\x00", "")
    r = runner.invoke(app, ["validate", str(CONIC), "--set", f"{path}={text}"])
    assert r.exit_code in (0, 2), (r.exit_code, r.output)
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    errors = [ln for ln in r.output.splitlines() if ln.startswith("error: ")]
    if r.exit_code == 2:
        body = [ln for ln in r.output.strip().splitlines()
                if not ln.startswith(("warning: ", "note: "))]
        assert len(body) == 1 and errors == body, r.output
    assert "Traceback" not in r.output


# ---- API arguments ---------------------------------------------------------------------------

anything = st.one_of(values, st.builds(object), st.just(b"configs/conic.yaml"),
                     st.just(Path("/nonexistent/x.yaml")), st.just(CONIC),
                     st.sampled_from([str, len, 1j, ...]))


@FEW
@given(a=anything, b=anything)
def test_api_arguments_raise_dobc_errors_only(a, b, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # whatever is accepted writes nothing into the repository
    sc = dobc.load_scenario(CONIC)
    calls = [lambda: dobc.load_scenario(a), lambda: dobc.load_scenario(CONIC, a),
             lambda: sc.with_values(a),
             lambda: sc.with_values({"plant.mass": a}) if not isinstance(a, dict) else None,
             lambda: sc.with_values({str(a)[:30]: b}),
             lambda: dobc.open_result(a), lambda: dobc.design_for(a),
             lambda: dobc.run_scenario(a, write=False) if not isinstance(a, Scenario) else None,
             # write=a: never a bool here, so refused before anything is flown or written
             lambda: dobc.run_scenario(sc, a, write=a) if not isinstance(a, bool) else None,
             lambda: dobc.simulate(a, b)]
    for call in calls:
        try:
            call()
        except DobcError as e:
            assert str(e)
        # (an accepted argument is fine: the property is "no other exception type")


# ---- forged HDF5 files -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def result_file(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("prop")
    (d / "s.yaml").write_text(SHORT)
    r = runner.invoke(app, ["run", str(d / "s.yaml"), "--out", str(d / "o"), "--no-plots"])
    assert r.exit_code == 0, r.output
    return d / "o" / "result.h5"


def _items(f: h5py.File) -> list[tuple[str, str | None]]:
    """Every (group or dataset path, attribute name or None) of a file."""
    out: list[tuple[str, str | None]] = [("/", k) for k in f.attrs]

    def visit(name, obj):
        out.append((name, None))
        out.extend((name, k) for k in obj.attrs)

    f.visititems(visit)
    return out


forged_values = st.one_of(
    st.sampled_from([np.inf, -np.inf, np.nan, 1e308, -1, 0, 2**62, "text", "", "[" * 200,
                     "{}", b"\xff\xfe", np.zeros(0), np.full(3, np.nan),
                     np.array(["a", "b"], dtype=object), np.zeros((2, 2, 2)),
                     np.array([1 + 2j]), np.zeros(5, dtype=[("a", "f8")])]),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6).map(np.array))


@FEW
@given(data=st.data())
def test_forged_result_files_open_or_raise_one_result_error(result_file, tmp_path, data):
    forged = tmp_path / "f.h5"
    forged.write_bytes(result_file.read_bytes())
    with h5py.File(forged, "r+") as f:
        items = _items(f)
        for _ in range(data.draw(st.integers(1, 3))):
            path, attr = data.draw(st.sampled_from(items))
            value = data.draw(forged_values)
            try:
                if data.draw(st.booleans()) and path != "/":
                    del f[path]
                elif attr is not None:
                    f[path].attrs[attr] = value
                elif isinstance(f.get(path), h5py.Dataset):
                    parent, name = path.rsplit("/", 1) if "/" in path else ("/", path)
                    del f[path]
                    dt = h5py.string_dtype() if np.asarray(value).dtype == object else None
                    f[parent].create_dataset(name, data=value, dtype=dt)
            except (KeyError, TypeError, ValueError, OSError):
                pass  # h5py cannot store that value: this mutation is skipped
    before = forged.read_bytes()
    try:
        dobc.open_result(forged)
    except ResultError as e:
        _one_line(str(e))
        assert str(forged) in str(e)
    r = runner.invoke(app, ["show", str(forged)])
    assert r.exit_code in (0, 2), (r.exit_code, r.output)
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    if r.exit_code == 2:
        assert len(r.output.strip().splitlines()) == 1, r.output
    assert forged.read_bytes() == before  # reading changed nothing


# ---- reference files -------------------------------------------------------------------------

arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=8).map(np.array),
    st.lists(st.integers(-10**6, 10**6), max_size=8).map(np.array),
    st.sampled_from([np.zeros(0), np.zeros((3, 3)), np.array([1 + 1j, 2]),
                     np.array(["a", "b"]), np.zeros(4, dtype=[("a", "f8")]),
                     np.linspace(0, 30, 5), np.linspace(30, 0, 5)]))


def _npz(columns: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for k, a in columns.items():
            b = io.BytesIO()
            np.lib.format.write_array(b, a, allow_pickle=False)
            z.writestr(f"{k}.npy", b.getvalue())
    return buf.getvalue()


_COUNTER = __import__("itertools").count()


@FEW
@given(st.one_of(
    st.binary(max_size=300),
    st.dictionaries(st.sampled_from(["t", "x", "y", "z", "psi", "q"]), arrays,
                    max_size=6).map(_npz),
    st.text(max_size=200).map(lambda s: ("t,x,y,z\n" + s).encode("utf-8", "replace")),
    st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=4,
                      max_size=4), max_size=6).map(
        lambda rows: ("\ufefft,x,y,z\n" + "".join(",".join(map(repr, r)) + "\n"
                                                  for r in rows)).encode())),
    st.sampled_from([".npz", ".csv"]))
def test_reference_files_load_or_raise_one_value_error(tmp_path, content, suffix):
    from dobc_cli.reference_file import load_reference_file

    p = tmp_path / f"ref{next(_COUNTER)}{suffix}"  # a new name: the reader caches per file
    p.write_bytes(content)
    try:
        t, r = load_reference_file(p)
    except ValueError as e:
        _one_line(str(e))
        return
    assert t.ndim == 1 and t.size >= 2 and r.shape[0] == t.size and r.shape[1] in (3, 4)
    assert np.all(np.isfinite(t)) and np.all(np.isfinite(r)) and np.all(np.diff(t) > 0)
