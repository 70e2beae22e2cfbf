"""Baseline controllers: a cascade PID and an LQR with a plain state observer.

**LQR** uses the DOBC's own K with an observer on the 12-state nominal model and *no
disturbance states*: ``L0 = dlqr(An^T, Cn^T, Qo, Ro)^T`` (Qo restricted to the 12 plant states).
So the only difference from DOBC is the disturbance model; it runs in the same kernel with
nx = 12 and v_hat = 0.

**LQI** (:func:`lqi_design`) is LQR with integral action on the x, y, z, psi tracking error,
the fair state-feedback baseline (docs/design-space.md, "LQI"); it flies in the same kernel with
the integral held as ``w = Ki z`` in the observer's disturbance block.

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

from dataclasses import dataclass

import numpy as np

from .errors import DesignError
from .scenario import PIDGains, Vehicle, matrix_from_spec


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


@dataclass(frozen=True)
class LQIDesign:
    """The LQI baseline in the kernel's observer form (docs/design-space.md, "LQI").

    ``u = -Kx x_hat - Ki z`` with ``z(i+1) = z(i) + Ts (y_m(i) - r(i))``; the kernel holds
    ``w = Ki z`` in the observer's 4-entry disturbance block, so its state is
    ``[x_hat (12); w (4)]``, ``A = [[An, 0], [Ts Ki Cn, I]]``, ``B = [Bn; 0]``,
    ``K_ob = [L0; Ts Ki]`` and the law ``u = -Kx x_hat - w`` is the DOBC's.
    """

    Kx: np.ndarray
    Ki: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Kob: np.ndarray
    eig_ctrl: np.ndarray


def lqi_design(An: np.ndarray, Bn: np.ndarray, Cn: np.ndarray, Ts: float, L0: np.ndarray,
               Q: object, Qi: object, R: object) -> LQIDesign:
    """The LQI baseline (see :class:`LQIDesign`): ``[Kx, Ki] = dlqr([[An, 0], [Ts Cn, I]],
    [Bn; 0], diag(Q, Qi), R)`` (python-control) and the LQR baseline's observer L0."""
    import control

    A_i = np.zeros((16, 16))
    A_i[:12, :12] = An
    A_i[12:, :12] = Ts * Cn
    A_i[12:, 12:] = np.eye(4)
    B_i = np.vstack([Bn, np.zeros((4, 4))])
    W = np.zeros((16, 16))
    try:
        W[:12, :12] = matrix_from_spec(Q, 12)
        W[12:, 12:] = np.diag(np.broadcast_to(np.asarray(Qi, float), (4,)))
        Rm = matrix_from_spec(R, 4)
        Kfull, _, _ = control.dlqr(A_i, B_i, W, Rm)
    except Exception as e:  # python-control raises several types
        raise DesignError(f"LQI dlqr failed: {e}", path="lqi") from None
    Kfull = np.asarray(Kfull, float)
    Kx, Ki = Kfull[:, :12], Kfull[:, 12:]
    eig = np.linalg.eigvals(A_i - B_i @ Kfull)
    if not np.max(np.abs(eig)) < 1.0 - 1e-9:  # design.STABILITY_MARGIN
        raise DesignError("the LQI loop is not stable", path="lqi")
    A = np.zeros((16, 16))
    A[:12, :12] = An
    A[12:, :12] = Ts * Ki @ Cn
    A[12:, 12:] = np.eye(4)
    B = np.vstack([Bn, np.zeros((4, 4))])
    Kob = np.vstack([L0, Ts * Ki])
    arrays = tuple(np.ascontiguousarray(a) for a in (Kx, Ki, A, B, Kob, eig))
    for a in arrays:
        a.setflags(write=False)
    return LQIDesign(*arrays)
