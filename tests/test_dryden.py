"""Tests of dobc_cli.dryden: analytic identities, statistics of generated gusts, validation.

Statistical tolerances come from the standard error of the estimator for the *correlated*
process (computed from the analytic autocorrelation), not from guessed percentages: each check
uses 4.5 standard errors, and the test also asserts that this is tight (a few percent), so
passing means something. Seeds are fixed, so the outcome is deterministic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from dobc_cli import dryden
from dobc_cli.dryden import (
    FORMS,
    DiscreteDryden,
    DrydenParams,
    discretise,
    generate,
    low_altitude_params,
    psd,
    shaping_filters,
)

SIGMAS = (1.0, 2.0, 0.5)
N_SE = 4.5  # tolerance in standard errors; P(false failure) ~ 7e-6 per check


def make_params(form: str, sigmas: tuple[float, float, float] = SIGMAS) -> DrydenParams:
    # Short scale lengths (T = L/V = 0.15 .. 0.4 s) so a run spans many correlation times.
    return DrydenParams(form=form, airspeed=20.0, scale_lengths=(5.0, 4.0, 3.0), intensities=sigmas)


def time_constants(p: DrydenParams) -> np.ndarray:
    """T [s] per axis, written from the documents (1797 v/w use 2L/V)."""
    lu, lv, lw = p.scale_lengths
    k = 1.0 if p.form == "mil-f-8785c" else 2.0
    return np.array([lu, k * lv, k * lw]) / p.airspeed


def analytic_autocov(p: DrydenParams, tau: np.ndarray) -> np.ndarray:
    """R(tau) [(m/s)^2], shape (len(tau), 3): u exponential, v/w (1 - tau/2T) exp(-tau/T)."""
    tau = np.abs(np.asarray(tau, dtype=float))[:, None]
    t = time_constants(p)[None, :]
    shape = np.exp(-tau / t)
    shape[:, 1:] *= 1.0 - tau / (2.0 * t[:, 1:])
    return np.asarray(p.intensities)[None, :] ** 2 * shape


def documented_psd(p: DrydenParams, omega: np.ndarray) -> np.ndarray:
    """The Dryden spectra as printed in MIL-F-8785C / MIL-HDBK-1797, one-sided, rad/s."""
    (lu, lv, lw), (su, sv, sw), v = p.scale_lengths, p.intensities, p.airspeed
    w = omega[:, None]
    phi_u = su**2 * 2 * lu / (math.pi * v) / (1 + (lu * w / v) ** 2)
    if p.form == "mil-f-8785c":
        lvw, svw = np.array([lv, lw]), np.array([sv, sw])
        x2 = (lvw * w / v) ** 2
        phi_vw = svw**2 * lvw / (math.pi * v) * (1 + 3 * x2) / (1 + x2) ** 2
    else:
        lvw, svw = np.array([lv, lw]), np.array([sv, sw])
        x2 = (lvw * w / v) ** 2
        phi_vw = svw**2 * 2 * lvw / (math.pi * v) * (1 + 12 * x2) / (1 + 4 * x2) ** 2
    return np.column_stack([phi_u, phi_vw])


def documented_h(p: DrydenParams, s: complex) -> np.ndarray:
    """H(s) of each axis, as in the documents."""
    (lu, lv, lw), (su, sv, sw), v = p.scale_lengths, p.intensities, p.airspeed
    h_u = su * math.sqrt(2 * lu / (math.pi * v)) / (1 + lu / v * s)
    out = [h_u]
    for length, sig in ((lv, sv), (lw, sw)):
        if p.form == "mil-f-8785c":
            k, a, t = math.sqrt(length / (math.pi * v)), math.sqrt(3) * length / v, length / v
        else:
            k, a = math.sqrt(2 * length / (math.pi * v)), 2 * math.sqrt(3) * length / v
            t = 2 * length / v
        out.append(sig * k * (1 + a * s) / (1 + t * s) ** 2)
    return np.array(out)


def var_rel_se(p: DrydenParams, dt: float, n: int) -> np.ndarray:
    """Relative standard error of the sample variance: sqrt((2/N) sum_k rho_k^2), per axis."""
    lags = np.arange(0, int(60 * time_constants(p).max() / dt) + 1) * dt
    rho = analytic_autocov(p, lags) / np.asarray(p.intensities) ** 2
    total = rho[0] ** 2 + 2.0 * np.sum(rho[1:] ** 2, axis=0)
    return np.sqrt(2.0 * total / n)


def autocorr_se(p: DrydenParams, dt: float, n: int, h: int) -> np.ndarray:
    """Bartlett's standard error of the lag-h sample autocorrelation, per axis."""
    k_max = int(60 * time_constants(p).max() / dt) + h
    k = np.arange(-k_max, k_max + 1)

    def rho(lag: np.ndarray) -> np.ndarray:
        return analytic_autocov(p, lag * dt) / np.asarray(p.intensities) ** 2

    r_h, r_k, r_kph, r_kmh = rho(np.array([h])), rho(k), rho(k + h), rho(k - h)
    terms = r_kph**2 + r_kmh * r_kph + 2 * r_h**2 * r_k**2 - 4 * r_h * r_k * r_kph
    return np.sqrt(np.sum(terms, axis=0) / n)


def sample_autocorr(x: np.ndarray, h: int) -> np.ndarray:
    x = x - x.mean(axis=0)
    return np.sum(x[:-h] * x[h:], axis=0) / np.sum(x * x, axis=0)


# --------------------------------------------------------------------------- analytic


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("dt", [1e-4, 0.01, 0.3, 50.0])
def test_stationary_output_covariance_is_sigma_squared(form: str, dt: float) -> None:
    p = make_params(form)
    d = discretise(p, dt)
    cov = d.C @ d.P0 @ d.C.T
    np.testing.assert_allclose(np.diag(cov), np.square(SIGMAS), rtol=1e-10, atol=0)
    np.testing.assert_allclose(cov - np.diag(np.diag(cov)), 0.0, atol=1e-14)  # independent axes


@pytest.mark.parametrize("form", FORMS)
def test_continuous_lyapunov_gives_sigma_squared_with_q_pi(form: str) -> None:
    p = make_params(form)
    for (a, b, c), sigma in zip(shaping_filters(p), SIGMAS, strict=True):
        p0 = scipy.linalg.solve_continuous_lyapunov(a, -math.pi * b @ b.T)
        assert (c @ p0 @ c.T).item() == pytest.approx(sigma**2, rel=1e-12)
    assert math.pi == dryden.WHITE_NOISE_INTENSITY


@pytest.mark.parametrize("form", FORMS)
def test_shaping_filters_realise_the_documented_transfer_functions(form: str) -> None:
    p = make_params(form)
    filters = shaping_filters(p)
    assert [a.shape[0] for a, _, _ in filters] == [1, 2, 2]
    for s in (0.0, 0.7j, 3.0 + 2.0j, 40.0j):
        got = [(c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b)).item() for a, b, c in filters]
        np.testing.assert_allclose(got, documented_h(p, s), rtol=1e-12)
    for a, b, c in filters:  # strictly proper and stable
        assert b.shape == (a.shape[0], 1) and c.shape == (1, a.shape[0])
        assert np.all(np.linalg.eigvals(a).real < 0)


@pytest.mark.parametrize("form", FORMS)
def test_psd_matches_documented_spectrum_and_filters(form: str) -> None:
    p = make_params(form)
    omega = np.concatenate([[0.0], np.logspace(-3, 4, 50)])
    got = psd(p, omega)
    assert got.shape == (omega.size, 3)
    np.testing.assert_allclose(got, documented_psd(p, omega), rtol=1e-12)
    for axis, (a, b, c) in enumerate(shaping_filters(p)):
        eye = np.eye(a.shape[0])
        h = np.array([(c @ np.linalg.solve(1j * w * eye - a, b)).item() for w in omega])
        # One-sided PSD of the output of white noise of intensity q is |H|^2 q / pi.
        expected = np.abs(h) ** 2 * dryden.WHITE_NOISE_INTENSITY / math.pi
        np.testing.assert_allclose(got[:, axis], expected, rtol=1e-12)


@pytest.mark.parametrize("form", FORMS)
def test_psd_integrates_to_sigma_squared(form: str) -> None:
    p = make_params(form)
    for axis, sigma in enumerate(SIGMAS):
        value, _ = scipy.integrate.quad(lambda w, i=axis: psd(p, w)[0, i], 0.0, np.inf)
        assert value == pytest.approx(sigma**2, rel=1e-8)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("dt", [0.005, 0.02, 0.05, 0.4])
def test_discrete_autocovariance_is_exact_at_any_dt(form: str, dt: float) -> None:
    # C Phi^k P0 C^T is the autocovariance of the generated sequence at lag k dt; it must equal
    # the continuous R(k dt), which is the algebraic form of "statistics do not depend on dt".
    p = make_params(form)
    d = discretise(p, dt)
    lags = np.arange(0, 60)
    state = d.P0.copy()
    got = []
    for _ in lags:
        got.append(np.diag(d.C @ state @ d.C.T))
        state = d.Phi @ state
    np.testing.assert_allclose(got, analytic_autocov(p, lags * dt), rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("form", FORMS)
def test_discrete_model_structure(form: str) -> None:
    d = discretise(make_params(form), 0.02)
    assert isinstance(d, DiscreteDryden) and d.dt == 0.02
    assert d.Phi.shape == d.Lq.shape == d.P0.shape == (5, 5) and d.C.shape == (3, 5)
    assert np.array_equal(d.Lq, np.tril(d.Lq)) and np.all(np.diag(d.Lq) > 0)
    assert np.array_equal(d.Phi, np.triu(d.Phi))
    # Block diagonal: u -> state 0, v -> 1..2, w -> 3..4.
    mask = scipy.linalg.block_diag(np.ones((1, 1)), np.ones((2, 2)), np.ones((2, 2))) == 0
    for arr in (d.Phi, d.Lq, d.P0):
        assert np.all(arr[mask] == 0)
    # Stationarity: P0 = Phi P0 Phi^T + Qd.
    np.testing.assert_allclose(d.Lq @ d.Lq.T, d.P0 - d.Phi @ d.P0 @ d.Phi.T, rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match="read-only"):
        d.Phi[0, 0] = 1.0


@settings(max_examples=60, deadline=None, database=None)
@given(
    form=st.sampled_from(FORMS),
    speed=st.floats(0.5, 100.0),
    lengths=st.tuples(*[st.floats(1.0, 600.0)] * 3),
    dt_over_t=st.floats(1e-5, 1e3),
)
def test_discretisation_is_consistent_over_scales(form, speed, lengths, dt_over_t) -> None:
    p = DrydenParams(form, speed, lengths, SIGMAS)
    dt = dt_over_t * lengths[0] / speed
    d = discretise(p, dt)
    np.testing.assert_allclose(np.diag(d.C @ d.P0 @ d.C.T), np.square(SIGMAS), rtol=1e-9)
    qd = d.Lq @ d.Lq.T
    scale = np.abs(d.P0).max()
    np.testing.assert_allclose(qd, d.P0 - d.Phi @ d.P0 @ d.Phi.T, atol=1e-8 * scale)
    assert np.all(np.isfinite(d.Lq)) and np.all(np.diag(d.Lq) >= 0)


# --------------------------------------------------------------------------- statistics


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sample_variance_is_sigma_squared(form: str, seed: int) -> None:
    p = make_params(form)
    dt, n = 0.05, 400_000  # 20 000 s, i.e. 50 000 .. 130 000 correlation times
    tol = N_SE * var_rel_se(p, dt, n)
    assert np.all(tol < 0.03)  # the check is tight enough to mean something
    g = generate(p, dt, n, np.random.default_rng(seed))
    ratio = g.var(axis=0) / np.square(SIGMAS)
    assert np.all(np.abs(ratio - 1.0) < tol), (ratio, tol)


@pytest.mark.parametrize("form", FORMS)
def test_welch_spectrum_matches_psd(form: str) -> None:
    p = make_params(form)
    dt, n, nperseg = 0.01, 2**19, 4096
    g = generate(p, dt, n, np.random.default_rng(7))
    f, pxx = scipy.signal.welch(g, fs=1.0 / dt, nperseg=nperseg, axis=0)
    # Band: above a few resolution bins (leakage), below Nyquist/4 (aliasing of the sampled
    # process stays < 5 % there).
    df = f[1] - f[0]
    keep = (f >= 8 * df) & (f <= 0.25 * (0.5 / dt))
    f, pxx = f[keep], pxx[keep]
    expected = 2.0 * math.pi * psd(p, 2.0 * math.pi * f)  # per Hz
    # Mean over the (mostly high-frequency) bins: aliasing lifts it by ~ +0.02.
    log_ratio = np.log(pxx / expected)
    assert np.all(np.abs(log_ratio.mean(axis=0)) < 0.05), log_ratio.mean(axis=0)
    # Octave bands, the lowest with 9 bins: band means have a standard error <= ~4 %.
    edges = np.geomspace(f[0], f[-1] * (1 + 1e-12), 7)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (f >= lo) & (f < hi)
        assert band.sum() >= 8
        ratio = pxx[band].mean(axis=0) / expected[band].mean(axis=0)
        assert np.all(np.abs(ratio - 1.0) < 0.15), (lo, hi, ratio)


@pytest.mark.parametrize("form", FORMS)
def test_variance_and_autocorrelation_do_not_depend_on_dt(form: str) -> None:
    p = make_params(form)
    duration, tau = 6000.0, 0.2  # tau is a whole number of samples for every dt
    rho_true = analytic_autocov(p, np.array([tau]))[0] / np.square(SIGMAS)
    for seed, dt in enumerate((0.005, 0.02, 0.05)):
        n, h = round(duration / dt), round(tau / dt)
        var_tol = N_SE * var_rel_se(p, dt, n)
        rho_tol = N_SE * autocorr_se(p, dt, n, h)
        assert np.all(var_tol < 0.05) and np.all(rho_tol < 0.03)
        g = generate(p, dt, n, np.random.default_rng(100 + seed))
        ratio = g.var(axis=0) / np.square(SIGMAS)
        assert np.all(np.abs(ratio - 1.0) < var_tol), (dt, ratio, var_tol)
        rho = sample_autocorr(g, h)
        assert np.all(np.abs(rho - rho_true) < rho_tol), (dt, rho, rho_true, rho_tol)


# --------------------------------------------------------------------------- generate


def test_generate_matches_state_space_recursion() -> None:
    # The vectorised recursion equals the plain loop x[k+1] = Phi x[k] + Lq e[k], y = C x,
    # started from x[0] = chol(P0) e: with C P0 C^T = sigma^2 (tested above) the first sample
    # is stationary.
    p = make_params("mil-hdbk-1797")
    d = discretise(p, 0.03)
    n = 500
    got = generate(p, 0.03, n, np.random.default_rng(5))
    z = np.random.default_rng(5).standard_normal((n, 5))
    x = np.linalg.cholesky(d.P0) @ z[0]
    ref = []
    for k in range(n):
        ref.append(d.C @ x)
        if k + 1 < n:
            x = d.Phi @ x + d.Lq @ z[k + 1]
    np.testing.assert_allclose(got, np.array(ref), rtol=1e-10, atol=1e-12)


def test_generate_is_deterministic_given_seed() -> None:
    p = make_params("mil-f-8785c")
    a = generate(p, 0.01, 1000, np.random.default_rng(42))
    b = generate(p, 0.01, 1000, np.random.default_rng(42))
    c = generate(p, 0.01, 1000, np.random.default_rng(43))
    assert a.shape == (1000, 3)
    assert np.array_equal(a, b)
    assert not np.any(np.all(a == c, axis=0))


def test_zero_intensity_axis_is_exactly_zero_and_others_unchanged() -> None:
    full = generate(make_params("mil-f-8785c"), 0.01, 2000, np.random.default_rng(3))
    p0 = make_params("mil-f-8785c", (1.0, 0.0, 0.5))
    part = generate(p0, 0.01, 2000, np.random.default_rng(3))
    assert np.all(part[:, 1] == 0.0) and not np.any(np.signbit(part[:, 1]))
    np.testing.assert_array_equal(part[:, [0, 2]], full[:, [0, 2]])
    doubled = generate(
        make_params("mil-f-8785c", (2.0, 4.0, 1.0)), 0.01, 2000, np.random.default_rng(3)
    )
    np.testing.assert_allclose(doubled, 2.0 * full, rtol=1e-12)
    calm = generate(make_params("mil-f-8785c", (0.0, 0.0, 0.0)), 0.01, 50, np.random.default_rng(3))
    assert np.array_equal(calm, np.zeros((50, 3)))


def test_generate_edge_sizes() -> None:
    p = make_params("mil-f-8785c")
    assert generate(p, 0.01, 0, np.random.default_rng(0)).shape == (0, 3)
    assert generate(p, 0.01, 1, np.random.default_rng(0)).shape == (1, 3)
    # np.int64 is an acceptable count.
    assert generate(p, 0.01, np.int64(130), np.random.default_rng(0)).shape == (130, 3)


# --------------------------------------------------------------------------- low altitude


def test_low_altitude_params_hand_computed_8785c() -> None:
    # h = 50 m = 164.042 ft; d = 0.177 + 0.000823 * 164.042 = 0.3120066;
    # d^1.2 = 0.247186 -> Lu = 164.042 / 0.247186 ft = 663.64 ft = 202.290 m;
    # d^0.4 = 0.627577 -> sigma_u / sigma_w = 1.593436; W20 = 15 kn = 7.7167 m/s.
    lengths, sigmas = low_altitude_params(50.0, 7.7167)
    assert lengths == pytest.approx((202.290, 202.290, 50.0), rel=2e-5)
    assert sigmas == pytest.approx((1.229606, 1.229606, 0.77167), rel=2e-6)


def test_low_altitude_params_hand_computed_1797_halves_v_and_w() -> None:
    lengths, sigmas = low_altitude_params(50.0, 7.7167, form="mil-hdbk-1797")
    assert lengths == pytest.approx((202.290, 101.145, 25.0), rel=2e-5)
    assert sigmas == pytest.approx((1.229606, 1.229606, 0.77167), rel=2e-6)


def test_low_altitude_top_of_range() -> None:
    # At 1000 ft the denominator is 1: Lu = Lv = Lw = h and sigma_u = sigma_w.
    lengths, sigmas = low_altitude_params(304.8, 10.0)
    assert lengths == pytest.approx((304.8, 304.8, 304.8), rel=1e-12)
    assert sigmas == pytest.approx((1.0, 1.0, 1.0), rel=1e-12)
    assert low_altitude_params(3.048, 10.0)[0][2] == pytest.approx(3.048)


def test_low_altitude_forms_give_the_same_turbulence() -> None:
    # The 1797 half-lengths with the 1797 filters give the 8785C spectra.
    omega = np.logspace(-3, 2, 40)
    spectra = []
    for form in FORMS:
        lengths, sigmas = low_altitude_params(80.0, 12.0, form=form)
        spectra.append(psd(DrydenParams(form, 15.0, lengths, sigmas), omega))
    np.testing.assert_allclose(spectra[0], spectra[1], rtol=1e-12)


@pytest.mark.parametrize("altitude", [3.0, 305.0, 0.0, -5.0, 1000.0])
def test_low_altitude_out_of_range_raises(altitude: float) -> None:
    with pytest.raises(ValueError, match="altitude"):
        low_altitude_params(altitude, 7.7)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"altitude": float("nan"), "w20": 7.7}, "altitude must be finite"),
        ({"altitude": 50.0, "w20": -1.0}, "w20 must be finite and >= 0"),
        ({"altitude": 50.0, "w20": float("inf")}, "w20"),
        ({"altitude": 50.0, "w20": 7.7, "form": "MIL-F-8785C"}, "form must be one of"),
    ],
)
def test_low_altitude_bad_inputs(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        low_altitude_params(**kwargs)


# --------------------------------------------------------------------------- validation


def test_params_are_coerced_to_float_tuples() -> None:
    p = DrydenParams("mil-f-8785c", np.float64(12), [5, 4, 3], np.array([1, 2, 0]))
    assert p.scale_lengths == (5.0, 4.0, 3.0) and p.intensities == (1.0, 2.0, 0.0)
    assert type(p.airspeed) is float and all(type(x) is float for x in p.scale_lengths)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("form", "dryden", r"form must be one of mil-f-8785c, mil-hdbk-1797; got 'dryden'"),
        ("airspeed", 0.0, r"airspeed must be finite and > 0, got 0.0"),
        ("airspeed", -3.0, r"airspeed must be finite and > 0"),
        ("airspeed", float("nan"), r"airspeed must be finite"),
        ("airspeed", "fast", r"airspeed must be a real number, got 'fast'"),
        ("airspeed", True, r"airspeed must be a real number"),
        ("scale_lengths", (1.0, 2.0), r"scale_lengths must have 3 entries"),
        ("scale_lengths", (1.0, 0.0, 1.0), r"scale_lengths\[1\] must be finite and > 0"),
        ("scale_lengths", (1.0, 1.0, math.inf), r"scale_lengths\[2\] must be finite"),
        ("intensities", (1.0, -0.1, 1.0), r"intensities\[1\] must be finite and >= 0"),
        ("intensities", 5.0, r"intensities must be a sequence of 3 numbers"),
    ],
)
def test_bad_params_raise(field: str, value: object, match: str) -> None:
    kwargs = {
        "form": "mil-f-8785c",
        "airspeed": 10.0,
        "scale_lengths": (5.0, 5.0, 5.0),
        "intensities": (1.0, 1.0, 1.0),
    }
    kwargs[field] = value
    with pytest.raises(ValueError, match=match):
        DrydenParams(**kwargs)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_dt_raises(dt: float) -> None:
    p = make_params("mil-f-8785c")
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        discretise(p, dt)
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        generate(p, dt, 10, np.random.default_rng(0))


@pytest.mark.parametrize("n_samples", [-1, 2.5, True, "10"])
def test_bad_n_samples_raises(n_samples: object) -> None:
    with pytest.raises(ValueError, match="n_samples must be an integer >= 0"):
        generate(make_params("mil-f-8785c"), 0.01, n_samples, np.random.default_rng(0))


def test_bad_rng_and_params_types_raise() -> None:
    p = make_params("mil-f-8785c")
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        generate(p, 0.01, 10, np.random.RandomState(0))
    with pytest.raises(TypeError, match="params must be a DrydenParams"):
        discretise({"form": "mil-f-8785c"}, 0.01)


@pytest.mark.parametrize(
    ("omega", "match"),
    [
        (np.array([1.0, -1.0]), "omega must be finite and >= 0"),
        (np.array([np.nan]), "omega must be finite"),
        (np.ones((2, 2)), r"omega must be 1-D, got shape \(2, 2\)"),
    ],
)
def test_bad_omega_raises(omega: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        psd(make_params("mil-f-8785c"), omega)


@pytest.mark.parametrize("n", [1, 3, 5, 6])
def test_propagate_is_the_recursion_term_for_term(n: int) -> None:
    # x[k+1, i] = drive[k, i] + Phi[i, 0] x[k, 0] + ... in that order, in Python floats: the
    # compiled recursion (and its 5-state form, which keeps the state in registers) gives
    # these bits exactly.
    rng = np.random.default_rng(n)
    phi = rng.uniform(-0.6, 0.6, (n, n))
    drive = rng.standard_normal((300, n)) * 10.0 ** rng.uniform(-6, 2, (300, n))
    x = np.empty((301, n))
    x[0] = rng.standard_normal(n)
    want = [list(x[0])]
    for k in range(300):
        want.append([])
        for i in range(n):
            acc = float(drive[k, i])
            for j in range(n):
                acc += float(phi[i, j]) * want[k][j]
            want[k + 1].append(acc)
    dryden._propagate(phi, drive, x)
    assert np.array_equal(x, np.array(want))
