"""A compiled plug-in: the built-in cascade PID's law as a numba-jitted step (docs/plugins.md).

A plug-in with a ``jitted()`` method flies the compiled path: the whole flight runs in
compiled code, ``step`` is not called. ``jitted()`` returns ``(fn, mem)``: ``fn(k, t, y, r,
r_dot, r_ddot, state, mem) -> (T, tau_phi, tau_theta, tau_psi)`` is an ``@numba.njit``
function of the observation's fields (float arrays) and ``mem``, a float64 array holding the
law's parameters and state (it may change it). This one reproduces the built-in PID's flight
bit for bit (tests/test_plugins.py) and times the compiled path (experiments/benchmark.py,
``plugin_compiled_flight_ms``)::

    controllers: [pid, {plugin: "pid_jit.py:CompiledPID", name: pid_jit}]
"""

import numba
import numpy as np

from dobc_cli.baselines import pid_vector
from dobc_cli.core.dynamics import pack_params
from dobc_cli.core.kernel import PID_LEN, pid_law
from dobc_cli.scenario import PIDGains

# mem: gains (PID_LEN), the design model packed (8), Ts, m g, the three error integrals.
_G, _N, _TS, _HOVER, _I = 0, PID_LEN, PID_LEN + 8, PID_LEN + 9, PID_LEN + 10


@numba.njit(cache=True)
def pid_step(k, t, y, r, r_dot, r_ddot, s, mem):  # pragma: no cover - jitted
    g = mem[_G:_G + PID_LEN]
    gains = (g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8], g[9], g[10])
    nm = mem[_N:_N + 8]
    nom = (nm[0], nm[1], nm[2], nm[3], nm[4], nm[5], nm[6], nm[7])
    u = pid_law((s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11]),
                (r[0], r[1], r[2], r[3]), (r_dot[0], r_dot[1], r_dot[2], r_dot[3]),
                (mem[_I], mem[_I + 1], mem[_I + 2]), gains, nom)
    for a in range(3):
        mem[_I + a] = mem[_I + a] + mem[_TS] * (r[a] - s[a])
    return u[0] + mem[_HOVER], u[1], u[2], u[3]


class CompiledPID:
    def __init__(self, **gains):
        self.gains = PIDGains(**gains)

    def reset(self, ctx):
        self.mem = np.concatenate([pid_vector(self.gains),
                                   pack_params(ctx.mass, ctx.g, ctx.inertia, ctx.drag),
                                   [ctx.Ts, ctx.mass * ctx.g, 0.0, 0.0, 0.0]])

    def jitted(self):
        return pid_step, self.mem

    def step(self, obs):  # the Python path (unused when jitted() exists; kept for reading)
        return pid_step(obs.k, obs.t, obs.y, obs.r, obs.r_dot, obs.r_ddot, obs.state, self.mem)
