"""Controller plug-ins (docs/plugins.md): the schema entries, consent, loading, the harness
(checked bit for bit against the built-in PID), failures, the SE(3) controller, and a
plug-in written from the documentation alone flown by the command line."""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import dobc_cli as dobc
from dobc_cli.cli import app
from dobc_cli.errors import ConfigError
from dobc_cli.plugins import fly
from dobc_cli.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

# A cascade PD written from docs/plugins.md alone (obs.y, obs.r, obs.r_dot, obs.state, ctx).
HELD_OUT = '''
import math


class HeldOutPD:
    def __init__(self, kp=3.0, kd=2.5, kpz=5.0, kdz=3.5, ka=120.0, da=18.0):
        self.kp, self.kd, self.kpz, self.kdz, self.ka, self.da = kp, kd, kpz, kdz, ka, da

    def reset(self, ctx):
        self.m, self.g, self.J = ctx.mass, ctx.g, ctx.inertia

    def step(self, obs):
        px, py, pz, psi = obs.y
        s = obs.state
        ex, ey, ez = obs.r[0] - px, obs.r[1] - py, obs.r[2] - pz
        ax = self.kp * ex + self.kd * (obs.r_dot[0] - s[3])
        ay = self.kp * ey + self.kd * (obs.r_dot[1] - s[4])
        az = self.kpz * ez + self.kdz * (obs.r_dot[2] - s[5])
        c, sn = math.cos(psi), math.sin(psi)
        th = max(-0.4, min(0.4, (ax * c + ay * sn) / self.g))
        ph = max(-0.4, min(0.4, (ax * sn - ay * c) / self.g))
        T = self.m * (self.g + az) / max(0.5, math.cos(s[6]) * math.cos(s[7]))
        return [T, self.J[0] * (self.ka * (ph - s[6]) - self.da * s[9]),
                self.J[1] * (self.ka * (th - s[7]) - self.da * s[10]),
                self.J[2] * (40.0 * (obs.r[3] - psi) - 8.0 * s[11])]
'''

# The built-in PID's law through the plug-in interface: its flight must be the PID's, bit for
# bit (the harness adds nothing and loses nothing: noise, delay, rate, wind, rotors, motors).
PID_COPY = '''
from dobc_cli.baselines import pid_vector
from dobc_cli.core.dynamics import pack_params
from dobc_cli.core.kernel import pid_law
from dobc_cli.scenario import PIDGains


class PIDCopy:
    def reset(self, ctx):
        self.gains = tuple(pid_vector(PIDGains()))
        self.nom = tuple(pack_params(ctx.mass, ctx.g, ctx.inertia, ctx.drag))
        self.integ = [0.0, 0.0, 0.0]
        self.Ts, self.hover = ctx.Ts, ctx.mass * ctx.g

    def step(self, obs):
        s, r, rd = tuple(obs.state.tolist()), tuple(obs.r.tolist()), tuple(obs.r_dot.tolist())
        u = pid_law(s, r, rd, tuple(self.integ), self.gains, self.nom)
        for a in range(3):
            self.integ[a] += self.Ts * (r[a] - s[a])
        return (u[0] + self.hover, u[1], u[2], u[3])
'''

BOOM = '''
class Boom:
    def __init__(self, at=100, mode="raise"):
        self.at, self.mode = at, mode

    def reset(self, ctx):
        self.T = ctx.mass * ctx.g

    def step(self, obs):
        if obs.k == self.at:
            if self.mode == "raise":
                raise RuntimeError("boom")
            if self.mode == "shape":
                return [1.0, 2.0]
            if self.mode == "array":
                import numpy

                return numpy.zeros((2, 2))
            if self.mode == "text":
                return ("4.9", "x", 0.0, 0.0)
            return (float("nan"), 0.0, 0.0, 0.0)
        return (self.T, 0.0, 0.0, 0.0)
'''


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture
def laws(tmp_path):
    d = tmp_path / "laws"
    d.mkdir()
    _write(d / "held_out.py", HELD_OUT)
    _write(d / "pid_copy.py", PID_COPY)
    _write(d / "boom.py", BOOM)
    return d


def _scenario(data: dict) -> Scenario:
    return Scenario.model_validate(data)


NONLINEAR_NOISY = {
    "plant": {"model": "nonlinear", "rotors": {"enabled": True},
              "motors": {"time_constant": 0.02}},
    "controller": {"disturbance_model": "integrator_sinusoidal"},
    "trajectory": {"type": "conic", "initial_radius": 0.05, "growth_rate": 0.01,
                   "angular_rate": 2.5, "ramp_time": 2.0},
    "design": {"steps": 400},
    "sensors": {"noise": {"position": [0.002, 0.002, 0.002], "yaw": 0.001,
                          "velocity": [0.01, 0.01, 0.01], "attitude": [0.002, 0.002],
                          "rates": [0.01, 0.01, 0.01]},
                "bias": {"position": [0.001, 0.0, 0.0]}, "delay": 2, "rate_divider": 2},
    "wind": {"enabled": True, "altitude": 10, "w20": 3, "mean": [1.0, 0.5, 0.0]},
}


# --- the schema ------------------------------------------------------------------------------

def test_entry_resolves_into_plugins_and_anchors_the_path(tmp_path, laws):
    cfg = _write(tmp_path / "s.yaml", "trajectory: {type: hover}\ncontrollers:\n  - dobc\n"
                 "  - {plugin: 'laws/held_out.py:HeldOutPD', name: mine, params: {kp: 2.0}}\n"
                 "expect:\n  mine: {tail_rmse_xyz: {max: 0.5}}\n")
    sc = dobc.load_scenario(cfg)
    assert sc.controllers == ("dobc", "mine")
    entry = sc.plugins["mine"]
    assert entry.plugin == f"{(laws / 'held_out.py').resolve()}:HeldOutPD"
    assert entry.params == {"kp": 2.0} and entry.expect["tail_rmse_xyz"].max == 0.5
    assert sc.plugin_bounds() == {"mine": entry.expect}
    # The resolved form validates to the same scenario, and params are --set / sweep paths.
    again = Scenario.model_validate(json.loads(json.dumps(sc.model_dump(mode="json"))))
    assert again == sc
    assert sc.with_values({"plugins.mine.params.kp": 5.0}).plugins["mine"].params == {"kp": 5.0}
    loaded = dobc.load_scenario(cfg, ["plugins.mine.params.kd=1.5"])
    assert loaded.plugins["mine"].params == {"kp": 2.0, "kd": 1.5}


@pytest.mark.parametrize(("controllers", "message"), [
    (["dobc", "dbc"], r"controllers\.1: none of dobc, pid, lqr.*did you mean 'dobc'\? "
                      r"\(got 'dbc'\)$"),
    (["dobc", {"name": "x"}], r"controllers\.1: a controller entry is a name"),
    (["dobc", {"plugin": "not a spec", "name": "x"}], r"plugins\.x\.plugin: a plug-in is"),
    ([{"plugin": "a.py:A", "name": "m"}, {"plugin": "b.py:B", "name": "m"}],
     r"each controller at most once"),
    (["dobc", {"plugin": "a.py:A", "name": "bad-name"}], r"plug-in name is letters"),
])
def test_bad_entries_are_one_line(controllers, message):
    with pytest.raises(ConfigError, match=message):
        dobc.validate_data({"controllers": controllers}, source="s.yaml")


def test_plugin_bounds_are_checked_like_the_builtins():
    with pytest.raises(ConfigError, match=r"rmse_vhat_T: a plug-in has no disturbance"):
        dobc.validate_data({"controllers": [{"plugin": "a.py:A", "name": "m"}],
                            "expect": {"m": {"rmse_vhat_T": {"max": 1.0}}}}, source="s.yaml")
    with pytest.raises(ConfigError, match=r"tail_rmse_xyzz"):
        dobc.validate_data({"controllers": [{"plugin": "a.py:A", "name": "m"}],
                            "expect": {"m": {"tail_rmse_xyzz": {"max": 1.0}}}}, source="s.yaml")


def test_plugin_named_like_a_builtin_and_unused_entries_are_refused():
    with pytest.raises(ConfigError, match=r"plugins\.pid: pid is a built-in"):
        dobc.validate_data({"controllers": ["pid"], "plugins": {"pid": {"plugin": "a.py:A"}}},
                           source="s.yaml")
    with pytest.raises(ConfigError, match=r"plugins\.m: not in controllers"):
        dobc.validate_data({"controllers": ["dobc"], "plugins": {"m": {"plugin": "a.py:A"}}},
                           source="s.yaml")


def test_api_names_the_protocol():
    from dobc_cli.plugins.se3 import SE3

    assert "ControllerPlugin" in dobc.__all__
    assert isinstance(SE3(), dobc.ControllerPlugin)


# --- loading ---------------------------------------------------------------------------------

def test_load_errors_are_config_errors(laws):
    from dobc_cli.plugins.loading import load_class

    with pytest.raises(ConfigError, match="no such file"):
        load_class(f"{laws}/missing.py:X")
    with pytest.raises(ConfigError, match="has no class 'Nope'"):
        load_class(f"{laws}/boom.py:Nope")
    _write(laws / "broken.py", "def (:\n")
    with pytest.raises(ConfigError, match="cannot import .*SyntaxError"):
        load_class(f"{laws}/broken.py:X")
    with pytest.raises(ConfigError, match="no installed entry point of that name"):
        load_class("no_such_entry_point")
    sc = _scenario({"trajectory": {"type": "hover"}, "design": {"steps": 10}, "controllers": [
        {"plugin": f"{laws}/boom.py:Boom", "name": "b", "params": {"nope": 1}}]})
    with pytest.raises(ConfigError, match=r"plugins\.b\.params: Boom\(\*\*params\) failed"):
        fly(sc, dobc.design_for(sc), "b")


def test_entry_point_of_an_installed_package(tmp_path, monkeypatch):
    site = tmp_path / "site"
    (site / "labctl").mkdir(parents=True)
    _write(site / "labctl" / "__init__.py", "class Hold:\n    def reset(self, ctx):\n"
           "        self.T = ctx.mass * ctx.g\n    def step(self, obs):\n"
           "        return (self.T, 0.0, 0.0, 0.0)\n")
    info = site / "labctl-0.1.dist-info"
    info.mkdir()
    _write(info / "METADATA", "Metadata-Version: 2.1\nName: labctl\nVersion: 0.1\n")
    _write(info / "entry_points.txt", "[dobc.controllers]\nhold = labctl:Hold\n")
    monkeypatch.syspath_prepend(str(site))
    from dobc_cli.plugins.loading import load_class, needs_consent

    assert not needs_consent("hold") and not needs_consent("se3")
    assert needs_consent("x.py:X") and needs_consent("pkg.mod:X")
    assert load_class("hold").__name__ == "Hold"
    # Entry points need no --allow-plugins.
    cfg = _write(tmp_path / "ep.yaml", "trajectory: {type: hover}\ndesign: {steps: 50}\n"
                 "disturbance: {intensity: [0, 0, 0, 0]}\n"
                 "controllers: [dobc, {plugin: hold, name: hold}]\n")
    r = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "o"), "--no-plots"])
    assert r.exit_code == 0, r.output
    sys.modules.pop("labctl", None)


# --- the harness -----------------------------------------------------------------------------

@pytest.mark.parametrize("extra", [{}, {"plant": {"model": "nonlinear"}}])
def test_pid_through_the_interface_is_the_builtin_pid(laws, extra):
    data = json.loads(json.dumps(NONLINEAR_NOISY))
    data["controllers"] = ["pid", {"plugin": f"{laws}/pid_copy.py:PIDCopy", "name": "copy"}]
    data.update(extra)
    sc = _scenario(data)
    design = dobc.design_for(sc)
    a, b = fly(sc, design, "pid"), fly(sc, design, "copy")
    assert a.status == b.status == "ok"
    for field in ("x", "y", "y_meas", "wrench", "v", "wind", "r"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    if sc.plant.rotors.enabled:
        assert np.array_equal(a.saturated, b.saturated)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-12)  # u = T - m g: one rounding


def test_pid_copy_on_the_linear_plant(laws):
    sc = _scenario({"design": {"steps": 300}, "sensors": NONLINEAR_NOISY["sensors"],
                    "controllers": ["pid", {"plugin": f"{laws}/pid_copy.py:PIDCopy",
                                            "name": "copy"}]})
    design = dobc.design_for(sc)
    a, b = fly(sc, design, "pid"), fly(sc, design, "copy")
    # Linear plant: the deviation T - m g is formed once more (rounding), nothing else.
    np.testing.assert_allclose(b.x, a.x, rtol=1e-9, atol=1e-12)


def test_hover_thrust_holds_the_hover_equilibrium():
    # Hover is an equilibrium of eqs. 8-11: the open-loop hover thrust keeps x(k) = x(0).
    sc = _scenario({"plant": {"model": "nonlinear",
                              "initial_state": {"position": [0.5, -0.2, 1.0]}},
                    "trajectory": {"type": "hover"}, "design": {"steps": 200},
                    "disturbance": {"intensity": [0, 0, 0, 0]},
                    "controllers": [{"plugin": str(ROOT / "experiments" / "plugins" /
                                                   "hover_thrust.py") + ":HoverThrust",
                                     "name": "hold"}]})
    res = fly(sc, dobc.design_for(sc), "hold")
    assert res.status == "ok"
    np.testing.assert_array_equal(res.x, np.tile(res.x[0], (201, 1)))
    np.testing.assert_array_equal(res.u, 0.0)  # T = m_n g exactly: no deviation
    assert res.x_hat.shape == (201, 0)


def test_reset_is_optional_and_a_failing_reset_fails_the_flight(tmp_path):
    _write(tmp_path / "laws.py", "class NoReset:\n    def step(self, obs):\n"
           "        return (0.5 * 9.80122, 0.0, 0.0, 0.0)\n\n"
           "class BadReset(NoReset):\n    def reset(self, ctx):\n        1 / 0\n")
    sc = _scenario({"plant": {"model": "nonlinear"}, "trajectory": {"type": "hover"},
                    "design": {"steps": 30}, "disturbance": {"intensity": [0, 0, 0, 0]},
                    "controllers": [{"plugin": f"{tmp_path}/laws.py:NoReset", "name": "a"},
                                    {"plugin": f"{tmp_path}/laws.py:BadReset", "name": "b"}]})
    d = dobc.design_for(sc)
    assert fly(sc, d, "a").status == "ok"
    bad = fly(sc, d, "b")
    assert bad.status == "failed" and bad.diverged_reason.endswith(
        "laws.py:BadReset): reset raised ZeroDivisionError: division by zero")


def test_observation_is_what_the_sensors_give(tmp_path):
    # The plug-in records what it was shown; compare with the closed form of the sensors.
    _write(tmp_path / "rec.py", "SEEN = []\nclass Rec:\n    def reset(self, ctx):\n"
           "        self.ctx = ctx; SEEN.clear(); SEEN.append(ctx)\n"
           "    def step(self, obs):\n        SEEN.append((obs.k, obs.t, obs.y.copy(), "
           "obs.state.copy(), obs.r.copy(), obs.r_dot.copy(), obs.r_ddot.copy()))\n"
           "        return (self.ctx.mass * self.ctx.g, 0.0, 0.0, 0.0)\n")
    data = json.loads(json.dumps(NONLINEAR_NOISY))
    data.update(design={"steps": 60}, controllers=[{"plugin": f"{tmp_path}/rec.py:Rec",
                                                    "name": "rec"}])
    sc = _scenario(data)
    res = fly(sc, dobc.design_for(sc), "rec")
    from dobc_cli.core.simulation import measurement_noise

    mod = sys.modules[next(k for k, m in sys.modules.items()
                           if k.startswith("dobc_plugin_") and hasattr(m, "Rec")
                           and Path(m.__file__) == tmp_path / "rec.py")]
    ctx, rows = mod.SEEN[0], mod.SEEN[1:]
    assert ctx.Ts == 0.02 and ctx.n_steps == 60 and ctx.mass == 0.5
    assert ctx.rotor_limits == pytest.approx((0.0, 4 * 3.13e-5 * 330.0**2))
    noise = measurement_noise(sc, 61)
    Ts = 0.02
    rdot = np.gradient(res.r, Ts, axis=0)
    for k, t, y, state, r, rd, rdd in rows:
        j = 0 if k - 2 <= 0 else ((k - 2) // 2) * 2  # delay 2, rate divider 2
        want_y = res.x[j, [0, 1, 2, 8]] + noise[j, [0, 1, 2, 8]]
        np.testing.assert_array_equal(y, want_y)
        want_state = res.x[k] + noise[k]
        want_state[[0, 1, 2, 8]] = want_y
        np.testing.assert_array_equal(state, want_state)
        assert t == k * Ts
        np.testing.assert_array_equal(r, res.r[k])
        np.testing.assert_array_equal(rd, rdot[k])
        np.testing.assert_array_equal(rdd, np.gradient(rdot, Ts, axis=0)[k])
    assert len(rows) == 60 or res.status != "ok"


@pytest.mark.parametrize(("mode", "problem"), [
    ("raise", "raised RuntimeError: boom"),
    ("shape", "returned 2 values, not 4"),
    ("array", r"returned an array of shape \(2, 2\), not \(4,\)"),
    ("text", r"returned \('4.9', 'x', 0.0, 0.0\), not 4 numbers"),
    ("nan", r"returned a non-finite wrench \[nan, 0, 0, 0\]"),
])
def test_a_failing_step_fails_that_flight_only(laws, mode, problem):
    sc = _scenario({"plant": {"model": "nonlinear"}, "trajectory": {"type": "hover"},
                    "design": {"steps": 150},
                    "controllers": ["dobc", {"plugin": f"{laws}/boom.py:Boom", "name": "boom",
                                             "params": {"mode": mode}}]})
    out = dobc.run_scenario(sc, write=False)
    res = out.runs["boom"]
    assert out.runs["dobc"].status == "ok"
    assert res.status == "failed" and res.diverged_at == pytest.approx(2.0)
    assert re.match(rf"plug-in boom \(.*boom\.py:Boom\): step 100 \(t = 2\.000 s\): {problem}",
                    res.diverged_reason), res.diverged_reason
    assert "\n" not in res.diverged_reason
    assert np.isfinite(res.x[:101]).all() and np.isnan(res.x[101:]).all()
    assert math.isnan(out.metrics["boom"]["rmse_xyz"]) or out.metrics["boom"]["rmse_xyz"] >= 0


# --- the SE(3) controller --------------------------------------------------------------------

SE3_CASES = {
    "hover": {"type": "hover"},
    "conic": {"type": "conic", "initial_radius": 0.05, "growth_rate": 0.01,
              "angular_rate": 2.5, "ramp_time": 2.0},
    "figure8": {"type": "figure8", "ramp_time": 2.0},
}


@pytest.mark.parametrize("case", [*SE3_CASES, "wind"])
def test_se3_tracks_at_least_as_well_as_the_pid(case):
    if case == "wind":
        sc = dobc.load_scenario(ROOT / "configs" / "wind.yaml").with_values(
            {"expect": {}, "controllers": ["pid", {"plugin": "se3", "name": "se3"}]})
    else:
        sc = _scenario({"plant": {"model": "nonlinear"},
                        "controller": {"disturbance_model": "integrator_sinusoidal"},
                        "trajectory": SE3_CASES[case],
                        "disturbance": {"model": "sinusoidal",
                                        "intensity": [0.0, 1e-5, 1e-5, 0.0]},
                        "controllers": ["pid", {"plugin": "se3", "name": "se3"}]})
    out = dobc.run_scenario(sc, write=False)
    assert out.runs["se3"].status == "ok"
    se3, pid = out.metrics["se3"]["tail_rmse_xyz"], out.metrics["pid"]["tail_rmse_xyz"]
    assert se3 <= pid, (se3, pid)
    if case == "conic":
        assert se3 < 0.5 * pid  # the acceleration feed-forward: well below, not a tie


def test_se3_rotation_and_attitude_error_closed_forms():
    from dobc_cli.plugins.se3 import rotation

    phi, theta, psi = 0.3, -0.2, 1.1
    Rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)],
                   [0, math.sin(phi), math.cos(phi)]])
    Ry = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0],
                   [-math.sin(theta), 0, math.cos(theta)]])
    Rz = np.array([[math.cos(psi), -math.sin(psi), 0], [math.sin(psi), math.cos(psi), 0],
                   [0, 0, 1]])
    np.testing.assert_allclose(rotation(phi, theta, psi), Rz @ Ry @ Rx, atol=1e-15)


def test_se3_at_hover_commands_the_hover_wrench():
    from dobc_cli.plugins.interface import Context, Observation
    from dobc_cli.plugins.se3 import SE3

    c = SE3()
    c.reset(Context(Ts=0.02, n_steps=10, mass=0.5, inertia=(0.0075, 0.0075, 0.013), g=9.8,
                    drag=(0.25, 0.25, 0.25), rotor_limits=None, name="se3"))
    z = np.zeros(4)
    w = c.step(Observation(0.0, 0, z, z, z, z, np.zeros(12)))
    np.testing.assert_allclose(w, (0.5 * 9.8, 0.0, 0.0, 0.0), atol=1e-15)
    with pytest.raises(ValueError, match="kx must be non-negative"):
        SE3(kx=-1.0)


# --- the command line ------------------------------------------------------------------------

def _held_out_scenario(tmp_path: Path) -> Path:
    (tmp_path / "elsewhere").mkdir()
    _write(tmp_path / "elsewhere" / "held_out.py", HELD_OUT)
    return _write(tmp_path / "held.yaml", (
        "name: held\nplant: {model: nonlinear}\n"
        "controller: {disturbance_model: integrator_sinusoidal}\n"
        "trajectory: {type: conic, initial_radius: 0.05, growth_rate: 0.01, "
        "angular_rate: 2.5, ramp_time: 2.0}\ndesign: {steps: 500}\n"
        "controllers:\n  - dobc\n  - pid\n"
        "  - {plugin: 'elsewhere/held_out.py:HeldOutPD', name: held, params: {kp: 3.0}}\n"))


def test_without_consent_nothing_runs_and_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.delenv("DOBC_ALLOW_PLUGINS", raising=False)
    cfg = _held_out_scenario(tmp_path)
    out = tmp_path / "out"
    for argv in (["run", str(cfg), "--out", str(out)], ["check", str(cfg)],
                 ["sweep", str(cfg), "--out", str(out)]):
        r = runner.invoke(app, argv)
        assert r.exit_code == 2, (argv, r.output)
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert len(lines) == 1, r.output
        assert str((tmp_path / "elsewhere" / "held_out.py").resolve()) in lines[0]
        assert "--allow-plugins" in lines[0] and "DOBC_ALLOW_PLUGINS=1" in lines[0]
        assert not out.exists()
    assert not any(m.startswith("dobc_plugin_") and getattr(sys.modules[m], "__file__", "")
                   == str(tmp_path / "elsewhere" / "held_out.py") for m in list(sys.modules))


def test_held_out_plugin_flies_beside_dobc_and_pid_over_20_seeds(tmp_path):
    cfg = _held_out_scenario(tmp_path)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(cfg), "--allow-plugins", "--seeds", "20", "--out",
                            str(out)])
    assert r.exit_code in (0, 3), r.output
    assert "held" in r.output and "pid" in r.output
    for f in ("result.h5", "metrics.json", "config.yaml", "tracking.png", "error.png"):
        assert (out / f).is_file(), f
    stored = dobc.open_result(out / "result.h5")
    assert list(stored.runs) == ["dobc", "pid", "held"]
    m = json.loads((out / "metrics.json").read_text())
    assert "held" in json.dumps(m)
    # The same realisations: the plug-in's kept flight met the disturbance and reference the
    # PID meets on that seed.
    run = stored.runs["held"]
    seed = int(run.attrs["seed"])
    sc = dobc.load_scenario(out / "config.yaml").with_values({"seeds": None,
                                                              "disturbance.seed": seed})
    pid = fly(sc, dobc.design_for(sc), "pid")
    np.testing.assert_array_equal(run["v"], pid.v)
    np.testing.assert_array_equal(run["r"], pid.r)
    # Export and compare take it like any controller.
    r = runner.invoke(app, ["export", str(out / "result.h5"), "-o", str(tmp_path / "exp")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "exp" / "result_held.csv").is_file()
    r = runner.invoke(app, ["compare", str(out / "result.h5"), str(out / "result.h5"), "-c",
                            "held", "-o", str(tmp_path / "cmp")])
    assert r.exit_code == 0, r.output


def test_env_var_consents_and_a_failing_plugin_keeps_the_others(tmp_path, laws, monkeypatch):
    monkeypatch.setenv("DOBC_ALLOW_PLUGINS", "1")
    cfg = _write(tmp_path / "b.yaml", "plant: {model: nonlinear}\ntrajectory: {type: hover}\n"
                 "design: {steps: 200}\ncontrollers: [dobc, pid, {plugin: 'laws/boom.py:Boom',"
                 " name: boom}]\n")
    out = tmp_path / "o"
    r = runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plots"])
    assert r.exit_code == 3, r.output
    hits = [ln for ln in r.output.splitlines() if ln.startswith("plug-in boom")]
    assert hits == [f"plug-in boom ({laws.resolve()}/boom.py:Boom): step 100 (t = 2.000 s): "
                    "raised RuntimeError: boom"]
    stored = dobc.open_result(out / "result.h5")
    assert {c: stored.runs[c].status for c in stored.runs} == {
        "dobc": "ok", "pid": "ok", "boom": "failed"}


def test_check_reads_plugin_bounds(tmp_path, laws):
    cfg = _write(tmp_path / "c.yaml", "plant: {model: nonlinear}\ntrajectory: {type: hover}\n"
                 "design: {steps: 200}\ncontrollers: [dobc, {plugin: 'laws/held_out.py:HeldOutPD'"
                 ", name: held}]\nexpect:\n  held: {tail_max_xyz: {max: 1.0e-9}}\n")
    r = runner.invoke(app, ["check", str(cfg), "--allow-plugins"])
    assert r.exit_code == 1, r.output
    assert re.search(r"held\s+│ tail_max_xyz", r.output) and "FAIL" in r.output


def test_sweep_over_plugin_params(tmp_path, laws):
    cfg = _write(tmp_path / "sw.yaml", "plant: {model: nonlinear}\ntrajectory: {type: hover}\n"
                 "design: {steps: 100}\ncontrollers: [{plugin: 'laws/held_out.py:HeldOutPD', "
                 "name: held}, dobc]\nsweep:\n  parameters:\n"
                 "    - {path: plugins.held.params.kp, values: [2.0, 4.0]}\n")
    out = tmp_path / "sw"
    r = runner.invoke(app, ["sweep", str(cfg), "--allow-plugins", "--workers", "1", "--out",
                            str(out), "--no-plots"])
    assert r.exit_code == 0, r.output
    assert "plugins.held.params.kp=2.0" in r.output and "plugins.held.params.kp=4.0" in r.output
    rows = (out / "summary.csv").read_text().splitlines()
    assert len(rows) >= 3


def test_doc_example_runs(tmp_path):
    # The first Python block of docs/plugins.md, as a user would save it.
    doc = (ROOT / "docs" / "plugins.md").read_text()
    code = re.search(r"```python\n(.*?)```", doc, re.S)[1]
    _write(tmp_path / "my_pd.py", code)
    sc = _scenario({"plant": {"model": "nonlinear"}, "trajectory": {"type": "hover"},
                    "design": {"steps": 200},
                    "controllers": ["dobc", {"plugin": f"{tmp_path}/my_pd.py:CascadePD",
                                             "name": "mine", "params": {"kp": 4.0}}]})
    out = dobc.run_scenario(sc, write=False)
    assert out.runs["mine"].status == "ok"
    assert out.metrics["mine"]["tail_max_xyz"] < 0.05


# --- the compiled path -----------------------------------------------------------------------

JIT_BAD = '''
import numba
import numpy as np


@numba.njit
def bad_step(k, t, y, r, r_dot, r_ddot, state, mem):
    if mem[0] == 1.0 and k == 30:
        raise ValueError("bad gain")
    if mem[0] == 2.0 and k == 50:
        return np.nan, 0.0, 0.0, 0.0
    return mem[1], 0.0, 0.0, 0.0


class JitBad:
    def __init__(self, mode=0.0):
        self.mode = mode

    def reset(self, ctx):
        self.mem = np.array([self.mode, ctx.mass * ctx.g])

    def jitted(self):
        return bad_step, self.mem

    def step(self, obs):
        raise AssertionError("the compiled path does not call step")
'''


def test_compiled_path_is_the_builtin_pid():
    data = json.loads(json.dumps(NONLINEAR_NOISY))
    law = ROOT / "experiments" / "plugins" / "pid_jit.py"
    data["controllers"] = ["pid", {"plugin": f"{law}:CompiledPID", "name": "pid_jit"}]
    sc = _scenario(data)
    design = dobc.design_for(sc)
    a, b = fly(sc, design, "pid"), fly(sc, design, "pid_jit")
    assert a.status == b.status == "ok"
    for field in ("x", "y_meas", "wrench", "saturated"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


@pytest.mark.parametrize(("mode", "problem"), [
    (1.0, r"step 30 \(t = 0\.600 s\): compiled step raised ValueError: bad gain"),
    (2.0, r"step 50 \(t = 1\.000 s\): returned a non-finite wrench"),
])
def test_compiled_path_failures(tmp_path, mode, problem):
    _write(tmp_path / "jit_bad.py", JIT_BAD)
    sc = _scenario({"plant": {"model": "nonlinear"}, "trajectory": {"type": "hover"},
                    "design": {"steps": 80}, "disturbance": {"intensity": [0, 0, 0, 0]},
                    "controllers": ["dobc", {"plugin": f"{tmp_path}/jit_bad.py:JitBad",
                                             "name": "jb", "params": {"mode": mode}}]})
    out = dobc.run_scenario(sc, write=False)
    assert out.runs["dobc"].status == "ok"
    res = out.runs["jb"]
    assert res.status == "failed" and re.search(problem, res.diverged_reason), \
        res.diverged_reason
    assert res.diverged_reason.startswith("plug-in jb (")


def test_benchmark_keys_compute():
    import importlib.util

    spec = importlib.util.spec_from_file_location("dobc_benchmark_plugins",
                                                  ROOT / "experiments" / "benchmark.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["dobc_benchmark_plugins"] = mod
    spec.loader.exec_module(mod)
    out = mod.bench_plugins(repeat=1)
    assert out["plugin_trivial_status"] == "ok"
    for k in ("plugin_trivial_flight_ms", "plugin_trivial_flight_cpu_ms", "plugin_se3_flight_ms",
              "plugin_pid_flight_ms", "plugin_compiled_flight_ms", "plugin_compiled_over_pid"):
        assert out[k] > 0, k


def test_a_broken_plugin_is_an_input_error_before_anything_is_written(tmp_path, laws):
    cfg = _write(tmp_path / "x.yaml", "trajectory: {type: hover}\ndesign: {steps: 20}\n"
                 "controllers: [dobc, {plugin: 'laws/boom.py:Nope', name: b}]\n")
    out = tmp_path / "o"
    r = runner.invoke(app, ["run", str(cfg), "--allow-plugins", "--out", str(out)])
    assert r.exit_code == 2 and not out.exists()
    assert r.output.strip().splitlines()[-1] == (
        f"error: {cfg}: plugins.b.plugin: plug-in '{laws.resolve()}/boom.py:Nope': "
        f"{laws.resolve()}/boom.py has no class 'Nope'")


def test_a_failing_plugin_over_seeds_is_failed_not_diverged(laws):
    # Over several seeds a plug-in's failure stays "failed" in the seed table (the one-line
    # reason is what `dobc run` prints), and the built-in beside it flies batched.
    sc = _scenario({"plant": {"model": "nonlinear"}, "trajectory": {"type": "hover"},
                    "design": {"steps": 150}, "seeds": 3,
                    "controllers": ["dobc", {"plugin": f"{laws}/boom.py:Boom", "name": "boom",
                                             "params": {"mode": "raise"}}]})
    from dobc_cli.montecarlo import run_seeds

    mc = run_seeds(sc, workers=1)
    assert mc.tables["boom"].status == ("failed",) * 3
    assert all(r.endswith("raised RuntimeError: boom") for r in mc.tables["boom"].reasons)
    assert mc.tables["dobc"].status == ("ok",) * 3
