"""Baseline controllers: a cascade PID and an LQR with a plain state observer.

**LQR** uses the DOBC's own K with an observer on the 12-state nominal model and *no
disturbance states*: ``L0 = dlqr(An^T, Cn^T, Qo, Ro)^T`` (Qo restricted to the 12 plant states).
So the only difference from DOBC is the disturbance model; it runs in the same kernel with
nx = 12 and v_hat = 0.

**PID** is a cascade with access to the full state (as a flight controller with an IMU and a
position estimate would have; DOBC sees only x, y, z, psi), tuned on the nominal model by pole
placement (:func:`pid_gains`):

* roll/pitch: ``tau = I (kp_att (angle_d - angle) - kd_att rate)`` gives
  ``s^2 + kd_att s + kp_att = s^2 + 2 zeta w_att s + w_att^2``; yaw likewise with ``w_yaw``;
* x/y: desired acceleration ``a = kp e + ki int(e) + kd (r_dot - v)``; with the attitude loop
  taken as fast, ``x'' = -k/m x' + a``, so ``s^3 + (kd + k/m) s^2 + kp s + ki`` is matched to
  ``(s + w)(s^2 + 2 zeta w s + w^2)``: ``kd = (2 zeta + 1) w - k/m``, ``kp = (2 zeta + 1) w^2``,
  ``ki = w^3``; z likewise with ``w_z`` and the thrust ``T = m_n (g + a_z) / (cos phi cos theta)``;
* desired angles from the horizontal accelerations, rotated by the yaw:
  ``theta_d = (a_x cos psi + a_y sin psi)/g``, ``phi_d = (a_x sin psi - a_y cos psi)/g``, clipped
  to ``max_tilt``.

The bandwidths are chosen by ``experiments/tune_pid.py``: a grid search on the nominal plant
(no disturbance) over a conic and a line flight, minimising their RMS tracking error, with the
attitude loop at most omega_s/20 = 15.7 rad/s and at least 4x faster than the position loops.
The result (``w_att = 15.7``, ``w_yaw = 7.85``, ``w_xy = w_z = 3.5`` rad/s, ``zeta = 0.8``, at
the paper's nominal model) is written out in :class:`dobc_cli.scenario.PIDGains`; a test checks
that those defaults equal this procedure's output.
"""

from __future__ import annotations

import numpy as np

from .scenario import PIDGains, Vehicle


def pid_gains(vehicle: Vehicle, *, w_att: float = 15.7, w_yaw: float = 7.85, w_xy: float = 3.5,
              w_z: float = 3.5, zeta: float = 0.8, max_tilt: float = 0.5) -> PIDGains:
    """PID gains by pole placement on the nominal model (see the module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        Nominal model (its mass and drag enter the position loops).
    w_att, w_yaw, w_xy, w_z : float
        Loop bandwidths [rad/s].
    zeta : float
        Damping ratio [-].
    max_tilt : float
        Largest commanded tilt [rad].
    """
    m = vehicle.mass
    kx, _, kz = vehicle.drag
    c = 2.0 * zeta + 1.0
    return PIDGains(
        kp_xy=round(c * w_xy**2, 10), ki_xy=round(w_xy**3, 10),
        kd_xy=round(c * w_xy - kx / m, 10),
        kp_z=round(c * w_z**2, 10), ki_z=round(w_z**3, 10), kd_z=round(c * w_z - kz / m, 10),
        kp_att=round(w_att**2, 10), kd_att=round(2 * zeta * w_att, 10),
        kp_yaw=round(w_yaw**2, 10), kd_yaw=round(2 * zeta * w_yaw, 10), max_tilt=max_tilt)


def pid_vector(g: PIDGains) -> np.ndarray:
    """Gains packed for the kernel, in :class:`PIDGains` field order."""
    return np.array([g.kp_xy, g.ki_xy, g.kd_xy, g.kp_z, g.ki_z, g.kd_z, g.kp_att, g.kd_att,
                     g.kp_yaw, g.kd_yaw, g.max_tilt], dtype=float)
