"""Reference trajectories r(t) = (x, y, z, psi): hover, line, cylindrical and conic spirals.

A smooth start (``ramp_time`` T > 0) blends from the vehicle's starting point ``p0`` (initial
position and yaw) with the C2 quintic ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``:
``r(t) = p0 + s(t/T) (r_raw(t) - p0)``, so the reference starts where the vehicle is, at rest,
and is exactly the raw trajectory from T on. With T = 0 the reference starts abruptly, as in the
paper.
"""

from __future__ import annotations

import numpy as np

from .scenario import Conic, Hover, Line, Spiral


def smoothstep(tau: np.ndarray) -> np.ndarray:
    """Quintic ramp from 0 to 1 on [0, 1] with zero first and second derivatives at both ends."""
    s = np.clip(tau, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def raw_reference(traj: Hover | Line | Spiral | Conic, t: np.ndarray) -> np.ndarray:
    """The trajectory without smooth start, shape ``(len(t), 4)`` [m, m, m, rad]."""
    t = np.asarray(t, dtype=float)
    r = np.empty((t.size, 4))
    if isinstance(traj, Hover):
        r[:, :3] = traj.position
    elif isinstance(traj, Line):
        r[:, :3] = np.asarray(traj.start) + np.outer(t, traj.velocity)
    elif isinstance(traj, (Spiral, Conic)):
        radius = traj.radius if isinstance(traj, Spiral) else (
            traj.initial_radius + traj.growth_rate * t)
        ang = traj.angular_rate * t
        cx, cy, cz = traj.centre
        r[:, 0] = cx + radius * np.cos(ang)
        r[:, 1] = cy + radius * np.sin(ang)
        r[:, 2] = cz + traj.climb_rate * t
    else:  # pragma: no cover - the schema admits no other type
        raise TypeError(f"unknown trajectory {type(traj).__name__}")
    r[:, 3] = traj.yaw + traj.yaw_rate * t
    return r


def reference(traj: Hover | Line | Spiral | Conic, t: np.ndarray,
              start: np.ndarray | None = None) -> np.ndarray:
    """Reference samples at times ``t`` [s], shape ``(len(t), 4)``, columns x, y, z, psi.

    Parameters
    ----------
    traj : Hover, Line, Spiral or Conic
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
