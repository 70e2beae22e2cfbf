"""The closed loop against closed forms and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make

from dobc_cli.core.simulation import simulate
from dobc_cli.design import design_for

QUIET = {"intensity": [0, 0, 0, 0]}


def run(data):
    sc = make(data)
    return simulate(sc, design_for(sc))


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_hover_is_an_equilibrium(model):
    res = run({"plant": {"model": model}, "trajectory": {"type": "hover"},
               "disturbance": QUIET})
    assert res.status == "ok"
    np.testing.assert_array_equal(res.x, 0.0)
    np.testing.assert_array_equal(res.x_hat, 0.0)
    np.testing.assert_array_equal(res.u, 0.0)


def test_hover_equilibrium_away_from_origin_nonlinear():
    p = [1.0, -2.0, 3.0]
    res = run({"plant": {"model": "nonlinear", "initial_state": {"position": p}},
               "trajectory": {"type": "hover", "position": p}, "disturbance": QUIET})
    np.testing.assert_array_equal(res.x[:, :3], np.tile(p, (res.x.shape[0], 1)))


def test_sinusoid_at_omega_d_tracked_exactly():
    # Linear plant, sinusoidal D: a reference at omega_d is in the disturbance model, so the
    # error vanishes (the eigenvalues of the loop are < 0.98, so 16 s leaves < 1e-6 m).
    res = run({"plant": {"model": "linear"}, "controller": {"disturbance_model": "sinusoidal"},
               "trajectory": {"type": "spiral", "radius": 0.5, "angular_rate": 2.5},
               "disturbance": QUIET})
    assert res.t[-1] == pytest.approx(18.0)
    tail = res.t >= res.t[-1] - 2.0
    err = np.abs(res.y[tail, :3] - res.r[tail, :3]).max()
    assert err < 1e-6
    # ...and it is not trivially zero: the transient was large.
    assert np.abs(res.y[:, 0] - res.r[:, 0]).max() > 0.1


def test_sinusoid_off_omega_d_is_not_tracked_exactly():
    res = run({"controller": {"disturbance_model": "sinusoidal"},
               "trajectory": {"type": "spiral", "radius": 0.5, "angular_rate": 1.5},
               "disturbance": QUIET})
    tail = res.t >= res.t[-1] - 2.0
    assert np.abs(res.y[tail, :3] - res.r[tail, :3]).max() > 1e-3


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_constant_input_disturbance_estimated(model):
    v = [0.05, 1e-3, -1e-3, 5e-4]
    res = run({"plant": {"model": model}, "controller": {"disturbance_model": "integrator"},
               "trajectory": {"type": "hover"},
               "disturbance": {"intensity": [0, 0, 0, 0], "constant": v},
               "design": {"duration": 30.0}})
    assert res.status == "ok"
    np.testing.assert_allclose(res.v_hat[-1], v, atol=1e-6, rtol=0)
    # Compensated: the vehicle returns to the hover point.
    assert np.abs(res.y[-1] - res.r[-1]).max() < 1e-6


def test_mass_mismatch_is_a_constant_thrust_disturbance():
    # The hover thrust comes from the design model, so the true plant sees an input deficit of
    # (m_n - m) g on the thrust channel; the integrator D estimates exactly that.
    res = run({"plant": {"model": "linear", "mass_scale": 1.2},
               "controller": {"disturbance_model": "integrator"},
               "trajectory": {"type": "hover"}, "disturbance": QUIET,
               "design": {"duration": 30.0}})
    m_n, g = 0.5, 9.80122
    assert res.v_hat[-1, 0] == pytest.approx((m_n - 1.2 * m_n) * g, abs=1e-6)


def test_linear_and_nonlinear_agree_to_first_order():
    # A small smooth reference: the plants differ by O(amplitude^2).
    def diff(a):
        base = {"controller": {"disturbance_model": "integrator_sinusoidal"},
                "trajectory": {"type": "spiral", "radius": a, "angular_rate": 2.5,
                               "ramp_time": 2.0}, "disturbance": QUIET}
        lin = run({**base, "plant": {"model": "linear"}})
        non = run({**base, "plant": {"model": "nonlinear"}})
        assert lin.status == non.status == "ok"
        return np.abs(lin.y - non.y).max()

    d1, d2 = diff(1e-3), diff(2e-3)
    assert d1 < 1e-3 * 1e-2  # far below first order in the amplitude
    assert 3.0 < d2 / d1 < 5.0  # quadratic scaling: doubling the amplitude gives ~4x


def test_nonlinear_paper_spiral_diverges_and_is_recorded():
    res = run({"plant": {"model": "nonlinear"},
               "trajectory": {"type": "spiral", "radius": 0.5, "angular_rate": 2.5}})
    assert res.status == "diverged"
    assert "tilt" in res.diverged_reason
    k = int(round(res.diverged_at / 0.02))
    assert 0 < k < 900
    assert np.isfinite(res.x[k]).all() and np.isnan(res.x[k + 1:]).all()
    assert max(abs(res.x[k, 6]), abs(res.x[k, 7])) > 1.2


def test_divergence_by_position_limit():
    res = run({"plant": {"limits": {"max_position_error": 0.05}},
               "trajectory": {"type": "hover", "position": [1.0, 0, 0]}})
    assert res.status == "diverged"
    assert "position error" in res.diverged_reason


def test_same_seed_same_arrays_other_seed_differs():
    base = {"disturbance": {"seed": 7}, "wind": {"enabled": True, "altitude": 10, "w20": 3}}
    a, b = run(base), run(base)
    for k in ("x", "u", "v", "wind"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    c = run({**base, "disturbance": {"seed": 8}})
    assert not np.array_equal(a.v, c.v)
    assert not np.array_equal(a.wind, c.wind)


def test_wind_statistics_in_the_loop():
    res = run({"trajectory": {"type": "hover"}, "design": {"duration": 600.0},
               "wind": {"enabled": True, "scale_lengths": [5, 5, 5], "intensities": [1, 1, 1],
                        "airspeed": 5.0, "mean": [2.0, 0, 0]}})
    w = res.wind
    assert w.shape == (res.t.size, 3)
    assert w[:, 0].mean() == pytest.approx(2.0, abs=0.15)
    np.testing.assert_allclose(w.std(axis=0), 1.0, rtol=0.1)


def test_default_rk4_substeps_are_converged():
    # The default substep count against 100 substeps, with Dryden gusts on: the integration
    # error is far below any tracking error dobc reports (mm).
    base = {"plant": {"model": "nonlinear"},
            "controller": {"disturbance_model": "integrator_sinusoidal"},
            "trajectory": {"type": "spiral", "radius": 0.3, "ramp_time": 3.0},
            "wind": {"enabled": True, "altitude": 10, "w20": 3, "mean": [2.0, 0, 0]}}
    default = run(base)
    fine = run({**base, "plant": {"model": "nonlinear", "substeps": 100}})
    assert default.status == fine.status == "ok"
    assert np.abs(default.y - fine.y).max() < 1e-6


def test_tilt_limit_applies_to_the_linear_plant_when_set():
    base = {"plant": {"model": "linear"}, "trajectory": {"type": "conic"}}
    assert run(base).status == "ok"  # the paper's preset: no tilt limit on the linear plant
    limited = run({**base, "plant": {"model": "linear", "limits": {"max_tilt": 0.5}}})
    assert limited.status == "diverged" and "max_tilt 0.5" in limited.diverged_reason


def test_wind_does_not_depend_on_the_rk4_substeps():
    # The gusts are sampled at Ts from the exact discretisation and held over the sample, so
    # the substep count cannot change them (their Ts-independence is tested in test_dryden).
    base = {"plant": {"model": "nonlinear", "substeps": 2}, "trajectory": {"type": "hover"},
            "wind": {"enabled": True, "altitude": 10, "w20": 3}}
    a = run(base)
    b = run({**base, "plant": {"model": "nonlinear", "substeps": 13}})
    np.testing.assert_array_equal(a.wind, b.wind)
    assert a.wind.std() > 0.1


def test_nonlinear_model_linearises_to_the_design_model():
    # The Jacobian of eqs. 8-11 (dynamics.rhs) at hover, by central differences, is the
    # analytic hover linearisation the design uses; and hover thrust m g is an equilibrium.
    from dobc_cli.core.dynamics import linearise_hover, rhs

    m, g, inertia, drag = 0.5, 9.80122, (0.0075, 0.0075, 0.013), (0.25, 0.25, 0.25)
    Ac, Bc, _, Ec = linearise_hover(m, g, inertia, drag)

    def f(x, u, w=(0.0, 0.0, 0.0)):
        rates = rhs(*x[3:], m * g + u[0], u[1], u[2], u[3], *w, m, g, *drag, *inertia)
        return np.concatenate([x[3:6], rates])  # the position's derivative is the velocity

    x0, u0 = np.zeros(12), np.zeros(4)
    np.testing.assert_array_equal(f(x0, u0), 0.0)
    eps = 1e-6
    J = np.column_stack([(f(x0 + eps * e, u0) - f(x0 - eps * e, u0)) / (2 * eps)
                         for e in np.eye(12)])
    Ju = np.column_stack([(f(x0, u0 + eps * e) - f(x0, u0 - eps * e)) / (2 * eps)
                          for e in np.eye(4)])
    Jw = np.column_stack([(f(x0, u0, eps * e) - f(x0, u0, -eps * e)) / (2 * eps)
                          for e in np.eye(3)])
    np.testing.assert_allclose(J, Ac, atol=1e-7)
    np.testing.assert_allclose(Ju, Bc, atol=1e-7)
    np.testing.assert_allclose(Jw, Ec, atol=1e-7)


def test_kernel_arguments_follow_loop_inputs():
    # kernel_args passes LoopInputs fields by the kernel's own parameter names, so the order is
    # stated once; every kernel input must be a LoopInputs field (x0, xhat0 seed the outputs).
    import dataclasses

    from dobc_cli.core.simulation import KERNEL_INPUTS, LoopInputs, closed_loop

    fields = {f.name for f in dataclasses.fields(LoopInputs)}
    assert set(KERNEL_INPUTS) <= fields
    assert fields - set(KERNEL_INPUTS) == {"x0", "xhat0"}
    import inspect

    params = list(inspect.signature(closed_loop).parameters)
    assert params == [*KERNEL_INPUTS, "x", "xh", "y", "u", "vh", "sat", "ym", "wr"]
