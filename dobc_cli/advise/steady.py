"""``steady-error``: the steady-state response of the loop to its persistent inputs."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..conventions import N_STATES, OUTPUT_NAMES, PHI, THETA
from ..design import Design
from ..robustness import LoopSystem, scenario_loop
from ..scenario import Scenario
from .dmodel import unit_circle_roots
from .finding import NOTE, STEADY_ERROR_WARN, WARNING, Finding, _axes


@dataclass(frozen=True)
class Mode:
    """A persistent input ``s(i) = Re(z0^i sum_k coeffs[k] i^k)`` into one input of the loop.

    ``inp`` is ``"r"`` (reference, 4), ``"w"`` (plant input, 4) or ``"wind"`` (3); ``source``
    names it in messages.
    """

    z0: complex
    coeffs: tuple
    inp: str
    source: str


def reference_modes(scenario: Scenario) -> list[Mode]:
    """The reference's modes from its definition (valid from ``ramp_time`` on), time in
    samples (``t = i Ts``)."""
    tr = scenario.trajectory
    Ts = scenario.design.Ts
    z1: list[np.ndarray] = [np.zeros(4, complex), np.zeros(4, complex)]  # z0 = 1: const, i
    modes: list[Mode] = []
    kind = tr.type
    if kind == "file":
        return []  # samples, no modes known
    if kind == "hover":
        z1[0][:3] = tr.position
    elif kind == "line":
        z1[0][:3] = tr.start
        z1[1][:3] = np.asarray(tr.velocity) * Ts
    elif kind == "waypoints":
        z1[0][:3] = tr.points[-1]  # it comes to rest at the last point
    elif kind == "figure8":
        z1[0][:3] = tr.centre
        z1[1][2] = tr.climb_rate * Ts
        w = 2.0 * np.pi / tr.period
        # x = a sin(w t) = Re(-j a e^{jwt}), y = (b/2) sin(2 w t) = Re(-j b/2 e^{j2wt})
        for rate, c in ((w, np.array([-1j * tr.size[0], 0, 0, 0], complex)),
                        (2 * w, np.array([0, -0.5j * tr.size[1], 0, 0], complex))):
            modes.append(Mode(complex(np.exp(1j * rate * Ts)), (c,), "r",
                              f"the figure eight's {rate:.3g} rad/s component"))
    else:
        z1[0][:3] = tr.centre
        z1[1][2] = tr.climb_rate * Ts
        r0 = tr.radius if kind == "spiral" else tr.initial_radius
        growth = 0.0 if kind == "spiral" else tr.growth_rate
        # x = R(t) cos(w t) = Re(R e^{jwt}), y = R(t) sin(w t) = Re(-j R e^{jwt})
        c0 = np.array([r0, -1j * r0, 0, 0], complex)
        c1 = np.array([growth, -1j * growth, 0, 0], complex) * Ts
        modes.append(Mode(complex(np.exp(1j * tr.angular_rate * Ts)), (c0, c1), "r",
                          f"the {kind}'s turn at {tr.angular_rate:g} rad/s"
                          + (" with growing radius" if growth else "")))
    yaw = tr.yaw
    if isinstance(yaw, (int, float)):
        z1[0][3], z1[1][3] = yaw, tr.yaw_rate * Ts
    elif yaw.mode == "fixed":
        z1[0][3] = yaw.value
    elif yaw.mode == "rate":
        z1[0][3], z1[1][3] = yaw.initial, yaw.value * Ts
    # face_velocity: the heading follows the path (no closed-form mode here).
    polys = []
    if np.any(z1[1][:3] != 0):
        polys.append("a constant velocity (ramp)")
    if z1[1][3] != 0:
        polys.append("a yaw rate")
    modes.append(Mode(1.0 + 0j, tuple(z1), "r",
                      " and ".join(polys) if polys else "the reference's offset"))
    return modes


def disturbance_modes(scenario: Scenario) -> list[Mode]:
    """Constant plant-input and wind modes: constant disturbance (+ step), hover-thrust
    mismatch, mean wind."""
    nom, true = scenario.design.model, scenario.true_vehicle()
    dist = scenario.disturbance
    modes = []
    const = np.asarray(dist.constant, float) + (np.asarray(dist.step.value, float)
                                                if dist.step is not None else 0.0)
    if np.any(const != 0):
        modes.append(Mode(1.0 + 0j, (const.astype(complex),), "w",
                          "the constant input disturbance"))
    dT = nom.mass * nom.g - true.mass * true.g
    if dT != 0:
        modes.append(Mode(1.0 + 0j, (np.array([dT, 0, 0, 0], complex),), "w",
                          f"the hover-thrust mismatch (m_n g_n - m g) = {dT:.4g} N"))
    if scenario.wind.enabled and any(scenario.wind.mean):
        modes.append(Mode(1.0 + 0j, (np.asarray(scenario.wind.mean, complex),), "wind",
                          "the mean wind through drag"))
    return modes


def particular_solution(M: np.ndarray, z0: complex, b: list[np.ndarray]) -> list[np.ndarray]:
    """Coefficients ``p_k`` of the steady-state ``z(i) = z0^i sum_k p_k i^k`` of
    ``z(i+1) = M z(i) + z0^i sum_k b_k i^k`` (requires z0 not an eigenvalue of M)."""
    n = M.shape[0]
    K = len(b) - 1
    p: list[np.ndarray] = [np.zeros(n, complex)] * (K + 1)
    lhs = z0 * np.eye(n) - M
    for j in range(K, -1, -1):
        rhs = np.asarray(b[j], complex).copy()
        for k in range(j + 1, K + 1):
            rhs -= z0 * math.comb(k, j) * p[k]
        p[j] = np.linalg.solve(lhs, rhs)
    return p


def steady_signals(sys: LoopSystem, mode: Mode, i: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state tracking error ``(len(i), 4)`` and true plant state ``(len(i), 12)`` caused
    by one mode."""
    B = {"r": sys.Br, "w": sys.Bv, "wind": sys.Bwind}[mode.inp]
    p = particular_solution(sys.M, mode.z0, [B @ c for c in mode.coeffs])
    i = np.asarray(i, float)
    zi = mode.z0 ** i
    e = np.zeros((i.size, 4), complex)
    x = np.zeros((i.size, N_STATES), complex)
    for k, (pk, ck) in enumerate(zip(p, mode.coeffs, strict=True)):
        ek = sys.Ce @ pk - (ck if mode.inp == "r" else 0.0)
        e += np.outer(zi * i**k, ek)
        x += np.outer(zi * i**k, pk[:N_STATES])
    return e.real, x.real


def random_tail_std(scenario: Scenario, sys: LoopSystem) -> np.ndarray:
    """Standard deviation over realisations [m, rad] of the tail mean of e caused by the random
    part of the input disturbance, ``v = z^-1 eps / D_gen``, eps white with
    ``disturbance.intensity`` per channel (the gusts are not included).

    The tail mean is ``sum_k H_k eps(k)`` with ``H_k = (1/L) sum_{i in tail, i > k} h(i - k)``
    and h the impulse response from eps to e (generator, then the loop), so its variance is
    ``sum_c sigma_c^2 sum_k H_k^2``.
    """
    from ..disturbance import companion, d_coefficients

    dist, ctl = scenario.disturbance, scenario.controller
    sig = np.asarray(dist.intensity, float)
    if not np.any(sig):
        return np.zeros(4)
    gen = dist.model if dist.model is not None else ctl.disturbance_model
    omega = dist.omega_d if dist.omega_d is not None else ctl.omega_d
    Adis, Beps, Ceps = companion(d_coefficients(gen, omega), 1)
    n = scenario.design.n_steps
    i = tail_samples(scenario)
    if not i.size:
        return np.zeros(4)
    i0, L = int(i[0]), i.size
    var = np.zeros(4)
    ng = Adis.shape[0]
    for c in np.nonzero(sig)[0]:
        nz = sys.M.shape[0]
        A = np.zeros((nz + ng, nz + ng))
        A[:nz, :nz] = sys.M
        A[:nz, nz:] = np.outer(sys.Bv[:, c], Ceps[0])
        A[nz:, nz:] = Adis
        s = np.zeros(nz + ng)
        s[nz:] = Beps[:, 0]
        h = np.zeros((n + 1, 4))  # h[j]: e at lag j after a unit eps; h[0] = 0
        with np.errstate(over="ignore", invalid="ignore"):
            for j in range(1, n + 1):
                h[j] = sys.Ce @ s[:nz]
                s = A @ s
            # (A growing generator, a root of D outside the unit circle, overflows: inf.)
            cs = np.cumsum(h, axis=0)
            k = np.arange(n)
            lo = np.maximum(i0 - k, 1) - 1
            H = (cs[n - k] - cs[lo]) / L
            H[n - k < np.maximum(i0 - k, 1)] = 0.0
            var += sig[c] ** 2 * np.sum(H**2, axis=0)
    return np.where(np.isfinite(var), np.sqrt(np.abs(var)), np.inf)


def tail_samples(scenario: Scenario) -> np.ndarray:
    """Sample indices of the metrics' tail window (as :mod:`dobc_cli.metrics` selects them)."""
    n, Ts = scenario.design.n_steps, scenario.design.Ts
    ts = scenario.metrics.tail_start
    ts = 0.5 * scenario.duration if ts is None else ts
    i = np.arange(n + 1)
    return i[i * Ts >= ts - 1e-12]


def steady_error(scenario: Scenario, design: Design, sys: LoopSystem | None = None) -> Finding:
    """``steady-error``: predicted tail-mean tracking error per output [m, rad]."""
    sys = scenario_loop(design, scenario) if sys is None else sys
    rho = float(np.max(np.abs(np.linalg.eigvals(sys.M))))
    if not rho < 1.0:
        return Finding("steady-error", WARNING, f"no steady state: the loop of the true plant "
                       f"with the nominal design is unstable (spectral radius {rho:.5f} >= 1)",
                       {"x": None, "y": None, "z": None, "psi": None, "rho": rho})
    i = tail_samples(scenario)
    total = np.zeros((i.size, 4))
    tilt = np.zeros((i.size, 2))
    contrib = {}

    def add(mode: Mode) -> None:
        nonlocal total, tilt
        e, x = steady_signals(sys, mode, i)
        total += e
        tilt += x[:, [PHI, THETA]]
        mean, amp = e.mean(axis=0), np.abs(e).max(axis=0)
        if np.max(amp) > 1e-6:
            contrib[mode.source] = (mean, amp)

    for mode in reference_modes(scenario) + disturbance_modes(scenario):
        add(mode)
    if scenario.plant.model == "nonlinear" and i.size:
        # Second order in the tilt: the thrust's vertical part is T cos(phi) cos(theta)
        # ~ m g (1 - (phi^2 + theta^2) / 2), a constant loss while the vehicle stays tilted
        # (e.g. circling), which is a constant thrust disturbance for the loop.
        tv = scenario.true_vehicle()
        loss = -0.5 * tv.mass * tv.g * float(np.mean(np.sum(tilt**2, axis=1)))
        if loss != 0.0:
            add(Mode(1.0 + 0j, (np.array([loss, 0, 0, 0], complex),), "w",
                     f"the thrust's tilt loss on the nonlinear plant ({loss:.3g} N, second "
                     "order)"))
    mean, amp = total.mean(axis=0), np.abs(total).max(axis=0)
    mean[np.abs(mean) < 1e-12] = 0.0  # rounding residue of exactly rejected modes
    amp[amp < 1e-12] = 0.0
    # How much of the initial transient is left at the start of the tail window.
    left = rho ** float(i[0]) if i.size else 1.0
    worst = int(np.argmax(np.maximum(np.abs(mean), amp)))
    big = max(np.max(np.abs(mean)), np.max(amp)) > STEADY_ERROR_WARN
    causes = sorted(contrib.items(), key=lambda kv: -np.max(kv[1][1]))
    why = "; ".join(f"{src} (" + ", ".join(
        f"{a} {m:+.4g}" + (f" mean, {am:.3g} amplitude" if am > 1.01 * abs(m) + 1e-6 else "")
        for a, m, am in zip(OUTPUT_NAMES, mu, amp_c, strict=True) if am > 1e-6) + ")"
        for src, (mu, amp_c) in causes[:3])
    unit = "rad" if worst == 3 else "m"
    msg = (f"steady error (tail mean) x {mean[0]:+.4g} m, y {mean[1]:+.4g} m, "
           f"z {mean[2]:+.4g} m, psi {mean[3]:+.4g} rad, largest steady amplitude "
           f"{amp[worst]:.4g} {unit} ({OUTPUT_NAMES[worst]})"
           + (f"; from {why}" if why else "; the persistent inputs leave none")
           + f"; {_d_text(design)}")
    if left > 0.02:
        msg += (f"; the transient (rho {rho:.5f}) is still {left:.1%} at the tail start, so the "
                "simulated tail also holds transient")
    rstd = random_tail_std(scenario, sys)
    rstd[rstd < 1e-12] = 0.0
    if any(scenario.disturbance.intensity):
        msg += ("; the random input disturbance (disturbance.intensity) adds a tail mean of "
                f"std x {rstd[0]:.2g}, y {rstd[1]:.2g}, z {rstd[2]:.2g} m over realisations")
    pred = _axes(mean)
    pred.update(amplitude=_axes(amp), rho=rho, transient_left=left, random_std=_axes(rstd),
                contributions={src: _axes(mu) for src, (mu, _) in contrib.items()})
    return Finding("steady-error", WARNING if big else NOTE, msg, pred)


def _d_text(design: Design) -> str:
    d1 = float(np.sum(design.D))
    roots = unit_circle_roots(design.D)
    txt = ", ".join(("z = 1" if a < 1e-9 else f"{a / design.Ts:.4g} rad/s")
                    + (f" (x{m})" if m > 1 else "") for a, m in roots)
    return (f"D's unit-circle roots: {txt or 'none'}" + ("" if abs(d1) < 1e-12 else
            f"; D(1) = {d1:.4g} != 0, so a constant input is not rejected"))

