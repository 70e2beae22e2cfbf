"""Scenario schema: defaults, overrides, and one clear line per kind of bad input."""

from __future__ import annotations

import pytest
import yaml
from conftest import make

from dobc_cli.errors import ConfigError
from dobc_cli.scenario import (
    Scenario,
    apply_overrides,
    load_scenario,
    metric_names,
    validate_data,
)


def test_empty_file_is_the_paper_preset(tmp_path):
    p = tmp_path / "preset.yaml"
    p.write_text("name: preset\n")
    sc = load_scenario(p)
    assert sc.design.model.mass == 0.5
    assert sc.design.model.g == 9.80122
    assert sc.design.model.inertia == (0.0075, 0.0075, 0.013)
    assert sc.design.model.drag == (0.25, 0.25, 0.25)
    assert sc.design.Ts == 0.02 and sc.design.n_steps == 900
    assert sc.controller.disturbance_model == "sinusoidal" and sc.controller.omega_d == 0.05
    assert sc.duration == pytest.approx(18.0)


def test_name_defaults_to_file_stem(tmp_path):
    p = tmp_path / "my_case.yaml"
    p.write_text("plant: {model: linear}\n")
    assert load_scenario(p).name == "my_case"


def test_overrides_applied_before_validation_and_stored(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("plant:\n  mass_scale: 0.9\n")
    sc = load_scenario(p, ["plant.mass_scale=0.7", "trajectory.type=line",
                           "trajectory.velocity=[0.2, 0, 0]"])
    assert sc.plant.mass_scale == 0.7
    assert sc.trajectory.velocity == (0.2, 0.0, 0.0)
    assert sc.true_vehicle().mass == pytest.approx(0.35)
    assert "mass_scale: 0.7" in sc.to_yaml()


def test_resolved_yaml_round_trips():
    sc = make({"plant": {"mass_scale": 0.7}, "trajectory": {"type": "spiral", "radius": 0.2}})
    import yaml

    again = Scenario.model_validate(yaml.safe_load(sc.to_yaml()))
    assert again == sc


def test_explicit_true_values_replace_scales():
    sc = make({"plant": {"mass": 1.5, "inertia_scale": 0.85}})
    v = sc.true_vehicle()
    assert v.mass == 1.5
    assert v.inertia == pytest.approx((0.0075 * 0.85, 0.0075 * 0.85, 0.013 * 0.85))
    # The stored, resolved scenario carries both (the scale at 1) and reloads to the same.
    again = Scenario.model_validate(yaml.safe_load(sc.to_yaml()))
    assert again == sc
    # A value and a scale other than 1 contradict each other.
    for value, scale in (({"mass": 1.5}, {"mass_scale": 0.5}),
                         ({"inertia": [0.01, 0.01, 0.02]}, {"inertia_scale": 0.9}),
                         ({"drag": [0.1, 0.1, 0.1]}, {"drag_scale": 2.0})):
        with pytest.raises(ConfigError, match=f"give {next(iter(value))} or "
                                              f"{next(iter(scale))}, not both"):
            validate_data({"plant": {**value, **scale}})


def test_scenario_is_frozen():
    sc = make()
    with pytest.raises(Exception, match="frozen"):
        sc.plant.mass_scale = 2.0  # type: ignore[misc]


def test_override_into_a_scalar_is_an_error():
    with pytest.raises(ConfigError, match="not a section"):
        apply_overrides({"name": "x"}, ["name.sub=1"])


BAD = [
    # (file text, substring of the message, expected line or None)
    ("trajectroy:\n  type: conic\n", "did you mean 'trajectory'", 1),
    ("plant:\n  mas_scale: 0.7\n", "did you mean 'mass_scale'", 2),
    ("plant:\n  mass_scale: -0.7\n", "plant.mass_scale: Input should be greater than 0", 2),
    ("plant:\n  mass_scale: 0\n", "greater than 0", 2),
    ("design:\n  Ts: 0\n", "design.Ts", 2),
    ("design:\n  Ts: .nan\n", "finite number", 2),
    ("design:\n  Ts: .inf\n", "design.Ts", 2),
    ("design:\n  steps: 100000000\n", "design.steps", 2),
    ("design:\n  steps: 10\n  duration: 5\n", "design.duration: give steps or duration", 3),
    ("plant:\n  inertia: [0.1, 0.1]\n", "plant.inertia", 2),
    ("plant:\n  mass: heavy\n", "plant.mass", 2),
    ("plant:\n  model: quadratic\n", "plant.model", 2),
    ("trajectory:\n  type: circle\n", "unknown trajectory type 'circle'", 2),
    ("trajectory:\n  radius: 1\n", "missing 'type'", 1),
    ("trajectory:\n  type: conic\n  radius: 0.5\n", "did you mean 'initial_radius'", 3),
    ("controller:\n  disturbance_model: sinusoid\n", "one of 'integrator'", 2),
    ("controller:\n  disturbance_model: [2, 1]\n", "must be monic", 2),
    ("controller:\n  disturbance_model: [1]\n", "gamma >= 1", 2),
    ("controller:\n  omega_d: 4\n", "controller.omega_d", 2),
    ("design:\n  Q: [1, 2]\n", "12 diagonal entries", 2),
    ("design:\n  R: [[1, 2], [3, 4]]\n", "design.R", 2),
    ("design:\n  R: -1\n", "positive definite", 2),
    ("design:\n  Q: [-1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n", "positive semidefinite", 2),
    ("expect:\n  dobc:\n    rmse_xzy: {max: 1}\n", "did you mean 'rmse_xyz'", 3),
    ("expect:\n  dobc:\n    rmse_xyz: {}\n", "give min, max or both", 3),
    ("expect:\n  dobc:\n    rmse_xyz: {min: 2, max: 1}\n", "greater than max", 3),
    ("expect:\n  mpc:\n    rmse_xyz: {max: 1}\n", "unknown key 'mpc'", 2),
    ("metrics:\n  tail_start: 30\n", "before the end of the flight", None),
    ("wind:\n  enabled: true\n", "altitude and w20", 1),
    ("wind:\n  enabled: true\n  altitude: 1000\n  w20: 3\n", "wind.altitude", 3),
    ("name: 'bad name!'\n", "name", 1),
    ("- a\n- b\n", "top level must be a mapping", None),
    ("a: [1, 2\nb: 3\n", "YAML error", 2),
    ("x: !!python/object/apply:os.system ['echo hi']\n", "no tags that build objects", 1),
    ("", "empty file", None),
]


@pytest.mark.parametrize("text,needle,line", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_input_one_clear_line(tmp_path, text, needle, line):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert "\n" not in msg
    assert needle in msg
    assert str(p) in msg
    if line is not None:
        assert f"{p}:{line}:" in msg


def test_binary_missing_and_directory(tmp_path):
    b = tmp_path / "b.yaml"
    b.write_bytes(b"\x00\x01\x02")
    with pytest.raises(ConfigError, match="binary"):
        load_scenario(b)
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_scenario(tmp_path)


def test_alias_bomb_rejected(tmp_path):
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    p = tmp_path / "bomb.yaml"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match="alias bomb"):
        load_scenario(p)


def test_override_errors_name_the_override(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("name: s\n")
    with pytest.raises(ConfigError, match=r"\(--set\): plant.mass_scale"):
        load_scenario(p, ["plant.mass_scale=0"])
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        load_scenario(p, ["plant.mass_scale"])
    with pytest.raises(ConfigError, match="did you mean 'radius'"):
        load_scenario(p, ["trajectory.type=spiral", "trajectory.radus=1"])


def test_metric_names_are_unique_and_cover_the_issue():
    names = metric_names()
    assert len(names) == len(set(names))
    for k in ("rmse_x", "rmse_psi", "rmse_xyz", "max_xyz", "tail_rmse_xyz", "tail_max_z",
              "convergence_time", "rms_u_T", "rms_u_tau_psi"):
        assert k in names
