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
#: Controller kinds of the kernels: observer-based state feedback (DOBC, and LQR with nv = 0),
#: and the cascade PID.
OBSERVER, PID = 0, 1
PID_LEN = 11
OK, NONFINITE, TILT, POSITION = 0, 1, 2, 3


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
        Controller name (``"dobc"``, ``"pid"``, ``"lqr"``).
    saturated : (N,) ndarray or None
        Number of rotors at a speed limit per sample (rotor limits on), else None.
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
    saturated: np.ndarray | None = None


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
    ctrl_kind: int = 0
    nv: int = 4
    rotor: np.ndarray = field(default_factory=lambda: np.zeros(6))
    pid: np.ndarray = field(default_factory=lambda: np.zeros(PID_LEN))
    nominal: np.ndarray = field(default_factory=lambda: np.zeros(8))
    #: Reference derivative for the PID's velocity terms: a central difference of the known
    #: reference (np.gradient), so it uses r(i+1) -- fine for a planned trajectory.
    rdot: np.ndarray = field(default_factory=lambda: np.zeros((1, 4)))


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
    if not w.enabled:
        return np.zeros((n_samples, 3))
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


def prepare(scenario: Scenario, design: Design, controller: str = "dobc") -> LoopInputs:
    """Resolve a scenario and its design into kernel inputs (reference, disturbance, matrices).

    ``controller`` is ``"dobc"``, ``"lqr"`` (the same K with a 12-state observer and no
    disturbance states, v_hat = 0) or ``"pid"`` (the cascade PID of
    :mod:`dobc_cli.baselines`). Every controller gets the identical reference, disturbance and
    wind arrays.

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
    rot = scenario.plant.rotors
    rotor = np.array([1.0 if rot.enabled else 0.0, rot.b_t, rot.k_d, rot.d_mm,
                      rot.omega_min**2, rot.omega_max**2])
    extra: dict = {"rotor": rotor}
    K, A, B, Kob = (_readonly_view(design.K), _readonly_view(design.A),
                    _readonly_view(design.B), _readonly_view(design.Kob))
    xhat0 = np.zeros(design.nx)
    if controller == "lqr":
        from .baselines import lqr_observer

        A, B = _readonly_view(design.An), _readonly_view(design.Bn)
        Kob = _readonly_view(lqr_observer(design, dsg.Qo, dsg.Ro))
        xhat0 = np.zeros(12)
        extra["nv"] = 0
    elif controller == "pid":
        from .baselines import pid_vector

        extra.update(ctrl_kind=PID, nv=0, pid=pid_vector(scenario.pid),
                     nominal=np.array([nominal.mass, nominal.g, *nominal.inertia,
                                       *nominal.drag]),
                     rdot=np.ascontiguousarray(np.gradient(r, Ts, axis=0)))
        xhat0 = np.zeros(3)
    elif controller != "dobc":
        raise ValueError(f"unknown controller {controller!r}; one of dobc, pid, lqr")
    return LoopInputs(
        plant_kind=LINEAR if scenario.plant.model == "linear" else NONLINEAR,
        Ad=Ad.copy(), Bd=Bd.copy(), Ed=Ed.copy(),
        du0=np.array([(nominal.mass * nominal.g - true.mass * true.g), 0.0, 0.0, 0.0]),
        params=pack_params(true.mass, true.g, true.inertia, true.drag),
        hover_thrust=nominal.mass * nominal.g,
        substeps=scenario.plant.substeps, Ts=Ts,
        K=K, A=A, B=B, Kob=Kob,
        r=r, v=v, wind=wind,
        x0=np.array(scenario.plant.initial_state.vector(), dtype=float),
        xhat0=xhat0,
        limits=np.array([lim.tilt_limit(scenario.plant.model), lim.max_position_error]),
        **extra,
    )


@numba.njit(cache=True)
def _clip(w, lo, hi):  # pragma: no cover - jitted
    if w < lo:
        return lo, 1
    if w > hi:
        return hi, 1
    return w, 0


@numba.njit(cache=True)
def mix_clip(tw, rotor):  # pragma: no cover - jitted
    """Rotor mixing of eq. 1 with speed limits, in place on the total wrench ``tw``.

    ``rotor = [enabled, b_t, k_d, d_mm, omega_min^2, omega_max^2]``. The wrench
    (T, tau_phi, tau_theta, tau_psi) is inverted to squared speeds w_i, clipped, and mapped
    back. Returns the number of rotors at a limit. (Scalars only: no per-step allocation.)
    """
    b, kd, d, lo, hi = rotor[1], rotor[2], rotor[3], rotor[4], rotor[5]
    S = tw[0] / b
    P = tw[1] / (d * b)
    Q = tw[2] / (d * b)
    R = tw[3] / kd
    w13 = 0.5 * (S + R)
    w24 = 0.5 * (S - R)
    w1, n1 = _clip(0.5 * (w13 - Q), lo, hi)
    w3, n3 = _clip(0.5 * (w13 + Q), lo, hi)
    w2, n2 = _clip(0.5 * (w24 - P), lo, hi)
    w4, n4 = _clip(0.5 * (w24 + P), lo, hi)
    tw[0] = b * (w1 + w2 + w3 + w4)
    tw[1] = d * b * (w4 - w2)
    tw[2] = d * b * (w3 - w1)
    tw[3] = kd * (w1 + w3 - w2 - w4)
    return n1 + n2 + n3 + n4


@numba.njit(cache=True)
def _transpose_plant(Ad, Bd, Ed):  # pragma: no cover - jitted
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
    return AdT, BdT, EdT


@numba.njit(cache=True)
def plant_step(plant_kind, xi, ui, vi, windi, AdT, BdT, EdT, du0, params, hover_thrust, h,
               substeps, rotor, wr, acc, out):  # pragma: no cover - jitted
    """Advance the true plant over one sample with ``u + v`` held; writes ``out``.

    Returns the number of saturated rotors (0 when the rotor model is off).
    """
    nsat = 0
    if rotor[0] != 0.0:
        # The rotors see the total wrench: hover thrust of the design model + u + v.
        wr[0] = hover_thrust + ui[0] + vi[0]
        for c in range(1, 4):
            wr[c] = ui[c] + vi[c]
        nsat = mix_clip(wr, rotor)
        if plant_kind == 0:
            wr[0] = wr[0] - hover_thrust + du0[0]
    elif plant_kind == 0:
        for c in range(4):
            wr[c] = ui[c] + vi[c] + du0[c]
    else:
        wr[0] = hover_thrust + ui[0] + vi[0]
        for c in range(1, 4):
            wr[c] = ui[c] + vi[c]
    if plant_kind == 0:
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
            wc = windi[c]
            for a in range(12):
                acc[a] += EdT[c, a] * wc
        for a in range(12):
            out[a] = acc[a]
    else:
        rk4_substeps(xi, wr, windi, params, h, substeps, out)
    return nsat


@numba.njit(cache=True)
def check_state(plant_kind, xn, r_next, max_tilt, max_pos):  # pragma: no cover - jitted
    """Divergence code of a new state: 0 ok, 1 non-finite, 2 tilt, 3 position."""
    for j in range(12):
        if not math.isfinite(xn[j]):
            return 1
    # The tilt limit is inf on the linear plant unless the scenario sets one (Limits).
    if abs(xn[6]) > max_tilt or abs(xn[7]) > max_tilt:
        return 2
    dx, dy, dz = xn[0] - r_next[0], xn[1] - r_next[1], xn[2] - r_next[2]
    if dx * dx + dy * dy + dz * dz > max_pos * max_pos:
        return 3
    return 0


@numba.njit(cache=True)
def closed_loop(plant_kind, Ad, Bd, Ed, du0, params, hover_thrust, substeps, Ts, K, A, B, Kob,
                r, v, wind, limits, nv, rotor, x, xh, y, u, vh, sat):  # pragma: no cover
    """Observer-based loop (DOBC; the LQR baseline with ``nv = 0``) in place on preallocated
    outputs (``x[0]``, ``xh[0]`` set by the caller).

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
    AdT, BdT, EdT = _transpose_plant(Ad, Bd, Ed)
    h = Ts / substeps
    max_tilt, max_pos = limits[0], limits[1]
    for i in range(n):
        xi = x[i]
        y[i, 0], y[i, 1], y[i, 2], y[i, 3] = xi[0], xi[1], xi[2], xi[8]
        xhi = xh[i]
        for c in range(4):
            vhat = xhi[12 + c] if nv > 0 else 0.0
            vh[i, c] = vhat
            s = -vhat
            for j in range(12):
                s -= K[c, j] * xhi[j]
            u[i, c] = s
        sat[i] = plant_step(plant_kind, xi, u[i], v[i], wind[i], AdT, BdT, EdT, du0, params,
                            hover_thrust, h, substeps, rotor, wr, acc, x[i + 1])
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
        code = check_state(plant_kind, x[i + 1], r[i + 1], max_tilt, max_pos)
        if code == 0:
            for j in range(nx):
                if not math.isfinite(xh[i + 1, j]):
                    code = 1
        if code != 0:
            return code, i + 1
    xn = x[n]
    y[n, 0], y[n, 1], y[n, 2], y[n, 3] = xn[0], xn[1], xn[2], xn[8]
    return 0, -1


@numba.njit(cache=True)
def pid_law(xi, ri, rdi, integ, gains, nominal, ui):  # pragma: no cover - jitted
    """Cascade PID (see :mod:`dobc_cli.baselines`): writes ``ui`` (deviation from hover).

    ``nominal = [m, g, Ix, Iy, Iz, ...]`` of the design model; ``integ`` holds the integrals of
    the x, y, z position errors [m s].
    """
    kp, ki, kd = gains[0], gains[1], gains[2]
    kpz, kiz, kdz = gains[3], gains[4], gains[5]
    kpa, kda, kpy, kdy, tilt = gains[6], gains[7], gains[8], gains[9], gains[10]
    m, g = nominal[0], nominal[1]
    ax = kp * (ri[0] - xi[0]) + ki * integ[0] + kd * (rdi[0] - xi[3])
    ay = kp * (ri[1] - xi[1]) + ki * integ[1] + kd * (rdi[1] - xi[4])
    az = kpz * (ri[2] - xi[2]) + kiz * integ[2] + kdz * (rdi[2] - xi[5])
    psi = xi[8]
    cps, sps = math.cos(psi), math.sin(psi)
    theta_d = min(max((ax * cps + ay * sps) / g, -tilt), tilt)
    phi_d = min(max((ax * sps - ay * cps) / g, -tilt), tilt)
    tilt_factor = math.cos(xi[6]) * math.cos(xi[7])
    thrust = m * (g + az) / max(tilt_factor, 0.1)
    ui[0] = max(thrust, 0.0) - m * g
    ui[1] = nominal[2] * (kpa * (phi_d - xi[6]) - kda * xi[9])
    ui[2] = nominal[3] * (kpa * (theta_d - xi[7]) - kda * xi[10])
    ui[3] = nominal[4] * (kpy * (ri[3] - xi[8]) - kdy * xi[11])


@numba.njit(cache=True)
def closed_loop_pid(plant_kind, Ad, Bd, Ed, du0, params, hover_thrust, substeps, Ts, gains,
                    nominal, r, rdot, v, wind, limits, rotor, x, xh, y, u, vh, sat
                    ):  # pragma: no cover - jitted
    """The PID baseline's loop; ``xh`` holds its integrator states (x, y, z) [m s]."""
    n = u.shape[0]
    wr = np.empty(4)
    acc = np.empty(12)
    AdT, BdT, EdT = _transpose_plant(Ad, Bd, Ed)
    h = Ts / substeps
    max_tilt, max_pos = limits[0], limits[1]
    for i in range(n):
        xi = x[i]
        y[i, 0], y[i, 1], y[i, 2], y[i, 3] = xi[0], xi[1], xi[2], xi[8]
        pid_law(xi, r[i], rdot[i], xh[i], gains, nominal, u[i])
        for c in range(4):
            vh[i, c] = 0.0
        sat[i] = plant_step(plant_kind, xi, u[i], v[i], wind[i], AdT, BdT, EdT, du0, params,
                            hover_thrust, h, substeps, rotor, wr, acc, x[i + 1])
        for c in range(3):
            xh[i + 1, c] = xh[i, c] + Ts * (r[i, c] - xi[c])
        code = check_state(plant_kind, x[i + 1], r[i + 1], max_tilt, max_pos)
        if code != 0:
            return code, i + 1
    xn = x[n]
    y[n, 0], y[n, 1], y[n, 2], y[n, 3] = xn[0], xn[1], xn[2], xn[8]
    return 0, -1


def run_loop(inp: LoopInputs) -> tuple[np.ndarray, ...]:
    """Allocate outputs, run the kernel; returns ``(x, x_hat, y, u, v_hat, status, step)``.

    The saturation counts of the last call are returned by :func:`run_loop_full`.
    """
    return run_loop_full(inp)[:7]


def allocate_outputs(inp: LoopInputs) -> tuple[np.ndarray, ...]:
    """NaN-filled ``(x, x_hat, y, u, v_hat)`` for a flight, with ``x[0]`` and ``x_hat[0]`` set.

    ``x_hat`` has the observer's nx columns (the PID: its three error integrals).
    """
    n = inp.v.shape[0]
    nx = inp.A.shape[0] if inp.ctrl_kind == OBSERVER else 3
    x = np.full((n + 1, 12), np.nan)
    xh = np.full((n + 1, nx), np.nan)
    x[0] = inp.x0
    xh[0] = inp.xhat0
    return x, xh, np.full((n + 1, 4), np.nan), np.full((n, 4), np.nan), np.full((n, 4), np.nan)


def run_loop_full(inp: LoopInputs) -> tuple[np.ndarray, ...]:
    """As :func:`run_loop`, plus the per-sample count of saturated rotors ``(N,)``."""
    x, xh, y, u, vh = allocate_outputs(inp)
    sat = np.zeros(inp.v.shape[0], dtype=np.int64)
    if inp.ctrl_kind == OBSERVER:
        status, step = closed_loop(inp.plant_kind, inp.Ad, inp.Bd, inp.Ed, inp.du0, inp.params,
                                   inp.hover_thrust, inp.substeps, inp.Ts, inp.K, inp.A, inp.B,
                                   inp.Kob, inp.r, inp.v, inp.wind, inp.limits, inp.nv,
                                   inp.rotor, x, xh, y, u, vh, sat)
    else:
        status, step = closed_loop_pid(inp.plant_kind, inp.Ad, inp.Bd, inp.Ed, inp.du0,
                                       inp.params, inp.hover_thrust, inp.substeps, inp.Ts,
                                       inp.pid, inp.nominal, inp.r, inp.rdot, inp.v, inp.wind,
                                       inp.limits, inp.rotor, x, xh, y, u, vh, sat)
    return x, xh, y, u, vh, int(status), int(step), sat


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


def simulate(scenario: Scenario, design: Design, controller: str = "dobc") -> SimResult:
    """Simulate one closed-loop flight of ``scenario`` with ``design``.

    Parameters
    ----------
    scenario : Scenario
    design : Design
        The DOBC design (the LQR baseline reuses its K).
    controller : str
        ``"dobc"``, ``"lqr"`` or ``"pid"``.

    Returns
    -------
    SimResult
        Divergence is a result (``status="diverged"``), not an exception.
    """
    inp = prepare(scenario, design, controller)
    x, xh, y, u, vh, status, step, sat = run_loop_full(inp)
    n = inp.v.shape[0]
    t = np.arange(n + 1) * inp.Ts
    v = inp.v.copy()
    common = dict(t=t, r=inp.r, y=y, x=x, x_hat=xh, u=u, v=v, v_hat=vh, wind=inp.wind,
                  controller=controller,
                  saturated=sat if scenario.plant.rotors.enabled else None)
    if status != OK:
        # Invalidate everything from the divergent sample on (it is outside the limits).
        x[step + 1:] = np.nan
        y[step:] = np.nan
        y[step, :] = x[step, [0, 1, 2, 8]]
        return SimResult(**common, status="diverged", diverged_at=float(step * inp.Ts),
                         diverged_reason=_divergence_detail(status, step, x, inp.r, inp.Ts,
                                                            inp.limits))
    return SimResult(**common)
