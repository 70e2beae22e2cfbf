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
    gain, phase and (balanced, skew 0) disk margins on a frequency grid up to Nyquist, the
    gain margin's sign explained, the delay margin ``min PM / w_pm``.
``stability``
    One verdict, ``rho < 1 - 1e-9``, for validate, design and advise; rho for a measurement
    delay one sample off the design model's (:mod:`.stability`).
``tilt-unstable``
    The largest static tilt with rho < 1 on the nonlinear plant's linearisation against the
    tilt the reference and the mean wind need (:mod:`.tilt`).
``plausibility``
    Probable unit slips: mass or inertia beyond 10x the design model's, yaw beyond 2 pi, an
    omega_d that reads as rad/s (:mod:`.plausibility`).

The loop includes ``sensors.delay`` samples of measurement delay and the rotors' lag.

May import: the foundations, the scenario and the flat numerics (design, robustness,
disturbance, trajectory) and :mod:`dobc_cli.core.dynamics`; never the writers, the
orchestration or the command line.
"""

from __future__ import annotations

import math

from ..design import Design
from ..robustness import scenario_loop
from ..scenario import Scenario
from .attitude import linear_response, linear_validity, stable_yaw_range, yaw_unstable
from .dmodel import d_roots, observer_gain, omega_detuned, unit_circle_roots
from .finding import (
    DETUNE_TOL,
    KOB_WARN,
    NOISE_GAIN_WARN,
    NOTE,
    SMALL_ANGLE_LIMIT,
    STEADY_ERROR_WARN,
    WARNING,
    Finding,
)
from .plausibility import plausibility
from .stability import is_stable, margins, spectral_radius, stability, verdict
from .steady import (
    Mode,
    disturbance_modes,
    particular_solution,
    random_tail_std,
    reference_modes,
    steady_error,
    steady_signals,
    tail_samples,
)
from .tilt import linearise_tilted, needed_tilt, rho_tilted, tilt_limit, tilt_unstable

__all__ = [
    "loop_verdict",
    "design_summary",
    "tilt_unstable",
    "tilt_limit",
    "rho_tilted",
    "needed_tilt",
    "linearise_tilted",
    "verdict",
    "stability",
    "spectral_radius",
    "is_stable",
    "plausibility",
    "DETUNE_TOL",
    "Finding",
    "KOB_WARN",
    "Mode",
    "NOISE_GAIN_WARN",
    "NOTE",
    "SMALL_ANGLE_LIMIT",
    "STEADY_ERROR_WARN",
    "WARNING",
    "advise",
    "d_roots",
    "disturbance_modes",
    "linear_response",
    "linear_validity",
    "margins",
    "observer_gain",
    "omega_detuned",
    "particular_solution",
    "random_tail_std",
    "reference_modes",
    "stable_yaw_range",
    "steady_error",
    "steady_signals",
    "tail_samples",
    "unit_circle_roots",
    "with_measured",
    "yaw_unstable",
]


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
    """Every finding for a scenario and its design, warnings first (order otherwise fixed).

    Kept on disk for the next run of the same scenario and design (:mod:`.cache`); computed
    with one BLAS thread (:func:`dobc_cli.core.blas.single_threaded_blas`: some hundred
    factorisations of matrices of a few dozen rows, three times faster so)."""
    from . import cache

    path = cache.advice_file(scenario, design)
    found = cache.load(path) if path is not None else None
    if found is None:
        found = _advise(scenario, design)
        if path is not None:
            cache.store(path, found)
    return found


def _advise(scenario: Scenario, design: Design) -> tuple[Finding, ...]:
    from ..core.blas import single_threaded_blas

    with single_threaded_blas():
        sys = scenario_loop(design, scenario)
        found = [plausibility(scenario), stability(scenario, design, sys),
                 steady_error(scenario, design, sys), omega_detuned(scenario, design),
                 d_roots(design), observer_gain(design, sys), yaw_unstable(scenario, design),
                 tilt_unstable(scenario, design), linear_validity(scenario, sys),
                 margins(scenario, design, sys)]
    found = [f for f in found if f is not None]
    return tuple(sorted(found, key=lambda f: f.severity != WARNING))


def loop_verdict(scenario: Scenario, design: Design) -> str:
    """The one stability verdict of the loop of the true plant with the nominal design
    (:func:`dobc_cli.advise.stability.verdict`), as `dobc validate` prints it."""
    sys = scenario_loop(design, scenario)
    return verdict(spectral_radius(sys))


def design_summary(scenario: Scenario, design: Design) -> list[str]:
    """What `dobc design` prints after the gains: the options, the verdict, the margins."""
    sys = scenario_loop(design, scenario)
    o = design.options
    lines = []
    if o is not None:
        lines.append(f"options: observer form {o.form}, ltr {o.ltr:g}, Qo "
                     + ("by blocks " + str(list(o.qo_blocks)) if o.qo_blocks else "design.Qo")
                     + f", design model delay {o.delay} sample(s), motor lag {o.motor_lag:g} s")
    st = stability(scenario, design, sys)
    mg = margins(scenario, design, sys)
    return [*lines, f"{st.severity}: {st.message}", f"{mg.severity}: {mg.message}"]
