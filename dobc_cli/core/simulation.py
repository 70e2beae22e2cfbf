"""The closed loop: discrete DOBC at Ts, zero-order hold, linear or nonlinear plant.

Per sample i (paper eqs. 19, 25-26, observer driven by the tracking error as the paper does)::

    y(i)      = (x, y, z, psi) of the true state
    y_m(i)    = y(j) + bias + n(j), j = the sample the sensor holds (``sensors``: rate, delay)
    v_hat(i)  = Ceps h_hat(i)                       (first disturbance block of x_hat)
    u(i)      = -K x_hat_n(i) - v_hat(i)
    plant     : input = hover thrust m_n g of the design model + u(i) + v(i), held over Ts
                (through the rotor-speed lag when ``plant.motors`` is on)
    x_hat(i+1)= A x_hat(i) + B u(i) + K_ob (y_m(i) - r(i) - C x_hat(i))

With ``controller.frame: heading`` the horizontal parts of x_hat and of the error are taken in
the frame turned by the measured yaw for the law and the update (see :func:`closed_loop`).

``linear``: ``x(i+1) = Ad x + Bd (u + v + [(m_n - m) g, 0, 0, 0]) + Ed wind`` with (Ad, Bd, Ed)
the ZOH discretisation of the true plant's hover linearisation. ``nonlinear``: eqs. 8-11 with
fixed-step RK4, ``substeps`` per Ts. Divergence (non-finite state, tilt past the limit, position
error past the limit) stops the run; samples after it are NaN and the status says when and why.

This module prepares arrays (reference, disturbance, wind, sensor noise, matrices) with NumPy
and runs the loop in one numba-compiled kernel (:func:`dobc_cli.core.loop.closed_loop`, which
allocates nothing per step). It knows nothing of YAML, HDF5, plots or the CLI beyond the frozen
:class:`Scenario` it is given.

The parts of :func:`prepare` that are pure functions of frozen (hashable) scenario sections are
memoised: the ZOH of the true plant per (vehicle, Ts), the wind per (wind section, seed, N, Ts),
the input disturbance per (disturbance section, D, N, Ts) and the reference per (trajectory,
start, N, Ts). A sweep over the plant parameters therefore pays for the gusts once. The cached
arrays are read-only and :func:`prepare` hands out copies, so results are exactly those of the
uncached computation and a caller cannot corrupt the cache. Flights longer than
:data:`CACHE_MAX_STEPS` are not cached (memory).
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..conventions import (
    N_STATES,
    OUTPUT_IDX,
    PSI,
    X,
    Y,
    Z,
)
from ..design import Design
from ..disturbance import d_coefficients, input_disturbance
from ..scenario import Disturbance, Scenario, Vehicle, Wind
from ..trajectory import reference
from .compiled import announce
from .dynamics import linearise_hover, pack_params, zoh
from .kernel import (
    HEADING,
    LINEAR,
    MOTOR_LEN,
    NONLINEAR,
    OBSERVER,
    OK,
    PID,
    PID_LEN,
    POSITION,
    TILT,
    WORLD,
)
from .loop import closed_loop, flights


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
    y_meas : (N+1, 4) ndarray or None
        What the controller measured of (x, y, z, psi) (``sensors``; equal to ``y`` with
        perfect sensors).
    wrench : (N, 4) ndarray or None
        Total wrench the plant received (T [N], torques [N m]), averaged over each sample:
        the hover thrust + u + v after the rotor limits and the motor lag.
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
    y_meas: np.ndarray | None = None
    wrench: np.ndarray | None = None


@dataclass(frozen=True)
class LoopInputs:
    """Everything the kernel needs, as contiguous float64 arrays (built by :func:`prepare`).

    ``Ad, Bd, Ed`` (the ZOH of the true plant's hover linearisation) are zeros for the
    nonlinear plant, which does not use them. ``meas_noise`` (N+1, 12) is the measurement
    noise plus bias of each sample in state order (the observer-based controllers read the
    x, y, z, psi columns, the PID all); ``motor`` is ``(enabled, exp(-h/(2 tau)),
    exp(-h/tau), rate_limit h/2, rate_limit h, initial rotor speed)`` with h the RK4 substep.

    ``K`` is ``(4, nk)``, ``12 <= nk <= nx`` (columns past 12 multiply x_hat[12:nk]); ``Dfb``
    ``(4, 4)`` with ``use_dfb = 1`` feeds the measured error through (the kernel docstring).
    """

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
    motor: np.ndarray = field(default_factory=lambda: np.zeros(MOTOR_LEN))
    meas_noise: np.ndarray = field(default_factory=lambda: np.zeros((1, 12)))
    rate_divider: int = 1
    delay: int = 0
    frame: int = WORLD
    #: Feedthrough of the measured error into the law, ``u -= Dfb e`` (``use_dfb != 0``; see
    #: dobc_cli.core.loop.closed_loop). Zeros and 0: today's law.
    Dfb: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    use_dfb: int = 0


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
    gust = scenario.gust_seed() if w.enabled else None
    n_samples, Ts = int(n_samples), float(Ts)
    if w.enabled and w.airspeed == "auto":
        w = w.model_copy(update={"airspeed": auto_airspeed(scenario)})
    if n_samples > CACHE_MAX_STEPS:
        return _wind(w, gust, n_samples, Ts)
    return _wind_cached(w, gust, n_samples, Ts).copy()


def auto_airspeed(scenario: Scenario) -> float:
    """The Dryden airspeed of ``wind.airspeed: auto`` [m/s].

    Frozen turbulence is swept past the vehicle at its speed relative to the air, so V is the
    time average of ``|dr/dt - mean wind|`` over the reference, floored at
    :data:`~dobc_cli.scenario.AIRSPEED_FLOOR` (1 m/s): a hovering vehicle in still air has no
    meaningful Dryden airspeed, and the filters' time constants ``L/V`` grow without bound as
    V -> 0.
    """
    from ..scenario import AIRSPEED_FLOOR

    dsg = scenario.design
    n, Ts = dsg.n_steps, float(dsg.Ts)
    r = (_reference_cached(scenario.trajectory, _start(scenario), n, Ts) if n <= CACHE_MAX_STEPS
         else _reference(scenario.trajectory, _start(scenario), n, Ts))
    rel = np.gradient(r[:, :3], Ts, axis=0) - np.asarray(scenario.wind.mean, dtype=float)
    return max(AIRSPEED_FLOOR, float(np.mean(np.linalg.norm(rel, axis=1))))


def mean_wind_axes(mean: tuple[float, float, float]) -> np.ndarray:
    """Rotation (3, 3) from the turbulence axes (u, v, w) to world (x, y, z).

    u lies along the mean wind's horizontal direction, v is horizontal to its left, w is world
    z (the MIL and JSBSim convention); without a horizontal mean wind, the world axes.
    """
    mx, my = float(mean[0]), float(mean[1])
    h = math.hypot(mx, my)
    if h == 0.0:
        return np.eye(3)
    c, s = mx / h, my / h
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _wind(w: Wind, gust: int | tuple | None, n_samples: int, Ts: float) -> np.ndarray:
    if not w.enabled:
        return np.zeros((n_samples, 3))
    out = np.tile(np.asarray(w.mean, dtype=float), (n_samples, 1))
    from ..dryden import DrydenParams, generate

    L, sig = w.resolved()
    seed = gust if isinstance(gust, int) else np.random.SeedSequence(list(gust))
    gusts = generate(DrydenParams(form=w.form, airspeed=w.airspeed, scale_lengths=L,
                                  intensities=sig), Ts, n_samples, np.random.default_rng(seed))
    rot = mean_wind_axes(w.mean)
    # The identity case adds the gusts unrotated, so a wind along x is bit-identical to before.
    out += gusts if np.array_equal(rot, np.eye(3)) else gusts @ rot.T
    return np.ascontiguousarray(out)


@lru_cache(maxsize=_CACHE_SIZE)
def _wind_cached(w: Wind, gust: int | tuple | None, n_samples: int, Ts: float) -> np.ndarray:
    return _readonly(_wind(w, gust, n_samples, Ts))


#: Placeholder (Ad, Bd, Ed) of the nonlinear plant (zeros: read by nothing).
_NO_ZOH = (_readonly(np.zeros((12, 12))), _readonly(np.zeros((12, 4))),
           _readonly(np.zeros((12, 3))))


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


def measurement_noise(scenario: Scenario, n_samples: int) -> np.ndarray:
    """Measurement noise plus bias per sample in state order, ``(n_samples, 12)``.

    One standard-normal block ``(n_samples, 12)`` from ``numpy.random.default_rng(
    SeedSequence(scenario.sensor_seed()))`` scaled per state by
    :meth:`~dobc_cli.scenario.SensorNoise.state_sigmas`: every controller gets the identical
    noise on x, y, z, psi, and the PID's further noise (velocity, angles, rates) does not
    change it. Zeros when the sensors are perfect.
    """
    sen = scenario.sensors
    out = np.zeros((n_samples, N_STATES))
    sig = np.array(sen.noise.state_sigmas())
    if sig.any():
        seed = scenario.sensor_seed()
        seed = seed if isinstance(seed, int) else np.random.SeedSequence(list(seed))
        out += np.random.default_rng(seed).standard_normal((n_samples, N_STATES)) * sig
    if any(sen.bias.position) or sen.bias.yaw:
        out[:, [X, Y, Z]] += np.array(sen.bias.position)
        out[:, PSI] += sen.bias.yaw
    return out


def motor_vector(scenario: Scenario) -> np.ndarray:
    """The kernel's motor parameters (:attr:`LoopInputs.motor`); zeros when off."""
    mot, rot = scenario.plant.motors, scenario.plant.rotors
    if not mot.enabled:
        return np.zeros(MOTOR_LEN)
    h = scenario.design.Ts / scenario.plant.substeps
    tau = mot.time_constant
    rate = mot.rate_limit if mot.rate_limit is not None else math.inf
    nominal = scenario.design.model
    # The rotors start at the design model's hover (what u = 0 commands).
    omega0 = math.sqrt(nominal.mass * nominal.g / (4.0 * rot.b_t))
    return np.array([1.0, math.exp(-0.5 * h / tau), math.exp(-h / tau), 0.5 * h * rate,
                     h * rate, omega0])


def _start(scenario: Scenario) -> tuple[float, float, float, float]:
    ini = scenario.plant.initial_state
    return (*ini.position, ini.attitude[2])


def prepare(scenario: Scenario, design: Design, controller: str = "dobc") -> LoopInputs:
    """Resolve a scenario and its design into kernel inputs (reference, disturbance, matrices).

    ``controller`` is ``"dobc"``, ``"lqr"`` (the same K with a 12-state observer and no
    disturbance states, v_hat = 0) or ``"pid"`` (the cascade PID of
    :mod:`dobc_cli.baselines`). Every controller gets the identical reference, disturbance and
    wind arrays.

    The observer-based law reads two optional attributes of ``design`` (for ``"dobc"``; the
    ``"lqr"`` baseline keeps ``design.K`` and no feedthrough): ``design.K_full``, a ``(4, nk)``
    gain with ``12 <= nk <= design.nx`` whose columns past 12 multiply ``x_hat[12:nk]``
    (used instead of ``design.K`` when present and not None), and ``design.Dfb``, a ``(4, 4)``
    feedthrough ``u -= Dfb (y_m - r)`` (in the observer's frame; used when present and not
    None). Without them the law is today's, bit for bit.

    Every array is freshly allocated, contiguous and writable except ``K, A, B, Kob``: read-only
    views of the design's arrays. (Read-only whatever the design's own flags, e.g. after a
    pickle round trip, which drops them: the kernel is compiled per array type, and a writable
    variant would cost a second compilation.)
    """
    dsg = scenario.design
    n, Ts = dsg.n_steps, float(dsg.Ts)
    true = scenario.true_vehicle()
    nominal = dsg.model
    if scenario.plant.model == "linear":
        Ad, Bd, Ed = _plant_zoh(true, Ts)
    else:
        # The nonlinear plant does not use them; skipping the matrix exponential per distinct
        # true plant matters in a sweep over the plant's parameters.
        Ad, Bd, Ed = _NO_ZOH
    dist = scenario.disturbance
    spec, omega = scenario.disturbance_generator()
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
    sen = scenario.sensors
    extra: dict = {"rotor": rotor, "motor": motor_vector(scenario),
                   "meas_noise": measurement_noise(scenario, n + 1),
                   "rate_divider": sen.rate_divider, "delay": sen.delay,
                   "frame": HEADING if scenario.controller.frame == "heading" else WORLD}
    K, A, B, Kob = (_readonly_view(design.K), _readonly_view(design.kernel_A),
                    _readonly_view(design.B), _readonly_view(design.Kob))
    xhat0 = np.zeros(design.nx)
    if controller == "dobc":
        K_full, Dfb = getattr(design, "K_full", None), getattr(design, "Dfb", None)
        if K_full is not None:
            K = _readonly_view(np.asarray(K_full, dtype=float))
            if K.ndim != 2 or K.shape[0] != 4 or not 12 <= K.shape[1] <= design.nx:
                raise ValueError(f"design.K_full must be (4, nk) with 12 <= nk <= nx = "
                                 f"{design.nx} (got {K.shape})")
        if Dfb is not None:
            Dfb = np.ascontiguousarray(Dfb, dtype=float)
            if Dfb.shape != (4, 4):
                raise ValueError(f"design.Dfb must be (4, 4) (got {Dfb.shape})")
            extra.update(Dfb=Dfb.copy(), use_dfb=1)
    if controller == "lqi":
        # LQR with integral action: w = Ki z in the 4-entry disturbance block (baselines.LQIDesign).
        lqi = design.lqi_design()
        K, A, B, Kob = (_readonly_view(lqi.Kx), _readonly_view(lqi.A), _readonly_view(lqi.B),
                        _readonly_view(lqi.Kob))
        xhat0 = np.zeros(16)
    elif controller == "lqr":
        A, B = _readonly_view(design.An), _readonly_view(design.Bn)
        Kob = _readonly_view(design.lqr_observer())
        xhat0 = np.zeros(12)
        extra["nv"] = 0
    elif controller == "pid":
        from ..baselines import pid_vector

        extra.update(ctrl_kind=PID, nv=0, pid=pid_vector(scenario.pid),
                     nominal=pack_params(nominal.mass, nominal.g, nominal.inertia,
                                         nominal.drag),
                     rdot=np.ascontiguousarray(np.gradient(r, Ts, axis=0)))
        xhat0 = np.zeros(3)
    elif controller != "dobc":
        raise ValueError(f"unknown controller {controller!r}; one of dobc, pid, lqr, lqi")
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
        limits=np.array([scenario.tilt_limit(), lim.max_position_error]),
        **extra,
    )


#: The kernel's inputs, by name, in its argument order: read from its signature, so that the
#: order is stated once (tests/test_simulation.py checks each is a LoopInputs field).
KERNEL_INPUTS = tuple(inspect.signature(closed_loop).parameters)[:-8]


def kernel_args(inp: LoopInputs, x: np.ndarray, xh: np.ndarray, y: np.ndarray, u: np.ndarray,
                vh: np.ndarray, sat: np.ndarray, ym: np.ndarray, wr: np.ndarray) -> tuple:
    """The arguments of :func:`closed_loop` for ``inp`` and preallocated outputs."""
    return (*(getattr(inp, name) for name in KERNEL_INPUTS), x, xh, y, u, vh, sat, ym, wr)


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


def allocate_extra(inp: LoopInputs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The further outputs ``(sat (N,) zeros, y_meas (N+1, 4), wrench (N, 4))``, NaN-filled."""
    n = inp.v.shape[0]
    return (np.zeros(n, dtype=np.int64), np.full((n + 1, 4), np.nan),
            np.full((n, 4), np.nan))


def run_loop_full(inp: LoopInputs) -> tuple[np.ndarray, ...]:
    """As :func:`run_loop`, plus the per-sample count of saturated rotors ``(N,)``, the
    measurement ``y_meas (N+1, 4)`` and the applied wrench ``(N, 4)``."""
    # Uninitialised (the kernel writes every entry, NaN from a divergence on): filling 0.7 MB
    # first cost 50 us, 7 % of a flight.
    n = inp.v.shape[0]
    nx = inp.A.shape[0] if inp.ctrl_kind == OBSERVER else 3
    x, xh = np.empty((n + 1, 12)), np.empty((n + 1, nx))
    x[0], xh[0] = inp.x0, inp.xhat0
    y, ym = np.empty((n + 1, 4)), np.empty((n + 1, 4))
    u, vh, wr = np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 4))
    sat = np.empty(n, dtype=np.int64)
    status, step = closed_loop(*kernel_args(inp, x, xh, y, u, vh, sat, ym, wr))
    return x, xh, y, u, vh, int(status), int(step), sat, ym, wr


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


def _check_arguments(fn: str, scenario: object, design: object, controller: object) -> None:
    from ..errors import ConfigError
    from ..scenario import CONTROLLERS
    from ..scenario.door import need_scenario

    need_scenario(fn, scenario)
    if not isinstance(design, Design):
        raise ConfigError(f"{fn}: design must be a Design (dobc_cli.design_for(scenario)), got "
                          f"{type(design).__name__}")
    known = (*CONTROLLERS, *(c for c in scenario.controllers if isinstance(c, str)))
    if not isinstance(controller, str) or controller not in known:
        raise ConfigError(f"{fn}: controller {controller!r}: one of {', '.join(known)}")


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

    Raises
    ------
    ConfigError
        A wrong argument type, or a controller dobc does not know.
    """
    _check_arguments("simulate", scenario, design, controller)
    with announce("flight", (flights,)):  # before the wind and disturbance generators compile
        inp = prepare(scenario, design, controller)
        x, xh, y, u, vh, status, step, sat, ym, wr = run_loop_full(inp)
    n = inp.v.shape[0]
    t = np.arange(n + 1) * inp.Ts
    v = inp.v.copy()
    common = dict(t=t, r=inp.r, y=y, x=x, x_hat=xh, u=u, v=v, v_hat=vh, wind=inp.wind,
                  controller=controller, y_meas=ym, wrench=wr,
                  saturated=sat if scenario.plant.rotors.enabled else None)
    if status != OK:
        # Invalidate everything from the divergent sample on (it is outside the limits).
        x[step + 1:] = np.nan
        y[step:] = np.nan
        y[step, :] = x[step, list(OUTPUT_IDX)]
        return SimResult(**common, status="diverged", diverged_at=float(step * inp.Ts),
                         diverged_reason=_divergence_detail(status, step, x, inp.r, inp.Ts,
                                                            inp.limits))
    return SimResult(**common)
