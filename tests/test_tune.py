"""dobc tune: the uncertainty draws, the tune section's checks, the search (count, pruning,
constraints, samplers), resumption after a kill, the lock, tune.h5 / best.yaml reproduction."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

pytest.importorskip("optuna")

from conftest import make  # noqa: E402

from dobc_cli.cli import app  # noqa: E402
from dobc_cli.errors import ConfigError  # noqa: E402
from dobc_cli.montecarlo import realisation, run_seeds, wilson_interval  # noqa: E402
from dobc_cli.runner import run_scenario  # noqa: E402
from dobc_cli.scenario import load_scenario, load_with_source  # noqa: E402
from dobc_cli.tune import open_tune, run_tune  # noqa: E402

runner = CliRunner()

#: A cheap scenario: linear plant, hover, 1 s.
BASE = {"name": "t", "plant": {"model": "linear"}, "design": {"steps": 50},
        "trajectory": {"type": "hover"}, "disturbance": {"seed": 3}}


def tune_data(**tune) -> dict:
    t = {"parameters": [{"path": "design.Ro", "low": 1e-3, "high": 1e3, "log": True},
                        {"path": "controller.omega_d", "low": 0.01, "high": 0.5}],
         "seeds": 4, "trials": 5, "validation_seeds": {"start": 1000, "count": 5}}
    t.update(tune)
    return {**BASE, "tune": t}


def write(tmp_path: Path, data: dict, name: str = "t.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def load(tmp_path: Path, data: dict):
    return load_with_source(write(tmp_path, data))


# --- uncertainty ----------------------------------------------------------------------------


UNC = {"mass_scale": [0.8, 1.2], "inertia_scale": [0.9, 1.1], "drag_scale": [0.5, 1.5],
       "sensor_delay": [0, 3]}


def test_uncertainty_draws_follow_the_stated_ranges_and_the_seed():
    sc = make({**BASE, "uncertainty": UNC})
    u = np.random.default_rng([17, 0x554E4354]).random(8)  # the documented stream
    r = realisation(sc, 17)
    assert r.uncertainty is None and r.disturbance.seed == 17
    assert r.plant.mass_scale == pytest.approx(0.8 + 0.4 * u[0], rel=1e-15)
    assert r.true_vehicle().inertia[0] == pytest.approx(0.0075 * (0.9 + 0.2 * u[1]), rel=1e-15)
    assert r.plant.drag_scale == pytest.approx(0.5 + 1.0 * u[2], rel=1e-15)
    assert r.sensors.delay == min(3, int(u[6] * 4))
    assert realisation(sc, 18).plant.mass_scale != r.plant.mass_scale
    # An explicit mass is scaled itself (giving both mass and mass_scale is refused).
    r2 = realisation(make({**BASE, "plant": {"model": "linear", "mass": 0.7},
                           "uncertainty": UNC}), 17)
    assert r2.plant.mass == pytest.approx(0.7 * (0.8 + 0.4 * u[0]), rel=1e-15)


def test_a_drawn_realisation_is_the_single_run_of_its_seed():
    sc = make({**BASE, "uncertainty": UNC, "seeds": [5, 9]})
    mc = run_seeds(sc, workers=1)
    single = run_scenario(sc.with_values({"seeds": None, "disturbance.seed": 9}), write=False)
    assert mc.tables["dobc"].metrics["rmse_xyz"][1] == single.metrics["dobc"]["rmse_xyz"]
    nominal = run_scenario(make({**BASE, "disturbance": {"seed": 9}}), write=False)
    assert nominal.metrics["dobc"]["rmse_xyz"] != single.metrics["dobc"]["rmse_xyz"]


@pytest.mark.parametrize("extra, match", [
    ({"uncertainty": {"mass_scale": [1.2, 0.8]}}, "low <= high"),
    ({"uncertainty": {"wind_w20": [1, 2]}}, "wind draws need wind.enabled"),
    ({"uncertainty": {"mass_scale": [0.9, 1.1]}, "sweep": {"parameters": [
        {"path": "plant.mass", "values": [0.5]}]}}, "dobc sweep does not draw it"),
])
def test_bad_uncertainty_is_refused(extra, match):
    with pytest.raises(ValueError, match=match):
        make({**BASE, **extra})


# --- bad tune sections: one line with file:line, nothing run or written -----------------------


@pytest.mark.parametrize("param, tune, match", [
    ({"path": "controller.omegad", "low": 0.01, "high": 0.3}, {},
     r"t\.yaml:\d+: tune\.parameters\.0\.path: unknown key 'omegad' in controller; did you "
     r"mean 'controller\.omega_d'"),
    ({"path": "controler.omega_d", "low": 0.01, "high": 0.3}, {},
     r"t\.yaml:\d+: tune\.parameters\.0\.path: unknown section 'controler'"),
    ({"path": "controller.omega_d", "low": 0.3, "high": 0.01}, {},
     r"t\.yaml:\d+: tune\.parameters\.0\.low: must be at most high"),
    ({"path": "design.Ro", "low": 0.0, "high": 10.0, "log": True}, {},
     r"t\.yaml:\d+: tune\.parameters\.0\.low: a log range needs low > 0"),
    ({"path": "design.Ro", "low": 1, "high": 2}, {"constraints": {"divergence_rate": 1.5}},
     r"t\.yaml:\d+: tune\.constraints\.divergence_rate: Input should be less than or equal "
     r"to 1"),
    ({"path": "design.Ro", "low": 1, "high": 2}, {"constraints": {"divergence_rate": -0.1}},
     r"t\.yaml:\d+: tune\.constraints\.divergence_rate: Input should be greater than or "
     r"equal to 0"),
    ({"path": "design.Ro", "low": 1, "high": 2}, {"validation_seeds": [1, 5, 6]},
     r"t\.yaml:\d+: tune\.validation_seeds: 2 of them are tuning seeds too \(5, 6\)"),
    ({"path": "design.Ro", "low": 1, "high": 2}, {"constraints": {"divergence_rate": 0.1}},
     r"tune\.constraints\.divergence_rate: over 4 seeds the Wilson upper bound is at least "
     r"0\.49"),
    ({"path": "controller.omega_d", "low": 0.01, "high": 4.0}, {},
     r"t\.yaml:\d+: tune\.parameters\.0\.high: controller\.omega_d = 4\.0 is refused"),
    ({"path": "disturbance.seed", "low": 1, "high": 4}, {}, "cannot be tuned"),
])
def test_bad_tune_section_is_one_line_exit_2_nothing_written(tmp_path, param, tune, match):
    data = tune_data(parameters=[param], **tune)
    cfg = write(tmp_path, data)
    out = tmp_path / "out"
    res = runner.invoke(app, ["tune", str(cfg), "-o", str(out)])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    import re

    assert re.search(match, lines[0]), lines[0]
    assert not out.exists()


def test_the_line_is_that_of_the_offending_key(tmp_path):
    data = tune_data(parameters=[{"path": "design.Ro", "low": 1, "high": 2},
                                 {"path": "controller.nope", "low": 1, "high": 2}])
    sc_path = write(tmp_path, data)
    text = sc_path.read_text().splitlines()
    line = next(i for i, t in enumerate(text, 1) if "controller.nope" in t)
    with pytest.raises(ConfigError, match=rf"t\.yaml:{line}: tune\.parameters\.1\.path"):
        run_tune(*load_with_source(sc_path), out_dir=tmp_path / "o")


# --- the search -----------------------------------------------------------------------------


def test_study_counts_validates_and_best_yaml_reproduces_bit_for_bit(tmp_path):
    sc, src = load(tmp_path, {**tune_data(trials=5), "uncertainty": UNC})
    out = tmp_path / "o"
    res = run_tune(sc, src, out_dir=out)
    assert res.n_trials == 5 and res.counts["complete"] == 5
    st = open_tune(out / "tune.h5")
    assert list(st.trials["number"]) == [0, 1, 2, 3, 4]
    assert list(st.seeds["tuning"]) == [3, 4, 5, 6] and list(st.seeds["validation"]) == list(
        range(1000, 1005))
    best = st.best()[0]
    obj = st.trials["objective_0"]
    assert best["values"][0] == np.nanmin(obj)
    # The objective of a trial is p95 tail_max_xyz over its 4 realisations, recomputed here.
    i = best["number"]
    sc_best = sc.with_values({"tune": None, "controllers": ["dobc"], "seeds": [3, 4, 5, 6],
                              "design.Ro": best["params"]["design.Ro"],
                              "controller.omega_d": best["params"]["controller.omega_d"]})
    tail = run_seeds(sc_best, workers=1).tables["dobc"].metrics["tail_max_xyz"]
    assert obj[i] == np.percentile(tail, 95)
    # best.yaml flies the validation seeds: dobc run reproduces the stored statistics exactly.
    again = run_scenario(load_scenario(out / "best.yaml"), write=False)
    stats = again.montecarlo.statistics()["dobc"]
    stored = st.validation["tuned dobc"]
    for k in ("divergence_rate", "p50_tail_max_xyz", "p95_tail_max_xyz", "mean_rmse_xyz"):
        assert stats[k] == stored[k], k
    assert "dobc (untuned)" in st.validation
    for name in ("summary.csv", "history.png", "parallel.png"):
        assert (out / name).stat().st_size > 0
    shown = runner.invoke(app, ["show", str(out / "tune.h5")])
    assert shown.exit_code == 0 and "tuned dobc" in shown.output and "best trial" in shown.output


def test_rerun_with_more_trials_resumes_and_repeats_none(tmp_path):
    sc, src = load(tmp_path, tune_data(trials=3, validation_seeds=None))
    out = tmp_path / "o"
    run_tune(sc, src, out_dir=out, plots=False)
    first = open_tune(out / "tune.h5").trials
    res = run_tune(sc, src, out_dir=out, trials=6, plots=False)
    assert res.n_resumed == 3 and res.n_trials == 6
    t = open_tune(out / "tune.h5").trials
    assert list(t["number"]) == list(range(6))
    for k in ("param:design.Ro", "objective_0"):
        assert list(t[k][:3]) == list(first[k])
    again = run_tune(sc, src, out_dir=out, trials=6, plots=False)  # nothing left to do
    assert again.n_resumed == 6 and again.evaluate_s == 0


def test_a_changed_tune_section_is_refused_unless_fresh(tmp_path):
    sc, src = load(tmp_path, tune_data(trials=2, validation_seeds=None))
    out = tmp_path / "o"
    run_tune(sc, src, out_dir=out, plots=False)
    other = sc.with_values({"tune.seeds": 5})
    with pytest.raises(ConfigError, match="different tune section"):
        run_tune(other, out_dir=out, plots=False)
    assert run_tune(other, out_dir=out, plots=False, fresh=True).n_resumed == 0


def test_divergences_that_make_the_cap_unreachable_stop_the_trial_early(tmp_path):
    # max_position_error 1e-4..1e-3 m: every flight passes it at once (diverged).
    data = tune_data(parameters=[{"path": "plant.limits.max_position_error", "low": 1e-4,
                                  "high": 1e-3}],
                     seeds=8, batch=2, trials=2, constraints={"divergence_rate": 0.5},
                     validation_seeds=None)
    data["plant"]["initial_state"] = {"position": [0.01, 0, 0]}
    sc, src = load(tmp_path, data)
    out = tmp_path / "o"
    res = run_tune(sc, src, out_dir=out, plots=False)
    t = open_tune(out / "tune.h5").trials
    assert res.counts["pruned"] == 2 and res.n_trials == 2
    # 2 of 2 flown diverged: the Wilson bound over all 8 is already wilson(2, 8) > 0.5.
    assert wilson_interval(2, 8)[1] > 0.5 >= wilson_interval(1, 8)[1]
    assert list(t["n_flown"]) == [2, 2] and list(t["n_diverged"]) == [2, 2]
    assert t["divergence_high"][0] == wilson_interval(2, 8)[1]
    assert not (out / "best.yaml").exists()  # no trial completed


def test_advisor_constraints_are_checked_before_flying(tmp_path):
    data = tune_data(trials=2, validation_seeds=None,
                     constraints={"disk_margin": 1.9, "max_tilt": 0.3})
    sc, src = load(tmp_path, data)
    out = tmp_path / "o"
    run_tune(sc, src, out_dir=out, plots=False)
    t = open_tune(out / "tune.h5").trials
    assert list(t["state"]) == ["pruned", "pruned"] and list(t["n_flown"]) == [0, 0]
    assert all(r.startswith("not flown: disk margin") for r in t["reason"])
    assert np.all(t["disk_margin"] < 1.9) and np.all(t["predicted_tilt"] >= 0)


def test_two_objectives_give_a_pareto_front(tmp_path):
    data = tune_data(trials=8, validation_seeds=None,
                     second_objective={"metric": "rms_u_tau_phi", "statistic": "mean"})
    sc, src = load(tmp_path, data)
    out = tmp_path / "o"
    res = run_tune(sc, src, out_dir=out)
    st = open_tune(out / "tune.h5")
    assert st.attrs["sampler"] == "nsga2" and res.n_trials == 8
    ok = st.trials["state"] == "complete"
    f = np.column_stack([st.trials["objective_0"], st.trials["objective_1"]])[ok]
    nums = st.trials["number"][ok]

    def dominated(i: int) -> bool:
        return bool(np.any(np.all(f <= f[i], axis=1) & np.any(f < f[i], axis=1)))

    front = sorted(int(nums[i]) for i in range(len(f)) if not dominated(i))
    assert sorted(b["number"] for b in st.best()) == front
    assert (out / "pareto.png").exists()


@pytest.mark.parametrize("sampler", ["cmaes", "random"])
def test_other_samplers(tmp_path, sampler):
    sc, src = load(tmp_path, tune_data(trials=3, sampler=sampler, validation_seeds=None))
    assert run_tune(sc, src, out_dir=tmp_path / "o", plots=False).counts["complete"] == 3


def test_choices_integers_and_scale(tmp_path):
    data = tune_data(trials=4, validation_seeds=None, parameters=[
        {"path": "controller.disturbance_model", "choices": ["integrator", [1.0, -1.0]]},
        {"path": "sensors.delay", "low": 0, "high": 2, "integer": True},
        {"path": "design.Q", "low": 0.5, "high": 2.0, "scale": True}])
    data["design"]["Q"] = [1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2]
    sc, src = load(tmp_path, data)
    out = tmp_path / "o"
    run_tune(sc, src, out_dir=out, plots=False)
    st = open_tune(out / "tune.h5")
    for b in st.best():
        assert b["params"]["controller.disturbance_model"] in ("integrator", [1.0, -1.0])
        assert b["params"]["sensors.delay"] in (0.0, 1.0, 2.0)
    best = load_scenario(out / "best.yaml")
    s = st.best()[0]["params"]["design.Q"]
    assert best.design.Q == pytest.approx(tuple(s * q for q in data["design"]["Q"]), rel=1e-15)


def test_two_workers_finish_exactly_the_requested_trials(tmp_path):
    sc, src = load(tmp_path, tune_data(trials=5, validation_seeds=None))
    res = run_tune(sc, src, out_dir=tmp_path / "o", workers=2, plots=False)
    assert res.n_trials == 5 and sum(res.counts.values()) == 5


# --- the lock and a kill --------------------------------------------------------------------


def test_a_second_tune_on_the_directory_exits_2_at_once(tmp_path):
    from dobc_cli.sweep.lock import SweepLock

    cfg = write(tmp_path, tune_data(trials=2))
    out = tmp_path / "o"
    out.mkdir()
    held = SweepLock(out)
    held.acquire(create=True)
    try:
        res = runner.invoke(app, ["tune", str(cfg), "-o", str(out)])
    finally:
        held.release()
    assert res.exit_code == 2 and "another dobc sweep or tune" in res.output
    assert sorted(p.name for p in out.iterdir()) == ["sweep.lock"]


def test_sigkill_then_the_same_command_resumes_without_repeating(tmp_path):
    cfg = write(tmp_path, tune_data(trials=30, seeds=8, validation_seeds=None))
    out = tmp_path / "o"
    cmd = [sys.executable, "-c", "from dobc_cli.cli import main; main()", "tune", str(cfg),
           "-o", str(out), "--no-plots"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    log = tmp_path / "killed.log"
    with open(log, "wb") as err:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err)
    journal = out / "journal.log"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_bytes().count(b'"op_code":6') >= 3:
            break  # op 6: a trial's state set (told) -- at least 3 trials finished
        time.sleep(0.05)
    assert proc.poll() is None, log.read_text()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    before = optuna.load_study(study_name="dobc-tune", storage=JournalStorage(
        JournalFileBackend(str(journal)))).get_trials()
    finished = {t.number: t.params for t in before if t.state.is_finished()}
    assert 3 <= len(finished) < 30
    # The same command again (in this process: what it resumes from is the killed one's files).
    done = runner.invoke(app, cmd[3:])
    assert done.exit_code == 0, done.output
    t = open_tune(out / "tune.h5").trials
    counted = [s for s in t["state"] if s != "interrupted"]
    assert len(counted) == 30
    for n, params in finished.items():  # kept as they were, not flown again
        i = list(t["number"]).index(n)
        assert t["param:design.Ro"][i] == params["design.Ro"]
    assert len(t["number"]) == len(set(t["number"]))
    assert math.isfinite(float(np.nanmin(t["objective_0"])))


def test_api_names():
    import dobc_cli

    assert dobc_cli.run_tune is run_tune and dobc_cli.open_tune is open_tune
    assert {"run_tune", "open_tune"} <= set(dobc_cli.__all__)


@pytest.mark.leaves_threads
def test_bad_scheduler_address_exit_2_nothing_written(tmp_path):
    pytest.importorskip("distributed")
    cfg = write(tmp_path, tune_data(trials=2))
    res = runner.invoke(app, ["tune", str(cfg), "-o", str(tmp_path / "o"), "--scheduler",
                              "nonsense://nowhere"])
    assert res.exit_code == 2 and "--scheduler nonsense://nowhere: cannot connect" in res.output
    assert not (tmp_path / "o").exists()


@pytest.mark.leaves_threads
@pytest.mark.xdist_group("dask")
def test_dask_local_cluster_gives_the_in_process_trials(tmp_path, dask_cluster):
    # The random sampler's trials do not depend on the order results come back in.
    sc, src = load(tmp_path, tune_data(trials=4, sampler="random", validation_seeds=None))
    ref = run_tune(sc, src, out_dir=tmp_path / "ref", plots=False)
    res = run_tune(sc, src, out_dir=tmp_path / "dask", plots=False,
                   scheduler=dask_cluster.scheduler_address)
    assert res.executor.startswith("dask") and res.n_trials == 4
    a = open_tune(tmp_path / "ref" / "tune.h5").trials
    b = open_tune(tmp_path / "dask" / "tune.h5").trials
    assert ref.n_trials == 4
    for k in ("param:design.Ro", "objective_0"):
        assert list(a[k]) == list(b[k])


def test_without_optuna_one_line_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna -> ImportError
    cfg = write(tmp_path, tune_data(trials=2))
    res = runner.invoke(app, ["tune", str(cfg), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert res.output.strip() == "error: dobc tune needs optuna: pip install 'dobc[tune]'"
    assert not (tmp_path / "o").exists()
