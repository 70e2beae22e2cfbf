"""Reference trajectories r(t) = (x, y, z, psi).

Types: hover, line, cylindrical and conic spirals, a figure eight (lemniscate of Gerono),
waypoints joined by a minimum-jerk or minimum-snap spline, and samples read from a file
(:mod:`dobc_cli.reference_file`). The yaw is ``yaw + yaw_rate t`` for a numeric ``yaw``, or a
:class:`~dobc_cli.scenario.YawSpec` (fixed, rate, or facing the reference velocity).

A smooth start (``ramp_time`` T > 0) blends from the vehicle's starting point ``p0`` (initial
position and yaw) with the C2 quintic ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``:
``r(t) = p0 + s(t/T) (r_raw(t) - p0)``, so the reference starts where the vehicle is, at rest,
and is exactly the raw trajectory from T on. With T = 0 the reference starts abruptly, as in the
paper.

Waypoint splines (``k = 3`` minimum jerk, ``k = 4`` minimum snap): the minimiser of
``integral |x^(k)|^2 dt`` through the points at the given times, at rest at both ends (the first
k - 1 derivatives zero), is a piecewise polynomial of degree 2k - 1 whose first 2k - 2
derivatives are continuous at the interior points (the Euler-Lagrange conditions); it is found
per axis as one linear system, in the normalised time of each segment.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .scenario import (
    Conic,
    Figure8,
    FileTrajectory,
    Hover,
    Line,
    Spiral,
    Waypoints,
    YawSpec,
)

#: Half-width of the central difference of the reference velocity (face_velocity) [s].
_DT = 1e-6
#: Below this horizontal reference speed [m/s] face_velocity holds the previous heading.
_STILL = 1e-6


def smoothstep(tau: np.ndarray) -> np.ndarray:
    """Quintic ramp from 0 to 1 on [0, 1] with zero first and second derivatives at both ends."""
    s = np.clip(tau, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def _positions(traj: object, t: np.ndarray) -> np.ndarray:
    """Raw positions ``(len(t), 3)`` [m] (and the file's psi as a 4th column if it has one)."""
    p = np.empty((t.size, 3))
    if isinstance(traj, Hover):
        p[:] = traj.position
    elif isinstance(traj, Line):
        p[:] = np.asarray(traj.start) + np.outer(t, traj.velocity)
    elif isinstance(traj, (Spiral, Conic)):
        radius = traj.radius if isinstance(traj, Spiral) else (
            traj.initial_radius + traj.growth_rate * t)
        ang = traj.angular_rate * t
        cx, cy, cz = traj.centre
        p[:, 0] = cx + radius * np.cos(ang)
        p[:, 1] = cy + radius * np.sin(ang)
        p[:, 2] = cz + traj.climb_rate * t
    elif isinstance(traj, Figure8):
        w = 2.0 * math.pi / traj.period
        cx, cy, cz = traj.centre
        p[:, 0] = cx + traj.size[0] * np.sin(w * t)
        p[:, 1] = cy + 0.5 * traj.size[1] * np.sin(2.0 * w * t)
        p[:, 2] = cz + traj.climb_rate * t
    elif isinstance(traj, Waypoints):
        p = spline_eval(traj, t, 0)
    elif isinstance(traj, FileTrajectory):
        from .reference_file import file_reference

        p = file_reference(traj.path, t)
    else:  # pragma: no cover - the schema admits no other type
        raise TypeError(f"unknown trajectory {type(traj).__name__}")
    return p


def _yaw(traj: object, t: np.ndarray) -> np.ndarray:
    spec = traj.yaw
    if not isinstance(spec, YawSpec):
        return spec + traj.yaw_rate * t
    if spec.mode == "fixed":
        return np.full(t.size, spec.value)
    if spec.mode == "rate":
        return spec.initial + spec.value * t
    # face_velocity: heading of the horizontal reference velocity (central difference).
    v = (_positions(traj, t + _DT)[:, :2] - _positions(traj, t - _DT)[:, :2]) / (2 * _DT)
    moving = np.hypot(v[:, 0], v[:, 1]) > _STILL
    heading = np.zeros(t.size)
    if moving.any():
        ang = np.arctan2(v[moving, 1], v[moving, 0])
        heading[moving] = np.unwrap(ang) if t.size > 1 else ang
        # Hold the last heading while still (the first one before the first motion).
        idx = np.where(moving, np.arange(t.size), -1)
        idx = np.maximum.accumulate(idx)
        idx[idx < 0] = int(np.argmax(moving))
        heading = heading[idx]
    return heading + spec.value


def raw_reference(traj: object, t: np.ndarray) -> np.ndarray:
    """The trajectory without smooth start, shape ``(len(t), 4)`` [m, m, m, rad]."""
    t = np.asarray(t, dtype=float)
    p = _positions(traj, t)
    r = np.empty((t.size, 4))
    r[:, :3] = p[:, :3]
    r[:, 3] = p[:, 3] if p.shape[1] == 4 else _yaw(traj, t)
    return r


def reference(traj: object, t: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Reference samples at times ``t`` [s], shape ``(len(t), 4)``, columns x, y, z, psi.

    Parameters
    ----------
    traj : Hover, Line, Spiral, Conic, Figure8, Waypoints or FileTrajectory
    t : (n,) ndarray
        Times [s].
    start : (4,) ndarray, optional
        Vehicle's initial (x, y, z [m], psi [rad]) for the smooth start; default the
        trajectory's own r(0).
    """
    r = raw_reference(traj, t)
    if traj.ramp_time > 0:
        r0 = raw_reference(traj, np.zeros(1))[0] if start is None else np.asarray(start, float)
        s = smoothstep(np.asarray(t, dtype=float) / traj.ramp_time)[:, None]
        r = r0 + s * (r - r0)
    return r


# --------------------------------------------------------------------------------------------
# Waypoint splines
# --------------------------------------------------------------------------------------------


def _falling(n: int, m: int) -> float:
    """n (n-1) ... (n-m+1): the factor of the m-th derivative of s^n."""
    return float(math.prod(range(n - m + 1, n + 1))) if m <= n else 0.0


@lru_cache(maxsize=64)
def spline_coefficients(traj: Waypoints) -> tuple[np.ndarray, np.ndarray]:
    """``(knots (M+1,), coef (M, 2k, 3))``: per segment, the coefficients of ``s^0..s^(2k-1)``
    in the normalised time ``s = (t - t_j) / (t_{j+1} - t_j)`` for x, y, z."""
    k = 3 if traj.order == "minimum_jerk" else 4
    deg = 2 * k - 1
    nc = deg + 1
    knots = np.array(traj.knot_times(), dtype=float)
    pts = np.array(traj.points, dtype=float)
    M = knots.size - 1
    dur = np.diff(knots)
    A = np.zeros((nc * M, nc * M))
    b = np.zeros((nc * M, 3))
    row = 0

    def deriv_row(seg: int, s: float, m: int) -> np.ndarray:
        out = np.zeros(nc * M)
        for n in range(m, nc):
            out[seg * nc + n] = _falling(n, m) * s ** (n - m) / dur[seg] ** m
        return out

    for j in range(M):
        A[row], b[row] = deriv_row(j, 0.0, 0), pts[j]
        A[row + 1], b[row + 1] = deriv_row(j, 1.0, 0), pts[j + 1]
        row += 2
    for j in range(M - 1):
        for m in range(1, 2 * k - 1):
            A[row] = deriv_row(j, 1.0, m) - deriv_row(j + 1, 0.0, m)
            row += 1
    for m in range(1, k):
        A[row] = deriv_row(0, 0.0, m)
        A[row + 1] = deriv_row(M - 1, 1.0, m)
        row += 2
    coef = np.linalg.solve(A, b).reshape(M, nc, 3)
    knots.setflags(write=False)
    coef.setflags(write=False)
    return knots, coef


def spline_eval(traj: Waypoints, t: np.ndarray, m: int = 0) -> np.ndarray:
    """The m-th time derivative of the waypoint spline at ``t`` [s], ``(len(t), 3)``; before
    the first and after the last waypoint the reference rests there."""
    knots, coef = spline_coefficients(traj)
    t = np.asarray(t, dtype=float)
    tc = np.clip(t, knots[0], knots[-1])
    seg = np.clip(np.searchsorted(knots, tc, side="right") - 1, 0, knots.size - 2)
    dur = knots[seg + 1] - knots[seg]
    s = (tc - knots[seg]) / dur
    out = np.zeros((t.size, 3))
    for n in range(m, coef.shape[1]):
        out += (_falling(n, m) * s ** (n - m))[:, None] * coef[seg, n]
    if m > 0:
        out /= (dur ** m)[:, None]
        out[(t < knots[0]) | (t > knots[-1])] = 0.0
    return out
