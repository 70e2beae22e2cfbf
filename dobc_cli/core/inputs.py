"""The per-flight input arrays of the closed loop, memoised: wind, input disturbance, reference,
measurement noise, the true plant's ZOH.

The parts of :func:`dobc_cli.core.simulation.prepare` that are pure functions of frozen
(hashable) scenario sections are memoised: the ZOH of the true plant per (vehicle, Ts), the
Dryden model per wind section and the wind per (wind section, seed, N, Ts), the input
disturbance per (disturbance section, D, N, Ts) and the reference (and its rate, for the PID)
per (trajectory, start, N, Ts), with the Dryden airspeed of ``airspeed: auto`` per the same and
the mean wind. A sweep over the plant parameters therefore pays for the gusts
once, and a Monte Carlo realisation pays for its own seed's draws only. The cached arrays are
read-only and the callers get copies, so results are exactly those of the uncached computation
and a caller cannot corrupt the cache. Flights longer than :data:`CACHE_MAX_STEPS` are not
cached (memory).

May import: the foundations, the scenario and the flat numerics that build the inputs
(disturbance, trajectory, dryden) and :mod:`.dynamics`; nothing compiled is defined here.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..conventions import N_STATES, PSI, X, Y, Z
from ..disturbance import d_coefficients, input_disturbance
from ..scenario import Disturbance, Scenario, Vehicle, Wind
from ..trajectory import reference
from .dynamics import linearise_hover, zoh
from .kernel import MOTOR_LEN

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
    dsg = scenario.design
    n, Ts = dsg.n_steps, float(dsg.Ts)
    args = (scenario.trajectory, _start(scenario), n, Ts, tuple(scenario.wind.mean))
    # The same for every seed of a scenario: memoised with the reference (0.1 ms a seed).
    return _auto_airspeed_cached(*args) if n <= CACHE_MAX_STEPS else _auto_airspeed(*args)


def _auto_airspeed(traj: object, start: tuple, n: int, Ts: float,
                   mean: tuple[float, float, float]) -> float:
    from ..scenario import AIRSPEED_FLOOR

    r = (_reference_cached(traj, start, n, Ts) if n <= CACHE_MAX_STEPS
         else _reference(traj, start, n, Ts))
    rel = np.gradient(r[:, :3], Ts, axis=0) - np.asarray(mean, dtype=float)
    return max(AIRSPEED_FLOOR, float(np.mean(np.linalg.norm(rel, axis=1))))


@lru_cache(maxsize=_CACHE_SIZE)
def _auto_airspeed_cached(traj: object, start: tuple, n: int, Ts: float,
                          mean: tuple[float, float, float]) -> float:
    return _auto_airspeed(traj, start, n, Ts, mean)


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


@lru_cache(maxsize=_CACHE_SIZE)
def _gust_model(w: Wind) -> tuple[object, np.ndarray | None]:
    """(Dryden parameters, rotation of the gusts to world axes or None) of a wind section."""
    from ..dryden import DrydenParams

    L, sig = w.resolved()
    rot = mean_wind_axes(w.mean)
    return (DrydenParams(form=w.form, airspeed=w.airspeed, scale_lengths=L, intensities=sig),
            None if np.array_equal(rot, np.eye(3)) else _readonly(rot))


def _wind(w: Wind, gust: int | tuple | None, n_samples: int, Ts: float) -> np.ndarray:
    if not w.enabled:
        return np.zeros((n_samples, 3))
    from ..dryden import generate

    params, rot = _gust_model(w)
    seed = gust if isinstance(gust, int) else np.random.SeedSequence(list(gust))
    gusts = generate(params, Ts, n_samples, np.random.default_rng(seed))
    # The gusts plus the mean, entry by entry (the bits of the mean tiled plus the gusts:
    # addition commutes). The identity case adds the gusts unrotated, so a wind along x is
    # bit-identical to before.
    return np.ascontiguousarray((gusts if rot is None else gusts @ rot.T)
                                + np.asarray(w.mean, dtype=float))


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


@lru_cache(maxsize=_CACHE_SIZE)
def _d_coefficients(spec: object, omega_d: float) -> np.ndarray:
    return _readonly(d_coefficients(spec, omega_d))


def _disturbance(dist: Disturbance, spec: object, omega_d: float, n: int, Ts: float
                 ) -> np.ndarray:
    dgen = _d_coefficients(spec, omega_d)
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


def _reference_rate(r: np.ndarray, Ts: float, key: tuple | None = None) -> np.ndarray:
    """``np.gradient(r, Ts, axis=0)`` (the PID's ``rdot``), memoised by the reference's key."""
    if key is None:
        return np.ascontiguousarray(np.gradient(r, Ts, axis=0))
    return _rdot_cached(*key).copy()


@lru_cache(maxsize=_CACHE_SIZE)
def _rdot_cached(traj: object, start: tuple, n: int, Ts: float) -> np.ndarray:
    return _readonly(_reference_rate(_reference_cached(traj, start, n, Ts), Ts))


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


def noise_rows(scenario: Scenario, n_samples: int) -> np.ndarray:
    """The loop's measurement-noise input: :func:`measurement_noise`, or one row of zeros
    ``(1, 12)`` when the sensors are perfect (no noise, no bias).

    One row serves every sample in the loop bodies (:mod:`.loop`), so a batch of perfect
    sensors stacks 12 numbers a flight instead of ``12 (N+1)``, and the loop reads them from
    one cache line. (A fresh writable array: a read-only one is another compiled type.)
    """
    if perfect_sensors(scenario.sensors):
        return np.zeros((1, N_STATES))
    return measurement_noise(scenario, n_samples)


def perfect_sensors(sensors: object) -> bool:
    """No measurement noise and no bias: where :func:`measurement_noise` gives zeros (so
    :func:`noise_rows` gives its one row instead)."""
    return not (any(sensors.noise.state_sigmas()) or any(sensors.bias.position)
                or sensors.bias.yaw)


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


def _reference_key(scenario: Scenario) -> tuple | None:
    """The reference's memo key ``(trajectory, start, N, Ts)``; None when not memoised."""
    n = scenario.design.n_steps
    return ((scenario.trajectory, _start(scenario), n, float(scenario.design.Ts))
            if n <= CACHE_MAX_STEPS else None)
