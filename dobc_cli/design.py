"""The DOBC design: augmented model (eqs. 16-18), K and K_ob by dlqr, and its checks.

``K = dlqr(An, Bn, Q, R)`` and ``K_ob = dlqr(A^T, C^T, Qo, Ro)^T`` (predictor-form observer,
eq. 19), both from python-control. Before anything is simulated the design is checked:
(An, Bn) controllable, (A, C) observable (PBH test at every eigenvalue, robust where a Kalman
rank test is not: An is close to the identity at small Ts, so the powers in the Kalman matrix
lose rank numerically), and every eigenvalue of ``An - Bn K`` and ``A - K_ob C`` strictly inside
the unit circle. A failed check raises :class:`~dobc_cli.errors.DesignError` saying which.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .core.dynamics import linearise_hover, zoh
from .disturbance import companion
from .errors import DesignError
from .scenario import Scenario, Vehicle, matrix_from_spec

#: Eigenvalue magnitudes at or above this count as not strictly inside the unit circle.
STABILITY_MARGIN = 1.0 - 1e-9


@dataclass(frozen=True)
class Design:
    """A checked DOBC design. Arrays are read-only.

    Attributes
    ----------
    An, Bn, Cn : (12, 12), (12, 4), (4, 12) ndarray
        ZOH-discretised nominal model at Ts.
    A, B, C : (nx, nx), (nx, 4), (4, nx) ndarray
        Augmented model, nx = 12 + 4 gamma.
    K : (4, 12) ndarray
        State-feedback gain.
    Kob : (nx, 4) ndarray
        Observer gain.
    D : (gamma+1,) ndarray
        Disturbance polynomial of the observer.
    Ts : float
        Sampling period [s].
    eig_ctrl, eig_obs : ndarray
        Eigenvalues of An - Bn K and A - Kob C.
    ctrb_rank, obsv_rank : int
        PBH ranks: the smallest rank of [A - lambda I, B] (resp. [A - lambda I; C]) over the
        eigenvalues lambda; full rank means controllable (observable).
    L0 : (12, 4) ndarray or None
        Observer gain of the LQR baseline, ``dlqr(An^T, Cn^T, Qo[:12, :12], Ro)^T``: the same
        design without disturbance states. None when that design fails (``L0_error`` says
        why): it fails only a run that flies the LQR baseline.
    L0_error : str
        Why ``L0`` is None (empty otherwise).
    """

    An: np.ndarray
    Bn: np.ndarray
    Cn: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Kob: np.ndarray
    D: np.ndarray
    Ts: float
    eig_ctrl: np.ndarray
    eig_obs: np.ndarray
    ctrb_rank: int
    obsv_rank: int
    L0: np.ndarray | None = None
    L0_error: str = ""

    @property
    def nx(self) -> int:
        """Augmented state dimension."""
        return self.A.shape[0]

    def lqr_observer(self) -> np.ndarray:
        """``L0``, or the :class:`DesignError` of its failed design."""
        if self.L0 is None:
            raise DesignError(self.L0_error or "no LQR observer", path="design.Qo")
        return self.L0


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


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


_ARRAYS = ("An", "Bn", "Cn", "A", "B", "C", "K", "Kob", "D", "eig_ctrl", "eig_obs")


def _cache_file(model: Vehicle, Ts: float, d: tuple, Q: object, R: object, Qo: object,
                Ro: object) -> Path | None:
    """Where the on-disk copy of a design lives, or None when the disk cache is off.

    The key hashes every design input together with the source of the modules that compute a
    design and the versions of dobc, numpy, scipy and python-control, so a stale entry cannot be
    hit. ``DOBC_DESIGN_CACHE=0`` turns the cache off; its directory is
    ``$XDG_CACHE_HOME/dobc/designs`` (default ``~/.cache/dobc/designs``).
    """
    if os.environ.get("DOBC_DESIGN_CACHE", "1") == "0":
        return None
    from importlib.metadata import PackageNotFoundError, version

    from . import __version__

    h = hashlib.sha256()
    here = Path(__file__).parent
    for mod in ("design.py", "disturbance.py", "core/dynamics.py", "scenario/schema.py",
                "conventions.py"):
        h.update((here / mod).read_bytes())
    try:
        versions = [version(p) for p in ("numpy", "scipy", "control")]
    except PackageNotFoundError:  # pragma: no cover - broken installation
        return None
    h.update(json.dumps([__version__, versions, model.model_dump(mode="json"), Ts, list(d),
                         Q, R, Qo, Ro], sort_keys=True).encode())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "dobc" / "designs" / f"{h.hexdigest()[:32]}.npz"


def _load_cached(path: Path, Ts: float) -> Design | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.ascontiguousarray(z[k]) for k in _ARRAYS}
            ranks = z["ranks"]
            L0 = np.ascontiguousarray(z["L0"])
            L0_error = str(z["L0_error"])
    except (OSError, KeyError, ValueError):
        return None  # missing or damaged: recompute (and rewrite)
    _readonly(*arrays.values(), L0)
    return Design(**arrays, Ts=float(Ts), ctrb_rank=int(ranks[0]), obsv_rank=int(ranks[1]),
                  L0=L0 if L0.size else None, L0_error=L0_error)


def _store(path: Path, design: Design) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, **{k: getattr(design, k) for k in _ARRAYS},
                 ranks=np.array([design.ctrb_rank, design.obsv_rank]),
                 L0=design.L0 if design.L0 is not None else np.zeros(0),
                 L0_error=np.array(design.L0_error))
        os.replace(tmp, path)
    except OSError:  # a read-only home is no reason to fail a run
        pass


@lru_cache(maxsize=64)
def compute_design(model: Vehicle, Ts: float, d: tuple[float, ...], Q: object, R: object,
                   Qo: object, Ro: object) -> Design:
    """Design the DOBC for a nominal model; cached per distinct design (all arguments hashable).

    Cached in memory per process and on disk (see :func:`_cache_file`): a repeated ``dobc run``
    need not import python-control. A design that fails its checks is never cached.

    Parameters
    ----------
    model : Vehicle
        Nominal (design) model.
    Ts : float
        Sampling period [s].
    d : tuple of float
        D(z^-1) coefficients ``(1, d1, ..., d_gamma)``.
    Q, R, Qo, Ro : weight specs
        See :func:`dobc_cli.scenario.matrix_from_spec`.

    Raises
    ------
    DesignError
        Uncontrollable, unobservable, dlqr failure, or an eigenvalue on/outside the unit circle.
    """
    path = _cache_file(model, Ts, d, Q, R, Qo, Ro)
    if path is not None and path.exists():
        cached = _load_cached(path, Ts)
        if cached is not None:
            return cached
    design = _compute(model, Ts, d, Q, R, Qo, Ro)
    if path is not None:
        _store(path, design)
    return design


def _compute(model: Vehicle, Ts: float, d: tuple[float, ...], Q: object, R: object,
             Qo: object, Ro: object) -> Design:
    import control

    Ac, Bc, Cc, _ = linearise_hover(model.mass, model.g, model.inertia, model.drag)
    An, Bn = zoh(Ac, Bc, Ts)
    Cn = Cc
    dvec = np.asarray(d, dtype=float)
    A, B, C = augment(An, Bn, Cn, dvec)
    nx = A.shape[0]

    ctrb_rank, lam_c = pbh_rank(An, Bn, observe=False)
    if ctrb_rank < 12:
        raise DesignError(f"(An, Bn) is not controllable, at least numerically: PBH rank "
                          f"{ctrb_rank} < 12 at eigenvalue {lam_c:.6g} (relative tolerance "
                          "1e-9; check design.model and design.Ts)", path="design.model")
    obsv_rank, lam_o = pbh_rank(A, C, observe=True)
    if obsv_rank < nx:
        d_roots = np.roots(dvec)
        coeffs = [float(c) for c in np.round(dvec, 6)]
        if np.min(np.abs(d_roots - lam_o)) < 1e-6:
            why = (f"the root z = {complex(lam_o).real:.6g}"
                   + (f"{complex(lam_o).imag:+.6g}j" if abs(complex(lam_o).imag) > 1e-12 else "")
                   + f" of D(z^-1) = {coeffs} is a zero of the plant (An, Bn, Cn), so a "
                   "disturbance there never reaches the outputs; move the D root")
            where = "controller.disturbance_model"
        else:
            why = "the plant is not observable from x, y, z, psi"
            where = "design.model"
        raise DesignError(f"(A, C) of the augmented model is not observable, at least "
                          f"numerically (PBH rank {obsv_rank} < {nx}, relative tolerance 1e-9; "
                          f"at very small Ts the test is ill-conditioned): {why}", path=where)

    weights = []
    for name, spec, dim in (("Q", Q, 12), ("R", R, 4), ("Qo", Qo, nx), ("Ro", Ro, 4)):
        try:
            weights.append(matrix_from_spec(spec, dim))
        except ValueError as e:
            raise DesignError(f"{e} (the augmented state has nx = {nx} for D of degree "
                              f"{dvec.size - 1})", path=f"design.{name}") from None
    Qm, Rm, Qom, Rom = weights
    if np.linalg.eigvalsh((Qom + Qom.T) / 2).min() < -1e-12 * max(1.0, np.abs(Qom).max()):
        raise DesignError("must be positive semidefinite", path="design.Qo")
    try:
        K, _, eig_ctrl = control.dlqr(An, Bn, Qm, Rm)
    except Exception as e:  # python-control raises several types (ControlArgument, ValueError)
        raise DesignError(f"controller dlqr failed: {e}", path="design.Q") from None
    try:
        L, _, _ = control.dlqr(A.T, C.T, Qom, Rom)
    except Exception as e:
        raise DesignError(f"observer dlqr failed: {e}", path="design.Qo") from None
    K = np.asarray(K, dtype=float)
    Kob = np.ascontiguousarray(np.asarray(L, dtype=float).T)
    eig_ctrl = np.linalg.eigvals(An - Bn @ K)
    eig_obs = np.linalg.eigvals(A - Kob @ C)
    for label, eig in (("An - Bn K", eig_ctrl), ("A - K_ob C", eig_obs)):
        rho = float(np.max(np.abs(eig)))
        if not rho < STABILITY_MARGIN:
            raise DesignError(f"{label} has an eigenvalue of magnitude {rho:.9f}, not strictly "
                              "inside the unit circle",
                              path="design.Q" if label.startswith("An") else "design.Qo")
    arrays = (An, Bn, Cn, A, B, C, K, Kob, dvec, eig_ctrl, eig_obs)
    arrays = tuple(np.ascontiguousarray(a) for a in arrays)
    _readonly(*arrays)
    An, Bn, Cn, A, B, C, K, Kob, dvec, eig_ctrl, eig_obs = arrays
    try:
        L0, L0_error = _lqr_observer(An, Cn, Qo, Ro), ""
    except DesignError as e:
        L0, L0_error = None, str(e)
    return Design(An=An, Bn=Bn, Cn=Cn, A=A, B=B, C=C, K=K, Kob=Kob, D=dvec, Ts=float(Ts),
                  eig_ctrl=eig_ctrl, eig_obs=eig_obs, ctrb_rank=ctrb_rank, obsv_rank=obsv_rank,
                  L0=L0, L0_error=L0_error)


def _lqr_observer(An: np.ndarray, Cn: np.ndarray, Qo: object, Ro: object) -> np.ndarray:
    """Observer gain L0 (12 x 4) of the LQR baseline on the nominal (An, Cn).

    A full ``Qo`` matrix of the augmented size is restricted to its leading 12 x 12 block; a
    scalar or a diagonal is used as given (truncated to 12 entries).
    """
    import control

    if isinstance(Qo, tuple) and Qo and isinstance(Qo[0], tuple):
        Qo = tuple(tuple(row[:12]) for row in Qo[:12])
    elif isinstance(Qo, tuple):
        Qo = tuple(Qo[:12])
    Qm = matrix_from_spec(Qo, 12)
    Rm = matrix_from_spec(Ro, 4)
    try:
        L, _, _ = control.dlqr(An.T, Cn.T, Qm, Rm)
    except Exception as e:  # python-control raises several types
        raise DesignError(f"LQR observer dlqr failed: {e}", path="design.Qo") from None
    L0 = np.ascontiguousarray(np.asarray(L, dtype=float).T)
    if np.max(np.abs(np.linalg.eigvals(An - L0 @ Cn))) >= 1.0:
        raise DesignError("An - L0 Cn of the LQR observer is not stable", path="design.Qo")
    L0.setflags(write=False)
    return L0


def design_key(scenario: Scenario) -> tuple:
    """Everything a scenario's design depends on: the arguments of :func:`compute_design`
    (nominal model, Ts, D coefficients, Q, R, Qo, Ro). Scenarios with equal keys share a
    design."""
    from .disturbance import d_coefficients

    dsg = scenario.design
    ctl = scenario.controller
    d = tuple(float(c) for c in d_coefficients(ctl.disturbance_model, ctl.omega_d))
    return (dsg.model, float(dsg.Ts), d, dsg.Q, dsg.R, dsg.Qo, dsg.Ro)


def design_for(scenario: Scenario) -> Design:
    """The (cached) design of a scenario's controller on its nominal model."""
    return compute_design(*design_key(scenario))
