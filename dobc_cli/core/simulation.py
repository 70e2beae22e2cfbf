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

The input arrays are memoised where they are pure functions of frozen scenario sections
(:mod:`.inputs`); :func:`prepare` hands out copies, so results are exactly those of the
uncached computation and a caller cannot corrupt the cache.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..conventions import OUTPUT_IDX
from ..design import Design
from ..scenario import Scenario
from .compiled import announce
from .dynamics import pack_params
from .inputs import (
    _NO_ZOH,
    _disturbance,
    _disturbance_cached,
    _plant_zoh,
    _readonly_view,
    _reference,
    _reference_cached,
    _reference_key,
    _reference_rate,
    _start,
    measurement_noise,  # noqa: F401 - re-exported (the one-noise-array API of this module)
    motor_vector,
    noise_rows,
    wind_samples,
)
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
    x, y, z, psi columns, the PID all), or one row that serves every sample (perfect
    sensors: :func:`prepare` gives one row of zeros); ``motor`` is ``(enabled, exp(-h/(2 tau)),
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
    return prepare_controllers(scenario, design, (controller,))[0]


def prepare_controllers(scenario: Scenario, design: Design, controllers: Sequence[str]
                        ) -> list[LoopInputs]:
    """:func:`prepare` of one flight for several controllers, ``[prepare(scenario, design, c)
    for c in controllers]`` equal value for value, the flight's own arrays (reference, input
    disturbance, wind, measurement noise, the true plant) computed once.

    With several controllers those arrays are SHARED between the returned inputs (the batched
    kernel stacks them, reading only): a caller that writes into one input's ``r``, ``v``,
    ``wind`` ... writes into all of them. A single controller's are its own, as
    :func:`prepare`'s.
    """
    flight = _flight_inputs(scenario)
    return [LoopInputs(**flight, **_controller_inputs(scenario, design, c, flight["r"]))
            for c in controllers]


def _flight_inputs(scenario: Scenario) -> dict:
    """The :class:`LoopInputs` fields that do not depend on the controller (fresh arrays)."""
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
    key = _reference_key(scenario)
    if key is not None:
        v = _disturbance_cached(dist, spec, omega, n, Ts).copy()
        r = _reference_cached(*key).copy()
    else:
        v = _disturbance(dist, spec, omega, n, Ts)
        r = _reference(scenario.trajectory, _start(scenario), n, Ts)
    lim = scenario.plant.limits
    rot = scenario.plant.rotors
    sen = scenario.sensors
    return dict(
        plant_kind=LINEAR if scenario.plant.model == "linear" else NONLINEAR,
        Ad=Ad.copy(), Bd=Bd.copy(), Ed=Ed.copy(),
        du0=np.array([(nominal.mass * nominal.g - true.mass * true.g), 0.0, 0.0, 0.0]),
        params=pack_params(true.mass, true.g, true.inertia, true.drag),
        hover_thrust=nominal.mass * nominal.g,
        substeps=scenario.plant.substeps, Ts=Ts,
        r=r, v=v, wind=wind_samples(scenario, n + 1, Ts),
        x0=np.array(scenario.plant.initial_state.vector(), dtype=float),
        limits=np.array([scenario.tilt_limit(), lim.max_position_error]),
        rotor=np.array([1.0 if rot.enabled else 0.0, rot.b_t, rot.k_d, rot.d_mm,
                        rot.omega_min**2, rot.omega_max**2]),
        motor=motor_vector(scenario), meas_noise=noise_rows(scenario, n + 1),
        rate_divider=sen.rate_divider, delay=sen.delay,
        frame=HEADING if scenario.controller.frame == "heading" else WORLD)


def _controller_inputs(scenario: Scenario, design: Design, controller: str, r: np.ndarray
                       ) -> dict:
    """The :class:`LoopInputs` fields of ``controller`` (gains, observer, its initial state;
    ``r`` the flight's reference, for the PID's ``rdot``)."""
    extra: dict = {}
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

        nominal = scenario.design.model
        extra.update(ctrl_kind=PID, nv=0, pid=pid_vector(scenario.pid),
                     nominal=pack_params(nominal.mass, nominal.g, nominal.inertia,
                                         nominal.drag),
                     rdot=_reference_rate(r, float(scenario.design.Ts), _reference_key(scenario)))
        xhat0 = np.zeros(3)
    elif controller != "dobc":
        raise ValueError(f"unknown controller {controller!r}; one of dobc, pid, lqr, lqi")
    return dict(K=K, A=A, B=B, Kob=Kob, xhat0=xhat0, **extra)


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


def allocate_outputs(inp: LoopInputs, filled: bool = True) -> tuple[np.ndarray, ...]:
    """``(x, x_hat, y, u, v_hat)`` for a flight, NaN-filled (``filled=False``: uninitialised,
    for the compiled loop, which writes every entry), with ``x[0]`` and ``x_hat[0]`` set.

    ``x_hat`` has the observer's nx columns (the PID: its three error integrals).
    """
    new = _new(filled)
    n = inp.v.shape[0]
    nx = inp.A.shape[0] if inp.ctrl_kind == OBSERVER else 3
    x, xh = new((n + 1, 12)), new((n + 1, nx))
    x[0] = inp.x0
    xh[0] = inp.xhat0
    return x, xh, new((n + 1, 4)), new((n, 4)), new((n, 4))


def allocate_extra(inp: LoopInputs, filled: bool = True
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The further outputs ``(sat (N,) zeros, y_meas (N+1, 4), wrench (N, 4))``, NaN-filled
    (``filled=False``: uninitialised, as :func:`allocate_outputs`)."""
    n = inp.v.shape[0]
    sat = np.zeros(n, dtype=np.int64) if filled else np.empty(n, dtype=np.int64)
    new = _new(filled)
    return sat, new((n + 1, 4)), new((n, 4))


def _new(filled: bool):
    """NaN-filled or uninitialised float arrays (filling a flight's 0.7 MB costs 50 us, 7 % of
    the flight, where the compiled loop writes every entry anyway)."""
    return (lambda shape: np.full(shape, np.nan)) if filled else np.empty


def run_loop_full(inp: LoopInputs) -> tuple[np.ndarray, ...]:
    """As :func:`run_loop`, plus the per-sample count of saturated rotors ``(N,)``, the
    measurement ``y_meas (N+1, 4)`` and the applied wrench ``(N, 4)``."""
    x, xh, y, u, vh = allocate_outputs(inp, filled=False)
    sat, ym, wr = allocate_extra(inp, filled=False)
    status, step = closed_loop(*kernel_args(inp, x, xh, y, u, vh, sat, ym, wr))
    return x, xh, y, u, vh, int(status), int(step), sat, ym, wr


def mark_divergence(status: int, step: int, x: np.ndarray, y: np.ndarray, inp: LoopInputs
                    ) -> str:
    """A flight that diverged at sample ``step`` (the loop bodies have blanked its outputs
    from there on): the divergent sample keeps its true output ``y[step]`` (set in place);
    returns the reason, as :attr:`SimResult.diverged_reason`. ``x, y``: the flight's own
    ``(N+1, 12)`` and ``(N+1, 4)`` arrays (views into a batch's are fine)."""
    y[step, :] = x[step, list(OUTPUT_IDX)]
    return _divergence_detail(status, step, x, inp.r, inp.Ts, inp.limits)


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
        return SimResult(**common, status="diverged", diverged_at=float(step * inp.Ts),
                         diverged_reason=mark_divergence(status, step, x, y, inp))
    return SimResult(**common)
