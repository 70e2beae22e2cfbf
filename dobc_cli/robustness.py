"""Robust-stability map: spectral radius of the full loop with a perturbed true plant.

The controller K and observer K_ob are designed on the nominal model; the true plant is
linearised at *its* hover and discretised at Ts. When the two differ the separation principle no
longer holds, so the loop is assembled in full (reference and disturbances are inputs and do not
affect stability)::

    x(i+1)  = At x + Bt u,               u = -F x_hat,  F = [K, Ceps]
    xh(i+1) = A xh + B u + K_ob (Cn x - C xh)

    M = [[At, -Bt F], [K_ob Cn, A - B F - K_ob C]]

The loop is asymptotically stable iff the spectral radius rho(M) < 1. The constant hover-thrust
mismatch (m_n - m) g is an input, not a loop gain, so it does not enter M.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import numpy as np

from .core.dynamics import linearise_hover, zoh
from .design import Design, design_for
from .design_model import delay_chain
from .scenario import Scenario, Vehicle


@dataclass(frozen=True)
class LoopSystem:
    """The full closed loop of :func:`loop_matrix` with its exogenous inputs and outputs.

    State ``z = [x; x_hat]`` (true plant, then observer). ``z(i+1) = M z + Bv w + Bwind wind
    + Br r + Bn n``: ``w`` adds to the plant input (input disturbance, hover-thrust mismatch)
    [N, N m], ``wind`` the wind velocity [m/s], ``r`` the reference, ``n`` noise on the
    measured outputs [m, rad]. Outputs: the tracking error ``e = Ce z - r`` and the control
    ``u = Cu z``. ``F = [K, Ceps]`` is the control law on the observer state (``u = -F x_hat``;
    with the current form's feedthrough, ``F - Dfb C``). ``At, Bt, Cn``: the true plant with its
    measurement-delay states, Cn its measured output.
    """

    M: np.ndarray
    Bv: np.ndarray
    Bwind: np.ndarray
    Br: np.ndarray
    Bn: np.ndarray
    Ce: np.ndarray
    Cu: np.ndarray
    At: np.ndarray
    Bt: np.ndarray
    Cn: np.ndarray
    F: np.ndarray
    Dfb: np.ndarray | None = None

    @property
    def nplant(self) -> int:
        """States of the true plant in ``z`` (12, plus the measurement-delay states)."""
        return self.At.shape[0]


@lru_cache(maxsize=64)
def _hover_zoh(true: Vehicle, Ts: float, psi0: float) -> tuple[np.ndarray, ...]:
    """(At, Bt, Et, Cc): ZOH of the true plant's linearisation at hover and yaw psi0.

    With equal horizontal drag (kx = ky) the plant at psi0 is the plant at 0 seen in
    horizontal axes rotated by psi0, ``x_w = T x_0``: ``At = T At0 T^-1``, ``Bt = T Bt0`` (= Bt0:
    the inputs do not reach x, y, vx, vy directly), ``Et = T Et0 R^-1`` -- no matrix
    exponential per yaw."""
    kx, ky, _ = true.drag
    if psi0 != 0.0 and kx == ky:
        At0, Bt0, Et0, Cc = _hover_zoh(true, Ts, 0.0)
        c, s = np.cos(psi0), np.sin(psi0)
        R = np.array([[c, -s], [s, c]])
        T = np.eye(12)
        T[0:2, 0:2] = T[3:5, 3:5] = R
        Ti = T.copy()
        Ti[0:2, 0:2] = Ti[3:5, 3:5] = R.T
        R3 = np.eye(3)
        R3[:2, :2] = R.T
        return T @ At0 @ Ti, T @ Bt0, T @ Et0 @ R3, Cc
    Ac, Bc, Cc, Ec = linearise_hover(true.mass, true.g, true.inertia, true.drag, psi0)
    At, BtE = zoh(Ac, np.hstack([Bc, Ec]), Ts)
    out = (At, BtE[:, :4], BtE[:, 4:], Cc)
    for a in out:
        a.setflags(write=False)
    return out


def true_delay_plant(At: np.ndarray, Bt: np.ndarray, Et: np.ndarray, Cc: np.ndarray,
                     delay: int) -> tuple[np.ndarray, ...]:
    """The true plant with ``delay`` samples of measurement delay: ``delay`` blocks of four
    output-delay states appended, the measured output ``y_m(i) = Cc x(i - delay)``.
    Returns ``(At, Bt, Et, Cm, Ce)``: Cm the measured output, Ce the current (true) output."""
    if delay <= 0:
        return At, Bt, Et, Cc, Cc
    A, Cm = delay_chain(At, Cc, delay)
    pad = np.zeros((4 * delay, 4))
    return (A, np.vstack([Bt, pad]), np.vstack([Et, pad[:, :3]]), Cm,
            np.hstack([Cc, np.zeros((4, 4 * delay))]))


def loop_from_plant(design: Design, At: np.ndarray, Bt: np.ndarray, Et: np.ndarray,
                    Cc: np.ndarray, delay: int = 0) -> LoopSystem:
    """The closed loop of a discrete true plant (At, Bt, Et, Cc; ``delay`` samples of
    measurement delay) with the design's controller, ``u = -F xi - Dfb e_m``,
    ``xi(i+1) = A xi + B u + K_ob e_m``, ``e_m = y_m - r - C xi`` (docs/design-space.md).

    With ``Fe = F - Dfb C`` and ``Le = K_ob - B Dfb``::

        M = [[At - Bt Dfb Cm, -Bt Fe], [Le Cm, A - B Fe - K_ob C]]
    """
    At, Bt, Et, Cm, Ce = true_delay_plant(At, Bt, Et, Cc, delay)
    nx, n_p = design.nx, At.shape[0]
    F, Dfb = design.law, design.feedthrough
    Fe = F - Dfb @ design.C
    Le = design.Kob - design.B @ Dfb
    M = np.zeros((n_p + nx, n_p + nx))
    M[:n_p, :n_p] = At - Bt @ Dfb @ Cm
    M[:n_p, n_p:] = -Bt @ Fe
    M[n_p:, :n_p] = Le @ Cm
    M[n_p:, n_p:] = design.A - design.B @ Fe - design.Kob @ design.C
    zeros = np.zeros((nx, 4))
    Bn = np.vstack([-Bt @ Dfb, Le])
    return LoopSystem(M=M, Bv=np.vstack([Bt, zeros]), Bwind=np.vstack([Et, zeros[:, :3]]),
                      Br=-Bn, Bn=Bn, Ce=np.hstack([Ce, np.zeros((4, nx))]),
                      Cu=np.hstack([-Dfb @ Cm, -Fe]), At=At, Bt=Bt, Cn=Cm, F=Fe, Dfb=Dfb)


def lagged_zoh(Ac: np.ndarray, Bc: np.ndarray, Ec: np.ndarray, Cc: np.ndarray, Ts: float,
               motor_lag: float) -> tuple[np.ndarray, ...]:
    """(At, Bt, Et, Cc) of a continuous plant, with four first-order actuator states
    ``a' = (u - a) / tau`` between the input and the plant when ``motor_lag`` tau > 0 (the
    rotor-speed lag of ``plant.motors``, linearised: thrust and torques follow the speeds with
    the same tau), ZOH-discretised at Ts."""
    if motor_lag <= 0:
        At, BE = zoh(Ac, np.hstack([Bc, Ec]), Ts)
        return At, BE[:, :4], BE[:, 4:], Cc
    n = Ac.shape[0]
    A = np.zeros((n + 4, n + 4))
    A[:n, :n] = Ac
    A[:n, n:] = Bc
    A[n:, n:] = -np.eye(4) / motor_lag
    B = np.vstack([np.zeros((n, 4)), np.eye(4) / motor_lag])
    E = np.vstack([Ec, np.zeros((4, 3))])
    At, BE = zoh(A, np.hstack([B, E]), Ts)
    return At, BE[:, :4], BE[:, 4:], np.hstack([Cc, np.zeros((4, 4))])


def loop_system(design: Design, true: Vehicle, psi0: float = 0.0, delay: int = 0,
                motor_lag: float = 0.0) -> LoopSystem:
    """The closed loop of the true plant, linearised at hover and yaw ``psi0`` [rad], with the
    nominal design (designed at psi = 0); ``delay`` samples of measurement delay
    (``sensors.delay``) and the rotors' lag ``motor_lag`` [s] (``plant.motors.time_constant``;
    its actuator states sit after the 12 plant states)."""
    if motor_lag > 0:
        Ac, Bc, Cc, Ec = linearise_hover(true.mass, true.g, true.inertia, true.drag, psi0)
        At, Bt, Et, Cc = lagged_zoh(Ac, Bc, Ec, Cc, float(design.Ts), motor_lag)
    else:
        At, Bt, Et, Cc = _hover_zoh(true, float(design.Ts), float(psi0))
    return loop_from_plant(design, At, Bt, Et, Cc, delay)


def scenario_loop(design: Design, scenario: Scenario, psi0: float = 0.0,
                  delay: int | None = None) -> LoopSystem:
    """:func:`loop_system` of a scenario's true plant: its ``sensors.delay`` (unless ``delay``
    is given) and its rotors' lag."""
    return loop_system(design, scenario.true_vehicle(), psi0,
                       scenario.sensors.delay if delay is None else delay,
                       scenario.plant.motors.time_constant)


def loop_matrix(design: Design, true: Vehicle, psi0: float = 0.0) -> np.ndarray:
    """Closed-loop matrix M (12 + nx square) of the true plant with the nominal design."""
    return loop_system(design, true, psi0).M


def spectral_radius(design: Design, true: Vehicle, psi0: float = 0.0) -> float:
    """rho(M) [-] of :func:`loop_matrix`."""
    return float(np.max(np.abs(np.linalg.eigvals(loop_matrix(design, true, psi0)))))


@dataclass(frozen=True)
class RobustnessMap:
    """Spectral radius over a grid of scenario parameters.

    Attributes
    ----------
    paths : tuple of str
        Dotted scenario paths of the grid axes.
    axes : tuple of ndarray
        Values along each axis.
    rho : ndarray
        Spectral radius, shape ``tuple(len(a) for a in axes)``.
    """

    paths: tuple[str, ...]
    axes: tuple[np.ndarray, ...]
    rho: np.ndarray

    @property
    def stable_fraction(self) -> float:
        """Share of grid points with rho < 1."""
        return float(np.mean(self.rho < 1.0))


def robustness_map(base: Scenario, axes: dict[str, tuple[float, ...]]) -> RobustnessMap:
    """Compute rho over the cartesian grid of ``axes`` (dotted path -> values).

    Every grid point is a validated scenario (so a bad value is a ConfigError naming it); the
    design is the base scenario's unless a point changes the design model (cached per model).
    """
    paths = tuple(axes)
    vals = tuple(np.asarray(axes[p], dtype=float) for p in paths)
    rho = np.empty(tuple(v.size for v in vals))
    for idx in product(*(range(v.size) for v in vals)):
        # The sweep section (if any) is not this map's business: drop it, do not re-check it.
        sc = base.with_values({"sweep": None,
                               **{p: float(vals[k][idx[k]]) for k, p in enumerate(paths)}})
        rho[idx] = spectral_radius(design_for(sc), sc.true_vehicle())
    return RobustnessMap(paths=paths, axes=vals, rho=rho)
