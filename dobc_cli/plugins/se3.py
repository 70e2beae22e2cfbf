"""The geometric tracking controller on SE(3) (Lee, Leok & McClamroch, CDC 2010), as a plug-in.

The standard strong baseline of the field (RotorPy's default ``SE3Control``), written against
dobc's plug-in interface and shipped as the built-in plug-in ``se3``::

    controllers: [dobc, pid, {plugin: se3, name: se3, params: {kx: 25.0, kv: 10.0}}]

Per sample, with e_x = p - p_d, e_v = v - v_d from the onboard state ``obs.state``::

    F    = m (-kx e_x - kv e_v - ki int e_x + a_d + g e3) + k_drag v_d    desired force [N]
    T    = F . R e3                                                       thrust [N]
    R_d  = [b1d, b2d, b3d]: b3d = F/|F|, b2d = b3d x c1d/|.|, c1d = (cos psi_d, sin psi_d, 0)
    e_R  = vee(R_d^T R - R^T R_d) / 2,  e_W = w - R^T R_d (0, 0, psi_d')
    M    = J (-kR e_R - kW e_W) + w x J w                                 torques [N m]

R is the ZYX Euler rotation of (phi, theta, psi) (dobc's convention, docs/plugins.md), w the
body rates (p, q, r); m, J, g and the drag are the design model's (``ctx``), so the law knows
what DOBC knows. The drag feed-forward (``drag_feedforward``) cancels the design model's linear
drag at the reference velocity; ``ki`` adds an integral of e_x (not in Lee's law; ``ki: 0``
gives Lee's law; the default 4 beats the PID's tail error at hover too, docs/plugins.md).
"""

from __future__ import annotations

import math

import numpy as np


def _triple(v, name: str) -> tuple[float, float, float]:
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,))
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be non-negative (a number or 3), got {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


class SE3:
    """Geometric SE(3) tracking control (Lee et al. 2010): position loop, attitude on SO(3).

    Parameters
    ----------
    kx, kv, ki : float or 3 floats
        Position [1/s^2], velocity [1/s] and integral [1/s^3] gains per world axis.
    kR, kW : float or 3 floats
        Attitude [1/s^2] and rate [1/s] gains per body axis (multiplied by the inertia).
    drag_feedforward : bool
        Add the design model's drag at the reference velocity to the desired force.
    """

    def __init__(self, kx=(25.0, 25.0, 25.0), kv=(10.0, 10.0, 10.0), ki=4.0, kR=246.49,
                 kW=25.12, drag_feedforward: bool = True) -> None:
        self.kx, self.kv, self.ki = _triple(kx, "kx"), _triple(kv, "kv"), _triple(ki, "ki")
        self.kR, self.kW = _triple(kR, "kR"), _triple(kW, "kW")
        # The design model's, set by reset.
        self.m = self.g = self.Ts = 0.0
        self.J = self.drag = (0.0, 0.0, 0.0)
        self.integral = [0.0, 0.0, 0.0]
        self.drag_feedforward = bool(drag_feedforward)

    def reset(self, ctx) -> None:
        self.m, self.g, self.Ts = ctx.mass, ctx.g, ctx.Ts
        self.J = tuple(float(v) for v in ctx.inertia)
        self.drag = tuple(float(v) for v in ctx.drag) if self.drag_feedforward else (0.0,) * 3
        self.integral = [0.0, 0.0, 0.0]

    def step(self, obs) -> tuple[float, float, float, float]:
        # Scalar arithmetic (3-vectors in numpy cost ~10x more per call at this size).
        s, r, rd, rdd = obs.state.tolist(), obs.r.tolist(), obs.r_dot.tolist(), \
            obs.r_ddot.tolist()
        m, kx, kv, ki, dr, integ = self.m, self.kx, self.kv, self.ki, self.drag, self.integral
        F = [0.0, 0.0, 0.0]
        for a in range(3):
            ex = s[a] - r[a]
            F[a] = m * (-kx[a] * ex - kv[a] * (s[3 + a] - rd[a]) - ki[a] * integ[a] + rdd[a]) \
                + dr[a] * rd[a]
            integ[a] += self.Ts * ex
        F[2] += m * self.g
        R = rotation(s[6], s[7], s[8])
        thrust = F[0] * R[0][2] + F[1] * R[1][2] + F[2] * R[2][2]
        norm = math.sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2])
        b3 = [F[0] / norm, F[1] / norm, F[2] / norm] if norm > 1e-9 else [0.0, 0.0, 1.0]
        c1 = (math.cos(r[3]), math.sin(r[3]), 0.0)
        b2 = _cross(b3, c1)
        nb2 = math.sqrt(b2[0] ** 2 + b2[1] ** 2 + b2[2] ** 2)
        b2 = [b2[0] / nb2, b2[1] / nb2, b2[2] / nb2]
        b1 = _cross(b2, b3)
        Rd = [[b1[i], b2[i], b3[i]] for i in range(3)]  # columns b1, b2, b3
        # E = Rd^T R (its skew part is e_R); Rd^T R - R^T Rd = E - E^T.
        E = [[sum(Rd[k][i] * R[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        eR = (0.5 * (E[2][1] - E[1][2]), 0.5 * (E[0][2] - E[2][0]), 0.5 * (E[1][0] - E[0][1]))
        # Desired rate (0, 0, psi_d') in body axes: R^T Rd e3 psi_d' = E^T e3 psi_d'.
        wd = (E[2][0] * rd[3], E[2][1] * rd[3], E[2][2] * rd[3])
        w = (s[9], s[10], s[11])
        J, kR, kW = self.J, self.kR, self.kW
        Jw = (J[0] * w[0], J[1] * w[1], J[2] * w[2])
        g = _cross(w, Jw)
        M = [J[a] * (-kR[a] * eR[a] - kW[a] * (w[a] - wd[a])) + g[a] for a in range(3)]
        return (max(thrust, 0.0), M[0], M[1], M[2])


def _cross(a, b) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def rotation(phi: float, theta: float, psi: float) -> list[list[float]]:
    """Body-to-world rotation of ZYX Euler angles, ``Rz(psi) Ry(theta) Rx(phi)`` (rows)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return [[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf]]
