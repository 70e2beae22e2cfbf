"""Reference implementation of the closed loop: a plain per-step NumPy loop.

This is the oracle for the numba kernel :func:`~dobc_cli.core.kernel.closed_loop` and the baseline
of ``experiments/benchmark.py``. It is written independently of the kernel and of
:mod:`dobc_cli.core.dynamics`' kernels: matrix products are ``@`` on whole vectors, and the
nonlinear plant (paper eqs. 8-11) is written with its matrices,

* translational: ``m v' = R(phi, theta, psi) [0, 0, T] - [0, 0, m g] - k (v - v_wind)`` with
  ``R = Rz(psi) Ry(theta) Rx(phi)`` (ZYX Euler angles, body to world);
* rotational kinematics (eq. 10): ``[phi', theta', psi'] = W(phi, theta) [p, q, r]``;
* Euler's equations: ``I w' = tau - w x (I w)`` with ``I = diag(Ix, Iy, Iz)``;

integrated with the classical RK4, ``substeps`` steps per Ts, input and wind held over Ts.

It takes the same inputs (:class:`~dobc_cli.core.simulation.LoopInputs` from
:func:`dobc_cli.core.simulation.prepare`) and gives the same outputs as
:func:`dobc_cli.core.simulation.run_loop`, including where a divergence stops the run. It is slow
(a Python loop of small NumPy operations: about a second for a 900-step nonlinear flight) and
is meant for tests and benchmarks, not for experiments.
"""

from __future__ import annotations

import math

import numpy as np

from ..conventions import OUTPUT_IDX
from ..design import Design
from ..scenario import Scenario
from .dynamics import P_G, P_IX, P_IY, P_IZ, P_M
from .kernel import HEADING, LINEAR, NONFINITE, OBSERVER, OK, POSITION, TILT
from .simulation import (
    LoopInputs,
    SimResult,
    _divergence_detail,
    allocate_extra,
    allocate_outputs,
    prepare,
)

#: Columns of the state that are measured: x, y, z, psi.
MEASURED = np.array(OUTPUT_IDX)

__all__ = ["MEASURED", "derivative", "euler_rate_matrix", "mixing_matrix", "motors_over_sample",
           "pid_reference", "rk4", "rot2", "rotation", "rotor_limits", "run_loop_reference",
           "simulate_reference", "skew"]


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-world rotation ``R = Rz(psi) Ry(theta) Rx(phi)`` (ZYX Euler angles).

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw [rad].

    Returns
    -------
    (3, 3) ndarray
    """
    c, s = math.cos, math.sin
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, c(phi), -s(phi)], [0.0, s(phi), c(phi)]])
    Ry = np.array([[c(theta), 0.0, s(theta)], [0.0, 1.0, 0.0], [-s(theta), 0.0, c(theta)]])
    Rz = np.array([[c(psi), -s(psi), 0.0], [s(psi), c(psi), 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry @ Rx


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """Matrix ``W`` of eq. 10 mapping body rates (p, q, r) to ZYX Euler-angle rates.

    Parameters
    ----------
    phi, theta : float
        Roll and pitch [rad] (singular at ``|theta| = pi/2``).

    Returns
    -------
    (3, 3) ndarray
    """
    sp, cp = math.sin(phi), math.cos(phi)
    tt, ct = math.tan(theta), math.cos(theta)
    return np.array([[1.0, sp * tt, cp * tt],
                     [0.0, cp, -sp],
                     [0.0, sp / ct, cp / ct]])


def skew(w: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(w) @ v == np.cross(w, v)``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def derivative(state: np.ndarray, wrench: np.ndarray, wind: np.ndarray, params: np.ndarray
               ) -> np.ndarray:
    """Time derivative of the 12-state of the nonlinear plant.

    Parameters
    ----------
    state : (12,) ndarray
        ``x, y, z, vx, vy, vz, phi, theta, psi, p, q, r`` [m, m/s, rad, rad/s].
    wrench : (4,) ndarray
        Total thrust T [N] and body torques [N m].
    wind : (3,) ndarray
        Wind velocity, world frame [m/s].
    params : (8,) ndarray
        ``m, g, kx, ky, kz, Ix, Iy, Iz`` as packed by :func:`dobc_cli.core.dynamics.pack_params`.

    Returns
    -------
    (12,) ndarray
    """
    m, g = params[0], params[1]
    drag, inertia = params[2:5], params[5:8]
    vel, w = state[3:6], state[9:12]
    phi, theta, psi = state[6], state[7], state[8]
    out = np.empty(12)
    out[0:3] = vel
    thrust = np.array([0.0, 0.0, wrench[0]])
    out[3:6] = (rotation(phi, theta, psi) @ thrust - drag * (vel - wind)) / m
    out[5] -= g
    out[6:9] = euler_rate_matrix(phi, theta) @ w
    out[9:12] = (wrench[1:] - skew(w) @ (inertia * w)) / inertia
    return out


def rk4(state: np.ndarray, wrench: np.ndarray, wind: np.ndarray, params: np.ndarray, h: float,
        n: int) -> np.ndarray:
    """``n`` classical Runge-Kutta-4 steps of length ``h`` [s], wrench and wind held.

    Returns
    -------
    (12,) ndarray
        The state after ``n h`` seconds.
    """
    s = np.array(state, dtype=float)
    for _ in range(n):
        k1 = derivative(s, wrench, wind, params)
        k2 = derivative(s + 0.5 * h * k1, wrench, wind, params)
        k3 = derivative(s + 0.5 * h * k2, wrench, wind, params)
        k4 = derivative(s + h * k3, wrench, wind, params)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return s


def mixing_matrix(b_t: float, k_d: float, d_mm: float) -> np.ndarray:
    """Eq. 1 as a matrix: ``(T, tau_phi, tau_theta, tau_psi) = M (w1, w2, w3, w4)``, w = omega^2."""
    return np.array([[b_t, b_t, b_t, b_t],
                     [0.0, -d_mm * b_t, 0.0, d_mm * b_t],
                     [-d_mm * b_t, 0.0, d_mm * b_t, 0.0],
                     [k_d, -k_d, k_d, -k_d]])


def rotor_limits(wrench: np.ndarray, rotor: np.ndarray) -> tuple[np.ndarray, int]:
    """Apply the rotor speed limits to a total wrench: ``(applied wrench, rotors clipped)``."""
    M = mixing_matrix(rotor[1], rotor[2], rotor[3])
    w = np.linalg.solve(M, wrench)
    clipped = np.clip(w, rotor[4], rotor[5])
    return M @ clipped, int(np.sum(clipped != w))


def pid_reference(x: np.ndarray, r: np.ndarray, rdot: np.ndarray, integ: np.ndarray,
                  gains: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """The cascade PID of :mod:`dobc_cli.baselines` written with vectors: u (deviation).

    Parameters
    ----------
    x : (12,) ndarray
        True state.
    r, rdot : (4,) ndarray
        Reference and its time derivative.
    integ : (3,) ndarray
        Integrals of the position errors [m s].
    gains : (11,) ndarray
        :func:`dobc_cli.baselines.pid_vector`.
    nominal : (8,) ndarray
        The design model packed by :func:`dobc_cli.core.dynamics.pack_params`
        (``m, g, kx, ky, kz, Ix, Iy, Iz``).
    """
    kp = np.array([gains[0], gains[0], gains[3]])
    ki = np.array([gains[1], gains[1], gains[4]])
    kd = np.array([gains[2], gains[2], gains[5]])
    kpa, kda, kpy, kdy, tilt = gains[6:11]
    m, g = nominal[P_M], nominal[P_G]
    inertia = nominal[[P_IX, P_IY, P_IZ]]
    a = kp * (r[:3] - x[:3]) + ki * integ + kd * (rdot[:3] - x[3:6])
    psi = x[8]
    # Desired roll and pitch from the horizontal acceleration, in the yaw-rotated frame.
    rot = np.array([[math.sin(psi), -math.cos(psi)], [math.cos(psi), math.sin(psi)]])
    phi_d, theta_d = np.clip(rot @ a[:2] / g, -tilt, tilt)
    thrust = max(m * (g + a[2]) / max(math.cos(x[6]) * math.cos(x[7]), 0.1), 0.0)
    angle_cmd = np.array([kpa * (phi_d - x[6]) - kda * x[9],
                          kpa * (theta_d - x[7]) - kda * x[10],
                          kpy * (r[3] - x[8]) - kdy * x[11]])
    return np.concatenate([[thrust - m * g], inertia * angle_cmd])


def rot2(psi: float) -> np.ndarray:
    """The planar rotation Rz(psi) restricted to (x, y)."""
    return np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])


def motors_over_sample(state: np.ndarray, speeds: np.ndarray, wrench: np.ndarray,
                       wind: np.ndarray, inp: LoopInputs, h: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant over one sample with lagged rotor speeds, written with vectors.

    The commanded speeds are ``sqrt(clip(M^-1 W))``; over each RK4 substep the speeds obey
    ``om' = (cmd - om) / tau`` exactly, ``om(t) = cmd + (om0 - cmd) exp(-t / tau)``, the change
    capped at ``rate_limit t``, and the substep integrates the wrench of the midpoint speeds.
    Returns ``(state, speeds, mean wrench)`` (the state is unchanged on the linear plant).
    """
    rot, mot = inp.rotor, inp.motor
    M = mixing_matrix(rot[1], rot[2], rot[3])
    lo, hi = (rot[4], rot[5]) if rot[0] else (0.0, np.inf)
    cmd = np.sqrt(np.clip(np.linalg.solve(M, wrench), lo, hi))
    tau = -h / math.log(mot[2])
    rate = mot[4] / h

    def lagged(om: np.ndarray, dt: float) -> np.ndarray:
        return om + np.clip((cmd - om) * (1.0 - math.exp(-dt / tau)), -rate * dt, rate * dt)

    total = np.zeros(4)
    s = state
    for _ in range(inp.substeps):
        w = M @ lagged(speeds, 0.5 * h) ** 2
        if inp.plant_kind != LINEAR:
            s = rk4(s, w, wind, inp.params, h, 1)
        total += w
        speeds = lagged(speeds, h)
    return s, speeds, total / inp.substeps


def run_loop_reference(inp: LoopInputs) -> tuple[np.ndarray, ...]:
    """Run the closed loop step by step; same contract as :func:`dobc_cli.core.simulation.run_loop`.

    Per sample i: ``y = x[MEASURED]``; the controller holds the output measurement of sample ``j
    = max(0, floor((i - delay) / rate_divider) rate_divider)``, ``(x(j) +
    meas_noise(j))[MEASURED]`` (``y_meas``), the PID its other states from ``x(i) +
    meas_noise(i)``; ``v_hat = h_hat`` (the first disturbance block of ``x_hat``), ``u = -K
    x_hat[:nk] - v_hat`` (K is (4, nk)) minus ``Dfb e`` with the measured error e in the
    observer's frame when ``use_dfb``, the plant over Ts with ``u + v`` held (plus the nominal
    hover thrust on the nonlinear plant, the hover-thrust mismatch ``du0`` on the linear one),
    and ``x_hat(i+1) = A x_hat + B u + K_ob (y_meas - r - C x_hat)``. In the heading frame the
    horizontal estimates and error are rotated by ``Rz(-psi_meas)`` for the law and the update,
    and back. The run stops at the first new sample with a non-finite state, a tilt past
    ``limits[0]`` (inf on the linear plant unless set) or a position error past ``limits[1]``.

    Parameters
    ----------
    inp : LoopInputs
        From :func:`dobc_cli.core.simulation.prepare`.

    Returns
    -------
    x : (N+1, 12) ndarray
        True state; NaN after the stop.
    x_hat : (N+1, nx) ndarray
        Observer state (world axes); NaN after the stop.
    y : (N+1, 4) ndarray
        True output; NaN from the stop on.
    u, v_hat : (N, 4) ndarray
        Control and disturbance estimate; NaN from the stop on.
    status : int
        :data:`~dobc_cli.core.simulation.OK` or the divergence reason code.
    step : int
        Sample index where the state left the limits, -1 when ok.
    y_meas : (N+1, 4) ndarray
        What the controller measured; NaN from the stop on.
    wrench : (N, 4) ndarray
        Total wrench the plant received (mean over each sample).
    """
    n = inp.v.shape[0]
    x, xh, y, u, vh = allocate_outputs(inp)
    _, ym, wr = allocate_extra(inp)
    C = np.zeros((4, max(xh.shape[1], 12)))
    C[np.arange(4), MEASURED] = 1.0
    h = inp.Ts / inp.substeps
    hover = np.array([inp.hover_thrust, 0.0, 0.0, 0.0])
    max_tilt, max_pos = inp.limits
    # Like the kernel, a blow-up is a result (status), not a floating-point warning.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        status, step = _loop(inp, n, C, h, hover, max_tilt, max_pos, x, xh, y, u, vh, ym, wr)
    return x, xh, y, u, vh, status, step, ym, wr


def _held(i: int, inp: LoopInputs) -> int:
    """The sample whose measurement the controller holds at sample i."""
    return max(0, (i - inp.delay) // inp.rate_divider * inp.rate_divider)


def _loop(inp, n, C, h, hover, max_tilt, max_pos, x, xh, y, u, vh, ym, wr) -> tuple[int, int]:
    """The steps of :func:`run_loop_reference`, filling the outputs in place; (status, step)."""
    # One row of noise serves every sample (LoopInputs.meas_noise), as in the kernel.
    noise = (np.broadcast_to(inp.meas_noise, (n + 1, 12)) if inp.meas_noise.shape[0] == 1
             else inp.meas_noise)
    speeds = np.full(4, inp.motor[5])
    hv = np.array([0, 1])
    for i in range(n):
        y[i] = x[i, MEASURED]
        j = _held(i, inp)
        # Outputs from sample j; the PID's other states from this sample (onboard sensors).
        meas = x[i] + noise[i]
        meas[MEASURED] = (x[j] + noise[j])[MEASURED]
        ym[i] = meas[MEASURED]
        if inp.ctrl_kind == OBSERVER:
            xr = xh[i].copy()
            e = ym[i] - inp.r[i]
            if inp.frame == HEADING:
                Rt = rot2(ym[i, 3]).T
                xr[0:2], xr[3:5], e[hv] = Rt @ xr[0:2], Rt @ xr[3:5], Rt @ e[hv]
            vh[i] = xh[i, 12:16] if inp.nv else 0.0
            nk = inp.K.shape[1]
            u[i] = -inp.K[:, :12] @ xr[:12] - vh[i] - inp.K[:, 12:] @ xr[12:nk]
            if inp.use_dfb:
                u[i] = u[i] - inp.Dfb @ e
        else:
            vh[i] = 0.0
            u[i] = pid_reference(meas, inp.r[i], inp.rdot[i], xh[i], inp.pid, inp.nominal)
        total = hover + u[i] + inp.v[i]
        if inp.motor[0]:
            s, speeds, wr[i] = motors_over_sample(x[i], speeds, total, inp.wind[i], inp, h)
        else:
            wr[i] = rotor_limits(total, inp.rotor)[0] if inp.rotor[0] else total
        if inp.plant_kind == LINEAR:
            dev = wr[i] - hover + inp.du0
            x[i + 1] = inp.Ad @ x[i] + inp.Bd @ dev + inp.Ed @ inp.wind[i]
        elif inp.motor[0]:
            x[i + 1] = s
        else:
            x[i + 1] = rk4(x[i], wr[i], inp.wind[i], inp.params, h, inp.substeps)
        if inp.ctrl_kind == OBSERVER:
            nxt = inp.A @ xr + inp.B @ u[i] + inp.Kob @ (e - C @ xr)
            if inp.frame == HEADING:
                R = rot2(ym[i, 3])
                nxt[0:2], nxt[3:5] = R @ nxt[0:2], R @ nxt[3:5]
            xh[i + 1] = nxt
        else:
            xh[i + 1] = xh[i] + inp.Ts * (inp.r[i, :3] - meas[:3])
        if not (np.all(np.isfinite(x[i + 1])) and np.all(np.isfinite(xh[i + 1]))):
            return NONFINITE, i + 1
        if np.max(np.abs(x[i + 1, 6:8])) > max_tilt:
            return TILT, i + 1
        if np.linalg.norm(x[i + 1, :3] - inp.r[i + 1, :3]) > max_pos:
            return POSITION, i + 1
    y[n] = x[n, MEASURED]
    j = _held(n, inp)
    ym[n] = (x[j] + noise[j])[MEASURED]
    return OK, -1


def simulate_reference(scenario: Scenario, design: Design, controller: str = "dobc"
                       ) -> SimResult:
    """One flight with the reference loop; mirrors :func:`dobc_cli.core.simulation.simulate`.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its inputs are prepared by :func:`dobc_cli.core.simulation.prepare`).
    design : Design
        Its DOBC design.

    Returns
    -------
    SimResult
        As from :func:`dobc_cli.core.simulation.simulate`: samples from a divergence on are NaN
        (``x`` and ``y`` keep the divergent sample) and the status says when and why.
    """
    inp = prepare(scenario, design, controller)
    x, xh, y, u, vh, status, step, ym, wr = run_loop_reference(inp)
    n = inp.v.shape[0]
    t = np.arange(n + 1) * inp.Ts
    common = dict(t=t, r=inp.r, y=y, x=x, x_hat=xh, u=u, v=inp.v.copy(), v_hat=vh,
                  wind=inp.wind, controller=controller, y_meas=ym, wrench=wr)
    if status == OK:
        return SimResult(**common)
    x[step + 1:] = np.nan
    y[step:] = np.nan
    y[step] = x[step, MEASURED]
    return SimResult(**common, status="diverged", diverged_at=float(step * inp.Ts),
                     diverged_reason=_divergence_detail(status, step, x, inp.r, inp.Ts,
                                                        inp.limits))
