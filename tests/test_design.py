"""The DOBC design: the paper's printed gains, ranks, stability and the design checks."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make

from dobc_cli.core.dynamics import linearise_hover, zoh
from dobc_cli.design import compute_design, design_for
from dobc_cli.design_model import augment, pbh_rank
from dobc_cli.disturbance import companion, d_coefficients
from dobc_cli.errors import DesignError
from dobc_cli.scenario import Vehicle

# The paper prints K transposed (12 x 4) and K_ob (20 x 4) to 4 decimals.
PAPER_K_T = np.array([
    [0, 0, 0.3172, 0], [0, -0.3172, 0, 0], [0.9766, 0, 0, 0], [0, 0, 0.3841, 0],
    [0, -0.3841, 0, 0], [1.1623, 0, 0, 0], [0, 1.6566, 0, 0], [0, 0, 1.6566, 0],
    [0, 0, 0, 0.4875], [0, 0.3536, 0, 0], [0, 0, 0.3536, 0], [0, 0, 0, 0.5004],
])
PAPER_KOB = np.array([
    [1.2350, 0, 0, 0], [0, 1.2350, 0, 0], [0, 0, 0.8012, 0], [25.0089, 0, 0, 0],
    [0, 25.0089, 0, 0], [0, 0, 6.2022, 0], [0, -33.2883, 0, 0], [33.2883, 0, 0, 0],
    [0, 0, 0, 1.3037], [0, -275.4516, 0, 0], [275.4516, 0, 0, 0], [0, 0, 0, 28.1125],
    [0, 0, 14.1530, 0], [0, -10.4817, 0, 0], [10.4817, 0, 0, 0], [0, 0, 0, 4.9595],
    [0, 0, 13.7672, 0], [0, -10.0984, 0, 0], [10.0984, 0, 0, 0], [0, 0, 0, 4.3870],
])


def test_paper_gains_reproduced(paper):
    d = design_for(paper)
    assert d.K.shape == (4, 12)
    assert d.Kob.shape == (20, 4)
    np.testing.assert_allclose(d.K.T, PAPER_K_T, atol=5e-5, rtol=0)
    np.testing.assert_allclose(d.Kob, PAPER_KOB, atol=5e-5, rtol=0)


def test_paper_design_ranks_and_stability(paper):
    d = design_for(paper)
    assert d.ctrb_rank == 12
    assert d.obsv_rank == 20
    assert np.abs(d.eig_ctrl).max() < 1
    assert np.abs(d.eig_obs).max() < 1
    # Recomputed from the returned matrices, not trusted from the design object.
    assert np.abs(np.linalg.eigvals(d.An - d.Bn @ d.K)).max() < 1
    assert np.abs(np.linalg.eigvals(d.A - d.Kob @ d.C)).max() < 1


def test_zoh_matches_series_for_small_ts():
    Ac, Bc, _, _ = linearise_hover(0.5, 9.80122, (0.0075, 0.0075, 0.013), (0.25, 0.25, 0.25))
    Ts = 1e-4
    An, Bn = zoh(Ac, Bc, Ts)
    # Taylor series of expm to third order; the remainder is O(Ts^4 |A|^3 |B|) < 1e-13 here.
    A2 = Ac @ Ac
    np.testing.assert_allclose(An, np.eye(12) + Ac * Ts + A2 * Ts**2 / 2 + A2 @ Ac * Ts**3 / 6,
                               atol=1e-13, rtol=0)
    np.testing.assert_allclose(Bn, Bc * Ts + Ac @ Bc * Ts**2 / 2 + A2 @ Bc * Ts**3 / 6,
                               atol=1e-13, rtol=0)


@pytest.mark.parametrize("kind", ["integrator", "sinusoidal", "integrator_sinusoidal",
                                  "double_integrator"])
def test_companion_characteristic_polynomial(kind):
    # eq. 18: det(z I - Adis) = (z^gamma D(z^-1))^n.
    d = d_coefficients(kind, 0.05)
    Adis, Beps, Ceps = companion(d, 4)
    char = np.poly(Adis)
    expect = np.array([1.0])
    for _ in range(4):
        expect = np.convolve(expect, d)
    np.testing.assert_allclose(char, expect, atol=1e-9)
    assert Beps.shape == (4 * (d.size - 1), 4) and Ceps.shape == (4, 4 * (d.size - 1))


def test_augmented_structure():
    d = d_coefficients("sinusoidal", 0.05)
    An, Bn, Cn = np.eye(12), np.ones((12, 4)), np.zeros((4, 12))
    A, B, C = augment(An, Bn, Cn, d)
    assert A.shape == (20, 20) and B.shape == (20, 4) and C.shape == (4, 20)
    np.testing.assert_array_equal(A[:12, 12:16], Bn)  # Bn Ceps
    np.testing.assert_array_equal(A[12:, :12], 0)
    np.testing.assert_array_equal(B[12:], 0)


@pytest.mark.parametrize("kind", ["integrator", "integrator_sinusoidal", "double_integrator"])
def test_other_d_kinds_design(kind):
    d = design_for(make({"controller": {"disturbance_model": kind}}))
    assert d.obsv_rank == d.nx == 12 + 4 * (d.D.size - 1)
    assert np.abs(d.eig_obs).max() < 1


def test_d_zero_on_plant_zero_is_unobservable():
    # tau_psi -> psi is a double integrator; its ZOH has a sampling zero at exactly z = -1.
    # D(z^-1) = 1 + z^-1 has its root there: the augmented pair (A, C) loses observability.
    with pytest.raises(DesignError, match="not observable"):
        design_for(make({"controller": {"disturbance_model": [1.0, 1.0]}}))


def test_pbh_detects_uncontrollable():
    A = np.diag([0.5, 0.9])
    B = np.array([[1.0], [0.0]])
    rank, lam = pbh_rank(A, B, observe=False)
    assert rank == 1 and abs(lam - 0.9) < 1e-12


def test_unstable_observer_weights_rejected():
    # Qo of the wrong size for nx is a design-time error naming the problem.
    v = Vehicle()
    with pytest.raises(DesignError, match="nx = 16") as info:
        compute_design(v, 0.02, (1.0, -1.0), 1.0, 1.0, (1.0,) * 3, 1.0)
    assert info.value.path == "design.Qo"


def test_design_cached_per_design_model():
    a = design_for(make({"plant": {"mass_scale": 0.7}}))
    b = design_for(make({"plant": {"mass_scale": 1.3}, "trajectory": {"type": "hover"}}))
    assert a is b  # the true plant does not enter the design
    c = design_for(make({"design": {"model": {"mass": 0.6}}}))
    assert c is not a


def test_disk_cache_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("DOBC_DESIGN_CACHE", "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    args = (Vehicle(mass=0.61), 0.02, (1.0, -1.0), 1.0, 1.0, 1.0, 1.0)
    compute_design.cache_clear()
    first = compute_design(*args)
    files = list((tmp_path / "dobc" / "designs").glob("*.npz"))
    assert len(files) == 1
    compute_design.cache_clear()
    again = compute_design(*args)  # from disk
    for k in ("An", "Bn", "A", "B", "C", "K", "Kob", "D", "eig_ctrl", "eig_obs"):
        np.testing.assert_array_equal(getattr(first, k), getattr(again, k))
        assert not getattr(again, k).flags.writeable
    assert (again.ctrb_rank, again.obsv_rank) == (12, 16)
    files[0].write_bytes(b"damaged")  # a damaged entry is recomputed, not trusted
    compute_design.cache_clear()
    third = compute_design(*args)
    np.testing.assert_array_equal(third.K, first.K)
    compute_design.cache_clear()


# ---- design space (issue 21): each option against an independent computation ----

def _dobc(over: dict):
    from dobc_cli.scenario import load_scenario

    sc = load_scenario("configs/wind.yaml").with_values(over)
    return sc, design_for(sc)


def test_ltr_is_the_kalman_gain_of_the_recovered_weight():
    import control

    q = 1e6
    _, d = _dobc({"controller.observer.ltr": q})
    Qo = np.eye(d.nx) + q * d.B @ d.B.T
    L, _, _ = control.dlqe(d.A, np.eye(d.nx), d.C, Qo, np.eye(4))
    np.testing.assert_allclose(d.Kob, L, rtol=1e-6, atol=1e-8 * np.abs(L).max())


def test_qo_by_blocks_is_the_block_diagonal_weight():
    import control

    _, d = _dobc({"controller.observer.Qo": {"plant": 2.0, "disturbance": 0.5}})
    W = np.diag([2.0] * 12 + [0.5] * (d.nx - 12))
    L, _, _ = control.dlqe(d.A, np.eye(d.nx), d.C, W, np.eye(4))
    np.testing.assert_allclose(d.Kob, L, rtol=1e-6, atol=1e-7 * np.abs(L).max())
    with pytest.raises(DesignError, match="disturbance"):
        _dobc({"controller.observer.Qo": {"disturbance": [1.0, 2.0]}})


def test_current_form_feedthrough_is_f_times_the_measurement_update():
    import control

    _, pred = _dobc({})
    _, d = _dobc({"controller.observer.form": "current"})
    np.testing.assert_allclose(d.Kob, pred.Kob, rtol=1e-9)  # the same filter
    _, P, _ = control.dlqe(d.A, np.eye(d.nx), d.C, np.eye(d.nx), np.eye(4))
    Lc = P @ d.C.T @ np.linalg.inv(d.C @ P @ d.C.T + np.eye(4))
    np.testing.assert_allclose(d.A @ Lc, d.Kob, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(d.feedthrough, d.law @ Lc, rtol=1e-6, atol=1e-12)
    # The kernel's law: u = -v_hat - K_full x_hat - Dfb (y_m - r) is -F x_hat - Dfb e.
    E = np.zeros((4, d.nx))
    E[:, 12:16] = np.eye(4)
    np.testing.assert_allclose(d.K_full + E, d.law - d.Dfb @ d.C, atol=1e-12)


def test_delay_model_states_shift_the_measured_output():
    _, d = _dobc({"design.model.delay": 2})
    n0 = d.nx - 8
    rng = np.random.default_rng(1)
    xi = np.zeros(d.nx)
    xi[:n0] = rng.normal(size=n0)
    ys = []
    for _ in range(4):
        ys.append((d.C @ xi, d.Cn @ xi[:12]))
        xi = d.A @ xi
    # y_m(i) = Cn x(i - 2): the measurement two samples later is today's output.
    for i in range(2, 4):
        np.testing.assert_allclose(ys[i][0], ys[i - 2][1], atol=1e-12)
    # The controller weights no delay state: they do not move the plant.
    np.testing.assert_array_equal(d.law[:, n0:], 0.0)
    # The kernel's innovation y_m - r - x_hat[x, y, z, psi] with A_kernel gives the same update.
    Cout = np.zeros((4, d.nx))
    Cout[[0, 1, 2, 3], [0, 1, 2, 8]] = 1.0
    np.testing.assert_allclose(d.kernel_A - d.Kob @ Cout, d.A - d.Kob @ d.C, atol=1e-12)


def test_delay_auto_matches_sensors_delay():
    sc, d = _dobc({"design.model.delay": "auto", "sensors.delay": 3})
    assert d.model_delay == 3 and d.nx == 24 + 12


def test_motor_lag_states_are_the_exact_first_order_hold():
    tau, Ts = 0.03, 0.02
    _, d = _dobc({"design.model.motor_lag": tau})
    from dobc_cli.design_model import extended_plant

    An, Bn, _ = extended_plant(Vehicle(), Ts, tau)
    a = np.exp(-Ts / tau)
    np.testing.assert_allclose(An[12:, 12:], a * np.eye(4), atol=1e-12)
    np.testing.assert_allclose(Bn[12:, :], (1 - a) * np.eye(4), atol=1e-12)
    assert d.nx == 28 and np.any(d.law[:, 24:] != 0)
    np.testing.assert_allclose(d.K_full[:, 24:], d.law[:, 24:])
    np.testing.assert_array_equal(d.K_full[:, 12:16], 0.0)


def test_lqi_gains_and_kernel_form():
    import control

    sc, d = _dobc({})
    lq = d.lqi_design()
    Ts = d.Ts
    Ai = np.block([[d.An, np.zeros((12, 4))], [Ts * d.Cn, np.eye(4)]])
    Bi = np.vstack([d.Bn, np.zeros((4, 4))])
    W = np.diag([1e5] * 3 + [1.0] * 9 + [100.0] * 4)
    K, _, _ = control.dlqr(Ai, Bi, W, np.eye(4))
    np.testing.assert_allclose(np.hstack([lq.Kx, lq.Ki]), K, rtol=1e-6, atol=1e-9)
    # The kernel form (w = Ki z in the disturbance block) closed with the nominal plant has
    # the LQI's eigenvalues and the observer's (separation), computed independently.
    Cout = np.zeros((4, 16))
    Cout[[0, 1, 2, 3], [0, 1, 2, 8]] = 1.0
    F = np.hstack([lq.Kx, np.eye(4)])
    M = np.block([[d.An, -d.Bn @ F], [lq.Kob @ d.Cn, lq.A - lq.B @ F - lq.Kob @ Cout]])
    got = np.sort_complex(np.round(np.linalg.eigvals(M), 6))
    want = np.sort_complex(np.round(np.concatenate([
        np.linalg.eigvals(Ai - Bi @ K), np.linalg.eigvals(d.An - d.L0 @ d.Cn)]), 6))
    np.testing.assert_allclose(got, want, atol=2e-5)
