r"""Dryden turbulence, exactly discretised.

Gust velocities ``(u_g, v_g, w_g)`` [m/s] are produced by passing white noise through the Dryden
shaping filters of MIL-F-8785C or MIL-HDBK-1797, then sampled with the *exact* discretisation of
the filter (matrix exponential plus Van Loan's integral of the noise covariance). The statistics
of the samples (variance, autocorrelation at a given lag in seconds) therefore do not depend on
the sample time ``dt``; an Euler step with noise scaled by ``1/sqrt(dt)`` or ``sqrt(dt)`` would.

Derivation of the white-noise intensity
---------------------------------------
Let ``w(t)`` be white noise with ``E[w(t) w(t + tau)] = q delta(tau)``. Its two-sided PSD is
``q / (2 pi)`` per rad/s on ``(-inf, inf)``, i.e. its one-sided PSD is ``q / pi`` per rad/s on
``[0, inf)``. A filter ``H`` therefore outputs the one-sided spectrum

    Phi(omega) = |H(j omega)|^2 q / pi.

The Dryden spectra are documented as one-sided in rad/s with ``Phi = |H|^2``, e.g.
``Phi_u = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)``, hence ``q = pi``
(:data:`WHITE_NOISE_INTENSITY`; "unit white noise" in the one-sided rad/s convention).
With ``T = L/V`` and ``x = T omega``:

* ``u`` (both forms): ``int_0^inf Phi_u = sigma^2 (2T/pi) int_0^inf dx/(T (1 + x^2))
  = sigma^2 (2/pi)(pi/2) = sigma^2``.
* ``v, w`` (MIL-F-8785C): ``Phi = sigma^2 (T/pi) (1 + 3x^2)/(1 + x^2)^2`` and
  ``int_0^inf (1 + 3x^2)/(1 + x^2)^2 dx = pi/4 + 3 pi/4 = pi``, so the variance is ``sigma^2``.
* ``v, w`` (MIL-HDBK-1797): with ``T = 2L/V`` the filter is the 8785C one with ``L -> 2L``
  (``K^2 = sigma^2 2L/(pi V) = sigma^2 T/pi`` again), so the variance is ``sigma^2`` too.

So the normalisation constants of both documents give exactly ``sigma^2`` with one common
``q = pi``; no renormalisation was needed. The stationary covariance from the continuous Lyapunov
equation confirms it (``C P0 C^T = sigma^2``, checked in the tests). The corresponding
autocorrelations are ``R_u = sigma^2 exp(-|tau|/T)`` and
``R_{v,w} = sigma^2 (1 - |tau|/(2T)) exp(-|tau|/T)`` (``T = L/V`` for 8785C, ``2L/V`` for 1797).

Realisation
-----------
Every second-order filter is ``K (1 + sqrt(3) T s) / (1 + T s)^2`` with ``K^2 = sigma^2 T/pi``.
It is realised as two cascaded first-order lags (states of similar magnitude, well conditioned
for long ``T``): ``x2' = (w - x2)/T``, ``x1' = (x2 - x1)/T``,
``y = K ((1 - sqrt(3)) x1 + sqrt(3) x2)``. The ``u`` filter is ``x' = (w - x)/T``, ``y = K x``
with ``K^2 = 2 sigma^2 T/pi``. The intensity enters only ``C``, so the state covariances do not
depend on ``sigma`` and a zero intensity needs no special factorisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from numbers import Integral, Real

import numba
import numpy as np
import scipy.linalg

__all__ = [
    "FORMS",
    "WHITE_NOISE_INTENSITY",
    "DiscreteDryden",
    "DrydenParams",
    "discretise",
    "generate",
    "low_altitude_params",
    "psd",
    "shaping_filters",
]

FORMS = ("mil-f-8785c", "mil-hdbk-1797")

#: Intensity ``q`` [1/s] of the white noise driving :func:`shaping_filters`,
#: ``E[w(t) w(t + tau)] = q delta(tau)``; ``q = pi`` makes the one-sided PSD equal ``|H|^2``.
WHITE_NOISE_INTENSITY = math.pi

_FT = 0.3048  # metres per foot
# Validity of the low-altitude model, 10 ft .. 1000 ft, written in metres so the bounds are exact.
_H_MIN_M = 3.048
_H_MAX_M = 304.8
_SQRT3 = math.sqrt(3.0)


def _real(name: str, value: object, *, minimum: float, inclusive: bool) -> float:
    """Return ``value`` as a finite float ``> minimum`` (or ``>=``), else raise ValueError."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    out = float(value)
    ok = math.isfinite(out) and (out >= minimum if inclusive else out > minimum)
    if not ok:
        relation = ">=" if inclusive else ">"
        raise ValueError(f"{name} must be finite and {relation} {minimum:g}, got {value!r}")
    return out


def _triple(name: str, value: object, *, inclusive: bool) -> tuple[float, float, float]:
    """Return ``value`` as a 3-tuple of finite floats ``> 0`` (or ``>= 0``)."""
    try:
        items = tuple(value)
    except TypeError:
        raise ValueError(
            f"{name} must be a sequence of 3 numbers (u, v, w), got {value!r}"
        ) from None
    if len(items) != 3:
        raise ValueError(f"{name} must have 3 entries (u, v, w), got {len(items)}: {value!r}")
    a, b, c = (
        _real(f"{name}[{i}]", item, minimum=0.0, inclusive=inclusive)
        for i, item in enumerate(items)
    )
    return (a, b, c)


def _form(value: object) -> str:
    if value not in FORMS:
        raise ValueError(f"form must be one of {', '.join(FORMS)}; got {value!r}")
    return str(value)


@dataclass(frozen=True)
class DrydenParams:
    """Parameters of the Dryden model; validated and coerced to floats on construction.

    Parameters
    ----------
    form : str
        Filter form, one of :data:`FORMS`. Scale lengths mean different things in the two
        documents (see :func:`low_altitude_params`); they must match the form.
    airspeed : float
        Airspeed ``V`` [m/s], ``> 0``; the frozen-turbulence speed through the gust field.
    scale_lengths : tuple of float
        ``(L_u, L_v, L_w)`` [m], each ``> 0``.
    intensities : tuple of float
        ``(sigma_u, sigma_v, sigma_w)`` [m/s], each ``>= 0``; the standard deviations of the gusts.

    Raises
    ------
    ValueError
        If a field is of the wrong kind or out of range; the message names the field and value.
    """

    form: str
    airspeed: float
    scale_lengths: tuple[float, float, float]
    intensities: tuple[float, float, float]

    def __post_init__(self) -> None:
        # Frozen: write the coerced values through object.__setattr__.
        object.__setattr__(self, "form", _form(self.form))
        speed = _real("airspeed", self.airspeed, minimum=0.0, inclusive=False)
        object.__setattr__(self, "airspeed", speed)
        lengths = _triple("scale_lengths", self.scale_lengths, inclusive=False)
        object.__setattr__(self, "scale_lengths", lengths)
        sigmas = _triple("intensities", self.intensities, inclusive=True)
        object.__setattr__(self, "intensities", sigmas)


def _check_params(params: object) -> DrydenParams:
    if not isinstance(params, DrydenParams):
        raise TypeError(f"params must be a DrydenParams, got {type(params).__name__}")
    return params


def low_altitude_params(
    altitude: float, w20: float, form: str = "mil-f-8785c"
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Scale lengths and intensities of the MIL low-altitude model.

    With ``h`` the altitude in feet (the formulas are empirical fits in feet):

    * ``L_u = h / (0.177 + 0.000823 h)^1.2`` in both documents;
    * MIL-F-8785C: ``L_v = L_u`` and ``L_w = h``;
    * MIL-HDBK-1797: ``2 L_v = L_u`` and ``2 L_w = h``, i.e. ``L_v = L_u/2``, ``L_w = h/2``;
    * ``sigma_w = 0.1 W20`` and ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``.

    The factor of two is deliberate, not a typo in either document: the 1797 v/w filter uses
    ``2L/V`` where 8785C uses ``L/V`` (see the module docstring), so the halved 1797 lengths
    yield *the same* spectra as 8785C with its full lengths. This function returns the lengths
    of the document named by ``form``, which must then be used with the same ``form`` in
    :class:`DrydenParams`; mixing them would double (or halve) the v/w correlation lengths.

    Parameters
    ----------
    altitude : float
        Height above ground ``h`` [m], ``3.048 <= h <= 304.8`` (10 ft to 1000 ft, the model's
        validity range; the end points are accepted).
    w20 : float
        Mean wind speed at 20 ft (6.1 m) ``W20`` [m/s], ``>= 0``. The standards tabulate it in
        knots (15 light, 30 moderate, 45 severe); the relation is linear, so intensities come
        out in the unit of ``w20``.
    form : str, optional
        One of :data:`FORMS`; selects the scale-length convention.

    Returns
    -------
    scale_lengths : tuple of float
        ``(L_u, L_v, L_w)`` [m].
    intensities : tuple of float
        ``(sigma_u, sigma_v, sigma_w)`` [m/s].

    Raises
    ------
    ValueError
        If the altitude is outside 10 ft to 1000 ft, ``w20`` is negative or not finite, or the
        form is unknown.
    """
    form = _form(form)
    h_m = _real("altitude", altitude, minimum=0.0, inclusive=False)
    if not _H_MIN_M <= h_m <= _H_MAX_M:
        raise ValueError(
            f"altitude must be within the low-altitude model's range 3.048 m to 304.8 m "
            f"(10 ft to 1000 ft), got {altitude!r} m"
        )
    w20 = _real("w20", w20, minimum=0.0, inclusive=True)
    h = h_m / _FT
    d = 0.177 + 0.000823 * h
    lu = h / d**1.2 * _FT
    if form == "mil-f-8785c":
        lengths = (lu, lu, h_m)
    else:
        lengths = (lu, lu / 2.0, h_m / 2.0)
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / d**0.4
    return lengths, (sigma_uv, sigma_uv, sigma_w)


def _axis_constants(params: DrydenParams, axis: int) -> tuple[float, float]:
    """Return ``(T, K)`` of one axis: time constant [s] and filter gain [m/s * s^0.5]."""
    length = params.scale_lengths[axis]
    sigma = params.intensities[axis]
    speed = params.airspeed
    if axis == 0:
        tc = length / speed
        return tc, sigma * math.sqrt(2.0 * tc / math.pi)
    # 1797 puts 2L/V where 8785C puts L/V; in terms of T both are K^2 = sigma^2 T / pi.
    tc = length / speed if params.form == "mil-f-8785c" else 2.0 * length / speed
    return tc, sigma * math.sqrt(tc / math.pi)


def shaping_filters(params: DrydenParams) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Continuous state-space realisations of the three shaping filters.

    Parameters
    ----------
    params : DrydenParams
        Model parameters.

    Returns
    -------
    list of (A, B, C)
        One strictly proper realisation per axis ``(u, v, w)``: ``A`` (n, n) [1/s], ``B`` (n, 1)
        [1/s], ``C`` (1, n) [m/s * s^0.5], ``n = 1`` for ``u`` and ``2`` for ``v`` and ``w``, with
        ``C (sI - A)^-1 B`` equal to the documented ``H(s)``. Driven by white noise of intensity
        :data:`WHITE_NOISE_INTENSITY` (``pi``) the outputs have the Dryden spectra, variances
        ``sigma^2``.
    """
    params = _check_params(params)
    filters = []
    for axis in range(3):
        tc, gain = _axis_constants(params, axis)
        if axis == 0:
            a = np.array([[-1.0 / tc]])
            b = np.array([[1.0 / tc]])
            c = np.array([[gain]])
        else:
            # Two cascaded lags; the sqrt(3) mix produces the (1 + sqrt(3) T s) zero.
            a = np.array([[-1.0 / tc, 1.0 / tc], [0.0, -1.0 / tc]])
            b = np.array([[0.0], [1.0 / tc]])
            c = gain * np.array([[1.0 - _SQRT3, _SQRT3]])
        filters.append((a, b, c))
    return filters


def psd(params: DrydenParams, omega: np.ndarray) -> np.ndarray:
    """Analytic one-sided power spectral densities of the three gust components.

    Parameters
    ----------
    params : DrydenParams
        Model parameters.
    omega : array_like
        Angular frequencies [rad/s], 1-D (a scalar is treated as length 1), finite, ``>= 0``.

    Returns
    -------
    numpy.ndarray
        Shape ``(len(omega), 3)``, columns ``(u, v, w)``, in [(m/s)^2/(rad/s)]; each column
        integrates over ``[0, inf)`` to ``sigma^2``. Multiply by ``2 pi`` for the one-sided
        density per Hz, [(m/s)^2/Hz] (``Phi_Hz(f) = 2 pi Phi(2 pi f)``).

    Raises
    ------
    ValueError
        If ``omega`` is not 1-D, not finite or has negative entries.
    """
    params = _check_params(params)
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if w.ndim != 1:
        raise ValueError(f"omega must be 1-D, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0.0):
        raise ValueError("omega must be finite and >= 0 [rad/s] (one-sided PSD)")
    out = np.empty((w.size, 3))
    for axis in range(3):
        tc, gain = _axis_constants(params, axis)
        x2 = (tc * w) ** 2
        if axis == 0:
            out[:, axis] = gain**2 / (1.0 + x2)
        else:
            out[:, axis] = gain**2 * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
    return out


@dataclass(frozen=True, eq=False)
class DiscreteDryden:
    """Exact zero-order-sampled Dryden model over all three axes.

    ``x[k+1] = Phi x[k] + Lq e[k]``, ``y[k] = C x[k]``, ``e[k] ~ N(0, I)``, ``x[0] ~ N(0, P0)``
    reproduces the continuous filters' statistics at the sample instants for any ``dt``. The
    states are the unit-intensity filter states (``sigma`` is only in ``C``), so ``Lq`` and
    ``P0`` are positive definite even for zero intensities. Arrays are read-only. Equality is
    identity (``eq=False``) because arrays do not compare to a single bool.

    Attributes
    ----------
    Phi : numpy.ndarray
        (n, n) state transition ``expm(A dt)``, block diagonal (u, v, w blocks), upper
        triangular; ``n = 5``.
    Lq : numpy.ndarray
        (n, n) lower Cholesky factor of the exact discrete process-noise covariance
        ``Qd = int_0^dt expm(A s) B q B^T expm(A^T s) ds``.
    C : numpy.ndarray
        (3, n) output matrix [m/s per state unit].
    P0 : numpy.ndarray
        (n, n) stationary state covariance (``A P0 + P0 A^T + B q B^T = 0``).
    dt : float
        Sample time [s].
    """

    Phi: np.ndarray
    Lq: np.ndarray
    C: np.ndarray
    P0: np.ndarray
    dt: float


def _lower_factor(cov: np.ndarray) -> np.ndarray:
    """Lower-triangular ``L`` with ``L L^T = cov`` for a symmetric PSD ``cov``.

    Cholesky when it succeeds; otherwise (numerically singular) an eigen-square-root followed by
    a QR to return it to lower-triangular form, with negative round-off eigenvalues clipped.
    """
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        vals, vecs = np.linalg.eigh(cov)
        root = vecs * np.sqrt(np.clip(vals, 0.0, None))  # root @ root.T == cov
        _, r = np.linalg.qr(root.T)  # root.T = Q R  =>  cov = R^T R
        low = r.T
        return low * np.where(np.diag(low) < 0.0, -1.0, 1.0)  # non-negative diagonal


def discretise(params: DrydenParams, dt: float) -> DiscreteDryden:
    """Exact discretisation of the three shaping filters with sample time ``dt``.

    ``Phi = expm(A dt)``; ``Qd`` from Van Loan's method: with
    ``M = [[-A, B q B^T], [0, A^T]] dt`` and ``F = expm(M)``, ``Qd = Phi F[:n, n:]``; ``P0`` from
    ``scipy.linalg.solve_continuous_lyapunov``. Per-axis blocks are assembled block-diagonally.

    Parameters
    ----------
    params : DrydenParams
        Model parameters.
    dt : float
        Sample time [s], finite, ``> 0``.

    Returns
    -------
    DiscreteDryden

    Raises
    ------
    ValueError
        If ``dt`` is not a finite positive number.
    """
    params = _check_params(params)
    dt = _real("dt", dt, minimum=0.0, inclusive=False)
    return _discretise(params, dt)[0]


@lru_cache(maxsize=64)
def _discretise(params: DrydenParams, dt: float) -> tuple[DiscreteDryden, np.ndarray]:
    """:func:`discretise` of checked arguments, and ``_lower_factor(P0)``: the first sample's
    covariance factor, the same for every seed.

    Memoised: a Monte Carlo sweep draws new gusts per seed from the same filters; the arrays
    are read-only, so sharing them is safe."""
    q = WHITE_NOISE_INTENSITY
    phis, lqs, p0s, cs = [], [], [], []
    for a, b, c in shaping_filters(params):
        n = a.shape[0]
        bqb = q * (b @ b.T)
        # A is upper triangular, so is expm(A dt); drop round-off below the diagonal so that
        # `generate` can run the recursion row by row.
        phi = np.triu(scipy.linalg.expm(a * dt))
        tc = -1.0 / a[0, 0]
        p0 = scipy.linalg.solve_continuous_lyapunov(a, -bqb)
        p0 = 0.5 * (p0 + p0.T)
        if dt / tc < 20.0:
            m = np.zeros((2 * n, 2 * n))
            m[:n, :n] = -a
            m[:n, n:] = bqb
            m[n:, n:] = a.T
            f = scipy.linalg.expm(m * dt)
            qd = phi @ f[:n, n:]
        else:
            # Van Loan's block holds expm(+A dt) ~ exp(dt/T), which loses accuracy (and
            # overflows past dt/T ~ 700) when dt spans many time constants. There the
            # stationary identity Qd = P0 - Phi P0 Phi^T is exact and free of cancellation
            # (entries of Phi < 20 exp(-20) ~ 4e-8).
            qd = p0 - phi @ p0 @ phi.T
        qd = 0.5 * (qd + qd.T)
        phis.append(phi)
        lqs.append(_lower_factor(qd))
        p0s.append(p0)
        cs.append(c)
    c_full = np.zeros((3, 5))
    col = 0
    for axis, c in enumerate(cs):
        c_full[axis, col : col + c.shape[1]] = c[0]
        col += c.shape[1]
    arrays = [scipy.linalg.block_diag(*blocks) for blocks in (phis, lqs, p0s)]
    phi_full, lq_full, p0_full = arrays
    p0_low = _lower_factor(p0_full)
    for arr in (phi_full, lq_full, c_full, p0_full, p0_low):
        arr.setflags(write=False)
    return DiscreteDryden(Phi=phi_full, Lq=lq_full, C=c_full, P0=p0_full, dt=dt), p0_low


@numba.njit(cache=True)
def _propagate(phi: np.ndarray, drive: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover
    """``x[k + 1] = Phi x[k] + drive[k]`` for ``k = 0 .. len(x) - 2``, in place (``x[0]`` set).

    The filter state is 5 long, so the plain recursion compiled is a few microseconds per
    thousand samples; a new seed in a Monte-Carlo sweep pays this, not a NumPy call per sample.
    """
    n = x.shape[1]
    if n == 5:  # the full model (u, v, w): the state in registers, the same sums in order
        _propagate5(phi, drive, x)
        return
    for k in range(x.shape[0] - 1):
        for i in range(n):
            acc = drive[k, i]
            for j in range(n):
                acc += phi[i, j] * x[k, j]
            x[k + 1, i] = acc


@numba.njit(cache=True)
def _propagate5(phi: np.ndarray, drive: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover
    """:func:`_propagate` of a 5-state filter, term for term (``acc = drive; acc += Phi[i, j]
    x[j]`` for j in order): the state kept in locals, so the five rows' sums run side by side
    instead of one after the other through memory (3-4x faster, the same bits)."""
    p00, p01, p02, p03, p04 = phi[0, 0], phi[0, 1], phi[0, 2], phi[0, 3], phi[0, 4]
    p10, p11, p12, p13, p14 = phi[1, 0], phi[1, 1], phi[1, 2], phi[1, 3], phi[1, 4]
    p20, p21, p22, p23, p24 = phi[2, 0], phi[2, 1], phi[2, 2], phi[2, 3], phi[2, 4]
    p30, p31, p32, p33, p34 = phi[3, 0], phi[3, 1], phi[3, 2], phi[3, 3], phi[3, 4]
    p40, p41, p42, p43, p44 = phi[4, 0], phi[4, 1], phi[4, 2], phi[4, 3], phi[4, 4]
    s0, s1, s2, s3, s4 = x[0, 0], x[0, 1], x[0, 2], x[0, 3], x[0, 4]
    for k in range(x.shape[0] - 1):
        a0 = drive[k, 0] + p00 * s0
        a1 = drive[k, 1] + p10 * s0
        a2 = drive[k, 2] + p20 * s0
        a3 = drive[k, 3] + p30 * s0
        a4 = drive[k, 4] + p40 * s0
        a0 += p01 * s1
        a1 += p11 * s1
        a2 += p21 * s1
        a3 += p31 * s1
        a4 += p41 * s1
        a0 += p02 * s2
        a1 += p12 * s2
        a2 += p22 * s2
        a3 += p32 * s2
        a4 += p42 * s2
        a0 += p03 * s3
        a1 += p13 * s3
        a2 += p23 * s3
        a3 += p33 * s3
        a4 += p43 * s3
        a0 += p04 * s4
        a1 += p14 * s4
        a2 += p24 * s4
        a3 += p34 * s4
        a4 += p44 * s4
        x[k + 1, 0], x[k + 1, 1], x[k + 1, 2], x[k + 1, 3], x[k + 1, 4] = a0, a1, a2, a3, a4
        s0, s1, s2, s3, s4 = a0, a1, a2, a3, a4


def generate(
    params: DrydenParams, dt: float, n_samples: int, rng: np.random.Generator
) -> np.ndarray:
    """Sample gust velocities from the exactly discretised Dryden model.

    Parameters
    ----------
    params : DrydenParams
        Model parameters.
    dt : float
        Sample time [s], finite, ``> 0``.
    n_samples : int
        Number of samples, ``>= 0``.
    rng : numpy.random.Generator
        Source of randomness. Exactly ``n_samples * 5`` standard normals are drawn, whatever the
        intensities, so an axis' path does not change when another axis' intensity does, and a
        path scales linearly with its ``sigma``.

    Returns
    -------
    numpy.ndarray
        ``(u_g, v_g, w_g)`` [m/s], shape ``(n_samples, 3)``, at ``t = 0, dt, 2 dt, ...``; the
        first sample is already drawn from the stationary distribution. A zero-intensity axis is
        exactly zero. Deterministic given the state of ``rng``.

    Raises
    ------
    ValueError
        If ``dt`` or ``n_samples`` is out of range.
    TypeError
        If ``rng`` is not a :class:`numpy.random.Generator` or ``params`` not a DrydenParams.
    """
    params = _check_params(params)
    dt = _real("dt", dt, minimum=0.0, inclusive=False)
    if isinstance(n_samples, bool) or not isinstance(n_samples, Integral) or n_samples < 0:
        raise ValueError(f"n_samples must be an integer >= 0, got {n_samples!r}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    n_samples = int(n_samples)
    disc, p0_low = _discretise(params, dt)  # the arguments checked above
    n = disc.Phi.shape[0]
    z = rng.standard_normal((n_samples, n))
    gusts = np.zeros((n_samples, 3))
    if n_samples == 0:
        return gusts
    x0 = p0_low @ z[0]
    drive = z[1:] @ disc.Lq.T  # drive[k] = Lq e[k], the noise entering x[k+1]
    x = np.empty((n_samples, n))
    x[0] = x0
    _propagate(np.ascontiguousarray(disc.Phi), np.ascontiguousarray(drive), x)
    for axis in range(3):
        if params.intensities[axis] > 0.0:  # keep zero axes exactly 0.0 (not -0.0)
            gusts[:, axis] = x @ disc.C[axis]
    return gusts
