"""``tilt-unstable``: the loop linearised on the nonlinear plant at a static tilt.

The hover linearisation hides that the thrust, tilted, couples the attitude into every
acceleration. At a static tilt ``(phi0, theta0)`` (yaw 0, rates 0) held by the thrust
``T0 = m g / (cos phi0 cos theta0)`` (the horizontal force balanced by drag, e.g. of a mean wind
or of the reference's own acceleration), the Jacobian of eqs. 8-11 is, with ``a = T0 / m``::

    d(vx')/d(phi, theta, psi, T) = (-a s_th s_phi,  a c_th c_phi,  a s_phi,  s_th c_phi / m)
    d(vy')/d(phi, theta, psi, T) = (-a c_phi,       0,             a s_th c_phi,  -s_phi / m)
    d(vz')/d(phi, theta, T)      = (-a s_phi c_th, -a c_phi s_th,  c_phi c_th / m)
    phi'   = p + t_theta s_phi q + t_theta c_phi r,   theta' = c_phi q - s_phi r,
    psi'   = (s_phi q + c_phi r) / c_theta

(drag ``-k/m`` on the air-relative velocity, torques ``1/I``, the gyroscopic terms vanish at
zero rates). Its ZOH closed with the nominal design gives ``rho(tilt)``; the limit is the
smallest tilt, over pitch, roll and the diagonal, where ``rho >= 1`` (bisection to 1e-6 rad).
It is compared with the tilt the flight needs: the reference's
``max_t atan(|a_ref + k/m (v_ref - w_mean)| / g)`` in the horizontal plane (after the ramp),
i.e. the reference's own tilt plus the mean wind's ``atan(k |w_mean| / (m g))``.
"""

from __future__ import annotations

import math

import numpy as np

from ..design import STABILITY_MARGIN, Design
from ..robustness import lagged_zoh, loop_from_plant
from ..scenario import Scenario, Vehicle
from .finding import NOTE, WARNING, Finding

#: Directions of the static tilt searched: (phi, theta) unit vectors (pitch, roll, diagonal).
DIRECTIONS = {"pitch": (0.0, 1.0), "roll": (1.0, 0.0),
              "diagonal": (math.sqrt(0.5), math.sqrt(0.5))}
#: Largest tilt searched [rad].
TILT_MAX = 1.2


def linearise_tilted(true: Vehicle, phi0: float, theta0: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Ac, Bc, Cc, Ec): the Jacobian of eqs. 8-11 at the static tilt (see the module
    docstring); inputs: thrust deviation and torques, Ec: wind velocity."""
    m, g = true.mass, true.g
    kx, ky, kz = true.drag
    ix, iy, iz = true.inertia
    sf, cf, st, ct = math.sin(phi0), math.cos(phi0), math.sin(theta0), math.cos(theta0)
    a = g / (cf * ct)  # T0 / m
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    E = np.zeros((12, 3))
    A[0, 3] = A[1, 4] = A[2, 5] = 1.0
    A[3, 3], A[4, 4], A[5, 5] = -kx / m, -ky / m, -kz / m
    A[3, 6], A[3, 7], A[3, 8] = -a * st * sf, a * ct * cf, a * sf
    A[4, 6], A[4, 7], A[4, 8] = -a * cf, 0.0, a * st * cf
    A[5, 6], A[5, 7] = -a * sf * ct, -a * cf * st
    B[3, 0], B[4, 0], B[5, 0] = st * cf / m, -sf / m, cf * ct / m
    tt = st / ct
    A[6, 9], A[6, 10], A[6, 11] = 1.0, tt * sf, tt * cf
    A[7, 10], A[7, 11] = cf, -sf
    A[8, 10], A[8, 11] = sf / ct, cf / ct
    B[9, 1], B[10, 2], B[11, 3] = 1.0 / ix, 1.0 / iy, 1.0 / iz
    E[3, 0], E[4, 1], E[5, 2] = kx / m, ky / m, kz / m
    C = np.zeros((4, 12))
    for row, col in enumerate((0, 1, 2, 8)):
        C[row, col] = 1.0
    return A, B, C, E


def rho_tilted(design: Design, true: Vehicle, phi0: float, theta0: float, delay: int = 0,
               linearise=linearise_tilted, motor_lag: float = 0.0) -> float:
    """Spectral radius of the loop linearised at the static tilt [-] (``delay`` samples of
    measurement delay, rotor lag ``motor_lag`` [s])."""
    Ac, Bc, Cc, Ec = linearise(true, phi0, theta0)
    sys = loop_from_plant(design, *lagged_zoh(Ac, Bc, Ec, Cc, design.Ts, motor_lag), delay)
    return float(np.max(np.abs(np.linalg.eigvals(sys.M))))


def tilt_limit(design: Design, true: Vehicle, direction: tuple[float, float] = (0.0, 1.0),
               delay: int = 0, linearise=linearise_tilted, motor_lag: float = 0.0) -> float:
    """The largest static tilt [rad] along ``direction`` (phi, theta) with rho < 1: 0 when
    unstable at hover, :data:`TILT_MAX` when stable up to it."""
    def unstable(t: float) -> bool:
        return not rho_tilted(design, true, direction[0] * t, direction[1] * t, delay,
                              linearise, motor_lag) < STABILITY_MARGIN

    if unstable(0.0):
        return 0.0
    lo, hi, step = 0.0, None, 0.02
    t = step
    while t <= TILT_MAX + 1e-12:
        if unstable(t):
            hi = t
            break
        lo = t
        t += step
    if hi is None:
        return TILT_MAX
    while hi - lo > 1e-6:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return lo


def needed_tilt(scenario: Scenario) -> tuple[float, float, float]:
    """(total, reference's, mean wind's) static tilt the flight needs [rad]: see the module
    docstring (the reference after ``ramp_time``)."""
    from ..trajectory import reference

    tv = scenario.true_vehicle()
    Ts, n = scenario.design.Ts, scenario.design.n_steps
    ini = scenario.plant.initial_state
    t = np.arange(n + 1) * Ts
    r = reference(scenario.trajectory, t, start=np.array([*ini.position, ini.attitude[2]]))
    ramp = float(getattr(scenario.trajectory, "ramp_time", 0.0) or 0.0)
    keep = t >= ramp - 1e-12
    v = np.gradient(r[:, :3], Ts, axis=0)
    acc = np.gradient(v, Ts, axis=0)
    k = np.asarray(tv.drag, float) / tv.mass
    wm = np.asarray(scenario.wind.mean, float) if scenario.wind.enabled else np.zeros(3)
    edge = slice(2, -2) if keep.sum() > 4 else slice(None)

    def tilt(extra: np.ndarray) -> float:
        h = (acc + k * v + extra)[keep][edge]
        if not h.size:
            return 0.0
        return float(np.max(np.arctan2(np.hypot(h[:, 0], h[:, 1]), tv.g + h[:, 2])))

    ref = tilt(np.zeros(3))
    wind = float(math.atan2(math.hypot(k[0] * wm[0], k[1] * wm[1]), tv.g))
    return tilt(-k * wm), ref, wind


def tilt_unstable(scenario: Scenario, design: Design) -> Finding:
    """``tilt-unstable``: the tilt limit of the loop against the tilt the flight needs."""
    true = scenario.true_vehicle()
    delay = scenario.sensors.delay
    lag = scenario.plant.motors.time_constant
    limits = {name: tilt_limit(design, true, dirn, delay, motor_lag=lag)
              for name, dirn in DIRECTIONS.items()}
    worst = min(limits, key=limits.get)
    lim = limits[worst]
    total, ref, wind = needed_tilt(scenario)
    pred = {"tilt_limit": lim, "direction": worst, "limits": limits, "needed": total,
            "needed_reference": ref, "needed_mean_wind": wind}
    plant = scenario.plant.model
    need = (f"the flight needs a static tilt up to {total:.3g} rad (reference {ref:.3g} rad, "
            f"mean wind {wind:.3g} rad = atan(drag x wind / weight))")
    if lim <= 0.0:
        return Finding("tilt-unstable", WARNING, "the loop is unstable already at hover "
                       f"(rho >= 1 at zero tilt); {need}", pred)
    at = (f"the loop linearised on the nonlinear plant at a static tilt stays stable (rho < 1) "
          f"up to {lim:.3g} rad ({worst}" + (f"; stable up to {TILT_MAX} rad, the largest "
                                             "searched" if lim >= TILT_MAX else "") + ")")
    if total < lim:
        return Finding("tilt-unstable", NOTE, f"{at}; {need}, within it", pred)
    where = ("the nonlinear plant will likely diverge" if plant == "nonlinear" else
             "the linear plant (linearised at hover) hides this; the nonlinear plant would "
             "likely diverge")
    # On the linear plant the tilt never enters the dynamics flown (linear-validity already
    # warns when the tilt leaves the small-angle range): a note, not a warning.
    return Finding("tilt-unstable", WARNING if plant == "nonlinear" else NOTE,
                   f"{at}, but {need}: {where} (a structured observer weight, "
                   "controller.observer.ltr, raises the limit)", pred)
