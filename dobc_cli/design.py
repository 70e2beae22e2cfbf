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
import operator
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel

from .cachefiles import cache_home, write_entry
from .core.dynamics import linearise_hover, zoh
from .design_model import (
    augment_design_model,
    extended_plant,
    observer_weight,
    pbh_rank,
)
from .errors import DesignError
from .scenario import Scenario, Vehicle, matrix_from_spec

if TYPE_CHECKING:
    from .baselines import LQIDesign

#: Eigenvalue magnitudes at or above this count as not strictly inside the unit circle.
STABILITY_MARGIN = 1.0 - 1e-9


@dataclass(frozen=True)
class DesignOptions:
    """The design-space options of a design, resolved (hashable; docs/design-space.md).

    ``qo_blocks``: ``(plant, disturbance, model)`` weight specs or None (use design.Qo);
    ``ltr``: q of ``Qo + q Bbar Bbar^T``; ``form``: ``"predictor"`` or ``"current"``;
    ``delay``: output-delay states N [samples]; ``motor_lag``: actuator time constant [s]
    (0: none); ``lqi``: ``(Q, Qi, R)`` of the LQI baseline.
    """

    qo_blocks: tuple | None = None
    ltr: float = 0.0
    form: str = "predictor"
    delay: int = 0
    motor_lag: float = 0.0
    lqi: tuple = (1.0, 1.0, 1.0)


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
    F: np.ndarray | None = None
    Dfb: np.ndarray | None = None
    K_full: np.ndarray | None = None
    A_kernel: np.ndarray | None = None
    options: DesignOptions | None = None
    lqi: LQIDesign | None = None
    lqi_error: str = ""

    @property
    def law(self) -> np.ndarray:
        """``F`` (4 x nx): the control law on the observer state, ``u = -F x_hat - Dfb e``;
        ``[K, I, 0]`` for the paper's design."""
        if self.F is not None:
            return self.F
        return np.hstack([self.K, np.eye(4), np.zeros((4, self.nx - 16))])

    @property
    def feedthrough(self) -> np.ndarray:
        """``Dfb`` (4 x 4): the current-estimator form's direct term, zero in the predictor
        form."""
        return np.zeros((4, 4)) if self.Dfb is None else self.Dfb

    @property
    def model_delay(self) -> int:
        """Output-delay states N of the design model [samples]."""
        return 0 if self.options is None else self.options.delay

    @property
    def kernel_A(self) -> np.ndarray:
        """The observer's state matrix as the kernel applies it: the kernel's innovation is
        ``y_m - r - x_hat[x, y, z, psi]``, so with delay states (C != [Cn, 0])
        ``A + K_ob (Cout - C)`` gives the same update ``A x_hat + B u + K_ob (y_m - r - C
        x_hat)``."""
        return self.A if self.A_kernel is None else self.A_kernel

    @property
    def nx(self) -> int:
        """Augmented state dimension."""
        return self.A.shape[0]

    def lqi_design(self) -> LQIDesign:
        """The LQI baseline's design, or the :class:`DesignError` of its failed design."""
        if self.lqi is None:
            raise DesignError(self.lqi_error or "no LQI design", path="lqi")
        return self.lqi

    def lqr_observer(self) -> np.ndarray:
        """``L0``, or the :class:`DesignError` of its failed design."""
        if self.L0 is None:
            raise DesignError(self.L0_error or "no LQR observer", path="design.Qo")
        return self.L0


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


_ARRAYS = ("An", "Bn", "Cn", "A", "B", "C", "K", "Kob", "D", "eig_ctrl", "eig_obs")
#: Optional arrays (stored empty when None) and the LQI's.
_OPTIONAL = ("L0", "F", "Dfb", "A_kernel", "K_full")
_LQI = ("Kx", "Ki", "A", "B", "Kob", "eig_ctrl")


def _cache_file(model: Vehicle, Ts: float, d: tuple, Q: object, R: object, Qo: object,
                Ro: object, opts: DesignOptions | None = None) -> Path | None:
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
    opts = opts or DesignOptions()
    h.update(json.dumps([__version__, versions, model.model_dump(mode="json"), Ts, list(d),
                         Q, R, Qo, Ro, repr(opts)], sort_keys=True).encode())
    return cache_home() / "dobc" / "designs" / f"{h.hexdigest()[:32]}.npz"


def _load_cached(path: Path, Ts: float, opts: DesignOptions) -> Design | None:
    """The cached design at ``path``, or None (absent, or damaged: then removed, with a note on
    stderr, and rebuilt by the caller -- a damaged cache entry is never fatal)."""
    from .baselines import LQIDesign

    try:
        if path.stat().st_size > 10_000_000:  # a design is a few kB
            raise ValueError("larger than any design")
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:  # closed always
            arrays = {k: np.ascontiguousarray(z[k]) for k in _ARRAYS}
            ranks = z["ranks"]
            opt = {k: np.ascontiguousarray(z[k]) for k in _OPTIONAL}
            lqi = {k: np.ascontiguousarray(z["lqi_" + k]) for k in _LQI}
            L0_error, lqi_error = str(z["L0_error"]), str(z["lqi_error"])
        bad = [a for a in (*arrays.values(), *opt.values(), *lqi.values())
               if a.size and (a.dtype.kind not in "fc" or not np.all(np.isfinite(a)))]
        if ranks.shape != (2,) or arrays["K"].shape[0] != 4 or bad:
            raise ValueError("unexpected shapes or values")
        _readonly(*arrays.values(), *opt.values(), *lqi.values())
        opt = {k: (v if v.size else None) for k, v in opt.items()}
        design = Design(**arrays, **opt, Ts=float(Ts), ctrb_rank=int(ranks[0]),
                        obsv_rank=int(ranks[1]), L0_error=L0_error, options=opts,
                        lqi=LQIDesign(**lqi) if lqi["Kx"].size else None, lqi_error=lqi_error)
    except FileNotFoundError:
        return None
    except Exception as e:  # noqa: BLE001 - any damage (BadZipFile, EOFError, ...) heals
        import sys

        try:
            path.unlink()
        except OSError:
            pass
        sys.stderr.write(f"note: the design cache entry {path} was unreadable "
                         f"({type(e).__name__}); it is rebuilt\n")
        return None
    return design


def _store(path: Path, design: Design) -> None:
    def arr(a):
        return np.zeros(0) if a is None else a

    def write(tmp: Path) -> None:
        lqi = {"lqi_" + k: (getattr(design.lqi, k) if design.lqi is not None else np.zeros(0))
               for k in _LQI}
        np.savez(tmp, **{k: getattr(design, k) for k in _ARRAYS},
                 **{k: arr(getattr(design, k)) for k in _OPTIONAL}, **lqi,
                 ranks=np.array([design.ctrb_rank, design.obsv_rank]),
                 L0_error=np.array(design.L0_error), lqi_error=np.array(design.lqi_error))

    # A read-only home is no reason to fail a run (write_entry ignores an OSError); the
    # temporary name ends in .npz, which np.savez would append to any other.
    write_entry(path, write, suffix=".tmp.npz")


@lru_cache(maxsize=64)
def compute_design(model: Vehicle, Ts: float, d: tuple[float, ...], Q: object, R: object,
                   Qo: object, Ro: object, opts: DesignOptions | None = None) -> Design:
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
    opts : DesignOptions, optional
        Observer options, the design model's delay and lag, the LQI weights (default: the
        paper's design).

    Raises
    ------
    DesignError
        Uncontrollable, unobservable, dlqr failure, or an eigenvalue on/outside the unit circle.
    """
    opts = DesignOptions() if opts is None else opts
    if hasattr(model, "vehicle"):
        model = model.vehicle()
    path = _cache_file(model, Ts, d, Q, R, Qo, Ro, opts)
    if path is not None and path.exists():
        cached = _load_cached(path, Ts, opts)
        if cached is not None:
            return cached
    design = _guarded_compute(model, Ts, d, Q, R, Qo, Ro, opts)
    if path is not None:
        _store(path, design)
    return design


def _guarded_compute(model: Vehicle, Ts: float, d: tuple[float, ...], Q: object, R: object,
                     Qo: object, Ro: object, opts: DesignOptions) -> Design:
    """:func:`_compute` with numbers at the edges reported as one DesignError: weights beyond
    the schema's MAX_WEIGHT, and a solver's failure or overflow (its RuntimeWarnings are not
    printed: the error says what failed)."""
    import warnings

    from .scenario.schema import MAX_WEIGHT

    for name, spec in (("Q", Q), ("R", R), ("Qo", Qo), ("Ro", Ro)):
        try:
            flat = np.abs(np.asarray(spec, dtype=float)).ravel()
        except (TypeError, ValueError):  # not plain numbers: checked where it is built
            continue
        if len(flat) and not float(np.max(flat)) <= MAX_WEIGHT:
            raise DesignError(f"entries must be at most {MAX_WEIGHT:g} in magnitude (got "
                              f"{float(np.max(flat)):g})", path=f"design.{name}")
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return _compute(model, Ts, d, Q, R, Qo, Ro, opts)
        except (np.linalg.LinAlgError, FloatingPointError, OverflowError,
                ZeroDivisionError) as e:
            raise DesignError(f"the design's numerics failed ({type(e).__name__}: {e}); a "
                              "model, Ts or weight far from the others", path="design.model"
                              ) from None


def _compute(model: Vehicle, Ts: float, d: tuple[float, ...], Q: object, R: object,
             Qo: object, Ro: object, opts: DesignOptions) -> Design:
    import control

    An, Bn, Cn = extended_plant(model, Ts, opts.motor_lag)
    n_p = An.shape[0]
    dvec = np.asarray(d, dtype=float)
    A, B, C, na = augment_design_model(An, Bn, Cn, dvec, opts.delay)
    nx = A.shape[0]
    nx_dobc = 12 + 4 * (dvec.size - 1)

    ctrb_rank, lam_c = pbh_rank(An, Bn, observe=False)
    if ctrb_rank < n_p:
        raise DesignError(f"(An, Bn) is not controllable, at least numerically: PBH rank "
                          f"{ctrb_rank} < {n_p} at eigenvalue {lam_c:.6g} (relative tolerance "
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
    for name, spec, dim in (("Q", Q, 12), ("R", R, 4), ("Ro", Ro, 4)):
        try:
            weights.append(matrix_from_spec(spec, dim))
        except ValueError as e:
            raise DesignError(str(e), path=f"design.{name}") from None
    Qm, Rm, Rom = weights
    try:
        Qom = observer_weight(Qo, opts, nx_dobc, nx, B)
    except ValueError as e:
        raise DesignError(f"{e} (the augmented state has nx = {nx_dobc} for D of degree "
                          f"{dvec.size - 1})", path="design.Qo") from None
    if np.linalg.eigvalsh((Qom + Qom.T) / 2).min() < -1e-12 * max(1.0, np.abs(Qom).max()):
        raise DesignError("must be positive semidefinite", path="design.Qo")
    Qe = np.zeros((n_p, n_p))
    Qe[:12, :12] = Qm  # no weight on the actuator states
    try:
        Ke, _, _ = control.dlqr(An, Bn, Qe, Rm)
    except Exception as e:  # python-control raises several types (ControlArgument, ValueError)
        raise DesignError(f"controller dlqr failed: {e}", path="design.Q") from None
    try:
        L, P = _observer_dare(A, C, Qom, Rom)
    except Exception as e:
        raise DesignError(f"observer dlqr failed: {e}", path="design.Qo") from None
    Ke = np.asarray(Ke, dtype=float)
    K = Ke[:, :12]
    Kob = np.asarray(L, dtype=float).T
    F = np.zeros((4, nx))
    F[:, :12] = K
    F[:, 12:16] = np.eye(4)  # v_hat = h_1 (eq. 25)
    F[:, nx_dobc:nx_dobc + na] = Ke[:, 12:]
    Dfb = None
    if opts.form == "current":
        # x_hat(i|i) = x_bar + Lc (y - C x_bar), Lc = P C^T (C P C^T + Ro)^-1; K_ob = A Lc.
        P = np.asarray(P, float)
        Lc = P @ C.T @ np.linalg.inv(C @ P @ C.T + Rom)
        Dfb = F @ Lc
    Cout = np.zeros((4, nx))
    for row, col in enumerate((0, 1, 2, 8)):
        Cout[row, col] = 1.0
    A_kernel = A + Kob @ (Cout - C) if opts.delay > 0 else None
    # The kernel's law (kernel contract): u = -v_hat - K_full x_hat - Dfb (y_m - r), so
    # K_full = F - Dfb C without the identity on v_hat; None where design.K says it all.
    K_full = None
    if na or Dfb is not None:
        K_full = F - (0.0 if Dfb is None else Dfb @ C)
        K_full[:, 12:16] -= np.eye(4)
    eig_ctrl = np.linalg.eigvals(An - Bn @ Ke)
    eig_obs = np.linalg.eigvals(A - Kob @ C)
    for label, eig in (("An - Bn K", eig_ctrl), ("A - K_ob C", eig_obs)):
        rho = float(np.max(np.abs(eig)))
        if not rho < STABILITY_MARGIN:
            raise DesignError(f"{label} has an eigenvalue of magnitude {rho:.9f}, not strictly "
                              "inside the unit circle",
                              path="design.Q" if label.startswith("An") else "design.Qo")
    An12, Bn12 = (An, Bn) if n_p == 12 else zoh(*linearise_hover(
        model.mass, model.g, model.inertia, model.drag)[:2], Ts)
    Cn12 = Cn[:, :12]
    arrays = (An12, Bn12, Cn12, A, B, C, K, Kob, dvec, eig_ctrl, eig_obs)
    arrays = tuple(np.ascontiguousarray(a) for a in arrays)
    extra = tuple(None if a is None else np.ascontiguousarray(a)
                  for a in (F, Dfb, A_kernel, K_full))
    _readonly(*arrays, *(a for a in extra if a is not None))
    An12, Bn12, Cn12, A, B, C, K, Kob, dvec, eig_ctrl, eig_obs = arrays
    F, Dfb, A_kernel, K_full = extra
    try:
        L0, L0_error = _lqr_observer(An12, Cn12, Qo, Ro), ""
    except DesignError as e:
        L0, L0_error = None, str(e)
    try:
        from .baselines import lqi_design

        lqi, lqi_error = (lqi_design(An12, Bn12, Cn12, Ts, L0, *opts.lqi), "") \
            if L0 is not None else (None, L0_error)
    except DesignError as e:
        lqi, lqi_error = None, str(e)
    return Design(An=An12, Bn=Bn12, Cn=Cn12, A=A, B=B, C=C, K=K, Kob=Kob, D=dvec, Ts=float(Ts),
                  eig_ctrl=eig_ctrl, eig_obs=eig_obs, ctrb_rank=ctrb_rank, obsv_rank=obsv_rank,
                  L0=L0, L0_error=L0_error, F=F, Dfb=Dfb, A_kernel=A_kernel, K_full=K_full,
                  options=opts,
                  lqi=lqi, lqi_error=lqi_error)


def _observer_dare(A: np.ndarray, C: np.ndarray, Qo: np.ndarray, Ro: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(L^T, P)`` of ``dlqr(A^T, C^T, Qo, Ro)`` (python-control). The gain depends on the
    ratio of the weights only, so both are divided by ``max(1, max |Qo|)`` (a large ltr weight
    otherwise makes the Riccati solver's reordering fail); P is scaled back. If python-control
    still fails, SciPy's balanced ``solve_discrete_are`` is the fallback."""
    import control

    s = max(1.0, float(np.abs(Qo).max()))
    Qs, Rs = (Qo + Qo.T) / (2 * s), Ro / s
    try:
        L, P, _ = control.dlqr(A.T, C.T, Qs, Rs)
        return np.asarray(L, float), s * np.asarray(P, float)
    except Exception:  # python-control raises several types
        from scipy.linalg import solve_discrete_are

        P = solve_discrete_are(A.T, C.T, Qs, Rs, balanced=True)
        L = np.linalg.solve(C @ P @ C.T + Rs, C @ P @ A.T)
        return L, s * P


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


def design_options(scenario: Scenario) -> DesignOptions:
    """The scenario's design-space options, ``auto`` resolved (delay: sensors.delay; motor
    lag: plant.motors.time_constant)."""
    m = scenario.design.model
    obs = scenario.controller.observer
    delay = scenario.sensors.delay if m.delay == "auto" else int(m.delay)
    lag = scenario.plant.motors.time_constant if m.motor_lag == "auto" else float(m.motor_lag)
    blocks = None if obs.Qo is None else (obs.Qo.plant, obs.Qo.disturbance, obs.Qo.model)
    lq = scenario.lqi
    return DesignOptions(qo_blocks=blocks, ltr=float(obs.ltr), form=obs.form, delay=int(delay),
                         motor_lag=float(lag), lqi=(lq.Q, lq.Qi, lq.R))


#: The scenario's parts a design depends on: what :func:`design_key` and
#: :func:`design_options` read (a field they come to read is added here). :func:`design_for`'s
#: memo compares them, and a sweep over one of them checks each point's design before flying
#: (:func:`dobc_cli.sweep.plan.affects_design`).
DESIGN_INPUTS = ("design", "controller", "lqi", "sensors.delay", "plant.motors.time_constant")


#: The values of :data:`DESIGN_INPUTS` in a scenario, a tuple (sections as the objects).
design_inputs = operator.attrgetter(*DESIGN_INPUTS)


def design_key(scenario: Scenario) -> tuple:
    """Everything a scenario's design depends on: the arguments of :func:`compute_design`
    (nominal model, Ts, D coefficients, Q, R, Qo, Ro, the options). Scenarios with equal keys
    share a design."""
    from .disturbance import d_coefficients

    dsg = scenario.design
    ctl = scenario.controller
    d = tuple(float(c) for c in d_coefficients(ctl.disturbance_model, ctl.omega_d))
    return (dsg.model.vehicle(), float(dsg.Ts), d, dsg.Q, dsg.R, dsg.Qo, dsg.Ro,
            design_options(scenario))


def design_for(scenario: Scenario) -> Design:
    """The (cached) design of a scenario's controller on its nominal model.

    Raises
    ------
    ConfigError
        ``scenario`` is not a Scenario.
    DesignError
        The design fails a check.
    """
    from .scenario.door import need_scenario

    need_scenario("design_for", scenario)
    # The last design again when the scenario has the same DESIGN_INPUTS (its sections the
    # same objects: a sweep point or a seed's realisation shares them with its base; its
    # values equal) and compute_design's cache has not changed since (a cleared cache designs
    # again). design_key costs 0.1 ms; a sweep chunk asks once per point.
    same = design_inputs(scenario)
    global _LAST_DESIGN
    info = compute_design.cache_info()
    last = _LAST_DESIGN  # one read: another thread may replace it (a Dask worker's threads)
    if last is not None and last[1] == (info.misses, info.currsize) and all(
            a is b or (not isinstance(a, BaseModel) and a == b)
            for a, b in zip(last[0], same, strict=True)):
        return last[2]
    design = _design_for(scenario)
    info = compute_design.cache_info()
    _LAST_DESIGN = (same, (info.misses, info.currsize), design)
    return design


#: ``(sections, compute_design's (misses, size), design)`` of the last :func:`design_for`.
_LAST_DESIGN: tuple | None = None


def _design_for(scenario: Scenario) -> Design:
    if scenario.controller.frame == "heading" and design_options(scenario).delay > 0:
        raise DesignError("the heading frame rotates the plant estimates only, not the design "
                          "model's delay states: use controller.frame: world with "
                          "design.model.delay (got delay "
                          f"{design_options(scenario).delay})", path="design.model.delay")
    return compute_design(*design_key(scenario))
