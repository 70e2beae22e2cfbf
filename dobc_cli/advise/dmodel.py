"""The disturbance model D and the observer: ``omega-detuned``, ``d-roots``, ``observer-gain``."""

from __future__ import annotations

import math

import numpy as np

from ..conventions import INPUT_NAMES, OUTPUT_NAMES
from ..design import Design
from ..robustness import LoopSystem
from ..scenario import Scenario
from .finding import DETUNE_TOL, KOB_WARN, NOISE_GAIN_WARN, NOTE, WARNING, Finding


def unit_circle_roots(d: np.ndarray, tol: float = 1e-6) -> list[tuple[float, int]]:
    """(angle [rad/sample] >= 0, multiplicity) of D's roots on the unit circle (a conjugate
    pair counts once)."""
    roots = np.roots(d)
    on = [z for z in roots if abs(abs(z) - 1.0) < 1e-6]
    out: list[tuple[float, int]] = []
    for z in on:
        ang = abs(float(np.angle(z)))
        for k, (a, m) in enumerate(out):
            if abs(a - ang) < 1e-3:
                out[k] = (a, m + 1)
                break
        else:
            out.append((ang, 1))
    # Conjugate pairs count once.
    return [(a, m if a < tol or abs(a - math.pi) < tol else m // 2) for a, m in out]


def omega_detuned(scenario: Scenario, design: Design) -> Finding | None:
    """``omega-detuned``: D's unit-circle frequencies vs the reference's angular rate and the
    generating disturbance's frequency; None when D has no sinusoidal root."""
    Ts = scenario.design.Ts
    sines = [a for a, _ in unit_circle_roots(design.D) if a > 1e-9]
    if not sines:
        return None
    targets = {}
    tr = scenario.trajectory
    if tr.type in ("spiral", "conic") and tr.angular_rate != 0:
        targets["the reference's angular rate"] = abs(tr.angular_rate)
    dist = scenario.disturbance
    ctl = scenario.controller
    gen = dist.model if dist.model is not None else ctl.disturbance_model
    if any(dist.intensity):
        from ..disturbance import d_coefficients

        omega = dist.omega_d if dist.omega_d is not None else ctl.omega_d
        for a, _ in unit_circle_roots(d_coefficients(gen, omega)):
            if a > 1e-9:
                targets["the disturbance's frequency"] = a / Ts
    d_w = [a / Ts for a in sines]
    pred = {"omega_d_rad_per_sample": sines, "omega_d_rad_s": d_w, "targets_rad_s": targets}
    off = [(name, w) for name, w in targets.items()
           if min(abs(x - w) for x in d_w) > DETUNE_TOL * w]
    if not off:
        msg = (f"D's sinusoidal root at {sines[0]:.4g} rad/sample = {d_w[0]:.4g} rad/s at Ts "
               f"{Ts:g} s" + (f" matches {', '.join(targets)}" if targets else
                              " (no sinusoid in the reference or the disturbance)"))
        return Finding("omega-detuned", NOTE, msg, pred)
    w = off[0][1]  # the reference's rate first, then the disturbance's
    sugg = w * Ts
    pred["suggested_omega_d"] = sugg
    where = "; ".join(f"{n} is {x:.4g} rad/s" for n, x in off)
    msg = (f"D's sinusoidal root is at {sines[0]:.4g} rad/sample = {d_w[0]:.4g} rad/s at Ts "
           f"{Ts:g} s, but {where}: D is detuned (omega_d is per sample: changing "
           f"design.Ts moves it); use controller.omega_d {sugg:.6g} (or controller."
           f"omega_d_rad_s {w:.6g})")
    return Finding("omega-detuned", WARNING, msg, pred)


def d_roots(design: Design) -> Finding:
    """``d-roots``: roots of D outside, on or repeated on the unit circle and what they model."""
    roots = np.roots(design.D)
    mags = np.abs(roots)
    Ts = design.Ts
    outside = roots[mags > 1 + 1e-9]
    rep = [(a, m) for a, m in unit_circle_roots(design.D) if m > 1]
    pred = {"roots_abs": sorted(float(m) for m in mags), "max_abs": float(mags.max()),
            "growth_per_s": float(math.log(mags.max()) / Ts) if mags.max() > 1 else 0.0}
    bits = []
    if outside.size:
        z = outside[np.argmax(np.abs(outside))]
        bits.append(f"a root at |z| = {abs(z):.4g} outside the unit circle models a "
                    f"disturbance growing by {abs(z):.4g} per sample (e^{math.log(abs(z)) / Ts:.3g}"
                    " t): a generator with this D diverges, and an observer built on it is "
                    "fragile")
    for a, m in rep:
        what = "a constant" if a < 1e-9 else f"a sinusoid at {a / Ts:.4g} rad/s"
        bits.append(f"a root of multiplicity {m} at angle {a:.4g} rad/sample models {what} "
                    f"times t^{m - 1}")
    if not bits:
        unit = unit_circle_roots(design.D)
        txt = ", ".join(("z = 1 (a constant)" if a < 1e-9 else
                         f"e^(+-j {a:.4g}) (a sinusoid at {a / Ts:.4g} rad/s)") for a, _ in unit)
        return Finding("d-roots", NOTE, "D's roots are simple and on or inside the unit circle"
                       + (f": {txt}" if txt else ""), pred)
    return Finding("d-roots", WARNING if outside.size else NOTE, "; ".join(bits), pred)


def observer_gain(design: Design, sys: LoopSystem) -> Finding:
    """``observer-gain``: max |K_ob| and the H2 gain from white noise on each output to u."""
    from scipy.linalg import solve_discrete_lyapunov

    kmax = float(np.abs(design.Kob).max())
    rho = float(np.max(np.abs(np.linalg.eigvals(sys.M))))
    gains = {}
    for j, name in enumerate(OUTPUT_NAMES):
        if rho < 1:
            b = sys.Bn[:, j:j + 1]
            P = solve_discrete_lyapunov(sys.M, b @ b.T)
            cov = sys.Cu @ P @ sys.Cu.T
            gains[name] = {"total": float(math.sqrt(max(np.trace(cov), 0.0))),
                           **{c: float(math.sqrt(max(cov[k, k], 0.0)))
                              for k, c in enumerate(INPUT_NAMES)}}
        else:
            gains[name] = {"total": math.inf}
    worst = max(gains, key=lambda k: gains[k]["total"])
    g = gains[worst]["total"]
    warn = kmax > KOB_WARN or g > NOISE_GAIN_WARN
    unit = "N m/rad" if worst == "psi" else "N/m"
    msg = (f"max |K_ob| = {kmax:.4g}; unit white noise on the measured {worst} gives rms u "
           f"{g:.4g} ({unit}, all inputs; H2 norm of the loop)"
           + (f" -- above {KOB_WARN:g}: measurement noise will be amplified" if warn else ""))
    return Finding("observer-gain", WARNING if warn else NOTE, msg,
                   {"max_abs_Kob": kmax, "noise_gain": gains})

