"""The observer's design model: the augmented state space of the DOBC (eqs. 16-18), its
delay and actuator extensions, the observer weight, and the PBH rank test.

Pure linear algebra on NumPy arrays (no python-control, no scenario): :mod:`dobc_cli.design`
builds K and K_ob on what these functions return.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .core.dynamics import linearise_hover, zoh
from .disturbance import companion
from .errors import DesignError
from .scenario import matrix_from_spec

if TYPE_CHECKING:
    from .design import DesignOptions
    from .scenario import Vehicle


def pbh_rank(A: np.ndarray, M: np.ndarray, *, observe: bool) -> tuple[int, complex]:
    """Smallest PBH rank over the eigenvalues of ``A`` and the eigenvalue where it occurs.

    ``observe=True`` tests ``[A - lambda I; M]`` (M = C), otherwise ``[A - lambda I, M]`` (M = B).
    The rank tolerance is relative to the norm of the stacked matrix.
    """
    n = A.shape[0]
    worst, at = n, 0j
    for lam in np.linalg.eigvals(A):
        P = A - lam * np.eye(n)
        S = np.vstack([P, M]) if observe else np.hstack([P, M])
        sv = np.linalg.svd(S, compute_uv=False)
        rank = int(np.sum(sv > 1e-9 * max(1.0, sv[0])))
        if rank < worst:
            worst, at = rank, lam
    return worst, at


def augment(An: np.ndarray, Bn: np.ndarray, Cn: np.ndarray, d: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Augmented model of eqs. 16-18: ``A = [[An, Bn Ceps], [0, Adis]]``, ``B = [Bn; 0]``,
    ``C = [Cn, 0]``."""
    m = Bn.shape[1]
    Adis, _, Ceps = companion(d, m)
    n, nh = An.shape[0], Adis.shape[0]
    A = np.zeros((n + nh, n + nh))
    A[:n, :n] = An
    A[:n, n:] = Bn @ Ceps
    A[n:, n:] = Adis
    B = np.vstack([Bn, np.zeros((nh, m))])
    C = np.hstack([Cn, np.zeros((Cn.shape[0], nh))])
    return A, B, C


def extended_plant(model: Vehicle, Ts: float, motor_lag: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(An, Bn, Cn) of the hover model, with four first-order actuator states when
    ``motor_lag`` tau > 0: ``a' = (u - a) / tau`` feeds the plant in place of u, and the ZOH of
    the continuous pair ``[[Ac, Bc], [0, -I/tau]]``, ``[0; I/tau]`` is exact for a held u.
    State ``[x (12); a (4)]``."""
    Ac, Bc, Cc, _ = linearise_hover(model.mass, model.g, model.inertia, model.drag)
    if motor_lag <= 0:
        An, Bn = zoh(Ac, Bc, Ts)
        return An, Bn, Cc
    Ae = np.zeros((16, 16))
    Ae[:12, :12] = Ac
    Ae[:12, 12:] = Bc
    Ae[12:, 12:] = -np.eye(4) / motor_lag
    Be = np.vstack([np.zeros((12, 4)), np.eye(4) / motor_lag])
    An, Bn = zoh(Ae, Be, Ts)
    return An, Bn, np.hstack([Cc, np.zeros((4, 4))])


def augment_design_model(An: np.ndarray, Bn: np.ndarray, Cn: np.ndarray, d: np.ndarray,
                         delay: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The observer's model in the kernel's state order ``[x (12); h (4 gamma); a (0 or 4);
    y_1, ..., y_N (4 each)]`` and the number of actuator states.

    ``[x; a]`` is the (possibly lag-extended) plant (An, Bn, Cn), h the disturbance model of
    eqs. 16-18 entering where u does, and the delay states ``y_1(i+1) = Cn x(i)``,
    ``y_k(i+1) = y_(k-1)(i)``: the measured output is ``y_N = Cn x(i - N)``."""
    A0, B0, C0 = augment(An, Bn, Cn, d)  # [x; a; h]
    n_p = An.shape[0]
    na = n_p - 12
    nh = A0.shape[0] - n_p
    order = [*range(12), *range(n_p, n_p + nh), *range(12, n_p)]  # [x; h; a]
    A1 = A0[np.ix_(order, order)]
    B1 = B0[order]
    C1 = C0[:, order]
    if delay <= 0:
        return A1, B1, C1, na
    A, C = delay_chain(A1, C1, delay)
    return A, np.vstack([B1, np.zeros((4 * delay, 4))]), C, na


def delay_chain(A0: np.ndarray, C0: np.ndarray, delay: int) -> tuple[np.ndarray, np.ndarray]:
    """``A0`` with ``delay`` blocks of four output-delay states appended (``y_1(i+1) = C0
    x(i)``, ``y_k(i+1) = y_(k-1)(i)``) and the output ``C`` that reads the oldest block,
    ``y_m(i) = C0 x(i - delay)``: the one delay model of the observer's design model and of the
    true plant the robustness map and the advisor linearise (``delay >= 1``)."""
    n0 = A0.shape[0]
    n = n0 + 4 * delay
    A = np.zeros((n, n))
    A[:n0, :n0] = A0
    A[n0:n0 + 4, :n0] = C0
    for k in range(1, delay):
        A[n0 + 4 * k:n0 + 4 * k + 4, n0 + 4 * (k - 1):n0 + 4 * k] = np.eye(4)
    C = np.zeros((4, n))
    C[:, n - 4:] = np.eye(4)
    return A, C


def observer_weight(Qo: object, opts: DesignOptions, nx_dobc: int, nx: int,
                    B: np.ndarray) -> np.ndarray:
    """The observer's state weight (nx x nx): ``design.Qo`` on ``[x; h]`` (identity on the
    design model's actuator and delay states) or the blocks ``diag(plant, disturbance, model)``,
    plus ``ltr * B B^T``."""
    if opts.qo_blocks is None:
        base = matrix_from_spec(Qo, nx_dobc)
        W = np.eye(nx)
        W[:nx_dobc, :nx_dobc] = base
    else:
        W = np.zeros((nx, nx))
        blocks = ((opts.qo_blocks[0], 0, 12, "plant"),
                  (opts.qo_blocks[1], 12, nx_dobc, "disturbance"),
                  (opts.qo_blocks[2], nx_dobc, nx, "model"))
        for spec, a, b, name in blocks:
            if b == a:
                continue
            if isinstance(spec, tuple) and len(spec) != b - a:
                raise DesignError(f"{name}: a scalar or {b - a} diagonal entries, got "
                                  f"{len(spec)}", path=f"controller.observer.Qo.{name}")
            W[a:b, a:b] = np.diag(np.broadcast_to(np.asarray(spec, float), (b - a,)))
    return W + opts.ltr * (B @ B.T)
