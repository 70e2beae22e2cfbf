"""The advisor: where the method or the model will mislead, predicted before flying.

Pure numerics on a validated :class:`~dobc_cli.scenario.Scenario` and its
:class:`~dobc_cli.design.Design`; no YAML, HDF5, plots or CLI. Every finding is a frozen
:class:`Finding` with a code, a severity (``warning`` or ``note``), a message and the numbers it
predicts. The loop analysed is :func:`dobc_cli.robustness.loop_system`: the TRUE plant
linearised at hover (and, for ``yaw-unstable``, at a yaw psi0) closed with the nominal design,

    z(i+1) = M z + Bv w + Bwind wind + Br r + Bn n,   e = Ce z - r,   u = Cu z,

so the separation principle is not assumed. The codes and their formulas (README, "Advisor"):

``steady-error``
    The steady-state response of that loop to the persistent inputs: the reference's modes
    (polynomial in t, sinusoids at the spiral's angular rate: read from the trajectory
    definition, valid from ``ramp_time`` on), the constant input disturbance (+ its step), the
    hover-thrust mismatch ``(m_n g_n - m g)`` and the mean wind through drag; on the nonlinear
    plant also the thrust's tilt loss ``-m g mean(phi^2 + theta^2) / 2`` (second order, with
    the steady tilt of the other modes) as a constant thrust disturbance. For an input
    ``s(i) = Re(z0^i sum_k s_k i^k)`` the particular solution ``z(i) = z0^i sum_k p_k i^k`` solves
    ``(z0 I - M) p_j = B s_j - z0 sum_{k>j} C(k, j) p_k`` (from the top degree down; the
    final-value theorem for z0 = 1, k = 0 and the steady-state sinusoidal gain for |z0| = 1);
    the prediction is the mean of ``e`` over the metrics' tail window.
``omega-detuned``
    The unit-circle roots ``e^{+-j theta}`` of D at ``theta / Ts`` [rad/s] against the
    reference's angular rate and the generating disturbance's frequency.
``d-roots``
    Roots of D with ``|z| > 1`` (an exponentially growing disturbance model) or repeated on
    the unit circle (polynomial growth, t^(k-1)).
``observer-gain``
    ``max |K_ob|`` and, per measured output j, the H2 gain to u: the rms of u [N, N m] for unit
    white noise on output j, ``sqrt(trace(Cu P Cu^T))`` with ``P = M P M^T + Bn_j Bn_j^T``.
``yaw-unstable``
    ``rho(M(psi0))`` over the yaws the reference visits and the stable |psi| range of the design.
``linear-validity``
    Largest tilt and torques of the noise-free linear loop's response against
    :data:`SMALL_ANGLE_LIMIT` and the rotors' attainable torque ``d_mm b_t omega_max^2``.
``margins``
    The loop broken at the plant input, per channel (the others closed) and all at once:
    gain, phase and (balanced, skew 0) disk margins on a frequency grid up to Nyquist.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .conventions import INPUT_NAMES, N_STATES, OUTPUT_NAMES, PHI, THETA
from .design import Design
from .margins import LoopFrequencyResponse, disk_margin, loop_at_input, siso_margins
from .robustness import LoopSystem, loop_system
from .scenario import Scenario

#: Severity of a finding that asks for attention, and of one that informs.
WARNING, NOTE = "warning", "note"
#: A steady error (tail mean or steady amplitude) above this is a warning [m, rad].
STEADY_ERROR_WARN = 1e-3
#: D and the reference's/disturbance's frequency disagree by more than this (relative) [-].
DETUNE_TOL = 1e-3
#: Observer gain warning thresholds: max |K_ob| [-, SI] and the H2 noise gain [N/m, N m/m].
KOB_WARN = 1e3
NOISE_GAIN_WARN = 1e3
#: Small-angle limit [rad]: sin(a)/a = 1 - a^2/6 is 2 % off at 0.35 rad (20 deg).
SMALL_ANGLE_LIMIT = 0.35


@dataclass(frozen=True)
class Finding:
    """One piece of advice.

    Attributes
    ----------
    code : str
        ``steady-error``, ``omega-detuned``, ``d-roots``, ``observer-gain``, ``yaw-unstable``,
        ``linear-validity`` or ``margins``.
    severity : str
        ``"warning"`` or ``"note"``.
    message : str
        One line for a human.
    predicted : Mapping
        The numbers the finding predicts (JSON-able: floats, None, str, lists, mappings).
    """

    code: str
    severity: str
    message: str
    predicted: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "predicted", MappingProxyType(dict(self.predicted)))

    def as_dict(self) -> dict:
        """Plain-dict form (``code, severity, message, predicted``), non-finite floats None."""
        return {"code": self.code, "severity": self.severity, "message": self.message,
                "predicted": _plain(self.predicted)}


def _plain(v):
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _axes(vals) -> dict[str, float]:
    return {a: float(v) for a, v in zip(OUTPUT_NAMES, vals, strict=True)}


# ------------------------------------------------------------------------------------------
# Steady-state response to persistent modes
# ------------------------------------------------------------------------------------------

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
    from .disturbance import companion, d_coefficients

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
    sys = loop_system(design, scenario.true_vehicle()) if sys is None else sys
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


# ------------------------------------------------------------------------------------------
# D, its frequencies and the observer
# ------------------------------------------------------------------------------------------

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
        from .disturbance import d_coefficients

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


# ------------------------------------------------------------------------------------------
# Yaw, linear validity
# ------------------------------------------------------------------------------------------

def _rho(design: Design, true, psi0: float) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(loop_system(design, true, psi0).M))))


def stable_yaw_range(design: Design, true, limit: float = math.pi) -> tuple[float, float]:
    """The interval of constant yaws psi0 around 0 where rho(M(psi0)) < 1 [rad] (clipped to
    +-limit; (nan, nan) if unstable at 0)."""
    if _rho(design, true, 0.0) >= 1:
        return math.nan, math.nan
    ends = []
    for sgn in (1.0, -1.0):
        step, lo, hi = 0.05, 0.0, None
        x = step
        while x <= limit + 1e-12:
            if _rho(design, true, sgn * x) >= 1:
                hi = x
                break
            lo = x
            x += step
        if hi is None:
            ends.append(sgn * limit)
            continue
        for _ in range(20):  # bisection to ~5e-8 rad
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _rho(design, true, sgn * mid) < 1 else (lo, mid)
        ends.append(sgn * lo)
    return ends[1], ends[0]


def yaw_unstable(scenario: Scenario, design: Design) -> Finding:
    """``yaw-unstable``: rho of the loop linearised at the yaws the reference visits."""
    from .trajectory import reference

    true = scenario.true_vehicle()
    t = np.linspace(0.0, scenario.duration, 401)
    ini = scenario.plant.initial_state
    psi_ref = reference(scenario.trajectory, t, start=np.array([*ini.position,
                                                                ini.attitude[2]]))[:, 3]
    lo_v, hi_v = float(psi_ref.min()), float(psi_ref.max())
    samples = np.unique(np.concatenate([np.linspace(lo_v, hi_v, 13), [ini.attitude[2]]]))
    rhos = np.array([_rho(design, true, float(p)) for p in samples])
    lo, hi = stable_yaw_range(design, true)
    pred = {"psi_visited": [lo_v, hi_v], "max_rho": float(rhos.max()),
            "psi_at_max_rho": float(samples[np.argmax(rhos)]), "stable_psi": [lo, hi]}
    rng = f"stable for psi0 in [{lo:.4g}, {hi:.4g}] rad"
    if rhos.max() < 1:
        return Finding("yaw-unstable", NOTE, f"the loop linearised at the yaws the reference "
                       f"visits ([{lo_v:.4g}, {hi_v:.4g}] rad) has rho <= {rhos.max():.5f}; "
                       f"this design is {rng}", pred)
    if scenario.controller.frame == "heading":
        # The heading frame takes the psi = 0 design to every yaw (README, "Heading").
        return Finding("yaw-unstable", NOTE, f"the reference's yaw reaches [{lo_v:.4g}, "
                       f"{hi_v:.4g}] rad; the world-frame design is {rng}, and "
                       "controller.frame: heading carries the psi = 0 design to these yaws",
                       pred)
    first = float(samples[np.argmax(rhos >= 1)])
    hidden = (" The linear plant is linearised at psi = 0 and hides this; the nonlinear plant "
              "will diverge (controller.frame: heading avoids it there)."
              if scenario.plant.model == "linear" else
              " controller.frame: heading carries the psi = 0 design to any yaw.")
    return Finding("yaw-unstable", WARNING,
                   f"the reference's yaw reaches [{lo_v:.4g}, {hi_v:.4g}] rad, but the loop "
                   f"(designed at psi = 0) is {rng}: at psi0 = {first:.4g} rad rho = "
                   f"{_rho(design, true, first):.5f} >= 1 (max {rhos.max():.5f}).{hidden}",
                   pred)


def linear_response(scenario: Scenario, sys: LoopSystem) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free response of the loop (the reference, constant disturbances incl. the step,
    thrust mismatch, mean wind) from the initial state: true states ``(N+1, 12)`` and control
    ``(N, 4)``. The noise-free counterpart of a linear-plant run without gusts."""
    from .trajectory import reference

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
    tilt = np.nanmax(np.abs(x[:, [PHI, THETA]]), axis=1)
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


# ------------------------------------------------------------------------------------------
# Margins at the plant input
# ------------------------------------------------------------------------------------------

def margins(scenario: Scenario, design: Design, sys: LoopSystem,
            resp: LoopFrequencyResponse | None = None) -> Finding:
    """``margins``: loop broken at the plant input, per channel and all at once."""
    resp = loop_at_input(sys, design.Ts) if resp is None else resp
    pred = {}
    for j, c in enumerate(INPUT_NAMES):
        pred[c] = siso_margins(resp.omega, resp.channel[j])
    # All inputs at once: unstructured balanced disk margin, 1 / max sigma_max(S - I/2).
    S = np.linalg.inv(np.eye(4) + resp.mimo)
    sv = np.linalg.svd(S - 0.5 * np.eye(4), compute_uv=False)[:, 0]
    pred["all"] = disk_margin(resp.omega, sv)
    worst = min(INPUT_NAMES, key=lambda c: pred[c]["disk_margin"])
    w = pred[worst]
    al = pred["all"]
    warn = al["disk_margin"] < 0.3 or any(pred[c]["disk_margin"] < 0.3 for c in INPUT_NAMES)
    per = ", ".join(f"{c} {pred[c]['disk_margin']:.3g}" for c in INPUT_NAMES)
    msg = (f"at the plant input, disk margins {per}; smallest on {worst}: "
           f"+-{w['disk_gm_db']:.3g} dB / +-{w['disk_pm_deg']:.3g} deg at {w['w_disk']:.3g} "
           f"rad/s (GM {w['gm_db']:.3g} dB at {w['w_gm']:.3g} rad/s, PM {w['pm_deg']:.3g} deg "
           f"at {w['w_pm']:.3g} rad/s); all inputs at once {al['disk_margin']:.3g} "
           f"(+-{al['disk_gm_db']:.3g} dB, +-{al['disk_pm_deg']:.3g} deg at "
           f"{al['w_disk']:.3g} rad/s)" + (" -- below 0.3: fragile" if warn else ""))
    return Finding("margins", WARNING if warn else NOTE, msg, pred)


# ------------------------------------------------------------------------------------------

def with_measured(findings: tuple[Finding, ...], max_tilt: float) -> tuple[Finding, ...]:
    """The findings with the measured largest tilt [rad] of a flight added to
    ``linear-validity`` (``predicted.measured_max_tilt`` and the message)."""
    out = []
    for f in findings:
        if f.code == "linear-validity" and math.isfinite(max_tilt):
            f = Finding(f.code, f.severity, f"{f.message}; measured in the run: max tilt "
                        f"{max_tilt:.3g} rad", {**f.predicted, "measured_max_tilt": max_tilt})
        out.append(f)
    return tuple(out)


def advise(scenario: Scenario, design: Design) -> tuple[Finding, ...]:
    """Every finding for a scenario and its design, warnings first (order otherwise fixed)."""
    sys = loop_system(design, scenario.true_vehicle())
    found = [steady_error(scenario, design, sys), omega_detuned(scenario, design),
             d_roots(design), observer_gain(design, sys), yaw_unstable(scenario, design),
             linear_validity(scenario, sys), margins(scenario, design, sys)]
    found = [f for f in found if f is not None]
    return tuple(sorted(found, key=lambda f: f.severity != WARNING))
