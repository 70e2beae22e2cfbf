"""The closed loop: discrete DOBC at Ts, zero-order hold, linear or nonlinear plant.

Per sample i (paper eqs. 19, 25-26, observer driven by the tracking error as the paper does)::

    y(i)      = (x, y, z, psi) of the true state
    v_hat(i)  = Ceps h_hat(i)                       (first disturbance block of x_hat)
    u(i)      = -K x_hat_n(i) - v_hat(i)
    plant     : input = hover thrust m_n g of the design model + u(i) + v(i), held over Ts
    x_hat(i+1)= A x_hat(i) + B u(i) + K_ob (y(i) - r(i) - C x_hat(i))

``linear``: ``x(i+1) = Ad x + Bd (u + v + [(m_n - m) g, 0, 0, 0]) + Ed wind`` with (Ad, Bd, Ed)
the ZOH discretisation of the true plant's hover linearisation. ``nonlinear``: eqs. 8-11 with
fixed-step RK4, ``substeps`` per Ts. Divergence (non-finite state, tilt past the limit, position
error past the limit) stops the run; samples after it are NaN and the status says when and why.

This module prepares arrays (reference, disturbance, wind, matrices) with NumPy and runs the
loop in one numba-compiled kernel (:func:`closed_loop`) that allocates nothing per step. It
knows nothing of YAML, HDF5, plots or the CLI beyond the frozen :class:`Scenario` it is given.

The parts of :func:`prepare` that are pure functions of frozen (hashable) scenario sections are
memoised: the ZOH of the true plant per (vehicle, Ts), the wind per (wind section, seed, N, Ts),
the input disturbance per (disturbance section, D, N, Ts) and the reference per (trajectory,
start, N, Ts). A sweep over the plant parameters therefore pays for the gusts once. The cached
arrays are read-only and :func:`prepare` hands out copies, so results are exactly those of the
uncached computation and a caller cannot corrupt the cache. Flights longer than
:data:`CACHE_MAX_STEPS` are not cached (memory).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numba
import numpy as np

from .design import Design
from .disturbance import d_coefficients, input_disturbance
from .dynamics import linearise_hover, pack_params, rk4_substeps, zoh
from .scenario import Disturbance, Scenario, Vehicle, Wind
from .trajectory import reference

LINEAR, NONLINEAR = 0, 1
OK, NONFINITE, TILT, POSITION = 0, 1, 2, 3
REASONS = {NONFINITE: "non-finite state", TILT: "tilt past limits.max_tilt",
           POSITION: "position error past limits.max_position_error"}


@dataclass(frozen=True)
class SimResult:
    """One closed-loop flight. Rows after a divergence are NaN.

    Attributes
    ----------
    t : (N+1,) ndarray
        Sample times [s].
    r, y : (N+1, 4) ndarray
        Reference and measured output (x, y, z [m], psi [rad]).
    x : (N+1, 12) ndarray
        True state, :data:`~dobc_cli.scenario.STATE_NAMES` order.
    x_hat : (N+1, nx) ndarray
        Observer state (error coordinates: estimates x - reference, then h).
    u : (N, 4) ndarray
        Control deviation from hover (T [N], torques [N m]).
    v, v_hat : (N, 4) ndarray
        True and estimated input disturbance [N, N m].
    wind : (N+1, 3) ndarray
        Wind velocity (world frame) [m/s].
    status : str
        ``"ok"`` or ``"diverged"``.
    diverged_at : float
        Time of divergence [s], NaN when ok.
    diverged_reason : str
        Empty when ok.
    controller : str
        Controller name (``"dobc"``).
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    x: np.ndarray
    x_hat: np.ndarray
    u: np.ndarray
    v: np.ndarray
    v_hat: np.ndarray
    wind: np.ndarray
    status: str = "ok"
    diverged_at: float = math.nan
    diverged_reason: str = ""
    controller: str = "dobc"
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class LoopInputs:
    """Everything the kernel needs, as contiguous float64 arrays (built by :func:`prepare`)."""

    plant_kind: int
    Ad: np.ndarray
    Bd: np.ndarray
    Ed: np.ndarray
    du0: np.ndarray
    params: np.ndarray
    hover_thrust: float
    substeps: int
    Ts: float
    K: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Kob: np.ndarray
    r: np.ndarray
    v: np.ndarray
    wind: np.ndarray
    x0: np.ndarray
    xhat0: np.ndarray
    limits: np.ndarray


#: Longest flight [samples] whose prepared arrays are memoised. An entry holds about 32 kB per
#: 1000 samples; with :data:`_CACHE_SIZE` entries per cache the caches stay below ~60 MB.
CACHE_MAX_STEPS = 20_000
_CACHE_SIZE = 32


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _readonly_view(a: np.ndarray) -> np.ndarray:
    v = np.ascontiguousarray(a).view()
    v.setflags(write=False)
    return v


def wind_samples(scenario: Scenario, n_samples: int, Ts: float) -> np.ndarray:
    """Wind velocity at each sample [m/s], (n_samples, 3): mean plus Dryden gusts.

    The gusts are held over each sample (like the inputs); their exact discretisation makes the
    sampled statistics independent of Ts and of the RK4 substeps. Returns a new writable array
    (memoised underneath, see the module docstring).
    """
    w = scenario.wind
    # The disturbance seed only matters when the gusts are on and have no seed of their own.
    dseed = scenario.disturbance.seed if w.enabled and w.seed is None else None
    n_samples, Ts = int(n_samples), float(Ts)
    if n_samples > CACHE_MAX_STEPS:
        return _wind(w, dseed, n_samples, Ts)
    return _wind_cached(w, dseed, n_samples, Ts).copy()


def _wind(w: Wind, dseed: int | None, n_samples: int, Ts: float) -> np.ndarray:
    out = np.tile(np.asarray(w.mean, dtype=float), (n_samples, 1))
    if w.enabled:
        from .dryden import DrydenParams, generate

        L, sig = w.resolved()
        seed = w.seed if w.seed is not None else np.random.SeedSequence([dseed, 0x57494E44])
        out += generate(DrydenParams(form=w.form, airspeed=w.airspeed, scale_lengths=L,
                                     intensities=sig), Ts, n_samples,
                        np.random.default_rng(seed))
    return np.ascontiguousarray(out)


@lru_cache(maxsize=_CACHE_SIZE)
def _wind_cached(w: Wind, dseed: int | None, n_samples: int, Ts: float) -> np.ndarray:
    return _readonly(_wind(w, dseed, n_samples, Ts))


@lru_cache(maxsize=256)
def _plant_zoh(true: Vehicle, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ad, Bd, Ed): ZOH at Ts of the hover linearisation of the true plant (read-only)."""
    Ac, Bc, _, Ec = linearise_hover(true.mass, true.g, true.inertia, true.drag)
    Ad, BdE = zoh(Ac, np.hstack([Bc, Ec]), Ts)
    return _readonly(Ad), _readonly(BdE[:, :4]), _readonly(BdE[:, 4:])


def _disturbance(dist: Disturbance, spec: object, omega_d: float, n: int, Ts: float
                 ) -> np.ndarray:
    dgen = d_coefficients(spec, omega_d)
    rng = np.random.default_rng(dist.seed)
    return input_disturbance(dgen, np.array(dist.intensity), np.array(dist.constant), n, Ts, rng,
                             dist.step.time if dist.step else None,
                             np.array(dist.step.value) if dist.step else None)


@lru_cache(maxsize=_CACHE_SIZE)
def _disturbance_cached(dist: Disturbance, spec: object, omega_d: float, n: int, Ts: float
                        ) -> np.ndarray:
    return _readonly(_disturbance(dist, spec, omega_d, n, Ts))


def _reference(traj: object, start: tuple, n: int, Ts: float) -> np.ndarray:
    t = np.arange(n + 1) * Ts
    return np.ascontiguousarray(reference(traj, t, start=np.array(start)))


@lru_cache(maxsize=_CACHE_SIZE)
def _reference_cached(traj: object, start: tuple, n: int, Ts: float) -> np.ndarray:
    return _readonly(_reference(traj, start, n, Ts))


def _start(scenario: Scenario) -> tuple[float, float, float, float]:
    ini = scenario.plant.initial_state
    return (*ini.position, ini.attitude[2])


def prepare(scenario: Scenario, design: Design) -> LoopInputs:
    """Resolve a scenario and its design into kernel inputs (reference, disturbance, matrices).

    Every array is freshly allocated, contiguous and writable except ``K, A, B, Kob``: read-only
    views of the design's arrays. (Read-only whatever the design's own flags, e.g. after a
    pickle round trip, which drops them: the kernel is compiled per array type, and a writable
    variant would cost a second compilation.)
    """
    dsg = scenario.design
    n, Ts = dsg.n_steps, float(dsg.Ts)
    true = scenario.true_vehicle()
    nominal = dsg.model
    Ad, Bd, Ed = _plant_zoh(true, Ts)
    dist = scenario.disturbance
    ctl = scenario.controller
    spec = dist.model if dist.model is not None else ctl.disturbance_model
    omega = dist.omega_d if dist.omega_d is not None else ctl.omega_d
    start = _start(scenario)
    if n <= CACHE_MAX_STEPS:
        v = _disturbance_cached(dist, spec, omega, n, Ts).copy()
        r = _reference_cached(scenario.trajectory, start, n, Ts).copy()
    else:
        v = _disturbance(dist, spec, omega, n, Ts)
        r = _reference(scenario.trajectory, start, n, Ts)
    wind = wind_samples(scenario, n + 1, Ts)
    lim = scenario.plant.limits
    return LoopInputs(
        plant_kind=LINEAR if scenario.plant.model == "linear" else NONLINEAR,
        Ad=Ad.copy(), Bd=Bd.copy(), Ed=Ed.copy(),
        du0=np.array([(nominal.mass * nominal.g - true.mass * true.g), 0.0, 0.0, 0.0]),
        params=pack_params(true.mass, true.g, true.inertia, true.drag),
        hover_thrust=nominal.mass * nominal.g,
        substeps=scenario.plant.substeps, Ts=Ts,
        K=_readonly_view(design.K), A=_readonly_view(design.A), B=_readonly_view(design.B),
        Kob=_readonly_view(design.Kob),
        r=r, v=v, wind=wind,
        x0=np.array(scenario.plant.initial_state.vector(), dtype=float),
        xhat0=np.zeros(design.nx),
        limits=np.array([lim.max_tilt, lim.max_position_error]),
    )


@numba.njit(cache=True)
def closed_loop(plant_kind, Ad, Bd, Ed, du0, params, hover_thrust, substeps, Ts, K, A, B, Kob,
                r, v, wind, limits, x, xh, y, u, vh):  # pragma: no cover - jitted
    """Run the loop in place on preallocated outputs (``x[0]``, ``xh[0]`` set by the caller).

    Returns ``(status, step)``: status 0 ok, or the divergence reason code and the sample index
    at which the state left the limits.

    The matrix-vector products run column by column over transposed copies made once per call
    (so the compiler vectorises them across rows), and each row still sums its terms in the
    order ``A[a, 0] x[0] + ... + A[a, n-1] x[n-1]`` then the input terms: the arithmetic per
    entry is that of the plain row loop, operation for operation.
    """
    n = u.shape[0]
    nx = A.shape[0]
    e = np.empty(4)
    wr = np.empty(4)
    acc = np.empty(max(nx, 12))
    AT = np.empty((nx, nx))
    BT = np.empty((4, nx))
    KobT = np.empty((4, nx))
    for a in range(nx):
        for b in range(nx):
            AT[b, a] = A[a, b]
        for c in range(4):
            BT[c, a] = B[a, c]
            KobT[c, a] = Kob[a, c]
    AdT = np.empty((12, 12))
    BdT = np.empty((4, 12))
    EdT = np.empty((3, 12))
    for a in range(12):
        for b in range(12):
            AdT[b, a] = Ad[a, b]
        for c in range(4):
            BdT[c, a] = Bd[a, c]
        for c in range(3):
            EdT[c, a] = Ed[a, c]
    h = Ts / substeps
    max_tilt, max_pos = limits[0], limits[1]
    for i in range(n):
        xi = x[i]
        y[i, 0], y[i, 1], y[i, 2], y[i, 3] = xi[0], xi[1], xi[2], xi[8]
        xhi = xh[i]
        for c in range(4):
            vh[i, c] = xhi[12 + c]
            s = -xhi[12 + c]
            for j in range(12):
                s -= K[c, j] * xhi[j]
            u[i, c] = s
        # Plant over one sample, input held (ZOH).
        if plant_kind == 0:
            for c in range(4):
                wr[c] = u[i, c] + v[i, c] + du0[c]
            for a in range(12):
                acc[a] = 0.0
            for b in range(12):
                xb = xi[b]
                for a in range(12):
                    acc[a] += AdT[b, a] * xb
            for c in range(4):
                wc = wr[c]
                for a in range(12):
                    acc[a] += BdT[c, a] * wc
            for c in range(3):
                wc = wind[i, c]
                for a in range(12):
                    acc[a] += EdT[c, a] * wc
            for a in range(12):
                x[i + 1, a] = acc[a]
        else:
            wr[0] = hover_thrust + u[i, 0] + v[i, 0]
            for c in range(1, 4):
                wr[c] = u[i, c] + v[i, c]
            rk4_substeps(xi, wr, wind[i], params, h, substeps, x[i + 1])
        # Observer (predictor form, driven by the tracking error).
        e[0] = y[i, 0] - r[i, 0] - xhi[0]
        e[1] = y[i, 1] - r[i, 1] - xhi[1]
        e[2] = y[i, 2] - r[i, 2] - xhi[2]
        e[3] = y[i, 3] - r[i, 3] - xhi[8]
        for a in range(nx):
            acc[a] = 0.0
        for b in range(nx):
            xb = xhi[b]
            for a in range(nx):
                acc[a] += AT[b, a] * xb
        for c in range(4):
            uc = u[i, c]
            ec = e[c]
            for a in range(nx):
                acc[a] += BT[c, a] * uc + KobT[c, a] * ec
        for a in range(nx):
            xh[i + 1, a] = acc[a]
        # Divergence checks on the new state.
        xn = x[i + 1]
        for j in range(12):
            if not math.isfinite(xn[j]):
                return 1, i + 1
        for j in range(nx):
            if not math.isfinite(xh[i + 1, j]):
                return 1, i + 1
        # Tilt is a limit of the nonlinear model (eq. 11 is singular at |theta| = pi/2); the
        # linear plant has no such limit and reports its largest angle as a metric instead.
        if plant_kind == 1 and (abs(xn[6]) > max_tilt or abs(xn[7]) > max_tilt):
            return 2, i + 1
        dx, dy, dz = xn[0] - r[i + 1, 0], xn[1] - r[i + 1, 1], xn[2] - r[i + 1, 2]
        if dx * dx + dy * dy + dz * dz > max_pos * max_pos:
            return 3, i + 1
    xn = x[n]
    y[n, 0], y[n, 1], y[n, 2], y[n, 3] = xn[0], xn[1], xn[2], xn[8]
    return 0, -1


def run_loop(inp: LoopInputs) -> tuple[np.ndarray, ...]:
    """Allocate outputs, run the kernel; returns ``(x, x_hat, y, u, v_hat, status, step)``."""
    n = inp.v.shape[0]
    nx = inp.A.shape[0]
    x = np.full((n + 1, 12), np.nan)
    xh = np.full((n + 1, nx), np.nan)
    y = np.full((n + 1, 4), np.nan)
    u = np.full((n, 4), np.nan)
    vh = np.full((n, 4), np.nan)
    x[0] = inp.x0
    xh[0] = inp.xhat0
    status, step = closed_loop(inp.plant_kind, inp.Ad, inp.Bd, inp.Ed, inp.du0, inp.params,
                               inp.hover_thrust, inp.substeps, inp.Ts, inp.K, inp.A, inp.B,
                               inp.Kob, inp.r, inp.v, inp.wind, inp.limits, x, xh, y, u, vh)
    return x, xh, y, u, vh, int(status), int(step)


def _divergence_detail(status: int, step: int, x: np.ndarray, r: np.ndarray, Ts: float,
                       limits: np.ndarray) -> str:
    xs = x[step]
    if status == TILT:
        ang = "phi" if abs(xs[6]) > limits[0] else "theta"
        val = xs[6] if ang == "phi" else xs[7]
        return f"tilt |{ang}| = {abs(val):.3g} rad > max_tilt {limits[0]:g} rad"
    if status == POSITION:
        err = float(np.linalg.norm(xs[:3] - r[step, :3]))
        return f"position error {err:.3g} m > max_position_error {limits[1]:g} m"
    return "non-finite state (overflow)"


def simulate(scenario: Scenario, design: Design) -> SimResult:
    """Simulate one closed-loop flight of ``scenario`` with ``design``.

    Returns
    -------
    SimResult
        Divergence is a result (``status="diverged"``), not an exception.
    """
    inp = prepare(scenario, design)
    x, xh, y, u, vh, status, step = run_loop(inp)
    n = inp.v.shape[0]
    t = np.arange(n + 1) * inp.Ts
    v = inp.v.copy()
    if status != OK:
        # Invalidate everything from the divergent sample on (it is outside the limits).
        x[step + 1:] = np.nan
        y[step:] = np.nan
        y[step, :] = x[step, [0, 1, 2, 8]]
        return SimResult(t=t, r=inp.r, y=y, x=x, x_hat=xh, u=u, v=v, v_hat=vh, wind=inp.wind,
                         status="diverged", diverged_at=float(step * inp.Ts),
                         diverged_reason=_divergence_detail(status, step, x, inp.r, inp.Ts,
                                                            inp.limits))
    return SimResult(t=t, r=inp.r, y=y, x=x, x_hat=xh, u=u, v=v, v_hat=vh, wind=inp.wind)
