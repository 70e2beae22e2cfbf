"""``plausibility``: values that are allowed but are probably a unit slip (warnings, not
refusals)."""

from __future__ import annotations

import math

from ..scenario import Scenario
from .finding import WARNING, Finding

#: True / design-model ratio beyond which a mass or inertia is implausible [-].
RATIO_WARN = 10.0


def plausibility(scenario: Scenario) -> Finding | None:
    """``plausibility``: true mass or inertia beyond 10x (or below 1/10 of) the design
    model's, a fixed yaw or yaw rate beyond 2 pi, a rate that reads as rad/s where
    rad/sample is meant (controller.omega_d); None when nothing looks off."""
    nom, true = scenario.design.model, scenario.true_vehicle()
    bits, pred = [], {}
    r = true.mass / nom.mass
    if not 1 / RATIO_WARN <= r <= RATIO_WARN:
        bits.append(f"the true mass {true.mass:g} kg is {r:.3g} x the design model's "
                    f"{nom.mass:g} kg (grams given as kg?)")
        pred["mass_ratio"] = r
    ri = max(t / n for t, n in zip(true.inertia, nom.inertia, strict=True))
    ri_lo = min(t / n for t, n in zip(true.inertia, nom.inertia, strict=True))
    if ri > RATIO_WARN or ri_lo < 1 / RATIO_WARN:
        bad = ri if ri > RATIO_WARN else ri_lo
        bits.append(f"a true moment of inertia is {bad:.3g} x the design model's")
        pred["inertia_ratio"] = bad
    tr = scenario.trajectory
    yaw = getattr(tr, "yaw", None)
    if isinstance(yaw, (int, float)) and abs(yaw) > 2 * math.pi:
        bits.append(f"trajectory.yaw {yaw:g} rad is beyond 2 pi (degrees given as rad?)")
        pred["yaw"] = float(yaw)
    elif yaw is not None and not isinstance(yaw, (int, float)) and \
            abs(getattr(yaw, "value", 0.0) or 0.0) > 2 * math.pi:
        what = "yaw rate" if yaw.mode == "rate" else "yaw"
        unit = "rad/s" if yaw.mode == "rate" else "rad"
        bits.append(f"the {what} {yaw.value:g} {unit} is beyond 2 pi (degrees given?)")
        pred["yaw"] = float(yaw.value)
    rate = getattr(tr, "yaw_rate", 0.0) or 0.0
    if abs(rate) > 2 * math.pi:
        bits.append(f"trajectory.yaw_rate {rate:g} rad/s is beyond 2 pi rad/s (degrees?)")
        pred["yaw_rate"] = float(rate)
    Ts = scenario.design.Ts
    wd = scenario.controller.omega_d
    ang = getattr(tr, "angular_rate", None)
    if ang and abs(wd - abs(ang)) < 1e-9 * abs(ang) and abs(abs(ang) * Ts - wd) > 1e-9:
        bits.append(f"controller.omega_d {wd:g} rad/sample equals the trajectory's angular "
                    f"rate {ang:g} rad/s: omega_d is per sample, the rate in rad/s is "
                    f"{abs(ang) * Ts:.4g} rad/sample at Ts {Ts:g} s (or use "
                    "controller.omega_d_rad_s)")
        pred["omega_d"] = wd
    for where, w in (("controller.omega_d", wd), ("disturbance.omega_d",
                                                 scenario.disturbance.omega_d)):
        if w is not None and w > 1.0 and "omega_d" not in pred:
            bits.append(f"{where} {w:g} rad/sample is {w / Ts:.4g} rad/s at Ts {Ts:g} s, a "
                        f"period of {2 * math.pi / w:.3g} samples: a rate in rad/s where "
                        "rad/sample is meant?")
            pred["omega_d"] = w
    if not bits:
        return None
    return Finding("plausibility", WARNING, "; ".join(bits) + " -- allowed, but check the "
                   "units", pred)
