"""Names, indices and units of states, inputs and outputs: stated once, read everywhere.

State order (design model and true plant; docs/paper-parameters.md: angles before rates)::

    0 x   1 y   2 z   3 vx  4 vy  5 vz   6 phi  7 theta  8 psi   9 p  10 q  11 r

world-frame position [m] and velocity [m/s], ZYX Euler angles [rad], body rates [rad/s].
Inputs: thrust deviation ``T`` [N] from the design model's hover thrust m g and body torques
``tau_phi, tau_theta, tau_psi`` [N m]. Measured outputs (the paper's C): x, y, z, psi.

The DOBC observer's augmented state (eqs. 16-18) is ``[x_n (12), h_1 (4), ..., h_gamma (4)]``:
the 12 plant states followed by gamma blocks of the disturbance model's companion form, whose
first block ``h_1`` is the disturbance estimate v_hat (eq. 25).
"""

from __future__ import annotations

from typing import Literal

#: Design-model state order.
STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
#: Units of each state, in :data:`STATE_NAMES` order.
STATE_UNITS_LIST = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad",
                    "rad/s", "rad/s", "rad/s")
#: Input channels (columns of ``u``, ``v``, ``v_hat``).
INPUT_NAMES = ("T", "tau_phi", "tau_theta", "tau_psi")
INPUT_UNITS_LIST = ("N", "N m", "N m", "N m")
#: Output channels of the reference and measurement (columns of ``r`` and ``y``).
OUTPUT_NAMES = ("x", "y", "z", "psi")
OUTPUT_UNITS_LIST = ("m", "m", "m", "rad")

#: The same units as one comma-separated string (HDF5 ``units`` attributes).
STATE_UNITS = ", ".join(STATE_UNITS_LIST)
IN_UNITS = ", ".join(INPUT_UNITS_LIST)
OUT_UNITS = ", ".join(OUTPUT_UNITS_LIST)

N_STATES = len(STATE_NAMES)
N_INPUTS = len(INPUT_NAMES)
N_OUTPUTS = len(OUTPUT_NAMES)

# State indices, for code that reads one state (``x[PSI]``).
X, Y, Z, VX, VY, VZ, PHI, THETA, PSI, P, Q, R = range(N_STATES)

#: Rows of the state that are measured: y = C x with C selecting (x, y, z, psi).
OUTPUT_IDX = (X, Y, Z, PSI)
#: Offset of the disturbance estimate v_hat = h_1 in the augmented observer state.
V_HAT = N_STATES

#: Controllers known to the tool: DOBC and the baselines (PID, LQR without and LQI with
#: integral action).
CONTROLLERS = ("dobc", "pid", "lqr", "lqi")
ControllerName = Literal["dobc", "pid", "lqr", "lqi"]
#: How tables and figures name a controller (the plain LQR is not the fair baseline: say so).
CONTROLLER_LABELS = {"dobc": "dobc", "pid": "pid", "lqr": "lqr (no integral action)",
                     "lqi": "lqi (LQR + integral)"}
#: Controllers with an input-disturbance estimate v_hat (the LQR baseline's observer has no
#: disturbance state and the PID no observer): only theirs have ``rmse_vhat_<input>``.
ESTIMATES_DISTURBANCE = frozenset({"dobc"})
