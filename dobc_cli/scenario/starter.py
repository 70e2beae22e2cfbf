"""Starter scenarios: the commented YAML file ``dobc init`` writes.

A starter is a small, runnable example of the scenario language, not a second statement of its
defaults: it writes the keys a new user changes first, each with its unit and meaning, and
leaves the rest to the preset (``docs/scenario-reference.md`` lists every key). The values are
sized so that every combination of options validates and flies without diverging, on either
plant and for many seeds, not just the one written (``tests/test_starter.py`` flies them all):
the trajectories are the gentler ones of ``configs/*_nonlinear.yaml`` with a smooth start (the
paper's abrupt 0.5 m spiral tilts the linear model by several radians), the observer adds an
integrator to its sinusoidal model where a constant force is expected (a tilted thrust vector
on the nonlinear plant, a mean wind), and the wind is weak (W20 = 1 m/s, far below the MIL
"light" 7.72 m/s: DOBC on the nonlinear plant diverged for 11 of 12 seeds of the hover at
W20 = 3 m/s with a 2 m/s mean wind).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError

TRAJECTORIES = ("hover", "line", "spiral", "conic")
PLANTS = ("linear", "nonlinear")
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}$")  # Scenario.name's pattern


@dataclass(frozen=True)
class StarterOptions:
    """What ``dobc init`` was asked for."""

    name: str
    trajectory: str = "conic"
    plant: str = "linear"
    wind: bool = False
    baselines: bool = False


_COLUMN = 28  # where the comments start


def _line(key: str, value: str = "", comment: str = "", indent: int = 0) -> str:
    """One ``key: value  # comment`` line, the comment aligned."""
    text = " " * indent + f"{key}:" + (f" {value}" if value != "" else "")
    return f"{text:<{_COLUMN - 1}} # {comment}" if comment else text


def _scalar(text: str) -> str:
    """``text`` as a YAML scalar that reads back as that string (quoted only if needed)."""
    import json

    import yaml

    try:
        plain = yaml.safe_load(f"k: {text}") == {"k": text}
    except yaml.YAMLError:
        plain = False
    return text if plain else json.dumps(text)


def _trajectory_block(o: StarterOptions) -> list[str]:
    smooth = "smooth start [s] (0: abrupt, as in the paper)"
    rows: list[tuple[str, object, str]] = [("type", o.trajectory, "hover | line | spiral | conic")]
    if o.trajectory == "hover":
        rows += [("position", "[0.5, 0.5, 1.0]", "hover point (x, y, z) [m]; the vehicle "
                  "starts at 0"),
                 ("ramp_time", 2.0, "smooth start [s] (0: a step)")]
    elif o.trajectory == "line":
        rows += [("start", "[0.0, 0.0, 0.0]", "[m]"),
                 ("velocity", "[0.1, 0.1, 0.1]", "[m/s]"),
                 ("ramp_time", 2.0, smooth)]
    elif o.trajectory == "spiral":
        rows += [("radius", 0.3, "[m] (the paper: 0.5 m, abrupt start)"),
                 ("angular_rate", 2.5, "[rad/s]"),
                 ("climb_rate", 0.0, "[m/s]"),
                 ("ramp_time", 3.0, smooth)]
    else:
        rows += [("initial_radius", 0.05, "radius at t = 0 [m] (the paper: 0.1 m)"),
                 ("growth_rate", 0.01, "radius growth [m/s] (the paper: 0.05 m/s)"),
                 ("angular_rate", 2.5, "[rad/s]"),
                 ("climb_rate", 0.0, "[m/s]"),
                 ("ramp_time", 2.0, smooth)]
    return [_line(k, str(v), c, 2) for k, v, c in rows]


def starter_text(o: StarterOptions, schema_hint: str | None = None) -> str:
    """The text of a starter scenario.

    Parameters
    ----------
    o : StarterOptions
        Name, trajectory kind, plant model, wind and baselines.
    schema_hint : str, optional
        The ``# yaml-language-server: $schema=...`` line for editors (first line of the file);
        without one the file says how to get it.

    Returns
    -------
    str
        YAML with comments; it validates and ``dobc run`` flies it without diverging.
    """
    random_walk = o.trajectory == "line"  # Fig. 1: a random-walk disturbance, integrator D
    if random_walk:
        d_ctrl = "integrator_sinusoidal" if o.wind else "integrator"
    elif o.plant == "nonlinear" or o.wind or o.trajectory == "hover":
        d_ctrl = "integrator_sinusoidal"
    else:
        d_ctrl = "sinusoidal"
    what = {"hover": "hover", "line": "straight line", "spiral": "cylindrical spiral",
            "conic": "conic spiral"}[o.trajectory]
    desc = f"Starter scenario - {what}, {o.plant} plant" + (
        ", Dryden wind" if o.wind else "") + (", DOBC vs PID vs LQR" if o.baselines else "")
    file = f"{o.name}.yaml"
    out = [schema_hint] if schema_hint else []
    out += [
        f"# {o.name}: a starter scenario written by 'dobc init'; edit freely. Every key is",
        "# described in docs/scenario-reference.md of the dobc repository; a key left out takes",
        "# its default, the paper's preset (m = 0.5 kg, Ts = 0.02 s, Q = R = I).",
    ]
    if not schema_hint:
        out += ["# Editor completion: 'dobc schema --out dobc.schema.json', then make this the "
                "first line:", "#   # yaml-language-server: $schema=dobc.schema.json"]
    out += [
        f"#   dobc validate {file}   # schema, design and stability checks, no flight",
        f"#   dobc run {file}        # fly it: results/{o.name}/ (result.h5, metrics.json, "
        "plots)",
        _line("name", _scalar(o.name)),
        _line("description", _scalar(desc)),
    ]
    if o.baselines:
        out.append(_line("controllers", "[dobc, pid, lqr]", "the same disturbance and wind for "
                         "each; the first is primary"))
    out += [
        _line("plant", "", "the TRUE plant"),
        _line("model", o.plant, "linear: the paper's Jacobian model | nonlinear: 6-DOF, RK4",
              2),
        _line("mass_scale", "1.0", "true / design mass [-] (or mass: [kg]); 0.7: Fig. 5A", 2),
        _line("design", "", "the DOBC design on the nominal model (the paper's vehicle)"),
        _line("Ts", "0.02", "sampling period [s]", 2),
        _line("duration", "18.0", "flight time [s] (or steps: N)", 2),
        _line("Q", "1.0", "LQR state weight: a number (x I), 12 diagonal entries or 12x12", 2),
        _line("R", "1.0", "LQR input weight: a number (x I), 4 diagonal entries or 4x4", 2),
        _line("controller", "", "the disturbance observer's model D(z^-1)"),
        _line("disturbance_model", d_ctrl, "", 2),
        "  # integrator | sinusoidal | integrator_sinusoidal | double_integrator | [1, d1, ...]",
        _line("omega_d", "0.05", "disturbance frequency [rad/sample] (2.5 rad/s at 0.02 s)", 2),
        _line("trajectory", "", "the reference r(t)"),
        *_trajectory_block(o),
        _line("disturbance", "", "the input disturbance v(i) of eq. 15"),
    ]
    if random_walk:
        out += [_line("model", "integrator", "the D that generates it: a random walk", 2),
                _line("intensity", "[5.0e-4, 2.0e-5, 2.0e-5, 2.0e-5]", "std of each step "
                      "[N, N m, N m, N m]", 2)]
    else:
        out += [_line("model", "sinusoidal", "the D that generates it (default: the "
                      "controller's)", 2),
                _line("intensity", "[0.0, 1.0e-5, 1.0e-5, 0.0]", "std of eps per sample "
                      "[N, N m, N m, N m]", 2)]
    out.append(_line("seed", "1", "the same seed draws the same disturbance", 2))
    if o.wind:
        out += [
            _line("wind", "", "Dryden turbulence + mean wind, acting through drag"),
            _line("enabled", "true", "", 2),
            _line("form", "mil-f-8785c", "or mil-hdbk-1797", 2),
            _line("altitude", "10.0", "[m]; with w20: the low-altitude gust model", 2),
            _line("w20", "1.0", "wind at 20 ft [m/s] (MIL 'light' is 7.72; 3 diverges often)",
                  2),
            _line("airspeed", "5.0", "[m/s]", 2),
            _line("mean", "[1.0, 0.0, 0.0]", "mean wind, world frame [m/s]", 2),
        ]
    out += [
        "# expect:                   # metric bounds for 'dobc check' (a CI gate): fly, measure,",
        "#   dobc:                   # then bound; docs/scenario-reference.md lists the metrics",
        "#     tail_max_xyz: {max: 0.02}   # [m]",
    ]
    return "\n".join(out) + "\n"


def starter_path(name: str) -> tuple[Path, str]:
    """``(file, scenario name)`` for ``dobc init NAME``: ``NAME.yaml`` in the working directory,
    or NAME itself when it ends in ``.yaml``/``.yml`` (its stem is the scenario name).

    Raises
    ------
    ConfigError
        A name the scenario's ``name`` key would reject.
    """
    bad = ConfigError(f"{name!r}: a scenario name is letters, digits, '_', '.' and '-', not "
                      "starting with '.' or '-' (at most 100), e.g. 'my_conic'")
    if not name or name.endswith(("/", os.sep)) or Path(name).name in ("", ".", ".."):
        raise bad
    from ..outpaths import path_problem

    problem = path_problem(name)
    if problem:
        raise ConfigError(f"{name!r}: {problem}")
    path = Path(name)
    if path.suffix not in (".yaml", ".yml"):
        path = path.with_name(path.name + ".yaml")
    stem = path.stem
    if not _NAME.match(stem):
        raise bad
    return path, stem


def find_schema(start: Path, filename: str) -> Path | None:
    """The nearest ``filename`` in ``start`` or one of its parents (None if there is none)."""
    for d in (start.resolve(), *start.resolve().parents):
        if (d / filename).is_file():
            return d / filename
    return None
