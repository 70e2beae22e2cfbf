"""What the disturbance observer really estimates: the lumped input-equivalent disturbance.

The observer models the tracking error ``e = x - R`` as ``e(i+1) = An e(i) + Bn (u(i) + d(i))``
with the *nominal* model (An, Bn). ``R`` is the state the nominal hover model must have to fly
the reference r exactly (its differential flatness: positions r, velocities r', tilts
``theta = (x'' + kx/m x')/g``, ``phi = -(y'' + ky/m y')/g``, yaw r_psi and the rates; derivatives
by second-order finite differences at Ts). The true flight obeys the observer's model exactly for

    d(i) = Bn^+ [ e(i+1) - An e(i) - Bn u(i) ]            (Bn^+: the Moore-Penrose pseudo-inverse)

computed here from the *true* states of the flight. ``d`` holds the injected input disturbance v
and everything else that drives the error off the nominal prediction, mapped through the input
matrix: wind drag, the model mismatch (true mass, inertia, drag; the nonlinear dynamics; the
hover-thrust offset (m_n - m) g) and minus the reference's feed-forward demand (the thrust and
torques the nominal model needs to fly r, which the DOBC law leaves to v_hat). With the nominal
linear plant, no wind and a constant reference, ``d = v`` to rounding. The part of the residual
outside the range of Bn (``unmatched``: wind drag on x/y, finite-difference error) is what no
input disturbance can explain.
"""

from __future__ import annotations

import numpy as np

from ..conventions import N_STATES, PHI, PSI, THETA, VX, VY, VZ, P, Q, X, Y, Z
from ..conventions import R as R_

#: Samples at each end of a flight where ``d`` is left undefined (NaN): the finite differences
#: of R there are one-sided and too coarse for the derivatives of the rates.
EDGE = 3

def reference_state(r: np.ndarray, Ts: float, *, mass: float, g: float,
                    drag: tuple[float, float, float]) -> np.ndarray:
    """The state ``R`` of the nominal hover model along the reference (flatness, see above).

    Parameters
    ----------
    r : (n, 4) ndarray
        Reference (x, y, z [m], psi [rad]) at the samples, n >= 3.
    Ts : float
        Sampling period [s].
    mass, g, drag
        Nominal mass [kg], gravity [m/s^2], drag coefficients (kx, ky, kz) [N s/m].

    Returns
    -------
    (n, 12) ndarray
        In :data:`~dobc_cli.conventions.STATE_NAMES` order.
    """
    def ddt(a: np.ndarray) -> np.ndarray:
        return np.gradient(a, Ts, axis=0, edge_order=2)

    pos = np.asarray(r, dtype=float)[:, :3]
    vel = ddt(pos)
    acc = ddt(vel)
    kx, ky, _ = drag
    theta = (acc[:, 0] + kx / mass * vel[:, 0]) / g
    phi = -(acc[:, 1] + ky / mass * vel[:, 1]) / g
    R = np.zeros((pos.shape[0], N_STATES))
    R[:, [X, Y, Z]], R[:, [VX, VY, VZ]] = pos, vel
    R[:, PHI], R[:, THETA], R[:, PSI] = phi, theta, r[:, 3]
    R[:, P], R[:, Q], R[:, R_] = ddt(phi), ddt(theta), ddt(np.asarray(r[:, 3], dtype=float))
    return R


def input_equivalent(x: np.ndarray, r: np.ndarray, u: np.ndarray, An: np.ndarray,
                     Bn: np.ndarray, *, Ts: float, mass: float, g: float,
                     drag: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The lumped input-equivalent disturbance of a flight and its unmatched residual.

    Parameters
    ----------
    x : (N+1, 12) ndarray
        True state (NaN after a divergence: those samples give NaN).
    r : (N+1, 4) ndarray
        Reference.
    u : (N, 4) ndarray
        Control deviation from the design model's hover [N, N m].
    An, Bn : (12, 12), (12, 4) ndarray
        Nominal discrete model of the design.
    Ts, mass, g, drag
        Sampling period [s] and the design model's mass [kg], g [m/s^2], drag [N s/m].

    Returns
    -------
    d : (N, 4) ndarray
        Input-equivalent disturbance [N, N m] (thrust, torques); NaN in the first and last
        :data:`EDGE` samples.
    unmatched : (N,) ndarray
        Euclidean norm of the residual ``Bn d - (e(i+1) - An e(i) - Bn u(i))`` [SI state units].
    """
    e = np.asarray(x, dtype=float) - reference_state(r, Ts, mass=mass, g=g, drag=drag)
    res = e[1:] - e[:-1] @ An.T - u @ Bn.T  # (N, 12)
    d = res @ np.linalg.pinv(Bn).T
    unmatched = np.linalg.norm(d @ Bn.T - res, axis=1)
    # The one-sided differences at the ends are too coarse for the rates' derivatives.
    d[:EDGE], d[-EDGE:] = np.nan, np.nan
    unmatched[:EDGE], unmatched[-EDGE:] = np.nan, np.nan
    return d, unmatched


def lumped_of(result, design, model) -> tuple[np.ndarray, np.ndarray]:
    """:func:`input_equivalent` of a :class:`~dobc_cli.core.simulation.SimResult` under a design and
    its nominal :class:`~dobc_cli.scenario.Vehicle` ``model``."""
    return input_equivalent(result.x, result.r, result.u, design.An, design.Bn, Ts=design.Ts,
                            mass=model.mass, g=model.g, drag=model.drag)
