"""The loop broken at the plant input: frequency responses and gain, phase and disk margins.

Pure numerics on a :class:`~dobc_cli.robustness.LoopSystem` (the true plant closed with the
nominal design); :mod:`dobc_cli.advise` turns the numbers into its ``margins`` finding and
:mod:`dobc_cli.plots.advice` draws them. Margins are read off a frequency grid up to Nyquist
(python-control's ``stability_margins`` and ``disk_margins`` agree with them, tests/test_advise.py,
but importing python-control costs ~1 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..robustness import LoopSystem

#: Frequencies of the margins grid: points, lowest frequency [rad/s].
N_FREQ, W_MIN = 1500, 1e-3


@dataclass(frozen=True)
class LoopFrequencyResponse:
    """Loop-at-input frequency responses on a grid.

    ``omega`` [rad/s]; ``channel[j]``: the SISO return ratio with input j broken and the others
    closed; ``mimo``: the 4x4 loop with every input broken, shape ``(n, 4, 4)``.
    """

    omega: np.ndarray
    channel: np.ndarray
    mimo: np.ndarray


def frequency_response(M: np.ndarray, B: np.ndarray, C: np.ndarray, zs: np.ndarray
                       ) -> np.ndarray:
    """``C (zI - M)^-1 B`` at each point of ``zs``, shape ``(len(zs), rows of C, cols of B)``."""
    # Modal form: C V diag(1 / (z - lambda)) V^-1 B, O(n) per frequency and one matrix
    # product for all of them; a batched solve (O(n^3) per frequency) when the eigenvectors
    # are ill-conditioned.
    lam, V = np.linalg.eig(M)
    if np.linalg.cond(V) < 1e8:
        left, right = C @ V, np.linalg.solve(V, B.astype(complex))
        W = (left[:, :, None] * right[None, :, :]).transpose(1, 0, 2).reshape(lam.size, -1)
        G = (1.0 / (zs[:, None] - lam[None, :])) @ W
        return G.reshape(zs.size, C.shape[0], B.shape[1])
    n = M.shape[0]
    lhs = zs[:, None, None] * np.eye(n) - M
    X = np.linalg.solve(lhs, np.broadcast_to(B.astype(complex), (zs.size, *B.shape)))
    return C @ X


def loop_at_input(sys: LoopSystem, Ts: float, omega: np.ndarray | None = None
                  ) -> LoopFrequencyResponse:
    """Return ratios at the plant input, negative feedback: ``L(z) = K(z) P(z)`` with the
    plant ``P = Cn (zI - At)^-1 Bt`` and the observer-controller ``K = F (zI - Ac)^-1 K_ob``,
    ``Ac = A - B F - K_ob C`` (``u_ctrl = -L p``). Input j broken, the others closed:
    ``l_j = L_jj - L_jr (I + L_rr)^-1 L_rj`` (r: the other inputs)."""
    omega = np.logspace(math.log10(W_MIN), math.log10(math.pi / Ts), N_FREQ) \
        if omega is None else np.asarray(omega, float)
    zs = np.exp(1j * omega * Ts)
    # The plant has Jordan blocks at z = 1 (integrators): a batched solve on its 12 states;
    # the controller part goes through frequency_response.
    n_p = sys.nplant
    lhs = zs[:, None, None] * np.eye(n_p) - sys.At
    P = sys.Cn @ np.linalg.solve(lhs, np.broadcast_to(sys.Bt.astype(complex),
                                                       (zs.size, *sys.Bt.shape)))
    Kob = sys.Bn[n_p:]
    K = frequency_response(sys.M[n_p:, n_p:], Kob, sys.F, zs)
    if sys.Dfb is not None:
        K = K + sys.Dfb
    mimo = K @ P
    chans = np.empty((4, omega.size), complex)
    for j in range(4):
        r = [k for k in range(4) if k != j]
        Lrr = mimo[:, r][:, :, r]
        x = np.linalg.solve(np.eye(3) + Lrr, mimo[:, r, j:j + 1])
        chans[j] = mimo[:, j, j] - (mimo[:, j:j + 1, r] @ x)[:, 0, 0]
    return LoopFrequencyResponse(omega=omega, channel=chans, mimo=mimo)


def siso_margins(omega: np.ndarray, L: np.ndarray) -> dict[str, float]:
    """Gain margin [dB] (the crossing of the negative real axis nearest 0 dB), phase margin
    [deg] (smallest over the unit-gain crossings) and the balanced disk margin (alpha = 1 /
    max |S - 1/2|, S = 1/(1+L)) with its gain [dB] and phase [deg] margins, each with its
    frequency [rad/s]; inf where a crossing does not occur on the grid."""
    out = {"gm_db": math.inf, "w_gm": math.nan, "pm_deg": math.inf, "w_pm": math.nan}
    im, re = L.imag, L.real
    crossings = []
    for k in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]:
        f = im[k] / (im[k] - im[k + 1]) if im[k] != im[k + 1] else 0.0
        crossings.append((re[k] + f * (re[k + 1] - re[k]), omega[k] + f * (omega[k + 1]
                                                                           - omega[k])))
    # A crossing on a grid end (e.g. at Nyquist, where a discrete loop is real) has no sign
    # change to find.
    for k in (0, L.size - 1):
        if abs(im[k]) <= 1e-9 * abs(L[k]):
            crossings.append((re[k], omega[k]))
    for x, w in crossings:
        if x < 0:
            gm = -20 * math.log10(-x)
            if abs(gm) < abs(out["gm_db"]):
                out["gm_db"], out["w_gm"] = gm, float(w)
    mag = np.abs(L)
    for k in np.nonzero(np.sign(mag[:-1] - 1) != np.sign(mag[1:] - 1))[0]:
        f = (mag[k] - 1) / (mag[k] - mag[k + 1])
        ph = np.angle(L[k] + f * (L[k + 1] - L[k]), deg=True)
        pm = 180.0 - abs(ph)
        if abs(pm) < abs(out["pm_deg"]):
            out["pm_deg"], out["w_pm"] = float(pm), float(omega[k] + f * (omega[k + 1]
                                                                        - omega[k]))
    sm = np.abs(1.0 / (1.0 + L) - 0.5)
    out.update(disk_margin(omega, sm))
    return out


def disk_margin(omega: np.ndarray, sm: np.ndarray) -> dict[str, float]:
    """Balanced disk margin from ``|S - 1/2|`` on the grid: alpha = 1 / max, with its gain
    [dB] and phase [deg] variations and the frequency [rad/s] of the peak."""
    k = int(np.argmax(sm))
    alpha = float(1.0 / sm[k])
    dgm = math.inf if alpha >= 2 else 20 * math.log10((1 + alpha / 2) / (1 - alpha / 2))
    return {"disk_margin": alpha, "disk_gm_db": dgm,
            "disk_pm_deg": math.degrees(2 * math.atan(alpha / 2)), "w_disk": float(omega[k])}
