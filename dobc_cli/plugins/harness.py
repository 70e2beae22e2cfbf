"""The plug-in flight: a Python loop around ``step(obs)``, the plant advanced by compiled code.

Per sample k the harness hands the plug-in an :class:`~.interface.Observation` (views into one
preallocated array), checks the returned wrench, then calls :func:`advance`, which moves the
plant over one sample with the compiled per-sample helpers of the built-in loop
(:func:`~dobc_cli.core.kernel.applied_wrench`, :func:`~dobc_cli.core.kernel.motor_sample`,
:func:`~dobc_cli.core.dynamics.rk4_substeps`, :func:`~dobc_cli.core.kernel.check_state`,
:func:`~dobc_cli.core.kernel.measured_index`) and the arrays :func:`~dobc_cli.core.simulation.
prepare` builds for the built-ins: the same reference, input disturbance, wind and sensor
noise (the same seeds), the same rotor mixing, limits, motor lag, sensor rate and delay and the
same divergence checks. One compiled call per sample, with few arguments: the per-sample
arrays share one ``(N+1, W)`` array (:data:`COLUMNS`) and the constants one vector.

A plug-in that raises, returns something other than 4 numbers, or a non-finite wrench ends
its flight with status ``failed`` and one line naming the plug-in, the step and the problem
(:attr:`SimResult.diverged_reason`); the other controllers fly on.
"""

from __future__ import annotations

import gc
import math

import numba
import numpy as np

from ..conventions import OUTPUT_IDX, PSI, X, Y, Z
from ..core.dynamics import rk4_substeps
from ..core.kernel import (
    LINEAR,
    OK,
    applied_wrench,
    check_state,
    measured_index,
    motor_sample,
    sparse_rows,
)
from ..errors import ConfigError, one_line
from .interface import Context, Observation

#: Column blocks of the per-sample array S: name -> (first column, width).
COLUMNS = {"x": (0, 12), "ym": (12, 4), "ms": (16, 12), "r": (28, 4), "rdot": (32, 4),
           "rddot": (36, 4), "wind": (40, 3), "noise": (43, 12), "v": (55, 4), "wr": (59, 4),
           "sat": (63, 1)}
WIDTH = 64
# Offsets of the constant vector c.
C_HOVER, C_H, C_TILT, C_POS, C_DU, C_ROT, C_MOT, C_PRM, C_OM = 0, 1, 2, 3, 4, 8, 14, 20, 28
C_LEN = 32
# Entries of the integer vector ci.
I_PLANT, I_SUB, I_DELAY, I_DIV = range(4)
# Column offsets used inside the compiled code.
_YM, _MS, _R, _W, _NZ, _V, _WR, _SAT = 12, 16, 28, 40, 43, 55, 59, 63


@numba.njit(cache=True)
def measure(i, S, ci):  # pragma: no cover - jitted
    """Write what the controller holds at sample ``i``: ``ym`` (x, y, z, psi of the sample
    :func:`measured_index` names, plus its noise) and ``ms`` (the onboard 12 states: ``ym``
    where measured, the others this sample's true state plus noise), as the built-in PID."""
    j = measured_index(i, ci[I_DELAY], ci[I_DIV])
    S[i, _YM + 0] = S[j, X] + S[j, _NZ + X]
    S[i, _YM + 1] = S[j, Y] + S[j, _NZ + Y]
    S[i, _YM + 2] = S[j, Z] + S[j, _NZ + Z]
    S[i, _YM + 3] = S[j, PSI] + S[j, _NZ + PSI]
    for a in range(12):
        S[i, _MS + a] = S[i, a] + S[i, _NZ + a]
    S[i, _MS + X], S[i, _MS + Y] = S[i, _YM + 0], S[i, _YM + 1]
    S[i, _MS + Z], S[i, _MS + PSI] = S[i, _YM + 2], S[i, _YM + 3]


@numba.njit(cache=True)
def advance(i, T, t1, t2, t3, S, c, ci, pcol, pval):  # pragma: no cover - jitted
    """The plant over sample ``i`` under the wrench ``(T [N], t1, t2, t3 [N m])`` (absolute),
    as in :func:`dobc_cli.core.kernel.closed_loop`; writes ``x[i+1]``, ``wr[i]``, ``sat[i]``
    and the measurement of ``i+1``. Returns the divergence code of ``x[i+1]`` (0 ok)."""
    plant = ci[I_PLANT]
    hover = c[C_HOVER]
    du = (c[C_DU], c[C_DU + 1], c[C_DU + 2], c[C_DU + 3])
    rot = (c[C_ROT], c[C_ROT + 1], c[C_ROT + 2], c[C_ROT + 3], c[C_ROT + 4], c[C_ROT + 5])
    mot = (c[C_MOT], c[C_MOT + 1], c[C_MOT + 2], c[C_MOT + 3], c[C_MOT + 4], c[C_MOT + 5])
    prm = (c[C_PRM], c[C_PRM + 1], c[C_PRM + 2], c[C_PRM + 3], c[C_PRM + 4], c[C_PRM + 5],
           c[C_PRM + 6], c[C_PRM + 7])
    v = (S[i, _V], S[i, _V + 1], S[i, _V + 2], S[i, _V + 3])
    xs = (S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5], S[i, 6], S[i, 7], S[i, 8],
          S[i, 9], S[i, 10], S[i, 11])
    wi = (S[i, _W], S[i, _W + 1], S[i, _W + 2])
    h, substeps = c[C_H], ci[I_SUB]
    # The built-in loop hands the plant hover + u + v: with T = hover + u that is T + v.
    if mot[0] != 0.0:
        om = (c[C_OM], c[C_OM + 1], c[C_OM + 2], c[C_OM + 3])
        xs, om, Wm, nsat = motor_sample(plant, xs, om, (T + v[0], t1 + v[1], t2 + v[2],
                                                        t3 + v[3]), wi, prm, h, substeps, mot,
                                        rot)
        c[C_OM], c[C_OM + 1], c[C_OM + 2], c[C_OM + 3] = om
        S[i, _WR], S[i, _WR + 1], S[i, _WR + 2], S[i, _WR + 3] = Wm
        W0, W1, W2, W3 = Wm[0] - hover + du[0], Wm[1], Wm[2], Wm[3]
    elif plant == LINEAR:
        W0, W1, W2, W3, nsat = applied_wrench(plant, (T - hover, t1, t2, t3), v, du, hover,
                                              rot)
        S[i, _WR], S[i, _WR + 1] = W0 - du[0] + hover, W1 - du[1]
        S[i, _WR + 2], S[i, _WR + 3] = W2 - du[2], W3 - du[3]
    else:
        # hover_thrust 0 and the absolute T: the plant gets T + v0 (+ the rotors' clipping).
        W0, W1, W2, W3, nsat = applied_wrench(plant, (T, t1, t2, t3), v, du, 0.0, rot)
        S[i, _WR], S[i, _WR + 1], S[i, _WR + 2], S[i, _WR + 3] = W0, W1, W2, W3
        xs = rk4_substeps(xs, (W0, W1, W2, W3), wi, prm, h, substeps)
    S[i, _SAT] = nsat
    if plant == LINEAR:
        # x(i+1) = [Ad | Bd | Ed] [x; W; wind], nonzeros in the kernel's order.
        zp = (S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5], S[i, 6], S[i, 7], S[i, 8],
              S[i, 9], S[i, 10], S[i, 11], W0, W1, W2, W3, wi[0], wi[1], wi[2])
        for a in range(12):
            acc = 0.0
            for k in range(pval.shape[1]):
                acc += pval[a, k] * zp[pcol[a, k]]
            S[i + 1, a] = acc
    else:
        for a in range(12):
            S[i + 1, a] = xs[a]
    xn = (S[i + 1, 0], S[i + 1, 1], S[i + 1, 2], S[i + 1, 3], S[i + 1, 4], S[i + 1, 5],
          S[i + 1, 6], S[i + 1, 7], S[i + 1, 8], S[i + 1, 9], S[i + 1, 10], S[i + 1, 11])
    code = check_state(xn, S[i + 1, _R], S[i + 1, _R + 1], S[i + 1, _R + 2], c[C_TILT],
                       c[C_POS])
    if code == 0:
        measure(i + 1, S, ci)
    return code


def _drop_stale_cache() -> None:
    """Forget this module's compiled code when the helpers it calls have changed.

    numba keys its on-disk cache on this file only, but :func:`advance` compiles the kernel's
    helpers into itself: a stamp of their sources (kernel, dynamics, trig) beside the cache
    files says which version the cached code holds, and a different one removes it (before
    the first call, so the next call compiles afresh).
    """
    import hashlib
    from pathlib import Path

    try:
        cache_dir = Path(advance._cache._cache_path)
    except AttributeError:  # pragma: no cover - numba without a file cache
        return
    core = Path(__file__).resolve().parents[1] / "core"
    h = hashlib.sha256()
    for name in ("kernel.py", "dynamics.py", "trig.py"):
        h.update((core / name).read_bytes())
    stamp = cache_dir / f"{Path(__file__).stem}.deps"
    want = h.hexdigest()
    try:
        if stamp.read_text() == want:
            return
    except OSError:
        pass
    try:
        for f in cache_dir.glob(f"{Path(__file__).stem}.*.nb[ic]"):
            f.unlink(missing_ok=True)
        stamp.write_text(want)
    except OSError:  # pragma: no cover - a read-only cache: numba then does not write either
        pass


_drop_stale_cache()


@numba.njit
def compiled_flight(fn, S, c, ci, pcol, pval, mem, u, hover, Ts, prog
                    ):  # pragma: no cover - jitted
    """The whole flight in compiled code for a plug-in with a numba-jitted step ``fn(k, t, y,
    r, r_dot, r_ddot, state, mem) -> (T, t1, t2, t3)`` (``mem``: its parameters and state,
    a float array it may change). ``prog[0]`` is the step being flown (for the message when
    ``fn`` raises). Returns ``(code, step)``: 0 ok, -1 a non-finite wrench at ``step``, else
    the divergence code and the sample that left the limits. Not cached on disk: it is
    compiled once per process for each plug-in function."""
    n = u.shape[0]
    for k in range(n):
        prog[0] = k
        T, t1, t2, t3 = fn(k, k * Ts, S[k, _YM:_YM + 4], S[k, _R:_R + 4], S[k, 32:36],
                           S[k, 36:40], S[k, _MS:_MS + 12], mem)
        if not (math.isfinite(T) and math.isfinite(t1) and math.isfinite(t2)
                and math.isfinite(t3)):
            return -1, k
        u[k, 0], u[k, 1], u[k, 2], u[k, 3] = T - hover, t1, t2, t3
        code = advance(k, T, t1, t2, t3, S, c, ci, pcol, pval)
        if code != 0:
            return code, k + 1
    return 0, n


def _wrench(w) -> tuple[float, float, float, float] | str:
    """The 4 floats of a step's return value, or what is wrong with it."""
    tw = type(w)
    try:
        if tw is tuple or tw is list:
            if len(w) != 4:
                return f"returned {len(w)} values, not 4 (T [N], tau_phi, tau_theta, tau_psi)"
            a, b, c, d = float(w[0]), float(w[1]), float(w[2]), float(w[3])
        elif isinstance(w, np.ndarray):
            if w.shape != (4,):
                return f"returned an array of shape {w.shape}, not (4,)"
            a, b, c, d = (float(e) for e in w.tolist())
        else:
            return (f"returned {tw.__name__}, not 4 numbers (T [N], tau_phi, tau_theta, "
                    "tau_psi [N m])")
    except (TypeError, ValueError) as e:
        return f"returned {w!r}, not 4 numbers ({e})"
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c) and math.isfinite(d)):
        return f"returned a non-finite wrench [{a:g}, {b:g}, {c:g}, {d:g}]"
    return a, b, c, d


def build(scenario, name: str):
    """A new instance of the plug-in controller ``name`` built from its ``params``.

    Raises
    ------
    ConfigError
        ``plugins.<name>.plugin: ...`` (it does not load) or ``plugins.<name>.params: ...``
        (the class refuses its parameters), one line.
    """
    from .loading import load_class

    entry = scenario.plugins[name]
    try:
        cls = load_class(entry.plugin)
    except ConfigError as e:
        raise ConfigError(f"plugins.{name}.plugin: {e}") from None
    try:
        return cls(**entry.params)
    except Exception as e:
        raise ConfigError(one_line(f"plugins.{name}.params: {cls.__name__}(**params) failed: "
                                   f"{type(e).__name__}: {e}")) from None


def fly_plugin(scenario, design, name: str):
    """Fly the plug-in controller ``name`` of ``scenario``; a :class:`SimResult`.

    Raises
    ------
    ConfigError
        The plug-in cannot be loaded or built from its ``params`` (before flying).
    """
    from ..core.simulation import SimResult, prepare

    ctrl = build(scenario, name)
    entry = scenario.plugins[name]
    # The built-ins' arrays: reference (and, as the PID's, its derivative), disturbance,
    # wind, noise, rotors, motors, the true plant.
    inp = prepare(scenario, design, "pid")
    n, Ts = inp.v.shape[0], inp.Ts
    S = np.full((n + 1, WIDTH), np.nan)
    S[:, 28:32], S[:, 32:36] = inp.r, inp.rdot
    S[:, 36:40] = np.gradient(inp.rdot, Ts, axis=0) if n > 1 else 0.0
    S[:, 40:43], S[:, 43:55] = inp.wind, inp.meas_noise
    S[:n, 55:59] = inp.v
    S[0, :12] = inp.x0
    c = np.zeros(C_LEN)
    c[C_HOVER], c[C_H] = inp.hover_thrust, Ts / inp.substeps
    c[C_TILT], c[C_POS] = inp.limits[0], inp.limits[1]
    c[C_DU:C_DU + 4], c[C_ROT:C_ROT + 6] = inp.du0, inp.rotor
    c[C_MOT:C_MOT + 6], c[C_PRM:C_PRM + 8] = inp.motor, inp.params
    c[C_OM:C_OM + 4] = inp.motor[5]
    ci = np.array([inp.plant_kind, inp.substeps, inp.delay, inp.rate_divider], dtype=np.int64)
    pcol, pval = sparse_rows(inp.Ad, inp.Bd, inp.Ed)
    measure(0, S, ci)
    ro = S.view()
    ro.flags.writeable = False
    nom = scenario.design.model
    rot = scenario.plant.rotors
    limits = ((4 * rot.b_t * rot.omega_min**2, 4 * rot.b_t * rot.omega_max**2)
              if rot.enabled else None)
    ctx = Context(Ts=Ts, n_steps=n, mass=nom.mass, inertia=tuple(nom.inertia), g=nom.g,
                  drag=tuple(nom.drag), rotor_limits=limits, name=name)
    where = f"plug-in {name} ({entry.plugin})"
    status, reason, stop, code = "ok", "", n, OK
    u = np.full((n, 4), np.nan)
    hover = inp.hover_thrust
    try:
        reset = getattr(ctrl, "reset", None)  # optional: a law without state needs none
        if reset is not None:
            reset(ctx)
    except Exception as e:
        status, stop = "failed", 0
        reason = one_line(f"{where}: reset raised {type(e).__name__}: {e}")
    jitted = getattr(ctrl, "jitted", None) if status == "ok" else None
    if jitted is not None:
        status, reason, stop, code = _fly_compiled(ctrl, jitted, where, S, c, ci, pcol, pval, u,
                                                   hover, Ts)
    elif status == "ok":
        # Row views made in C, once (list() of a 2-D view is ~4x faster than indexing).
        rows = zip(*(list(ro[:n, a:b]) for a, b in ((12, 16), (28, 32), (32, 36), (36, 40),
                                                   (16, 28))), strict=True)
        step = ctrl.step
        # No cyclic garbage collection inside the loop: a full collection of a heap holding
        # numba, scipy and pydantic costs milliseconds, more than the flight (re-enabled
        # after it; the flight's own garbage is collected then).
        gc_was = gc.isenabled()
        gc.disable()
        try:
            status, reason, stop, code = _python_loop(step, rows, where, S, c, ci, pcol, pval,
                                                      u, hover, Ts, n)
        finally:
            if gc_was:
                gc.enable()
    x = np.ascontiguousarray(S[:, :12])
    ym = np.ascontiguousarray(S[:, 12:16])
    y = x[:, list(OUTPUT_IDX)].copy()
    wr = np.ascontiguousarray(S[:n, 59:63])
    sat = np.nan_to_num(S[:n, 63]).astype(np.int64)
    t = np.arange(n + 1) * Ts
    common = dict(t=t, r=inp.r, y=y, x=x, x_hat=np.zeros((n + 1, 0)), u=u, v=inp.v.copy(),
                  v_hat=np.zeros((n, 4)), wind=inp.wind, controller=name, y_meas=ym,
                  wrench=wr, saturated=sat if rot.enabled else None)
    if status == "ok":
        return SimResult(**common)
    if status == "diverged":
        from ..core.simulation import _divergence_detail

        return SimResult(**common, status="diverged", diverged_at=float(stop * Ts),
                         diverged_reason=_divergence_detail(code, stop, x, inp.r, Ts,
                                                            inp.limits))
    y[stop + 1:] = np.nan
    return SimResult(**common, status="failed", diverged_at=float(stop * Ts),
                     diverged_reason=reason)


def _fly_compiled(ctrl, jitted, where, S, c, ci, pcol, pval, u, hover, Ts):
    """The compiled path (docs/plugins.md): ``ctrl.jitted()`` gives ``(fn, mem)``."""

    try:
        fn, mem = jitted()
        mem = np.ascontiguousarray(mem, dtype=np.float64)
    except Exception as e:
        return "failed", one_line(f"{where}: jitted() raised {type(e).__name__}: {e}"), 0, 0
    prog = np.zeros(1, dtype=np.int64)
    try:
        code, stop = compiled_flight(fn, S, c, ci, pcol, pval, mem, u, hover, Ts, prog)
    except Exception as e:  # a numba typing error is several lines: its first says what
        k = int(prog[0])
        first = str(e).strip().splitlines()[0] if str(e).strip() else ""
        return ("failed", one_line(f"{where}: step {k} (t = {k * Ts:.3f} s): compiled step "
                                   f"raised {type(e).__name__}: {first}"), k, 0)
    if code == -1:
        return ("failed", f"{where}: step {stop} (t = {stop * Ts:.3f} s): returned a "
                f"non-finite wrench", stop, 0)
    if code != OK:
        return "diverged", "", stop, code
    return "ok", "", stop, 0


def _python_loop(step, rows, where, S, c, ci, pcol, pval, u, hover, Ts, n):
    """The Python path: ``step(obs)`` per sample; ``(status, reason, stop, code)``."""

    status, reason, stop, code = "ok", "", n, OK
    for k, (y, r, rd, rdd, ms) in enumerate(rows):
        try:
            w = step(Observation(k * Ts, k, y, r, rd, rdd, ms))
        except Exception as e:
            status, stop = "failed", k
            reason = one_line(f"{where}: step {k} (t = {k * Ts:.3f} s): raised "
                              f"{type(e).__name__}: {e}")
            break
        wt = _wrench(w)
        if type(wt) is str:
            status, stop = "failed", k
            reason = one_line(f"{where}: step {k} (t = {k * Ts:.3f} s): {wt}")
            break
        T, t1, t2, t3 = wt
        u[k, 0], u[k, 1], u[k, 2], u[k, 3] = T - hover, t1, t2, t3
        code = advance(k, T, t1, t2, t3, S, c, ci, pcol, pval)
        if code != OK:
            status, stop = "diverged", k + 1
            break
    return status, reason, stop, code
