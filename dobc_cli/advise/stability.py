"""``stability`` and ``margins``: one verdict on the loop of the true plant, and the loop broken
at the plant input.

The verdict is the spectral radius rho of :func:`dobc_cli.robustness.scenario_loop` (the true
plant linearised at hover with ``sensors.delay`` samples of measurement delay and the rotors'
lag, closed with the
nominal design): stable iff ``rho < 1 - 1e-9`` (:data:`dobc_cli.design.STABILITY_MARGIN`), the
same test the design applies to its own eigenvalues; ``dobc validate``, ``dobc design`` and the
advisor print this one verdict (:func:`verdict`).
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import INPUT_NAMES
from ..design import STABILITY_MARGIN, Design
from ..robustness import LoopSystem, loop_system
from ..scenario import Scenario
from .finding import NOTE, WARNING, Finding
from .margins import LoopFrequencyResponse, disk_margin, loop_at_input, siso_margins


def spectral_radius(sys: LoopSystem) -> float:
    """rho(M) [-]."""
    return float(np.max(np.abs(np.linalg.eigvals(sys.M))))


def is_stable(rho: float) -> bool:
    """The one stability test: ``rho < 1 - 1e-9``."""
    return bool(rho < STABILITY_MARGIN)


def verdict(rho: float) -> str:
    """``"stable (rho 0.98020)"`` or ``"UNSTABLE (rho 1.00001 >= 1)"``."""
    if is_stable(rho):
        return f"stable (rho {rho:.5f})"
    return f"UNSTABLE (rho {rho:.5f} >= 1)"


def stability(scenario: Scenario, design: Design, sys: LoopSystem) -> Finding:
    """``stability``: the verdict on the loop of the true plant with the nominal design, and
    the same loop with a measurement delay one sample off the design model's."""
    rho = spectral_radius(sys)
    true = scenario.true_vehicle()
    lag = scenario.plant.motors.time_constant
    delay, model = scenario.sensors.delay, design.model_delay
    off = {}
    for dd in sorted({model - 1, model + 1} - {-1}):
        off[str(dd)] = spectral_radius(loop_system(design, true, delay=dd,
                                                   motor_lag=lag))
    pred = {"rho": rho, "stable": is_stable(rho), "sensors_delay": delay,
            "model_delay": model, "rho_at_delay": off}
    offs = ", ".join(f"{k} sample(s) {verdict(v)}" for k, v in off.items())
    msg = (f"the loop of the true plant (linearised at hover, {delay} sample(s) of measurement "
           f"delay) with the nominal design is {verdict(rho)}; with a delay one sample off the "
           f"design model's {model}: {offs}")
    # A warning when the loop as flown is unstable; a loop that one sample of timing error
    # would destabilise is reported here (a note) and counted in the margins' delay margin,
    # which warns when it is fragile.
    if is_stable(rho) and any(not is_stable(v) for v in off.values()):
        msg += " -- a one-sample timing error destabilises it (see the delay margin)"
    return Finding("stability", NOTE if is_stable(rho) else WARNING, msg, pred)


def delay_margin(pred: dict, Ts: float) -> float:
    """The smallest ``PM / w_pm`` over the channels [s]: the extra loop delay that would
    close the phase margin (inf when no channel crosses 0 dB)."""
    out = math.inf
    for c in INPUT_NAMES:
        pm, w = pred[c]["pm_deg"], pred[c]["w_pm"]
        if math.isfinite(pm) and math.isfinite(w) and w > 0:
            out = min(out, math.radians(max(pm, 0.0)) / w)
    return out


def margins(scenario: Scenario, design: Design, sys: LoopSystem,
            resp: LoopFrequencyResponse | None = None) -> Finding:
    """``margins``: loop broken at the plant input, per channel and all at once; the delay
    margin counts the loop as flown (the predictor form's sample is inside it)."""
    resp = loop_at_input(sys, design.Ts) if resp is None else resp
    pred = {}
    for j, c in enumerate(INPUT_NAMES):
        pred[c] = siso_margins(resp.omega, resp.channel[j])
    # All inputs at once: unstructured balanced disk margin, 1 / max sigma_max(S - I/2).
    S = np.linalg.inv(np.eye(4) + resp.mimo)
    sv = np.linalg.svd(S - 0.5 * np.eye(4), compute_uv=False)[:, 0]
    pred["all"] = disk_margin(resp.omega, sv)
    Ts = design.Ts
    dm = delay_margin(pred, Ts)
    form = design.options.form if design.options is not None else "predictor"
    pred.update(delay_margin_s=dm, delay_margin_samples=dm / Ts, form=form)
    worst = min(INPUT_NAMES, key=lambda c: pred[c]["disk_margin"])
    w = pred[worst]
    al = pred["all"]
    warn = al["disk_margin"] < 0.3 or any(pred[c]["disk_margin"] < 0.3 for c in INPUT_NAMES)
    per = ", ".join(f"{c} {pred[c]['disk_margin']:.3g}" for c in INPUT_NAMES)
    gm = w["gm_db"]
    gm_txt = ("no phase crossover" if not math.isfinite(gm) else
              f"GM {gm:.3g} dB at {w['w_gm']:.3g} rad/s, "
              + ("positive: the loop gain may grow by this much" if gm > 0 else
                 "negative: the loop goes unstable if its gain DROPS by this much"))
    pm_txt = ("no gain crossover" if not math.isfinite(w["pm_deg"]) else
              f"PM {w['pm_deg']:.3g} deg at {w['w_pm']:.3g} rad/s")
    dm_txt = ("no gain crossover, no delay margin" if not math.isfinite(dm) else
              f"delay margin {dm * 1e3:.3g} ms = {dm / Ts:.3g} samples beyond the loop as flown"
              + (" (the predictor form's one sample is already inside it)"
                 if form == "predictor" else " (current form)"))
    msg = (f"at the plant input, disk margins {per}; smallest on {worst}: "
           f"+-{w['disk_gm_db']:.3g} dB / +-{w['disk_pm_deg']:.3g} deg at {w['w_disk']:.3g} "
           f"rad/s ({gm_txt}; {pm_txt}); all inputs at once {al['disk_margin']:.3g} "
           f"(+-{al['disk_gm_db']:.3g} dB, +-{al['disk_pm_deg']:.3g} deg at "
           f"{al['w_disk']:.3g} rad/s); {dm_txt}" + (" -- below 0.3: fragile" if warn else ""))
    return Finding("margins", WARNING if warn else NOTE, msg, pred)
