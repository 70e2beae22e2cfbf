"""Attitude findings: ``yaw-unstable`` and ``linear-validity``."""

from __future__ import annotations

import math

import numpy as np

from ..conventions import N_STATES, PHI, THETA
from ..design import STABILITY_MARGIN, Design
from ..robustness import LoopSystem, loop_system
from ..scenario import Scenario
from .finding import NOTE, SMALL_ANGLE_LIMIT, WARNING, Finding


def _rho(design: Design, true, psi0: float, delay: int = 0, lag: float = 0.0) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(loop_system(design, true, psi0, delay,
                                                             lag).M))))


def _unstable(rho: float) -> bool:
    return not rho < STABILITY_MARGIN


def stable_yaw_range(design: Design, true, limit: float = math.pi, delay: int = 0,
                     lag: float = 0.0) -> tuple[float, float]:
    """The interval of constant yaws psi0 around 0 where rho(M(psi0)) < 1 [rad] (clipped to
    +-limit; (nan, nan) if unstable at 0)."""
    if _unstable(_rho(design, true, 0.0, delay, lag)):
        return math.nan, math.nan
    ends = []
    for sgn in (1.0, -1.0):
        step, lo, hi = 0.05, 0.0, None
        x = step
        while x <= limit + 1e-12:
            if _unstable(_rho(design, true, sgn * x, delay, lag)):
                hi = x
                break
            lo = x
            x += step
        if hi is None:
            ends.append(sgn * limit)
            continue
        for _ in range(20):  # bisection to ~5e-8 rad
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if _unstable(_rho(design, true, sgn * mid, delay, lag)) \
                else (mid, hi)
        ends.append(sgn * lo)
    return ends[1], ends[0]


def yaw_unstable(scenario: Scenario, design: Design) -> Finding:
    """``yaw-unstable``: rho of the loop linearised at the yaws the reference visits."""
    from ..trajectory import reference

    true = scenario.true_vehicle()
    t = np.linspace(0.0, scenario.duration, 401)
    ini = scenario.plant.initial_state
    psi_ref = reference(scenario.trajectory, t, start=np.array([*ini.position,
                                                                ini.attitude[2]]))[:, 3]
    lo_v, hi_v = float(psi_ref.min()), float(psi_ref.max())
    samples = np.unique(np.concatenate([np.linspace(lo_v, hi_v, 13), [ini.attitude[2]]]))
    delay, lag = scenario.sensors.delay, scenario.plant.motors.time_constant
    rhos = np.array([_rho(design, true, float(p), delay, lag) for p in samples])
    lo, hi = stable_yaw_range(design, true, delay=delay, lag=lag)
    pred = {"psi_visited": [lo_v, hi_v], "max_rho": float(rhos.max()),
            "psi_at_max_rho": float(samples[np.argmax(rhos)]),
            "stable_psi": None if math.isnan(lo) else [lo, hi]}
    rng = (f"unstable already at psi0 = 0 (rho {_rho(design, true, 0.0, delay, lag):.5f} >= 1), so "
           "no yaw range is stable" if math.isnan(lo) else
           f"stable for psi0 in [{lo:.4g}, {hi:.4g}] rad")
    if not _unstable(float(rhos.max())):
        return Finding("yaw-unstable", NOTE, f"the loop linearised at the yaws the reference "
                       f"visits ([{lo_v:.4g}, {hi_v:.4g}] rad) has rho <= {rhos.max():.5f}; "
                       f"this design is {rng}", pred)
    if scenario.controller.frame == "heading":
        # The heading frame takes the psi = 0 design to every yaw (README, "Heading").
        return Finding("yaw-unstable", NOTE, f"the reference's yaw reaches [{lo_v:.4g}, "
                       f"{hi_v:.4g}] rad; the world-frame design is {rng}, and "
                       "controller.frame: heading carries the psi = 0 design to these yaws",
                       pred)
    if math.isnan(lo):
        return Finding("yaw-unstable", WARNING, f"the loop (designed at psi = 0) is {rng}; "
                       "see the stability finding", pred)
    first = float(samples[np.argmax(~(rhos < STABILITY_MARGIN))])
    hidden = (" The linear plant is linearised at psi = 0 and hides this; the nonlinear plant "
              "will diverge (controller.frame: heading avoids it there)."
              if scenario.plant.model == "linear" else
              " controller.frame: heading carries the psi = 0 design to any yaw.")
    return Finding("yaw-unstable", WARNING,
                   f"the reference's yaw reaches [{lo_v:.4g}, {hi_v:.4g}] rad, but the loop "
                   f"(designed at psi = 0) is {rng}: at psi0 = {first:.4g} rad rho = "
                   f"{_rho(design, true, first, delay, lag):.5f} >= 1 (max {rhos.max():.5f})."
                   f"{hidden}",
                   pred)


def linear_response(scenario: Scenario, sys: LoopSystem) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free response of the loop (the reference, constant disturbances incl. the step,
    thrust mismatch, mean wind) from the initial state: true states ``(N+1, 12)`` and control
    ``(N, 4)``. The noise-free counterpart of a linear-plant run without gusts."""
    from ..trajectory import reference

    dsg = scenario.design
    n, Ts = dsg.n_steps, dsg.Ts
    ini = scenario.plant.initial_state
    t = np.arange(n + 1) * Ts
    r = reference(scenario.trajectory, t, start=np.array([*ini.position, ini.attitude[2]]))
    dist = scenario.disturbance
    nom, true = dsg.model, scenario.true_vehicle()
    w = np.tile(np.asarray(dist.constant, float), (n, 1))
    w[:, 0] += nom.mass * nom.g - true.mass * true.g
    if dist.step is not None:
        w[t[:-1] >= dist.step.time - 1e-12] += np.asarray(dist.step.value, float)
    wind = np.asarray(scenario.wind.mean, float) if scenario.wind.enabled else np.zeros(3)
    exo = w @ sys.Bv.T + r[:-1] @ sys.Br.T + sys.Bwind @ wind
    z = np.zeros((n + 1, sys.M.shape[0]))
    z[0, :N_STATES] = ini.vector()
    MT = sys.M.T
    for i in range(n):
        z[i + 1] = z[i] @ MT + exo[i]
        if not np.all(np.isfinite(z[i + 1])) or np.abs(z[i + 1]).max() > 1e12:
            z[i + 2:] = np.nan
            break
    return z[:, :N_STATES], z[:-1] @ sys.Cu.T


def linear_validity(scenario: Scenario, sys: LoopSystem) -> Finding:
    """``linear-validity``: the largest tilt and torques of the noise-free linear response
    against the small-angle limit and the rotors' attainable torques."""
    x, u = linear_response(scenario, sys)
    Ts = scenario.design.Ts
    tilt = np.abs(x[:, [PHI, THETA]]).max(axis=1)  # NaN after a divergence, no warning
    k = int(np.nanargmax(tilt))
    rot = scenario.plant.rotors
    tau_max = rot.d_mm * rot.b_t * rot.omega_max ** 2
    yaw_max = 2 * rot.k_d * rot.omega_max ** 2
    torque = np.nanmax(np.abs(u[:, 1:3]))  # tau_phi, tau_theta
    tau_psi = np.nanmax(np.abs(u[:, 3]))
    pred = {"max_tilt": float(tilt[k]), "at_time": float(k * Ts),
            "max_torque_roll_pitch": float(torque), "max_torque_yaw": float(tau_psi),
            "small_angle_limit": SMALL_ANGLE_LIMIT, "attainable_torque_roll_pitch": tau_max,
            "attainable_torque_yaw": yaw_max}
    over = []
    if tilt[k] > SMALL_ANGLE_LIMIT:
        over.append(f"tilt {tilt[k]:.3g} rad ({math.degrees(tilt[k]):.0f} deg) at t = "
                    f"{k * Ts:.3g} s > the small-angle limit {SMALL_ANGLE_LIMIT} rad")
    if torque > tau_max:
        over.append(f"roll/pitch torque {torque:.3g} N m > {tau_max:.3g} N m the rotors "
                    "can give")
    if tau_psi > yaw_max:
        over.append(f"yaw torque {tau_psi:.3g} N m > {yaw_max:.3g} N m")
    base = (f"the linear loop's largest tilt is {tilt[k]:.3g} rad at t = {k * Ts:.3g} s, "
            f"torque {torque:.3g} N m (roll/pitch), {tau_psi:.3g} N m (yaw)")
    if not over:
        return Finding("linear-validity", NOTE, base + f": within the small-angle limit "
                       f"{SMALL_ANGLE_LIMIT} rad and the rotors' {tau_max:.3g} N m", pred)
    tail = (": the linear plant flies this, the nonlinear plant (or real rotors) would not fly "
            "it the same way" if scenario.plant.model == "linear" else
            ": the linear design model is inaccurate here")
    return Finding("linear-validity", WARNING, "; ".join(over) + tail, pred)

