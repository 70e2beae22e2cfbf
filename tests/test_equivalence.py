"""The numba closed loop (dobc_cli.core) against the per-step NumPy oracle (core.oracle).

How a difference is measured: for each output array (x, x_hat, y, u, v_hat, y_meas, wrench,
shape (samples, channels)), the *normwise* error

    err = max_i ||fast_i - ref_i||_2 / max(1, max_i ||ref_i||_2)

over the samples i, i.e. the largest Euclidean error of one sample relative to the largest
Euclidean size of one sample (relative for signals larger than 1, absolute below). It is the
measure that fits rounding errors: the error of a matrix-vector product scales with the size of
the whole vector, not with that of one small entry (psi and the yaw rate stay near 1e-14 when
no yaw is commanded, so a per-entry relative error would compare rounding noise with itself).
The NaN pattern (samples after a divergence) must be identical.

Tolerances: 1e-12 on the linear plant, 1e-9 on the nonlinear plant. The two implementations
round differently (sequential sums in the kernel, BLAS in the oracle; the rotation matrix and
the Euler-rate matrix against the expanded formulas), and the closed loop amplifies rounding:
with D = integrator x sinusoid the observer gain reaches |K_ob| ~ 1.5e3, and both
implementations sit about 2e-12 (absolute, body rates) away from an extended-precision run.
The linear cases reach up to about 6e-13 on this measure.

Every case is a full flight (900 steps) unless it diverges. The linear plant runs every
trajectory with every D kind; the nonlinear plant (slow in the oracle: ~0.1 s per 1000 RK4
steps) runs five flights that cover each trajectory and each D kind, several substep counts
and small yaw references. All of them have Dryden wind on, a perturbed plant (mass x 0.8,
inertia x 1.1, except one flown heavier, see NONLINEAR_CASES) and a nonzero input disturbance.
"""

from __future__ import annotations

import numpy as np
import pytest

from dobc_cli.core import simulation as fast
from dobc_cli.core.oracle import run_loop_reference, simulate_reference
from dobc_cli.design import design_for
from dobc_cli.scenario import Scenario

LINEAR_TOL = 1e-12
NONLINEAR_TOL = 1e-9
N_STEPS = 900
FIELDS = ("x", "x_hat", "y", "u", "v_hat", "y_meas", "wrench")

WIND = {"enabled": True, "altitude": 10, "w20": 3}
PERTURBED = {"mass_scale": 0.8, "inertia_scale": 1.1}
DISTURBANCE = {"intensity": [1e-3, 1e-5, 1e-5, 1e-6], "constant": [0.05, 0.0, 0.0, 1e-4],
               "seed": 3}
D_KINDS = {
    "integrator": "integrator",
    "sinusoidal": "sinusoidal",
    "integrator_sinusoidal": "integrator_sinusoidal",
    "double_integrator": "double_integrator",
    "explicit": [1.0, -1.9, 0.95],
}
# Smooth starts (ramp_time >= 2 s) and modest radii/rates so that the nonlinear plant flies them.
TRAJECTORIES = {
    "hover": {"type": "hover", "position": [0.5, -0.3, 1.0], "ramp_time": 2.0},
    "line": {"type": "line", "velocity": [0.1, 0.05, 0.1], "ramp_time": 2.0},
    "spiral": {"type": "spiral", "radius": 0.3, "angular_rate": 1.0, "climb_rate": 0.05,
               "ramp_time": 2.0},
    "conic": {"type": "conic", "initial_radius": 0.1, "growth_rate": 0.03, "angular_rate": 1.0,
              "ramp_time": 3.0},
}


def make(plant: dict, trajectory: dict, d_kind: object, **extra: dict) -> Scenario:
    """A validated scenario: wind on, perturbed plant, nonzero disturbance, 900 steps."""
    data = {
        "plant": {**PERTURBED, **plant},
        "design": {"steps": N_STEPS},
        "controller": {"disturbance_model": d_kind},
        "trajectory": trajectory,
        "disturbance": DISTURBANCE,
        "wind": WIND,
        **extra,
    }
    return Scenario.model_validate(data)


def normwise(fast_arr: np.ndarray, ref_arr: np.ndarray) -> float:
    """The error measure of the module docstring; NaN patterns must agree."""
    assert fast_arr.shape == ref_arr.shape
    nan_f, nan_r = np.isnan(fast_arr), np.isnan(ref_arr)
    assert np.array_equal(nan_f, nan_r), "NaN patterns differ"
    rows = ~nan_r.any(axis=1)
    if not rows.any():
        return 0.0
    diff = np.linalg.norm(fast_arr[rows] - ref_arr[rows], axis=1).max()
    scale = max(1.0, float(np.linalg.norm(ref_arr[rows], axis=1).max()))
    return float(diff / scale)


def compare(scenario: Scenario) -> tuple[dict, int, int, int, int]:
    """Run both loops on the same prepared inputs: (errors per field, status/step of each)."""
    inp = fast.prepare(scenario, design_for(scenario))
    a = fast.run_loop_full(inp)
    b = run_loop_reference(inp)
    errors = {name: normwise(fa, rb)
              for name, fa, rb in zip(FIELDS, (*a[:5], *a[8:]), (*b[:5], *b[7:]), strict=True)}
    return errors, a[5], a[6], b[5], b[6]


def assert_close(scenario: Scenario, tol: float, *, expect_ok: bool = True) -> dict:
    errors, s_fast, k_fast, s_ref, k_ref = compare(scenario)
    assert (s_fast, k_fast) == (s_ref, k_ref)
    if expect_ok:
        assert s_fast == fast.OK and k_fast == -1
    worst = max(errors, key=errors.get)
    assert errors[worst] <= tol, f"{worst}: {errors[worst]:.3g} > {tol:g} ({errors})"
    return errors


@pytest.mark.parametrize("d_name", list(D_KINDS))
@pytest.mark.parametrize("traj_name", list(TRAJECTORIES))
def test_linear_plant_every_trajectory_and_d_kind(traj_name: str, d_name: str) -> None:
    sc = make({"model": "linear"}, TRAJECTORIES[traj_name], D_KINDS[d_name])
    assert_close(sc, LINEAR_TOL)


@pytest.mark.parametrize("plant", [
    {"mass_scale": 1.0, "inertia_scale": 1.0},  # nominal plant: no hover-thrust mismatch
    {"mass": 0.55, "inertia": [0.008, 0.007, 0.012], "drag": [0.2, 0.3, 0.25], "g": 9.81,
     "mass_scale": 1.0, "inertia_scale": 1.0},  # the explicit values replace the scales
], ids=["nominal", "explicit-parameters"])
def test_linear_plant_abrupt_start_and_other_plants(plant: dict) -> None:
    # The paper's abrupt start (ramp_time 0) with a yaw rate and an initial offset.
    traj = {"type": "conic", "yaw_rate": 0.1}
    sc = make({"model": "linear", **plant,
               "initial_state": {"position": [0.05, 0.0, -0.05], "attitude": [0.01, 0.0, 0.02]}},
              traj, "integrator")
    assert_close(sc, LINEAR_TOL)


NONLINEAR_CASES = {
    # id: (trajectory, D kind, plant overrides, extra trajectory keys). Yaw references stay
    # small: the design linearises at psi = 0 and larger yaw commands tip the nonlinear plant.
    "hover-integrator-10": ("hover", "integrator", {}, {"yaw": 0.05}),
    "line-sinusoidal-4": ("line", "sinusoidal", {"substeps": 4}, {"yaw_rate": 0.01}),
    # With D = integrator x sinusoid a lighter true plant (mass x 0.8) tips over at t ~ 1.5 s
    # in both implementations; fly it heavier instead.
    "spiral-integrator_sinusoidal-5": ("spiral", "integrator_sinusoidal",
                                       {"mass_scale": 1.2, "substeps": 5}, {}),
    "conic-double_integrator-3": ("conic", "double_integrator", {"substeps": 3}, {"yaw": 0.05}),
    "spiral-explicit-2": ("spiral", "explicit", {"substeps": 2}, {"yaw": 0.2}),
}


@pytest.mark.parametrize("case", list(NONLINEAR_CASES))
def test_nonlinear_plant_full_flight(case: str) -> None:
    traj_name, d_name, plant, traj_extra = NONLINEAR_CASES[case]
    sc = make({"model": "nonlinear", **plant}, {**TRAJECTORIES[traj_name], **traj_extra},
              D_KINDS[d_name])
    assert_close(sc, NONLINEAR_TOL)


DIVERGING = {
    # Too fast a spiral for the nonlinear plant: tilt past max_tilt at t ~ 2.8 s.
    "nonlinear-tilt": ({"model": "nonlinear"}, {"type": "spiral", "radius": 0.5,
                                                "angular_rate": 2.5, "ramp_time": 2.0},
                       "integrator_sinusoidal", fast.TILT, NONLINEAR_TOL),
    # A heavy, sluggish true plant destabilises the loop: position error past 50 m at ~8.4 s.
    "linear-position": ({"model": "linear", "mass_scale": 2.0, "inertia_scale": 3.0},
                        {"type": "line"}, "integrator", fast.POSITION, LINEAR_TOL),
}


@pytest.mark.parametrize("case", list(DIVERGING))
def test_divergence_same_step_and_reason(case: str) -> None:
    plant, traj, d_kind, reason, tol = DIVERGING[case]
    sc = make(plant, traj, d_kind)
    errors, s_fast, k_fast, s_ref, k_ref = compare(sc)
    assert s_fast == s_ref == reason
    assert k_fast == k_ref and 0 < k_fast < N_STEPS
    worst = max(errors, key=errors.get)
    assert errors[worst] <= tol, f"{worst}: {errors[worst]:.3g} > {tol:g}"
    # The SimResult built from it says the same in both.
    design = design_for(sc)
    ra, rb = fast.simulate(sc, design), simulate_reference(sc, design)
    assert ra.status == rb.status == "diverged"
    assert ra.diverged_at == rb.diverged_at == pytest.approx(k_fast * sc.design.Ts)
    assert ra.diverged_reason == rb.diverged_reason != ""
    for name in ("x", "y", "x_hat", "u", "v_hat"):
        assert normwise(getattr(ra, name), getattr(rb, name)) <= tol


def test_simresult_mirrors_simulate() -> None:
    sc = make({"model": "linear"}, TRAJECTORIES["spiral"], "sinusoidal")
    design = design_for(sc)
    ra, rb = fast.simulate(sc, design), simulate_reference(sc, design)
    assert ra.status == rb.status == "ok"
    for name in ("t", "r", "v", "wind"):  # inputs: identical, not merely close
        assert np.array_equal(getattr(ra, name), getattr(rb, name))
    for name in FIELDS:
        assert normwise(getattr(ra, name), getattr(rb, name)) <= LINEAR_TOL


# --------------------------------------------------------------------------------------------
# The memoised parts of prepare() give exactly the uncached results and cannot be corrupted.
# --------------------------------------------------------------------------------------------


def test_prepare_caches_are_exact_and_private() -> None:
    from dobc_cli.core.dynamics import linearise_hover, zoh
    from dobc_cli.disturbance import d_coefficients, input_disturbance
    from dobc_cli.dryden import DrydenParams, generate
    from dobc_cli.trajectory import reference

    # The linear plant: its prepare() also computes (and caches) the ZOH of the true plant.
    sc = make({"model": "linear"}, TRAJECTORIES["conic"], "integrator_sinusoidal")
    design = design_for(sc)
    n, Ts = sc.design.n_steps, sc.design.Ts
    first = fast.prepare(sc, design)
    # Written out from the library functions, without the caches.
    true = sc.true_vehicle()
    Ac, Bc, _, Ec = linearise_hover(true.mass, true.g, true.inertia, true.drag)
    Ad, BdE = zoh(Ac, np.hstack([Bc, Ec]), Ts)
    L, sig = sc.wind.resolved()
    gusts = generate(DrydenParams(form=sc.wind.form, airspeed=sc.wind.airspeed, scale_lengths=L,
                                  intensities=sig), Ts, n + 1,
                     np.random.default_rng(np.random.SeedSequence([sc.disturbance.seed,
                                                                   0x57494E44])))
    dist = sc.disturbance
    v = input_disturbance(d_coefficients(sc.controller.disturbance_model, sc.controller.omega_d),
                          np.array(dist.intensity), np.array(dist.constant), n, Ts,
                          np.random.default_rng(dist.seed))
    ini = sc.plant.initial_state
    r = reference(sc.trajectory, np.arange(n + 1) * Ts,
                  start=np.array([*ini.position, ini.attitude[2]]))
    expected = {"Ad": Ad, "Bd": BdE[:, :4], "Ed": BdE[:, 4:],
                "wind": gusts + np.array(sc.wind.mean), "v": v, "r": r}
    for name, want in expected.items():
        got = getattr(first, name)
        assert np.array_equal(got, want), name
        assert got.flags.writeable and got.flags.c_contiguous, name
        got[...] = 123.0  # a caller scribbling on its inputs ...
    second = fast.prepare(sc, design)
    for name, want in expected.items():  # ... does not reach the next caller
        assert np.array_equal(getattr(second, name), want), name
    assert np.array_equal(fast.wind_samples(sc, n + 1, Ts), expected["wind"])
    # The nonlinear plant shares the cached arrays and skips the ZOH it does not use.
    nl = fast.prepare(sc.model_copy(update={"plant": sc.plant.model_copy(
        update={"model": "nonlinear"})}), design)
    for name in ("wind", "v", "r"):
        assert np.array_equal(getattr(nl, name), expected[name]), name
    assert not nl.Ad.any() and not nl.Bd.any() and not nl.Ed.any()
    # Another seed is another gust path (the cache key includes it).
    other = make({"model": "nonlinear"}, TRAJECTORIES["conic"], "integrator_sinusoidal",
                 disturbance={**DISTURBANCE, "seed": DISTURBANCE["seed"] + 1})
    assert not np.array_equal(fast.wind_samples(other, n + 1, Ts), expected["wind"])


def compare_controller(scenario: Scenario, controller: str) -> tuple[dict, tuple, tuple]:
    inp = fast.prepare(scenario, design_for(scenario), controller)
    a = fast.run_loop_full(inp)
    b = run_loop_reference(inp)
    errors = {name: normwise(fa, rb)
              for name, fa, rb in zip(FIELDS, (*a[:5], *a[8:]), (*b[:5], *b[7:]), strict=True)}
    return errors, a[5:7], b[5:7]


ROTORS = {"enabled": True, "omega_max": 250.0}  # tight enough to saturate in the transient


@pytest.mark.parametrize("controller", ["lqr", "pid"])
@pytest.mark.parametrize("model,tol", [("linear", LINEAR_TOL), ("nonlinear", NONLINEAR_TOL)])
@pytest.mark.parametrize("rotors", [False, True], ids=["free", "rotor-limits"])
def test_baselines_and_rotor_limits(controller, model, tol, rotors):
    plant = {"model": model, **({"rotors": ROTORS} if rotors else {})}
    sc = make(plant, TRAJECTORIES["spiral"], "sinusoidal")
    errors, fast_status, ref_status = compare_controller(sc, controller)
    assert fast_status == ref_status
    assert fast_status[0] == fast.OK
    worst = max(errors, key=errors.get)
    assert errors[worst] <= tol, f"{worst}: {errors[worst]:.3g} > {tol:g} ({errors})"


@pytest.mark.parametrize("model,tol", [("linear", LINEAR_TOL), ("nonlinear", NONLINEAR_TOL)])
def test_dobc_with_rotor_limits_saturating(model, tol):
    sc = make({"model": model, "rotors": ROTORS}, TRAJECTORIES["conic"], "integrator_sinusoidal",
              )
    errors, fast_status, ref_status = compare_controller(sc, "dobc")
    assert fast_status == ref_status
    assert max(errors.values()) <= tol, errors
    res = fast.simulate(sc, design_for(sc))
    assert res.saturated is not None and res.saturated.max() > 0  # the limits were active


# --------------------------------------------------------------------------------------------
# The law's contract for augmented designs: K (4, nk) with nk >= 12 and the feedthrough Dfb.
# --------------------------------------------------------------------------------------------


class _Augmented:
    """A design with the optional attributes ``K_full`` and ``Dfb`` that prepare() reads."""

    def __init__(self, design: object, K_full: np.ndarray | None, Dfb: np.ndarray | None
                 ) -> None:
        self._design, self.K_full, self.Dfb = design, K_full, Dfb

    def __getattr__(self, name: str) -> object:
        return getattr(self._design, name)


def _augmented(sc: Scenario, seed: int = 0) -> _Augmented:
    d = design_for(sc)
    rng = np.random.default_rng(seed)
    extra = 1e-3 * rng.standard_normal((4, d.nx - 12))
    return _Augmented(d, np.hstack([d.K, extra]), 1e-2 * rng.standard_normal((4, 4)))


@pytest.mark.parametrize("model,tol,extra", [
    ("linear", LINEAR_TOL, {}),
    ("nonlinear", NONLINEAR_TOL, {"controller": {"disturbance_model": "integrator",
                                                 "frame": "heading"}}),
], ids=["linear", "nonlinear-heading"])
def test_extra_gain_columns_and_feedthrough_against_the_oracle(model, tol, extra):
    traj = {**TRAJECTORIES["spiral"], "yaw": {"mode": "rate", "value": 0.2}}
    sc = make({"model": model}, traj, "integrator", **extra)
    aug = _augmented(sc)
    inp = fast.prepare(sc, aug)
    assert inp.K.shape == (4, design_for(sc).nx) and inp.use_dfb == 1
    a, b = fast.run_loop_full(inp), run_loop_reference(inp)
    assert a[5:7] == b[5:7] and a[5] == fast.OK
    errors = {name: normwise(fa, rb)
              for name, fa, rb in zip(FIELDS, (*a[:5], *a[8:]), (*b[:5], *b[7:]), strict=True)}
    assert max(errors.values()) <= tol, errors
    # The extra terms act: the flight differs from the plain design's.
    plain = fast.run_loop_full(fast.prepare(sc, design_for(sc)))
    assert not np.array_equal(plain[3], a[3])


def test_default_contract_is_todays_law_bit_for_bit():
    sc = make({"model": "nonlinear"}, TRAJECTORIES["conic"], "integrator")
    d = design_for(sc)
    base = fast.run_loop_full(fast.prepare(sc, d))
    # K_full = K (nk = 12) and no Dfb: the same bits; a zero Dfb is skipped by its flag.
    same = fast.run_loop_full(fast.prepare(sc, _Augmented(d, d.K.copy(), None)))
    for p, q in zip(base, same, strict=True):
        assert np.array_equal(p, q)
    inp = fast.prepare(sc, d)
    assert inp.use_dfb == 0 and not inp.Dfb.any()
    with pytest.raises(ValueError, match="K_full"):
        fast.prepare(sc, _Augmented(d, d.K[:, :11], None))
