"""Quadrotor dynamics: the 6-DOF model (paper eqs. 8-11), its hover linearisation and ZOH.

State order everywhere (design model and true plant): ``x, y, z, vx, vy, vz, phi, theta, psi,
p, q, r`` -- world-frame position [m] and velocity [m/s], ZYX Euler angles [rad], body rates
[rad/s]. Inputs: total thrust ``T`` [N] and body torques ``tau_phi, tau_theta, tau_psi`` [N m].
Wind enters through the drag on the air-relative velocity, ``-k/m (v - v_wind)``.

The scalar kernels (:func:`deriv`, :func:`rk4_step`) are written for numba: no allocation,
no Python objects, parameters packed in one float array (:func:`pack_params`). They run as plain
Python too (slowly), which is how their tests can step through them.
"""

from __future__ import annotations

import math

import numpy as np
import numba

#: Indices of the packed parameter vector used by the kernels.
P_M, P_G, P_KX, P_KY, P_KZ, P_IX, P_IY, P_IZ = range(8)
#: Rows of the state that are measured (x, y, z, psi).
OUTPUT_IDX = (0, 1, 2, 8)


def pack_params(mass: float, g: float, inertia: tuple, drag: tuple) -> np.ndarray:
    """Pack vehicle parameters for the kernels.

    Parameters
    ----------
    mass : float
        m [kg].
    g : float
        Gravity [m/s^2].
    inertia : tuple of 3 float
        (Ix, Iy, Iz) [kg m^2].
    drag : tuple of 3 float
        (kx, ky, kz) [N s/m].
    """
    return np.array([mass, g, *drag, *inertia], dtype=np.float64)


def linearise_hover(mass: float, g: float, inertia: tuple, drag: tuple
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Jacobian linearisation at hover (psi = 0) of eqs. 8-11.

    Returns
    -------
    Ac : (12, 12) ndarray
        State matrix [1/s].
    Bc : (12, 4) ndarray
        Input matrix for the thrust *deviation* from ``m g`` and the torques.
    Cc : (4, 12) ndarray
        Output matrix selecting x, y, z, psi.
    Ec : (12, 3) ndarray
        Wind-velocity input matrix (drag on the air-relative velocity).
    """
    kx, ky, kz = drag
    ix, iy, iz = inertia
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    E = np.zeros((12, 3))
    A[0, 3] = A[1, 4] = A[2, 5] = 1.0
    A[3, 3], A[4, 4], A[5, 5] = -kx / mass, -ky / mass, -kz / mass
    A[3, 7] = g  # vx' = g theta
    A[4, 6] = -g  # vy' = -g phi
    A[6, 9] = A[7, 10] = A[8, 11] = 1.0
    B[5, 0] = 1.0 / mass
    B[9, 1], B[10, 2], B[11, 3] = 1.0 / ix, 1.0 / iy, 1.0 / iz
    E[3, 0], E[4, 1], E[5, 2] = kx / mass, ky / mass, kz / mass
    C = np.zeros((4, 12))
    for row, col in enumerate(OUTPUT_IDX):
        C[row, col] = 1.0
    return A, B, C, E


def zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation via the matrix exponential of ``[[A, B], [0, 0]]``.

    Parameters
    ----------
    Ac : (n, n) ndarray
    Bc : (n, m) ndarray
    Ts : float
        Sampling period [s].
    """
    from scipy.linalg import expm

    n, m = Bc.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ac
    M[:n, n:] = Bc
    E = expm(M * Ts)
    return E[:n, :n], E[:n, n:]


@numba.njit(cache=True)
def deriv(s, thrust, tphi, ttheta, tpsi, wx, wy, wz, p, out):  # pragma: no cover - jitted
    """Right-hand side of eqs. 8-11 with drag on the air-relative velocity; writes ``out``."""
    m = p[P_M]
    phi, theta, psi = s[6], s[7], s[8]
    pr, qr, rr = s[9], s[10], s[11]
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    sps, cps = math.sin(psi), math.cos(psi)
    tm = thrust / m
    out[0] = s[3]
    out[1] = s[4]
    out[2] = s[5]
    out[3] = -p[P_KX] / m * (s[3] - wx) + tm * (sth * cps * cphi + sphi * sps)
    out[4] = -p[P_KY] / m * (s[4] - wy) + tm * (sth * sps * cphi - sphi * cps)
    out[5] = -p[P_KZ] / m * (s[5] - wz) + tm * cphi * cth - p[P_G]
    tth = sth / cth
    out[6] = pr + qr * tth * sphi + rr * tth * cphi
    out[7] = qr * cphi - rr * sphi
    out[8] = qr * sphi / cth + rr * cphi / cth
    ix, iy, iz = p[P_IX], p[P_IY], p[P_IZ]
    out[9] = tphi / ix + rr * qr * (iy - iz) / ix
    out[10] = ttheta / iy + rr * pr * (iz - ix) / iy
    out[11] = tpsi / iz + qr * pr * (ix - iy) / iz


@numba.njit(cache=True)
def rk4_step(s, wrench, wind, p, h, work, out):  # pragma: no cover - jitted
    """One classical RK4 step of length ``h`` [s] with the wrench and wind held constant.

    ``work`` is a (5, 12) scratch array (k1..k4 and the stage state); ``out`` may alias ``s``.
    """
    k1, k2, k3, k4, st = work[0], work[1], work[2], work[3], work[4]
    T, t1, t2, t3 = wrench[0], wrench[1], wrench[2], wrench[3]
    wx, wy, wz = wind[0], wind[1], wind[2]
    deriv(s, T, t1, t2, t3, wx, wy, wz, p, k1)
    for j in range(12):
        st[j] = s[j] + 0.5 * h * k1[j]
    deriv(st, T, t1, t2, t3, wx, wy, wz, p, k2)
    for j in range(12):
        st[j] = s[j] + 0.5 * h * k2[j]
    deriv(st, T, t1, t2, t3, wx, wy, wz, p, k3)
    for j in range(12):
        st[j] = s[j] + h * k3[j]
    deriv(st, T, t1, t2, t3, wx, wy, wz, p, k4)
    for j in range(12):
        out[j] = s[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
