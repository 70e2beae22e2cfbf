"""The batched core (dobc_cli.core.batch, the one loop body of dobc_cli.core.loop): flights and
metrics equal the single flight's and metrics_of's, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from dobc_cli.core.batch import batch_metrics, fly_batch, pairwise_sum, run_batch
from dobc_cli.core.simulation import prepare, simulate
from dobc_cli.design import design_for
from dobc_cli.metrics import metrics_of
from dobc_cli.scenario import Scenario, metric_names

FIELDS = ("x", "x_hat", "y", "u", "v", "v_hat", "r", "wind")


def _scenario(**extra) -> Scenario:
    data = {"name": "b", "design": {"steps": 250}, "trajectory": {"type": "conic"},
            "controller": {"disturbance_model": "integrator_sinusoidal"},
            "wind": {"enabled": True, "altitude": 10, "w20": 3}, **extra}
    return Scenario.model_validate(data)


def _with_seed(sc: Scenario, seed: int) -> Scenario:
    return sc.model_copy(update={"disturbance": sc.disturbance.model_copy(update={"seed": seed})})


def _assert_same(res, b: int, single) -> None:
    for f in FIELDS:
        a, c = getattr(single, f), getattr(res, f)[b]
        np.testing.assert_array_equal(a, c, err_msg=f)
    assert res.status[b] == (single.status != "ok")
    np.testing.assert_array_equal(res.diverged_at[b], single.diverged_at)
    assert res.reasons[b] == single.diverged_reason


@pytest.mark.parametrize("extra", [
    {"plant": {"model": "nonlinear"}},
    {"plant": {"model": "linear"}},
    {"plant": {"model": "nonlinear", "rotors": {"enabled": True}}},
    {"plant": {"model": "nonlinear"}, "controllers": ["lqr"]},
])
def test_a_batch_of_seeds_equals_single_flights(extra):
    sc = _scenario(**extra)
    seeds = [0, 5, 11]
    res = fly_batch(sc, seeds)
    for b, s in enumerate(seeds):
        one = _with_seed(sc, s)
        _assert_same(res, b, simulate(one, design_for(one), sc.controllers[0]))


def test_flights_of_different_plants_and_a_divergence_in_one_batch():
    # A sweep over the true plant shares the design; the tipping flight stops, the others go on.
    base = _scenario(plant={"model": "nonlinear"},
                     trajectory={"type": "spiral", "radius": 0.1, "ramp_time": 1.0})
    tip = base.model_copy(update={"trajectory": base.trajectory.model_copy(
        update={"radius": 3.0})})
    heavy = base.model_copy(update={"plant": base.plant.model_copy(update={"mass_scale": 1.1})})
    scs = [base, tip, heavy]
    res = fly_batch(scs)
    assert res.status.tolist() == [0, 1, 0]
    for b, sc in enumerate(scs):
        _assert_same(res, b, simulate(sc, design_for(sc)))


def _spiral_batch() -> tuple[Scenario, list[Scenario], object]:
    """Two seeds of a gentle spiral and a wide one that diverges, flown as one batch."""
    sc = _scenario(plant={"model": "nonlinear"},
                   trajectory={"type": "spiral", "radius": 0.1, "ramp_time": 1.0})
    tip = sc.model_copy(update={"trajectory": sc.trajectory.model_copy(update={"radius": 3.0})})
    scs = [sc, _with_seed(sc, 9), tip]
    return sc, scs, fly_batch(scs)


def test_batch_metrics_equal_metrics_of_bit_for_bit():
    sc, scs, res = _spiral_batch()
    m = batch_metrics(res, 0.5 * sc.duration, sc.metrics.convergence_band)
    for b, one in enumerate(scs):
        ref = metrics_of(simulate(one, design_for(one)), one.metrics, one.duration)
        np.testing.assert_array_equal(m[b], [ref[k] for k in metric_names()])


def test_batch_metrics_of_a_batch_of_one_equal_metrics_of():
    # A batch of one is the single flight's own arrays as [None] views (run_batch's
    # _run_one): the metrics read them through the same sample-first layout.
    sc = _scenario()
    res = run_batch([prepare(sc, design_for(sc))])
    ref = metrics_of(simulate(sc, design_for(sc)), sc.metrics, sc.duration)
    m = batch_metrics(res, 0.5 * sc.duration, sc.metrics.convergence_band)
    np.testing.assert_array_equal(m[0], [ref[k] for k in metric_names()])


def test_batch_metrics_take_each_flights_tail_window_and_band():
    # A sweep over metrics.tail_start or convergence_band batches flights whose windows and
    # bands differ: each flight's metrics are its own spec's, bit for bit (a tail past the end
    # gives NaN tail metrics, as metrics_of).
    from dobc_cli.scenario import MetricsSpec

    sc, scs, res = _spiral_batch()
    tails = [0.5 * sc.duration, 0.0, 2.0 * sc.duration]
    bands = [sc.metrics.convergence_band, 0.01, 1.0]
    m = batch_metrics(res, tails, bands)
    for b, one in enumerate(scs):
        spec = MetricsSpec(tail_start=tails[b], convergence_band=bands[b])
        ref = metrics_of(simulate(one, design_for(one)), spec, one.duration)
        np.testing.assert_array_equal(m[b], [ref[k] for k in metric_names()])
        np.testing.assert_array_equal(m[b], batch_metrics(res, tails[b], bands[b])[b])
    assert np.isnan(m[2, metric_names().index("tail_rmse_x")])
    with pytest.raises(ValueError, match="one value or one per flight"):
        batch_metrics(res, tails[:2], bands)
    with pytest.raises(ValueError, match="got None"):
        batch_metrics(res, None, bands)
    # A controller per flight: NaN in the rmse_vhat columns of the one without an estimate
    # only, the rest as a call for each.
    per = batch_metrics(res, tails, bands, ["dobc", "pid", "dobc"])
    np.testing.assert_array_equal(per[[0, 2]], m[[0, 2]])
    np.testing.assert_array_equal(per[1], batch_metrics(res, tails, bands, "pid")[1])
    assert np.isnan(per[1, metric_names().index("rmse_vhat_T")])
    assert not np.isnan(per[0, metric_names().index("rmse_vhat_T")])
    with pytest.raises(ValueError, match="one name or one per flight"):
        batch_metrics(res, tails, bands, ["dobc", "pid"])


def test_batch_metrics_give_each_flights_error_norm_bit_for_bit():
    # |e_xyz| per sample comes out of the metrics pass (the Monte Carlo band reads it): equal
    # to montecarlo.error_norm of each single flight, the diverged one's NaN rows included.
    from dobc_cli.montecarlo import error_norm

    sc, scs, res = _spiral_batch()
    assert res.status.tolist() == [0, 0, 1]
    e = np.full(res.y.shape[:2], -1.0)
    batch_metrics(res, 0.5 * sc.duration, sc.metrics.convergence_band, exyz=e)
    for b, one in enumerate(scs):
        np.testing.assert_array_equal(e[b], error_norm(simulate(one, design_for(one))))
    assert np.isnan(e[2, -1])
    with pytest.raises(ValueError, match="writable C-contiguous float64"):
        batch_metrics(res, 0.5 * sc.duration, 0.1, exyz=np.empty((3, 5)))
    frozen = np.empty(res.y.shape[:2])
    frozen.setflags(write=False)
    with pytest.raises(ValueError, match="writable"):
        batch_metrics(res, 0.5 * sc.duration, 0.1, exyz=frozen)


@pytest.mark.parametrize("n", [1, 7, 8, 9, 127, 128, 129, 255, 256, 257, 901, 1000, 4099])
def test_pairwise_sum_is_numpys(n):
    rng = np.random.default_rng(n)
    a = rng.standard_normal(n + 5) * 10.0 ** rng.uniform(-8, 8, n + 5)
    assert pairwise_sum(a, 0, n) == np.sum(a[:n])
    assert pairwise_sum(a, 5, n) == np.sum(a[5:])


def test_flights_that_cannot_share_a_batch_are_refused():
    a = _scenario()
    b = _scenario(design={"steps": 260})
    with pytest.raises(ValueError, match="do not share"):
        run_batch([prepare(a, design_for(a)), prepare(b, design_for(b))])
    with pytest.raises(ValueError, match="do not share"):
        run_batch([prepare(a, design_for(a)), prepare(a, design_for(a), "pid")])


@pytest.mark.parametrize("extra", [
    {"sensors": {"noise": {"position": [0.001, 0.001, 0.001]}}},
    {"sensors": {"delay": 1, "rate_divider": 2}},
    {"plant": {"model": "nonlinear", "motors": {"time_constant": 0.03}}},
    {"plant": {"model": "linear", "motors": {"time_constant": 0.03}}},
    {"plant": {"model": "nonlinear"}, "controller": {"frame": "heading",
                                                     "disturbance_model": "integrator"},
     "trajectory": {"type": "conic", "yaw": {"mode": "rate", "value": 0.2}}},
    {"plant": {"model": "nonlinear", "rotors": {"enabled": True}}, "controllers": ["pid"],
     "sensors": {"noise": {"position": [0.001, 0.001, 0.001], "velocity": 0.01}}},
    {"plant": {"model": "linear"}, "controllers": ["pid"]},
])
@pytest.mark.parametrize("seeds", [[0, 5], [0, 5, 11, 12, 13]], ids=["scalar", "lanes"])
def test_every_model_flies_batched_as_single_flights(extra, seeds):
    # One loop body (core.loop): sensors, motors, the heading frame and the PID fly in
    # batches, bit for bit as alone; five flights run the RK4 in lanes (loop.LANE_MIN).
    sc = _scenario(**extra)
    res = fly_batch(sc, seeds)
    for b, s in enumerate(seeds):
        one = _with_seed(sc, s)
        single = simulate(one, design_for(one), sc.controllers[0])
        _assert_same(res, b, single)
        np.testing.assert_array_equal(res.y_meas[b], single.y_meas)
        np.testing.assert_array_equal(res.wrench[b], single.wrench)
        flight = res.flight(b, sc.controllers[0], sc.plant.rotors.enabled)
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(flight, f), getattr(single, f))


def test_extra_gain_columns_and_feedthrough_fly_batched_as_single():
    # The law's contract (kernel.closed_loop): K (4, nk > 12) and the feedthrough Dfb.
    from dobc_cli.core.simulation import run_loop

    sc = _scenario(plant={"model": "nonlinear"})
    d = design_for(sc)

    class Augmented:
        K_full = np.hstack([d.K, 1e-4 * np.ones((4, d.nx - 12))])
        Dfb = 1e-4 * np.arange(16.0).reshape(4, 4) / 16.0

        def __getattr__(self, name):
            return getattr(d, name)

    inputs = [prepare(_with_seed(sc, s), Augmented()) for s in (0, 4)]
    res = run_batch(inputs)
    for b, inp in enumerate(inputs):
        x, xh, y, u, vh, status, _ = run_loop(inp)
        assert res.status[b] == (status != 0)
        for name, one in (("x", x), ("x_hat", xh), ("u", u), ("v_hat", vh)):
            np.testing.assert_array_equal(getattr(res, name)[b], one, err_msg=name)


def test_one_row_of_noise_serves_every_sample_alone_and_batched():
    # LoopInputs' default meas_noise is one row (1, 12): the loop bodies read that row at every
    # sample (they read past it before); a constant row acts as a bias on every sample.
    import dataclasses

    from dobc_cli.core.simulation import run_loop_full

    sc = Scenario.model_validate({"design": {"steps": 120},
                                  "disturbance": {"intensity": [1e-3, 1e-5, 1e-5, 1e-6]}})
    d = design_for(sc)
    full = [prepare(sc.model_copy(update={"disturbance": sc.disturbance.model_copy(
        update={"seed": s})}), d) for s in (1, 2, 3, 4)]
    row = np.array([[2e-3, -1e-3, 5e-4, 0, 0, 0, 0, 0, 1e-3, 0, 0, 0]])
    one = [dataclasses.replace(i, meas_noise=row.copy()) for i in full]
    spread = [dataclasses.replace(i, meas_noise=np.repeat(row, i.meas_noise.shape[0], 0))
              for i in full]
    for a, b in zip(one, spread, strict=True):
        for p, q in zip(run_loop_full(a), run_loop_full(b), strict=True):
            assert np.array_equal(p, q, equal_nan=True)
    ra, rb = run_batch(one), run_batch(spread)
    for name in ("x", "x_hat", "y", "u", "v_hat", "y_meas", "wrench"):
        assert np.array_equal(getattr(ra, name), getattr(rb, name), equal_nan=True), name
    # The bias is seen at every sample: the measurement is the true output plus the row.
    assert not ra.status.any()
    assert np.allclose(ra.y_meas[:, 5:] - ra.y[:, 5:], row[0, [0, 1, 2, 8]], atol=1e-12)


def test_perfect_sensors_fly_one_row_of_zeros_beside_noisy_ones_in_a_batch():
    # prepare gives perfect sensors one row of zeros (LoopInputs.meas_noise); a batch that
    # mixes them with noisy flights (a sweep over the noise) gives each its own rows.
    from dobc_cli.core.simulation import measurement_noise

    quiet = _scenario(plant={"model": "nonlinear"})
    noisy = quiet.with_values({"sensors.noise.position": 1e-5})
    d = design_for(quiet)
    a, b = prepare(quiet, d), prepare(noisy, d)
    assert a.meas_noise.shape == (1, 12) and not a.meas_noise.any()
    assert a.meas_noise.flags.writeable  # a read-only array is another compiled type
    np.testing.assert_array_equal(b.meas_noise, measurement_noise(noisy, 251))
    np.testing.assert_array_equal(measurement_noise(quiet, 251), np.zeros((251, 12)))
    res = run_batch([a, b, a, b])
    for k, sc in enumerate([quiet, noisy, quiet, noisy]):
        _assert_same(res, k, simulate(sc, d))
    assert not np.array_equal(res.y_meas[0], res.y_meas[1], equal_nan=True)


LEAN_KEPT = ("x", "y", "u", "v", "v_hat", "r", "wind", "saturated", "status", "diverged_at")


@pytest.mark.parametrize("extra", [
    {"plant": {"model": "nonlinear"}},
    {"sensors": {"noise": {"position": [0.001, 0.001, 0.001]}, "delay": 1, "rate_divider": 2}},
    {"plant": {"model": "nonlinear", "motors": {"time_constant": 0.03}}},
    {"plant": {"model": "linear", "motors": {"time_constant": 0.03}}},
    {"plant": {"model": "nonlinear"}, "controller": {"frame": "heading",
                                                     "disturbance_model": "integrator"},
     "trajectory": {"type": "conic", "yaw": {"mode": "rate", "value": 0.2}}},
    {"plant": {"model": "nonlinear", "rotors": {"enabled": True}}, "controllers": ["pid"]},
    {"plant": {"model": "linear"}, "controllers": ["lqr"]},
    # Every other flight tips over at 0.16 s (the others fly on): see below.
    {"plant": {"model": "nonlinear"}, "trajectory": {"type": "spiral", "radius": 0.1,
                                                     "ramp_time": 1.0}},
])
@pytest.mark.parametrize("n", [3, 6], ids=["scalar", "lanes"])
def test_a_lean_batch_keeps_the_same_histories_and_metrics(extra, n):
    # run_batch(lean=True) keeps no x_hat, y_meas or wrench (one row each, core.loop.kept_step):
    # what it keeps, the divergences and the metrics are the full batch's, bit for bit. Below
    # LANE_MIN flights the single flight's body reads x_hat back: the batch keeps everything.
    sc = _scenario(**extra)
    c = sc.controllers[0]
    scs = [sc] * n
    if sc.trajectory.type == "spiral":  # a batch of survivors and flights that diverge
        tip = sc.model_copy(update={"trajectory": sc.trajectory.model_copy(
            update={"radius": 3.0})})
        scs = [sc if s % 2 == 0 else tip for s in range(n)]
    inputs = []
    for s, one in enumerate(scs):
        one = _with_seed(one, s)
        inputs.append(prepare(one, design_for(one), c))
    full, lean = run_batch(inputs), run_batch(inputs, lean=True)
    if sc.trajectory.type == "spiral":
        assert full.status.tolist() == [s % 2 for s in range(n)]
    for f in LEAN_KEPT:
        np.testing.assert_array_equal(getattr(lean, f), getattr(full, f), err_msg=f)
    assert lean.reasons == full.reasons
    tail, band = 0.5 * sc.duration, sc.metrics.convergence_band
    np.testing.assert_array_equal(batch_metrics(lean, tail, band, c),
                                  batch_metrics(full, tail, band, c))
    if n >= 4:
        assert lean.x_hat is None and lean.y_meas is None and lean.wrench is None
        with pytest.raises(ValueError, match="lean"):
            lean.flight(0, c)
    else:
        np.testing.assert_array_equal(lean.x_hat, full.x_hat)
