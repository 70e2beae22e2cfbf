"""The scenario schema: pydantic models of a scenario file, frozen and validated.

Every quantity is SI; units are written in each field's description. All models are frozen and
forbid unknown keys. Reading files, ``--set`` overrides and error messages live beside this
module (:mod:`dobc_cli.scenario.loading`, :mod:`dobc_cli.scenario.messages`).
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Mapping
from functools import cache, lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from ..conventions import (
    CONTROLLERS,
    ESTIMATES_DISTURBANCE,
    INPUT_NAMES,
    OUTPUT_NAMES,
    STATE_NAMES,
    ControllerName,
)
from .messages import fmt_value

__all__ = ["CONTROLLERS", "INPUT_NAMES", "OUTPUT_NAMES", "STATE_NAMES", "ControllerName"]

MAX_STEPS = 1_000_000
#: Largest seed: numpy and HDF5 store it as a signed 64-bit integer.
MAX_SEED = 2**63 - 1


def check_seeds(v: Any) -> Any:
    """A seed count (1..100000) or a list of distinct seeds (at most 100000, each in
    [0, 2^63)): the one rule for ``seeds`` and the tune section's seed lists."""
    if isinstance(v, int) and not 1 <= v <= 100_000:
        raise ValueError("a seed count must be 1..100000")
    if isinstance(v, tuple):
        if len(v) > 100_000:
            raise ValueError(f"at most 100000 seeds, got a list of {len(v)}")
        if not v or any(not 0 <= s <= MAX_SEED for s in v):
            raise ValueError("seeds must be a non-empty list of non-negative integers "
                             "below 2^63")
        if len(set(v)) != len(v):
            raise ValueError("seeds must be distinct (a repeated seed is the same flight)")
    return v


def _has_bool(v: Any) -> bool:
    if v is True or v is False:
        return True
    if type(v) is list or type(v) is tuple:
        for x in v:
            if x is True or x is False or ((type(x) is list or type(x) is tuple)
                                           and _has_bool(x)):
                return True
    return False


@cache
def _takes_bool(annotation: Any) -> bool:
    """Whether a field's type admits a bool anywhere (``Any`` counts: e.g. swept values)."""
    if annotation is bool or annotation is Any:
        return True
    return any(_takes_bool(a) for a in get_args(annotation))


@cache
def _takes_number(annotation: Any) -> bool:
    """Whether a field's type admits a number anywhere (float or int, possibly nested)."""
    if annotation is float or annotation is int:
        return True
    return any(_takes_number(a) for a in get_args(annotation))


class _Model(BaseModel):
    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True
    )

    @model_validator(mode="before")
    @classmethod
    def _no_bool_numbers(cls, data: Any) -> Any:
        # pydantic's lax mode reads true/false as 1/0 for a number; a YAML boolean where a
        # number belongs is a mistake (mass: true would fly a 1 kg vehicle).
        if isinstance(data, dict):
            fields = cls.__pydantic_fields__
            for key, v in data.items():
                if _has_bool(v):
                    field = fields.get(key) if isinstance(key, str) else None
                    if field is not None and _takes_number(field.annotation) and not \
                            _takes_bool(field.annotation):
                        raise ValueError(f"@{key}: expected a number, got a boolean "
                                         f"({fmt_value(v)})")
        return data


PosFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]
Pos3 = tuple[PosFloat, PosFloat, PosFloat]

# A weighting matrix: a scalar (times identity), a diagonal, or a full square matrix.
MatrixSpec = Union[float, tuple[float, ...], tuple[tuple[float, ...], ...]]


def matrix_from_spec(spec: MatrixSpec, n: int) -> Any:
    """Expand a weighting-matrix spec to an ``(n, n)`` float array.

    Parameters
    ----------
    spec : float or sequence of float or sequence of sequences
        Scalar (``spec * I``), diagonal of length ``n``, or a full ``n x n`` matrix.
    n : int
        Dimension.

    Raises
    ------
    ValueError
        Wrong shape, with expected and found shapes.
    """
    import numpy as np

    try:
        a = np.asarray(spec, dtype=float)
    except ValueError:
        raise ValueError("a matrix needs rows of equal length") from None
    if a.ndim == 0:
        return float(a) * np.eye(n)
    if a.ndim == 1:
        if a.shape != (n,):
            raise ValueError(f"expected a scalar, {n} diagonal entries or a {n}x{n} matrix "
                             f"but found {a.shape[0]} entries")
        return np.diag(a)
    if a.shape != (n, n):
        raise ValueError(f"expected a scalar, {n} diagonal entries or a {n}x{n} matrix "
                         f"but found shape {a.shape}")
    return a


#: Largest magnitude of a weight entry: beyond it the Riccati solvers overflow (Q = 1e308).
MAX_WEIGHT = 1e12


def _check_weight(spec: MatrixSpec, n: int, definite: bool) -> MatrixSpec:
    problem = _weight_problem(spec, n, definite)
    if problem:
        raise ValueError(problem)
    return spec


@lru_cache(maxsize=256)
def _weight_problem(spec: MatrixSpec, n: int, definite: bool) -> str:
    """What is wrong with a weight (empty if nothing); memoised: a sweep validates the same
    weights at every point, and the eigenvalue check dominated its expansion."""
    import numpy as np

    try:
        m = matrix_from_spec(spec, n)
    except ValueError as e:
        return str(e)
    if m.size and not float(np.abs(m).max()) <= MAX_WEIGHT:
        return (f"entries must be at most {MAX_WEIGHT:g} in magnitude (got "
                f"{float(np.abs(m).max()):g}); scale the other weights down instead")
    if not np.allclose(m, m.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(m).max()))):
        return "must be symmetric"
    eig = np.linalg.eigvalsh(m)
    tol = 1e-12 * max(1.0, float(np.abs(eig).max()))
    if definite and eig.min() <= tol:
        return f"must be positive definite (smallest eigenvalue {eig.min():.3g})"
    if not definite and eig.min() < -tol:
        return f"must be positive semidefinite (smallest eigenvalue {eig.min():.3g})"
    return ""


# --------------------------------------------------------------------------------------------
# Physical parameters and the plant
# --------------------------------------------------------------------------------------------


class Vehicle(_Model):
    """Rigid-body and drag parameters of a quadrotor (the paper's values by default)."""

    mass: PosFloat = Field(0.5, description="Mass m [kg].")
    g: PosFloat = Field(9.80122, description="Gravitational acceleration g [m/s^2].")
    inertia: Pos3 = Field(
        (0.0075, 0.0075, 0.013), description="Principal moments of inertia (Ix, Iy, Iz) [kg m^2]."
    )
    drag: tuple[NonNegFloat, NonNegFloat, NonNegFloat] = Field(
        (0.25, 0.25, 0.25), description="Translational drag coefficients (kx, ky, kz) [N s/m]."
    )


class InitialState(_Model):
    """Initial state of the true plant (world position and velocity, Euler angles, body rates)."""

    position: Vec3 = Field((0.0, 0.0, 0.0), description="Position (x, y, z) [m].")
    velocity: Vec3 = Field((0.0, 0.0, 0.0), description="Velocity (vx, vy, vz) [m/s].")
    attitude: Vec3 = Field((0.0, 0.0, 0.0), description="Euler angles (phi, theta, psi) [rad], "
                           "|phi|, |theta| < pi/2.")
    rates: Vec3 = Field((0.0, 0.0, 0.0), description="Body rates (p, q, r) [rad/s].")

    @field_validator("attitude")
    @classmethod
    def _tilt(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if abs(v[0]) >= math.pi / 2 or abs(v[1]) >= math.pi / 2:
            raise ValueError("|phi| and |theta| must be below pi/2 rad (eq. 11 is singular "
                             f"there), got phi {v[0]}, theta {v[1]}")
        return v

    def vector(self) -> tuple[float, ...]:
        """The 12-state vector in :data:`STATE_NAMES` order."""
        return (*self.position, *self.velocity, *self.attitude, *self.rates)


class Limits(_Model):
    """Divergence detection: the run stops and is recorded as diverged past these limits."""

    max_tilt: Annotated[float, Field(gt=0, le=math.pi / 2)] | None = Field(
        None, description="Largest |phi| or |theta| [rad] (<= pi/2). Default: 1.2 rad on the "
        "nonlinear plant (eq. 11 is singular at pi/2), none on the linear plant (the paper's "
        "Jacobian model has no such limit; its largest angle is the max_tilt metric); a value "
        "given here applies to either plant.")

    def tilt_limit(self, model: str) -> float:
        """The tilt limit in force for a plant model [rad] (inf: none)."""
        if self.max_tilt is not None:
            return self.max_tilt
        return 1.2 if model == "nonlinear" else math.inf
    max_position_error: PosFloat = Field(
        50.0, description="Largest 3-D distance from the reference [m]."
    )


class Rotors(_Model):
    """Rotor mixing and speed limits (paper eq. 1), off by default as in the paper.

    The commanded wrench (T, tau_phi, tau_theta, tau_psi) is mapped to squared rotor speeds,
    clipped to [omega_min^2, omega_max^2] and mapped back to the wrench the plant receives.
    """

    enabled: bool = Field(False, description="Apply mixing and limits.")
    b_t: PosFloat = Field(3.13e-5, description="Thrust coefficient b_t [N s^2].")
    k_d: PosFloat = Field(7.5e-7, description="Drag-torque coefficient k_d [N m s^2].")
    d_mm: PosFloat = Field(0.23, description="Arm length d_mm [m].")
    omega_min: NonNegFloat = Field(0.0, description="Lowest rotor speed [rad/s].")
    omega_max: PosFloat = Field(330.0, description="Highest rotor speed [rad/s] (330 rad/s: "
                                "thrust-to-weight 2.8 at the paper's 0.5 kg).")

    @model_validator(mode="after")
    def _order(self) -> Rotors:
        if self.omega_min >= self.omega_max:
            raise ValueError(f"@omega_min: must be below omega_max {self.omega_max} "
                             f"(got {self.omega_min})")
        return self


class Motors(_Model):
    """First-order rotor-speed lag (off while ``time_constant`` is 0, as in the paper).

    Each rotor's speed follows its command, ``omega' = (omega_cmd - omega) / tau``, with
    ``|omega'|`` at most ``rate_limit``; the command is the mixing of eq. 1 of the commanded
    wrench (with the speed limits of ``rotors`` when those are on, else speeds >= 0), and the
    plant receives the wrench of the lagged speeds. Uses the rotor coefficients of ``rotors``.
    """

    time_constant: NonNegFloat = Field(0.0, description="Rotor-speed time constant tau [s] "
                                       "(0: no lag, the paper's instantaneous thrust).")
    rate_limit: PosFloat | None = Field(None, description="Largest rotor acceleration "
                                        "|omega'| [rad/s^2] (default: none; applies with "
                                        "time_constant > 0 only).")

    @property
    def enabled(self) -> bool:
        """Whether the lag is modelled."""
        return self.time_constant > 0


class Plant(_Model):
    """The *true* plant: its model and how it differs from the design model.

    Each true parameter is the explicit value when given, otherwise the design model's value times
    the scale factor.
    """

    model: Literal["linear", "nonlinear"] = Field(
        "linear",
        description="'linear': ZOH-discretised Jacobian linearisation at hover of the true "
        "parameters (the paper's own simulation); 'nonlinear': the full 6-DOF eqs. 8-11 with RK4.",
    )
    mass: PosFloat | None = Field(None, description="True mass [kg]; instead of mass_scale.")
    mass_scale: PosFloat = Field(1.0, description="True mass / design mass [-].")
    inertia: Pos3 | None = Field(None, description="True (Ix, Iy, Iz) [kg m^2]; instead of "
                                 "inertia_scale.")
    inertia_scale: PosFloat = Field(1.0, description="True inertia / design inertia [-].")
    drag: tuple[NonNegFloat, NonNegFloat, NonNegFloat] | None = Field(
        None, description="True (kx, ky, kz) [N s/m]; instead of drag_scale."
    )
    drag_scale: NonNegFloat = Field(1.0, description="True drag / design drag [-].")
    g: PosFloat | None = Field(None, description="True g [m/s^2]; default: the design model's.")
    initial_state: InitialState = Field(default_factory=InitialState)
    substeps: int = Field(
        4, ge=1, le=1000, description="RK4 substeps per Ts (nonlinear) [-]. 4 (h = 5 ms at "
        "Ts = 0.02 s) keeps the integration error below 1e-7 m against 100 substeps on the "
        "shipped nonlinear scenarios, wind included (README, tests/test_simulation.py).")
    limits: Limits = Field(default_factory=Limits)
    rotors: Rotors = Field(default_factory=Rotors)
    motors: Motors = Field(default_factory=Motors, description="Rotor-speed lag (actuator "
                           "dynamics), off by default.")

    @model_validator(mode="after")
    def _value_or_scale(self) -> Plant:
        # An explicit value replaces the design model's; a scale beside it would be ignored.
        # (Scale 1 is allowed beside a value: the stored, resolved scenario has both.)
        for value, scale in (("mass", "mass_scale"), ("inertia", "inertia_scale"),
                             ("drag", "drag_scale")):
            if getattr(self, value) is not None and getattr(self, scale) != 1.0:
                raise ValueError(f"@{scale}: give {value} or {scale}, not both "
                                 f"(got {value} {getattr(self, value)}, {scale} "
                                 f"{getattr(self, scale)})")
        return self

    def true_vehicle(self, nominal: Vehicle) -> Vehicle:
        """Resolve the true vehicle parameters against the design model ``nominal``."""
        return Vehicle(
            mass=self.mass if self.mass is not None else nominal.mass * self.mass_scale,
            g=self.g if self.g is not None else nominal.g,
            inertia=self.inertia
            if self.inertia is not None
            else tuple(i * self.inertia_scale for i in nominal.inertia),
            drag=self.drag
            if self.drag is not None
            else tuple(k * self.drag_scale for k in nominal.drag),
        )


# --------------------------------------------------------------------------------------------
# Design, controller, disturbance polynomial
# --------------------------------------------------------------------------------------------


# ---- design space (issue 21): the design model's delay and lag, observer options, LQI ----
#: A diagonal weight block: a scalar (times identity) or its diagonal.
DiagSpec = Union[NonNegFloat, tuple[NonNegFloat, ...]]


class DesignModel(Vehicle):
    """The nominal (design) model: the vehicle, and optionally the sensor delay and the
    actuator lag the design accounts for (docs/design-space.md)."""

    delay: Union[Literal["auto"], Annotated[int, Field(ge=0, le=20)]] = Field(
        0, description="Output-delay states in the design model [samples]: the measurement "
        "y_m(i) = C x(i - N) is modelled by N delay states appended to the augmented model; "
        "'auto': sensors.delay. 0: none (the paper's design).")
    motor_lag: Union[Literal["auto"], NonNegFloat] = Field(
        0.0, description="First-order actuator time constant of the design model [s]: four "
        "actuator states, a' = (u - a) / tau, feed the plant; 'auto': "
        "plant.motors.time_constant. 0: none (the paper's design).")

    def vehicle(self) -> Vehicle:
        """The rigid-body and drag parameters alone."""
        return Vehicle(mass=self.mass, g=self.g, inertia=self.inertia, drag=self.drag)


class QoBlocks(_Model):
    """The observer's state weight by blocks, ``Qo = diag(plant, disturbance, model)``."""

    plant: DiagSpec = Field(1.0, description="Weight on the 12 plant states: a scalar or 12 "
                            "diagonal entries [-].")
    disturbance: DiagSpec = Field(1.0, description="Weight on the 4 gamma disturbance "
                                  "states: a scalar or 4 gamma diagonal entries [-].")
    model: DiagSpec = Field(1.0, description="Weight on the design model's actuator and "
                            "delay states (design.model.motor_lag, design.model.delay): a "
                            "scalar or their diagonal [-].")


class ObserverSpec(_Model):
    """Observer design options of the DOBC (docs/design-space.md)."""

    Qo: QoBlocks | None = Field(None, description="State weight by blocks; replaces "
                                "design.Qo when given.")
    ltr: NonNegFloat = Field(0.0, description="Loop-transfer recovery at the plant input: "
                             "Qo + ltr * Bbar Bbar^T, Bbar the augmented input matrix [-] "
                             "(0: off; 1e6 recovers most of the state-feedback margins).")
    form: Literal["predictor", "current"] = Field(
        "predictor", description="'predictor' (eq. 19: u(i) uses y up to i-1, one sample of "
        "delay inside the loop) or 'current' (u(i) uses the estimate updated with y(i): "
        "u = -F x_bar - Dfb (y_m - r - C x_bar)).")


class LQISpec(_Model):
    """Weights of the LQI baseline: LQR with integral action on the x, y, z, psi tracking
    error, ``z(i+1) = z(i) + Ts (y_m(i) - r(i))``, ``u = -Kx x_hat - Ki z``."""

    Q: MatrixSpec = Field(
        (1e5, 1e5, 1e5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
        description="Weight on the 12 plant states [-] (default: 1e5 on x, y, z -- Bryson's "
        "rule for a 3 mm error -- and 1 elsewhere).")
    Qi: DiagSpec = Field(100.0, description="Weight on the 4 integral states (x, y, z, psi) "
                         "[1/s^2]: a scalar or 4 diagonal entries.")
    R: MatrixSpec = Field(1.0, description="Input weight (4x4) [-].")

    @field_validator("Q")
    @classmethod
    def _q(cls, v: MatrixSpec) -> MatrixSpec:
        return _check_weight(v, 12, definite=False)

    @field_validator("R")
    @classmethod
    def _r(cls, v: MatrixSpec) -> MatrixSpec:
        return _check_weight(v, 4, definite=True)

    @field_validator("Qi")
    @classmethod
    def _qi(cls, v: DiagSpec) -> DiagSpec:
        if isinstance(v, tuple) and len(v) != 4:
            raise ValueError(f"a scalar or 4 entries (x, y, z, psi), got {len(v)}")
        return v
# ---- end of the design-space block ----


class DesignSpec(_Model):
    """The ``design:`` section: sampling, horizon, LQR weights and the nominal (design) model.

    The computed design (gains, augmented matrices, checks) is
    :class:`dobc_cli.design.Design`.
    """

    Ts: float = Field(0.02, gt=0, le=10.0, description="Sampling period Ts [s].")
    steps: int | None = Field(
        None, ge=1, le=MAX_STEPS, description="Number of samples N [-] (default 900 = 18 s)."
    )
    duration: PosFloat | None = Field(
        None, description="Flight duration [s]; alternative to steps (N = round(duration/Ts))."
    )
    model: DesignModel = Field(default_factory=DesignModel, description="Nominal design "
                               "model (the vehicle, and the delay and lag it models).")
    Q: MatrixSpec = Field(1.0, description="Controller state weight (12x12) [-].")
    R: MatrixSpec = Field(1.0, description="Controller input weight (4x4) [-].")
    Qo: MatrixSpec = Field(1.0, description="Observer weight on the augmented state (nx x nx).")
    Ro: MatrixSpec = Field(1.0, description="Observer weight on the outputs (4x4) [-].")

    @field_validator("Q")
    @classmethod
    def _q(cls, v: MatrixSpec) -> MatrixSpec:
        return _check_weight(v, 12, definite=False)

    @field_validator("R", "Ro")
    @classmethod
    def _r(cls, v: MatrixSpec) -> MatrixSpec:
        return _check_weight(v, 4, definite=True)

    @model_validator(mode="after")
    def _horizon(self) -> DesignSpec:
        if self.steps is not None and self.duration is not None:
            raise ValueError("@duration: give steps or duration, not both")
        if self.steps is None and self.duration is not None and not (
                self.duration / self.Ts <= MAX_STEPS):  # also an overflow to inf
            raise ValueError(f"@duration: duration/Ts = {self.duration:g}/{self.Ts:g} gives "
                             f"{self.duration / self.Ts:.3g} steps; at most {MAX_STEPS}")
        if self.n_steps > MAX_STEPS:
            raise ValueError(f"duration/Ts gives {self.n_steps} steps; at most {MAX_STEPS}")
        return self

    @property
    def n_steps(self) -> int:
        """Number of controller samples N [-]."""
        if self.steps is not None:
            return self.steps
        if self.duration is not None:
            return max(1, round(self.duration / self.Ts))
        return 900


DKind = Literal["integrator", "sinusoidal", "integrator_sinusoidal", "double_integrator"]
#: A disturbance polynomial D(z^-1): a named kind or explicit coefficients [1, d1, ..., d_gamma].
DSpec = Union[DKind, tuple[float, ...]]


def _check_dspec(v: DSpec) -> DSpec:
    if isinstance(v, tuple):
        if len(v) < 2:
            raise ValueError("coefficients [1, d1, ..., d_gamma] need gamma >= 1 (at least 2 "
                             "entries)")
        if v[0] != 1.0:
            raise ValueError(f"D(z^-1) must be monic: the first coefficient must be 1, got {v[0]}")
        if len(v) > 21:
            raise ValueError("at most 20 coefficients after the leading 1")
    return v


class Controller(_Model):
    """The disturbance-observer-based state-feedback controller (DOBC)."""

    type: Literal["dobc"] = Field("dobc", description="Controller kind.")
    disturbance_model: DSpec = Field(
        "sinusoidal",
        description="D(z^-1) of the observer: integrator (1 - z^-1), sinusoidal "
        "(1 - 2 cos(omega_d) z^-1 + z^-2), integrator_sinusoidal (their product), "
        "double_integrator ((1 - z^-1)^2), or coefficients [1, d1, ..., d_gamma].",
    )
    omega_d: float = Field(
        0.05, gt=0, lt=math.pi, description="Disturbance frequency omega_d [rad/sample] "
        "(0.05 rad/sample = 2.5 rad/s at Ts = 0.02 s)."
    )
    frame: Literal["world", "heading"] = Field(
        "world", description="Frame of the observer-based controllers (DOBC, LQR): 'world', "
        "the paper's design linearised at psi = 0; 'heading': horizontal error, velocity "
        "estimates and commanded tilt rotated by the measured yaw, so the psi = 0 design holds "
        "at any heading; needs the nonlinear plant. (The PID always works in the heading "
        "frame.)")
    observer: ObserverSpec = Field(default_factory=ObserverSpec, description="Observer "
                                   "design options (weights by blocks, ltr, form).")
    omega_d_rad_s: PosFloat | None = Field(
        None, description="Disturbance frequency in rad/s [rad/s], instead of omega_d (not "
        "both): resolved to omega_d = omega_d_rad_s * design.Ts, so it stays tuned when Ts "
        "changes.")

    @model_validator(mode="before")
    @classmethod
    def _one_omega(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("omega_d_rad_s") is not None \
                and data.get("omega_d") is not None:
            raise ValueError("@omega_d_rad_s: give omega_d [rad/sample] or omega_d_rad_s "
                             f"[rad/s], not both (got omega_d {data['omega_d']}, "
                             f"omega_d_rad_s {data['omega_d_rad_s']})")
        return data

    @field_validator("disturbance_model")
    @classmethod
    def _d(cls, v: DSpec) -> DSpec:
        return _check_dspec(v)


class PIDGains(_Model):
    """Cascade PID baseline: position -> attitude -> torque, thrust from z.

    Defaults come from :func:`dobc_cli.baselines.pid_gains` (pole placement on the nominal
    model: attitude loops at 15.7 rad/s, yaw 7.85 rad/s, x/y and z at 3.5 rad/s, zeta 0.8,
    the bandwidths chosen by ``experiments/tune_pid.py``), written out here as numbers so that
    the gains live in the configuration.
    """

    kp_xy: NonNegFloat = Field(31.85, description="x/y position gain [1/s^2].")
    ki_xy: NonNegFloat = Field(42.875, description="x/y integral gain [1/s^3].")
    kd_xy: NonNegFloat = Field(8.6, description="x/y velocity gain [1/s].")
    kp_z: NonNegFloat = Field(31.85, description="z position gain [1/s^2].")
    ki_z: NonNegFloat = Field(42.875, description="z integral gain [1/s^3].")
    kd_z: NonNegFloat = Field(8.6, description="z velocity gain [1/s].")
    kp_att: NonNegFloat = Field(246.49, description="roll/pitch angle gain [1/s^2].")
    kd_att: NonNegFloat = Field(25.12, description="roll/pitch rate gain [1/s].")
    kp_yaw: NonNegFloat = Field(61.6225, description="yaw angle gain [1/s^2].")
    kd_yaw: NonNegFloat = Field(12.56, description="yaw rate gain [1/s].")
    max_tilt: float = Field(0.5, gt=0, lt=math.pi / 2,
                            description="Largest commanded roll/pitch [rad].")


# --------------------------------------------------------------------------------------------
# Trajectories (discriminated union on `type`)
# --------------------------------------------------------------------------------------------


class YawSpec(_Model):
    """A yaw reference: fixed, at a constant rate, or facing the direction of travel."""

    mode: Literal["fixed", "rate", "face_velocity"] = Field(
        "fixed", description="'fixed': psi = value; 'rate': psi = initial + value t; "
        "'face_velocity': psi = atan2(vy, vx) of the reference velocity + value (held where "
        "the horizontal reference speed is below 1e-6 m/s).")
    value: float = Field(0.0, description="Yaw [rad] (fixed), yaw rate [rad/s] (rate) or "
                         "offset from the direction of travel [rad] (face_velocity).")
    initial: float = Field(0.0, description="Yaw at t = 0 [rad] (rate mode).")


class _Trajectory(_Model):
    ramp_time: NonNegFloat = Field(
        0.0, description="Smooth start [s]: the reference blends from its starting point with "
        "a C2 quintic over this time (0: abrupt start, as in the paper)."
    )
    yaw: float | YawSpec = Field(
        0.0, description="Yaw reference: a number, the yaw at t = 0 [rad] (plus yaw_rate t), "
        "or {mode: fixed | rate | face_velocity, value, initial}.")
    yaw_rate: float = Field(0.0, description="Yaw reference rate [rad/s] (with a numeric yaw).")

    @model_validator(mode="after")
    def _yaw_keys(self) -> _Trajectory:
        if isinstance(self.yaw, YawSpec) and self.yaw_rate != 0.0:
            raise ValueError(f"@yaw_rate: give yaw_rate with a numeric yaw only; with "
                             f"yaw.mode use mode: rate (got yaw_rate {self.yaw_rate})")
        return self

class Hover(_Trajectory):
    """Hold a point."""

    type: Literal["hover"] = Field(description="Trajectory kind (selects the keys below).")
    position: Vec3 = Field((0.0, 0.0, 0.0), description="Hover point (x, y, z) [m].")


class Line(_Trajectory):
    """Straight line at constant velocity: p(t) = start + velocity t."""

    type: Literal["line"] = Field(description="Trajectory kind (selects the keys below).")
    start: Vec3 = Field((0.0, 0.0, 0.0), description="Start point [m].")
    velocity: Vec3 = Field((0.1, 0.1, 0.1), description="Velocity [m/s].")


class Spiral(_Trajectory):
    """Cylindrical spiral: x = cx + R cos(w t), y = cy + R sin(w t), z = cz + climb t."""

    type: Literal["spiral"] = Field(description="Trajectory kind (selects the keys below).")
    radius: NonNegFloat = Field(0.5, description="Radius R [m].")
    angular_rate: float = Field(2.5, description="Angular rate w [rad/s].")
    climb_rate: float = Field(0.0, description="Climb rate [m/s].")
    centre: Vec3 = Field((0.0, 0.0, 0.0), description="Centre at t = 0 (cx, cy, cz) [m].")


class Conic(_Trajectory):
    """Conic spiral: as the spiral, with radius R(t) = R0 + growth t."""

    type: Literal["conic"] = Field(description="Trajectory kind (selects the keys below).")
    initial_radius: NonNegFloat = Field(0.1, description="Radius at t = 0, R0 [m].")
    growth_rate: float = Field(0.05, description="Radius growth rate [m/s].")
    angular_rate: float = Field(2.5, description="Angular rate w [rad/s].")
    climb_rate: float = Field(0.0, description="Climb rate [m/s].")
    centre: Vec3 = Field((0.0, 0.0, 0.0), description="Centre at t = 0 (cx, cy, cz) [m].")


class Figure8(_Trajectory):
    """Figure eight (lemniscate of Gerono): x = cx + a sin(w t), y = cy + (b/2) sin(2 w t),
    z = cz + climb t, with w = 2 pi / period (infinitely differentiable)."""

    type: Literal["figure8"] = Field(description="Trajectory kind (selects the keys below).")
    size: tuple[PosFloat, PosFloat] = Field((1.0, 0.5), description="Extent (a, b) [m]: x in "
                                            "[-a, a], y in [-b/2, b/2] about the centre.")
    period: PosFloat = Field(10.0, description="Time of one figure eight [s].")
    climb_rate: float = Field(0.0, description="Climb rate [m/s].")
    centre: Vec3 = Field((0.0, 0.0, 0.0), description="Centre (cx, cy, cz) [m].")


class Waypoints(_Trajectory):
    """Points joined by a minimum-jerk (quintic, C4) or minimum-snap (septic, C6) spline,
    at rest at the first and last point, holding the last point afterwards."""

    type: Literal["waypoints"] = Field(description="Trajectory kind (selects the keys below).")
    points: tuple[Vec3, ...] = Field(min_length=2, description="Waypoints (x, y, z) [m].",
                                     examples=[[[0, 0, 1], [1, 0, 1], [1, 1, 1.5]]])
    times: tuple[NonNegFloat, ...] | None = Field(
        None, description="Arrival time at each point [s], strictly increasing.")
    speed: PosFloat | None = Field(None, description="Or a mean speed [m/s]: each segment "
                                   "takes its straight-line length / speed, from t = 0.",
                                   examples=[0.5])
    order: Literal["minimum_jerk", "minimum_snap"] = Field(
        "minimum_jerk", description="Spline: minimum jerk (piecewise quintic, continuous to "
        "the 4th derivative) or minimum snap (piecewise septic, to the 6th).")

    @model_validator(mode="after")
    def _timing(self) -> Waypoints:
        if (self.times is None) == (self.speed is None):
            raise ValueError("@times: give times or speed (exactly one)")
        if self.times is not None:
            if len(self.times) != len(self.points):
                raise ValueError(f"@times: one time per point: {len(self.points)} points, "
                                 f"got {len(self.times)} times")
            if any(b <= a for a, b in zip(self.times, self.times[1:], strict=False)):
                raise ValueError(f"@times: must be strictly increasing (got "
                                 f"{list(self.times)})")
        elif any(p == q for p, q in zip(self.points, self.points[1:], strict=False)):
            raise ValueError("@points: consecutive points coincide; with speed a segment "
                             "needs a length (give times)")
        if len(self.points) > MAX_WAYPOINTS:  # a dense solve, O(n^3): limited by its cost
            raise ValueError(f"@points: at most {MAX_WAYPOINTS} waypoints (got "
                             f"{len(self.points)}); the spline is one dense solve")
        knots = self.knot_times() if self.times is None else self.times
        if not all(math.isfinite(b - a) and b - a >= 1e-3
                   for a, b in zip(knots, knots[1:], strict=False)):
            raise ValueError("@times: each segment must last at least 1 ms (finite times; "
                             "with speed: the segment length / speed)")
        return self

    def knot_times(self) -> tuple[float, ...]:
        """Arrival time at each point [s]."""
        if self.times is not None:
            return self.times
        t, out = 0.0, [0.0]
        for p, q in zip(self.points, self.points[1:], strict=False):
            t += math.dist(p, q) / self.speed
            out.append(t)
        return tuple(out)


class FileTrajectory(_Trajectory):
    """A reference read from a CSV (header ``t,x,y,z[,psi]``) or NPZ (arrays ``t, x, y, z``
    [, ``psi``]) file, linearly interpolated at the samples; ``psi`` from the file replaces
    the ``yaw`` keys."""

    type: Literal["file"] = Field(description="Trajectory kind (selects the keys below).")
    path: str = Field(description="CSV or NPZ file; a relative path is relative to the "
                      "scenario file's directory.", examples=["reference.csv"])

    @field_validator("path")
    @classmethod
    def _readable(cls, v: str) -> str:
        from ..reference_file import load_reference_file

        load_reference_file(v)  # ValueError with the problem
        return v

    def end_time(self) -> float:
        """Last time in the file [s]."""
        from ..reference_file import load_reference_file

        return float(load_reference_file(self.path)[0][-1])


Trajectory = Annotated[Hover | Line | Spiral | Conic | Figure8 | Waypoints | FileTrajectory,
                       Field(discriminator="type")]



# --------------------------------------------------------------------------------------------
# Sensors
# --------------------------------------------------------------------------------------------


def _broadcast3(v: Any) -> Any:
    return (v, v, v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v


class SensorNoise(_Model):
    """Standard deviations of white Gaussian measurement noise, per sample.

    ``position`` and ``yaw`` are on the outputs every controller measures (x, y, z, psi); the
    PID, which also reads the other states, gets ``velocity``, ``attitude`` and ``rates`` on
    those (0 by default: a perfect IMU).
    """

    position: tuple[NonNegFloat, NonNegFloat, NonNegFloat] = Field(
        (0.0, 0.0, 0.0), description="On (x, y, z) [m] (one number: all three).")
    yaw: NonNegFloat = Field(0.0, description="On psi [rad].")
    velocity: tuple[NonNegFloat, NonNegFloat, NonNegFloat] = Field(
        (0.0, 0.0, 0.0), description="On (vx, vy, vz) [m/s], read by the PID only.")
    attitude: tuple[NonNegFloat, NonNegFloat] = Field(
        (0.0, 0.0), description="On (phi, theta) [rad], read by the PID only.")
    rates: tuple[NonNegFloat, NonNegFloat, NonNegFloat] = Field(
        (0.0, 0.0, 0.0), description="On (p, q, r) [rad/s], read by the PID only.")

    # A single number applies to all three axes (the schema says so too).
    @field_validator("position", "velocity", "rates", mode="before",
                     json_schema_input_type=Union[NonNegFloat, tuple[NonNegFloat, NonNegFloat,
                                                                      NonNegFloat]])
    @classmethod
    def _b3(cls, v: Any) -> Any:
        return _broadcast3(v)

    def state_sigmas(self) -> tuple[float, ...]:
        """The standard deviations in state order (12 entries)."""
        return (*self.position, *self.velocity, *self.attitude, self.yaw, *self.rates)


class SensorBias(_Model):
    """Constant measurement offsets (added to every measurement)."""

    position: Vec3 = Field((0.0, 0.0, 0.0), description="On (x, y, z) [m].")
    yaw: float = Field(0.0, description="On psi [rad].")

    @field_validator("position", mode="before", json_schema_input_type=Union[float, Vec3])
    @classmethod
    def _b3(cls, v: Any) -> Any:
        return _broadcast3(v)


class Sensors(_Model):
    """What the controllers measure: noise, bias, sample rate and latency (all off by default).

    At control sample i the controller sees the measurement taken at sample
    ``j = floor((i - delay) / rate_divider) rate_divider`` (``j = 0`` while ``i < delay``):
    ``y_meas(i) = y(j) + bias + n(j)``, with n(j) the noise drawn for sample j.
    """

    noise: SensorNoise = Field(default_factory=SensorNoise)
    bias: SensorBias = Field(default_factory=SensorBias)
    rate_divider: int = Field(1, ge=1, le=10_000, description="A new measurement every k "
                              "control samples, held in between [-].")
    delay: int = Field(0, ge=0, le=10_000, description="Latency d [samples]: the controller "
                       "sees the measurement taken d samples earlier.")
    seed: int | None = Field(None, ge=0, description="Seed of the noise (default: derived "
                             "from disturbance.seed, see Scenario.sensor_seed).")

    @property
    def enabled(self) -> bool:
        """Whether the measurement differs from the true output at all."""
        return (any(self.noise.state_sigmas()) or any(self.bias.position) or
                self.bias.yaw != 0.0 or self.rate_divider != 1 or self.delay != 0)

# --------------------------------------------------------------------------------------------
# Input disturbance, metrics, expectations, output
# --------------------------------------------------------------------------------------------


class Step(_Model):
    """A step added to the input disturbance from ``time`` on."""

    time: NonNegFloat = Field(description="Step time [s].")
    value: Vec4 = Field(description="Step size per input (T [N], tau_phi, tau_theta, tau_psi "
                        "[N m]).")


def _broadcast4(v: Any) -> Any:
    return (v, v, v, v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v


class Disturbance(_Model):
    """The input disturbance v(i) of eq. 15, ``v(i+1) = -d1 v(i) - ... + eps(i)``.

    Its polynomial may differ from the controller's (the paper's Fig. 4 experiment).
    """

    model: DSpec | None = Field(
        None, description="D(z^-1) that generates v (default: the controller's)."
    )
    omega_d: float | None = Field(
        None, gt=0, lt=math.pi, description="omega_d of the generating D [rad/sample] "
        "(default: the controller's)."
    )
    intensity: tuple[NonNegFloat, NonNegFloat, NonNegFloat, NonNegFloat] = Field(
        (0.0, 1e-5, 1e-5, 0.0),
        description="Standard deviation of eps per input channel (T [N], tau_phi, tau_theta, "
        "tau_psi [N m]) per sample.",
    )
    constant: Vec4 = Field((0.0, 0.0, 0.0, 0.0), description="Constant component [N, N m].")
    step: Step | None = Field(None, description="Optional step component.")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Seed of the disturbance generator "
                      "[-] (0 <= seed < 2^63).")

    @field_validator("model")
    @classmethod
    def _d(cls, v: DSpec | None) -> DSpec | None:
        return None if v is None else _check_dspec(v)

    # A single number applies to all four input channels (the schema says so too).
    @field_validator("intensity", mode="before",
                     json_schema_input_type=Union[NonNegFloat, tuple[NonNegFloat, NonNegFloat,
                                                                      NonNegFloat, NonNegFloat]])
    @classmethod
    def _broadcast_intensity(cls, v: Any) -> Any:
        return _broadcast4(v)

    @field_validator("constant", mode="before", json_schema_input_type=Union[float, Vec4])
    @classmethod
    def _broadcast_constant(cls, v: Any) -> Any:
        return _broadcast4(v)


#: W20 [m/s] of the MIL-F-8785C / MATLAB turbulence levels (15, 30, 45 kt at 20 ft).
SEVERITY_W20 = {"light": 15 * 1852 / 3600, "moderate": 30 * 1852 / 3600,
                "severe": 45 * 1852 / 3600}
#: Floor of ``wind.airspeed: auto`` [m/s]: a hovering vehicle has no meaningful Dryden airspeed
#: (the frozen-turbulence time constants L/V grow without bound as V -> 0).
AIRSPEED_FLOOR = 1.0


class Wind(_Model):
    """Dryden turbulence plus a mean wind; enters the plant through drag on the air-relative
    velocity. Gust components (u, v, w) act along the mean wind's horizontal direction, the
    horizontal normal to it and world z (u along world x when the mean wind has no horizontal
    component).

    Scale lengths and intensities are the explicit values when given, otherwise derived from
    ``altitude`` and ``w20`` (or ``severity``) with the MIL low-altitude formulas (explicit
    values win).
    """

    enabled: bool = Field(False, description="Turn the wind (mean and gusts) on; for a mean "
                          "wind alone give intensities [0, 0, 0].")
    form: Literal["mil-f-8785c", "mil-hdbk-1797"] = Field(
        "mil-f-8785c", description="Which document's shaping filters.")
    airspeed: PosFloat | Literal["auto"] = Field(
        5.0, description="Airspeed V in the filters [m/s], or auto: the time average of the "
        "reference's speed relative to the mean wind, |dr/dt - mean|, floored at 1 m/s (hover "
        "has no meaningful Dryden airspeed).")
    scale_lengths: Pos3 | None = Field(None, description="(Lu, Lv, Lw) [m].")
    intensities: tuple[NonNegFloat, NonNegFloat, NonNegFloat] | None = Field(
        None, description="(sigma_u, sigma_v, sigma_w) [m/s].")
    altitude: Annotated[float, Field(ge=3.048, le=304.8)] | None = Field(
        None, description="Altitude h [m] for the low-altitude formulas (3.048-304.8 m, "
        "i.e. 10-1000 ft).")
    w20: NonNegFloat | None = Field(None, description="Wind speed at 20 ft, W20 [m/s].")
    @field_validator("airspeed", mode="before")
    @classmethod
    def _airspeed(cls, v: Any) -> Any:
        bad_number = isinstance(v, (int, float)) and not isinstance(v, bool) and not v > 0
        if (isinstance(v, str) and v != "auto") or bad_number:
            raise ValueError("a speed [m/s] > 0 or auto")
        return v

    severity: Literal["light", "moderate", "severe"] | None = Field(
        None, description="Instead of w20: the MIL-F-8785C turbulence level, W20 = 15, 30 or "
        "45 kt (7.72, 15.4, 23.2 m/s).")
    mean: Vec3 = Field((0.0, 0.0, 0.0), description="Mean wind velocity (world) [m/s].")
    seed: int | None = Field(
        None, ge=0, le=MAX_SEED,
        description="Seed of the gusts (default: derived from disturbance.seed) [-] (< 2^63).")

    @model_validator(mode="after")
    def _complete(self) -> Wind:
        if self.w20 is not None and self.severity is not None:
            raise ValueError("@severity: give w20 or severity, not both")
        if self.enabled and self.intensities is not None and not any(self.intensities):
            return self  # a mean wind without gusts needs no turbulence parameters
        if self.enabled and (self.scale_lengths is None or self.intensities is None):
            if self.altitude is None or self.w20_resolved is None:
                raise ValueError("wind needs scale_lengths and intensities, or altitude and w20 "
                                 "(or severity) to derive them")
        return self

    @property
    def w20_resolved(self) -> float | None:
        """W20 [m/s]: ``w20``, or the level named by ``severity``."""
        return SEVERITY_W20[self.severity] if self.severity is not None else self.w20

    def resolved(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(scale_lengths [m], intensities [m/s]) with explicit values winning."""
        L, sig = self.scale_lengths, self.intensities
        if sig is not None and not any(sig):
            return (L if L is not None else (1.0, 1.0, 1.0)), tuple(sig)
        if L is None or sig is None:
            from ..dryden import low_altitude_params

            L2, sig2 = low_altitude_params(self.altitude, self.w20_resolved, self.form)
            L = L if L is not None else L2
            sig = sig if sig is not None else sig2
        return tuple(L), tuple(sig)


class MetricsSpec(_Model):
    """How the error metrics are computed."""

    tail_start: NonNegFloat | None = Field(
        None, description="Start of the tail window [s] (default: half the flight)."
    )
    convergence_band: PosFloat = Field(
        0.05, description="Convergence band on the 3-D position error [m]."
    )


def metric_names() -> tuple[str, ...]:
    """Every metric name dobc computes (the keys ``expect`` may bound)."""
    axes = (*OUTPUT_NAMES, "xyz")
    names = [f"{k}_{a}" for k in ("rmse", "max", "tail_rmse", "tail_max") for a in axes]
    names.append("convergence_time")
    names += [f"convergence_time_{a}" for a in OUTPUT_NAMES[:3]]
    names += [f"rms_u_{c}" for c in INPUT_NAMES]
    names += [f"rmse_vhat_{c}" for c in INPUT_NAMES]
    names.append("max_tilt")
    return tuple(names)


def check_metric_names(names: Iterable[str], *, listing: bool = False) -> None:
    """Raise ValueError (with a did-you-mean, and the known names if ``listing``) for the first
    name that is not a metric."""
    known = metric_names()
    for k in names:
        if k not in known:
            hint = difflib.get_close_matches(k, known, n=1)
            extra = f"; did you mean '{hint[0]}'?" if hint else ""
            more = f" (known: {', '.join(known)})" if listing else ""
            raise ValueError(f"unknown metric '{k}'{extra}{more}")


#: Statistics over the realisations of a multi-seed run, as name prefixes: ``p95_tail_max_xyz``.
STATISTICS = ("mean", "std", "p50", "p95", "max")
#: The bound on the fraction of diverged realisations [-].
DIVERGENCE_RATE = "divergence_rate"


def split_statistic(name: str) -> tuple[str | None, str]:
    """``(statistic, metric)`` of a bound name: ``(None, m)`` for a plain metric,
    ``("p95", "tail_max_xyz")`` for ``p95_tail_max_xyz``, ``("divergence_rate", "")``.

    A plain metric wins: ``max_xyz`` is the metric, ``max_max_xyz`` its maximum over seeds.
    """
    if name in metric_names():
        return None, name
    if name == DIVERGENCE_RATE:
        return DIVERGENCE_RATE, ""
    head, _, rest = name.partition("_")
    if head in STATISTICS and rest in metric_names():
        return head, rest
    raise ValueError(name)


def check_bound_names(names: Iterable[str]) -> None:
    """Raise ValueError for the first name that is neither a metric, nor ``<stat>_<metric>``
    (stat in :data:`STATISTICS`), nor ``divergence_rate``."""
    for k in names:
        try:
            split_statistic(k)
        except ValueError:
            head, _, rest = k.partition("_")
            if head in STATISTICS:
                hint = difflib.get_close_matches(rest, metric_names(), n=1)
                extra = f"; did you mean '{head}_{hint[0]}'?" if hint else ""
                raise ValueError(f"unknown metric '{k}': '{rest}' is not a metric{extra}"
                                 ) from None
            try:
                check_metric_names([k], listing=True)
            except ValueError as e:
                raise ValueError(f"{e}; or a statistic over seeds, "
                                 f"<{'|'.join(STATISTICS)}>_<metric>, or "
                                 f"{DIVERGENCE_RATE}") from None


def bound_names() -> tuple[str, ...]:
    """Every name ``expect`` may bound: the metrics, ``<stat>_<metric>``, ``divergence_rate``."""
    return (*metric_names(), *(f"{s}_{m}" for s in STATISTICS for m in metric_names()),
            DIVERGENCE_RATE)


def _metric_keys(schema: dict[str, Any]) -> None:
    """JSON Schema: the keys of a bounds mapping are metric or statistic names (editors
    complete them)."""
    schema["propertyNames"] = {"enum": list(bound_names())}


def _metric_enum(schema: dict[str, Any]) -> None:
    """JSON Schema: a metric name (editors complete it)."""
    schema["enum"] = list(metric_names())


def _metric_items(schema: dict[str, Any]) -> None:
    """JSON Schema: the items of a list are metric names."""
    schema["items"] = {"enum": list(metric_names()), "type": "string"}


class Bound(_Model):
    """Bounds on one metric: ``min <= value <= max`` (either may be omitted, not both)."""

    model_config = ConfigDict(json_schema_extra={"minProperties": 1})

    min: float | None = Field(None, description="Lower bound (a 'this must fail' scenario).")
    max: float | None = Field(None, description="Upper bound.")

    @model_validator(mode="after")
    def _some(self) -> Bound:
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min {self.min} is greater than max {self.max}")
        return self


class Expect(_Model):
    """Expected bounds per controller, read by ``dobc check``: on a metric (with ``seeds``, it
    must hold in every realisation that did not diverge), on a statistic over the seeds
    (``p95_tail_max_xyz``, ``mean_rmse_xyz``, ...) or on ``divergence_rate``."""

    dobc: dict[str, Bound] = Field(default_factory=dict, description="Bounds for DOBC.",
                                        json_schema_extra=_metric_keys)
    pid: dict[str, Bound] = Field(default_factory=dict, description="Bounds for the PID.",
                                       json_schema_extra=_metric_keys)
    lqr: dict[str, Bound] = Field(default_factory=dict, description="Bounds for the LQR "
                                  "(no integral action).", json_schema_extra=_metric_keys)
    lqi: dict[str, Bound] = Field(default_factory=dict, description="Bounds for the LQI "
                                  "(LQR with integral action).", json_schema_extra=_metric_keys)
    status: dict[ControllerName, Literal["ok", "diverged"]] = Field(
        default_factory=dict, description="Expected run status per controller (default ok): "
        "a run that diverges fails every check unless 'diverged' is expected here.")

    def controllers(self) -> dict[str, dict[str, Bound]]:
        """Bounds keyed by controller (only controllers with bounds)."""
        return {c: getattr(self, c) for c in CONTROLLERS if getattr(self, c)}

    @field_validator("dobc", "pid", "lqr", "lqi")
    @classmethod
    def _names(cls, v: dict[str, Bound], info: ValidationInfo) -> dict[str, Bound]:
        check_bound_names(v)
        if info.field_name not in ESTIMATES_DISTURBANCE:
            for k in v:
                if "rmse_vhat_" in k:  # NaN for it: a bound could only fail
                    raise ValueError(f"@{k}: {info.field_name} has no disturbance estimate "
                                     "(rmse_vhat_* is not applicable to it)")
        return v


class Range(_Model):
    """Evenly spaced values, endpoints included (``numpy.linspace``)."""

    start: float = Field(description="First value (the unit of the swept value).")
    stop: float = Field(description="Last value (included).")
    num: int = Field(ge=1, le=100_000, description="Number of values [-].")

    def values(self) -> tuple[float, ...]:
        """The values."""
        if self.num == 1:
            return (self.start,)
        step = (self.stop - self.start) / (self.num - 1)
        # Rounded to 12 decimals so 0.35 + k 0.05 prints (and hashes) as typed.
        return tuple(round(self.start + k * step, 12) for k in range(self.num - 1)) + (
            self.stop,)


def _ints(values: Any) -> Iterable[int]:
    """Every int (not bool) in a nested list of values."""
    for v in values:
        if isinstance(v, (list, tuple)):
            yield from _ints(v)
        elif isinstance(v, int) and not isinstance(v, bool):
            yield v


class SweepParameter(_Model):
    """One swept scenario value, by dotted path (``plant.mass_scale``, ``trajectory.radius``)."""

    path: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)+$",
                      description="Dotted path of a scenario value.")
    values: tuple[Any, ...] | None = Field(None, min_length=1, description="Explicit values.")
    range: Range | None = Field(None, description="Or evenly spaced values.")

    @model_validator(mode="after")
    def _one(self) -> SweepParameter:
        if (self.values is None) == (self.range is None):
            raise ValueError("give exactly one of values or range")
        head = self.path.split(".")[0]
        if head in ("sweep", "expect", "output", "name", "description"):
            raise ValueError(f"'{self.path}' cannot be swept")
        if head not in Scenario.model_fields:
            hint = difflib.get_close_matches(head, list(Scenario.model_fields), n=1)
            extra = f"; did you mean '{hint[0]}'?" if hint else ""
            raise ValueError(f"unknown section '{head}' in path '{self.path}'{extra}")
        big = next((v for v in _ints(self.values or ()) if not -MAX_SEED - 1 <= v <= MAX_SEED),
                   None)
        if big is not None:
            raise ValueError(f"@values: integers must lie in -2^63 .. 2^63 - 1 (numpy and HDF5 "
                             f"store them as int64; write a float, e.g. {float(big):.3g}) (got "
                             f"{big})")
        return self

    def resolved(self) -> tuple[Any, ...]:
        """The values of this parameter."""
        return self.values if self.values is not None else self.range.values()


class Sweep(_Model):
    """A parameter sweep / Monte Carlo study over this scenario (``dobc sweep``)."""

    parameters: tuple[SweepParameter, ...] = Field(min_length=1, description="The swept "
                                                   "values, one entry per path.")
    mode: Literal["grid", "zip"] = Field("grid", description="Cartesian grid or zipped lists.")
    seeds: int | tuple[int, ...] = Field(
        1, description="Monte Carlo repetitions per point: a count (seeds 0..n-1 added to "
        "disturbance.seed) or an explicit list of seeds.")
    metrics: tuple[str, ...] = Field(("rmse_xyz", "tail_max_xyz"),
                                     description="Metrics to map (heatmaps, statistics).",
                                     json_schema_extra=_metric_items)
    plant: Literal["linear", "nonlinear"] | None = Field(
        None, description="Plant model for every point (default: the scenario's).")
    chunk_size: int | None = Field(None, ge=1, le=100_000,
                                   description="Points per task (default: automatic).")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: int | tuple[int, ...]) -> int | tuple[int, ...]:
        if isinstance(v, int) and not 1 <= v <= 100_000:
            raise ValueError("a seed count must be 1..100000")
        if isinstance(v, tuple) and len(v) > 100_000:
            raise ValueError(f"at most 100000 seeds, got a list of {len(v)}")
        if isinstance(v, tuple) and (not v or any(not 0 <= s <= MAX_SEED for s in v)):
            raise ValueError("seeds must be a non-empty list of non-negative integers below 2^63")
        return v

    @field_validator("metrics")
    @classmethod
    def _metrics(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        check_metric_names(v)
        return v

    @model_validator(mode="after")
    def _zip(self) -> Sweep:
        if self.mode == "zip":
            lens = {len(p.resolved()) for p in self.parameters}
            if len(lens) > 1:
                raise ValueError(f"zip mode needs equally long value lists, got {sorted(lens)}")
        n = self.n_points
        if n > 10_000_000:
            raise ValueError(f"{n} points; at most 10,000,000")
        return self

    def seed_list(self, base: int) -> tuple[int, ...]:
        """Seeds of the Monte Carlo repetitions."""
        return tuple(base + k for k in range(self.seeds)) if isinstance(self.seeds, int) \
            else self.seeds

    @property
    def n_points(self) -> int:
        """Grid points times seeds."""
        sizes = [len(p.resolved()) for p in self.parameters]
        n = sizes[0] if self.mode == "zip" else math.prod(sizes)
        return n * (self.seeds if isinstance(self.seeds, int) else len(self.seeds))


# --------------------------------------------------------------------------------------------
# Uncertainty: per-realisation draws of the true plant, the wind and the sensors
# (read by every multi-seed flight: dobc run --seeds, dobc check, dobc tune)
# --------------------------------------------------------------------------------------------

#: Entropy tag of the uncertainty draws: ``SeedSequence([disturbance.seed, 0x554E4354])``
#: ("UNCT"), independent of the disturbance, the gusts and the sensor noise.
UNCERTAINTY_TAG = 0x554E4354


def _check_interval(v: tuple | None) -> tuple | None:
    if v is not None and v[0] > v[1]:
        raise ValueError(f"[low, high] needs low <= high (got [{v[0]}, {v[1]}])")
    return v


class Uncertainty(_Model):
    """Per-realisation draws from stated ranges: each realisation (each seed) flies a plant,
    wind and sensor drawn uniformly from ``[low, high]``; the design stays the nominal one.

    The draws are a function of the realisation's ``disturbance.seed`` alone
    (``numpy.random.default_rng([seed, 0x554E4354])``, eight uniforms in a fixed order: mass,
    inertia, drag, W20, mean-wind speed, mean-wind direction, delay, motor lag; every one drawn
    whether its range is given or not), so ``dobc run`` with the same seeds flies exactly the
    plants ``dobc tune`` flew. :meth:`Scenario.drawn` applies them.
    """

    mass_scale: tuple[PosFloat, PosFloat] | None = Field(
        None, description="Factor on the true mass (plant.mass, or the design mass times "
        "plant.mass_scale), [low, high] [-].")
    inertia_scale: tuple[PosFloat, PosFloat] | None = Field(
        None, description="Factor on the true inertia, [low, high] [-].")
    drag_scale: tuple[NonNegFloat, NonNegFloat] | None = Field(
        None, description="Factor on the true drag, [low, high] [-].")
    wind_w20: tuple[NonNegFloat, NonNegFloat] | None = Field(
        None, description="Wind speed at 20 ft W20 (the turbulence severity), [low, high] "
        "[m/s]; replaces wind.w20 / wind.severity (needs wind.enabled with altitude-derived "
        "intensities).")
    wind_mean_speed: tuple[NonNegFloat, NonNegFloat] | None = Field(
        None, description="Horizontal mean-wind speed, [low, high] [m/s], blowing towards a "
        "direction drawn uniformly in [0, 2 pi); replaces wind.mean's x and y (needs "
        "wind.enabled).")
    sensor_delay: tuple[Annotated[int, Field(ge=0, le=10_000)],
                        Annotated[int, Field(ge=0, le=10_000)]] | None = Field(
        None, description="Sensor latency sensors.delay, integers in [low, high] inclusive "
        "[samples].")
    motor_time_constant: tuple[NonNegFloat, NonNegFloat] | None = Field(
        None, description="Rotor-speed lag plant.motors.time_constant, [low, high] [s].")

    @field_validator("mass_scale", "inertia_scale", "drag_scale", "wind_w20",
                     "wind_mean_speed", "sensor_delay", "motor_time_constant")
    @classmethod
    def _ordered(cls, v: tuple | None) -> tuple | None:
        return _check_interval(v)

    def draws(self, seed: int) -> dict[str, float]:
        """The drawn values of realisation ``seed`` (only the ranges given), by field name
        (``wind_mean_direction`` [rad] with ``wind_mean_speed``)."""
        import numpy as np

        u = np.random.default_rng([seed, UNCERTAINTY_TAG]).random(8)
        out: dict[str, float] = {}
        for k, name in enumerate(("mass_scale", "inertia_scale", "drag_scale", "wind_w20",
                                  "wind_mean_speed")):
            rng = getattr(self, name)
            if rng is not None:
                out[name] = float(rng[0] + (rng[1] - rng[0]) * u[k])
        if self.wind_mean_speed is not None:
            out["wind_mean_direction"] = float(2 * math.pi * u[5])
        if self.sensor_delay is not None:
            lo, hi = self.sensor_delay
            out["sensor_delay"] = float(min(hi, lo + int(u[6] * (hi - lo + 1))))
        if self.motor_time_constant is not None:
            lo, hi = self.motor_time_constant
            out["motor_time_constant"] = float(lo + (hi - lo) * u[7])
        return out

    def realise(self, scenario: Scenario) -> Scenario:
        """``scenario`` with this realisation's draws applied and ``uncertainty`` unset."""
        d = self.draws(scenario.disturbance.seed)
        plant, wind, sensors = scenario.plant, scenario.wind, scenario.sensors
        up: dict[str, Any] = {}
        for name, value in (("mass", "mass_scale"), ("inertia", "inertia_scale"),
                            ("drag", "drag_scale")):
            if value not in d:
                continue
            f = d[value]
            if getattr(plant, name) is None:
                up[value] = getattr(plant, value) * f
            elif name == "mass":
                up[name] = plant.mass * f
            else:
                up[name] = tuple(x * f for x in getattr(plant, name))
        if "motor_time_constant" in d:
            up["motors"] = plant.motors.model_copy(
                update={"time_constant": d["motor_time_constant"]})
        wup: dict[str, Any] = {}
        if "wind_w20" in d:
            wup.update(w20=d["wind_w20"], severity=None)
        if "wind_mean_speed" in d:
            s, a = d["wind_mean_speed"], d["wind_mean_direction"]
            wup["mean"] = (s * math.cos(a), s * math.sin(a), wind.mean[2])
        update: dict[str, Any] = {"uncertainty": None}
        if up:
            update["plant"] = plant.model_copy(update=up)
        if wup:
            update["wind"] = wind.model_copy(update=wup)
        if "sensor_delay" in d:
            update["sensors"] = sensors.model_copy(update={"delay": int(d["sensor_delay"])})
        return scenario.model_copy(update=update)


# --------------------------------------------------------------------------------------------
# Tune: the `tune:` section of `dobc tune` (optuna over Monte Carlo statistics)
# --------------------------------------------------------------------------------------------

#: Top-level sections (and paths) a tune parameter cannot set.
TUNE_FIXED = ("name", "description", "output", "expect", "seeds", "sweep", "tune",
              "uncertainty", "controllers", "disturbance.seed")


def wilson_high_at_zero(n: int, z: float = 1.959963984540054) -> float:
    """The smallest Wilson 95 % upper bound of a divergence rate over ``n`` seeds (none
    diverged): ``z^2 / (n + z^2)`` [-]."""
    return z * z / (n + z * z)


class TuneParameter(_Model):
    """One tuned scenario value, by dotted path: a range (``low``/``high``, optionally ``log``
    or ``integer``) or a list of ``choices``."""

    path: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)+$",
                      description="Dotted path of a scenario value (controller.omega_d, "
                      "design.Ro, pid.kp_xy, ...).")
    low: float | None = Field(None, description="Lower end of the range (the unit of the "
                              "value; with scale: the factor [-]).")
    high: float | None = Field(None, description="Upper end of the range.")
    log: bool = Field(False, description="Sample the range on a log scale (needs low > 0).")
    integer: bool = Field(False, description="Integer values in [low, high].")
    choices: tuple[Any, ...] | None = Field(None, min_length=1,
                                            description="Or a list of values to choose from.")
    scale: bool = Field(False, description="The sampled number multiplies the scenario's "
                        "value at path (a scalar, a diagonal or a matrix; e.g. design.Q) "
                        "instead of replacing it.")

    @model_validator(mode="after")
    def _range(self) -> TuneParameter:
        ranged = self.low is not None or self.high is not None
        if ranged == (self.choices is not None):
            raise ValueError("give low and high, or choices (exactly one of them)")
        head = self.path.split(".")[0]
        if head in TUNE_FIXED or self.path in TUNE_FIXED:
            raise ValueError(f"@path: '{self.path}' cannot be tuned (the tune section sets "
                             f"the seeds and the controllers) (got {self.path})")
        if head not in Scenario.model_fields:
            hint = difflib.get_close_matches(head, list(Scenario.model_fields), n=1)
            extra = f"; did you mean '{hint[0]}'?" if hint else ""
            raise ValueError(f"@path: unknown section '{head}'{extra} (got {self.path})")
        if self.choices is not None:
            if self.log or self.integer or self.scale:
                raise ValueError("@choices: log, integer and scale apply to a range, not to "
                                 "choices")
            return self
        if self.low is None or self.high is None:
            raise ValueError(f"@{'high' if self.high is None else 'low'}: a range needs both "
                             "low and high")
        if self.low > self.high:
            raise ValueError(f"@low: must be at most high (got low {self.low:g} > high "
                             f"{self.high:g})")
        if self.log and self.low <= 0:
            raise ValueError(f"@low: a log range needs low > 0 (got {self.low:g})")
        if self.integer and (self.low != int(self.low) or self.high != int(self.high)):
            raise ValueError(f"@low: an integer range needs whole ends (got [{self.low:g}, "
                             f"{self.high:g}])")
        return self


class TuneObjective(_Model):
    """What a trial scores: a statistic of a metric over the trial's realisations (those that
    did not diverge)."""

    metric: str = Field("tail_max_xyz", description="A metric name (tail_max_xyz [m], "
                        "rms_u_T [N], ...).",
                        json_schema_extra=_metric_enum)
    statistic: Literal["mean", "std", "p50", "p95", "max"] = Field(
        "p95", description="Statistic over the realisations that did not diverge.")
    direction: Literal["minimize", "maximize"] = Field("minimize", description="Minimise or "
                                                       "maximise it.")

    @field_validator("metric")
    @classmethod
    def _metric(cls, v: str) -> str:
        check_metric_names([v])
        return v

    @property
    def name(self) -> str:
        """``<statistic>_<metric>`` (the key in the statistics)."""
        return f"{self.statistic}_{self.metric}"


class TuneConstraints(_Model):
    """Constraints of a trial: advisor figures checked before flying (a trial failing them is
    not flown) and a cap on the divergence rate (a trial that cannot meet it stops early)."""

    divergence_rate: float = Field(1.0, ge=0, le=1, description="Cap on the Wilson 95 % "
                                   "upper bound of the divergence rate over the trial's seeds "
                                   "[-] (1: no cap).")
    disk_margin: PosFloat | None = Field(None, description="Smallest disk margin at the plant "
                                         "input the advisor must predict (each input and all "
                                         "at once) [-], e.g. 0.3.")
    max_tilt: Annotated[float, Field(gt=0, le=math.pi / 2)] | None = Field(
        None, description="Largest tilt the advisor may predict for the noise-free linear "
        "loop [rad] (e.g. the tilt limit, or 0.35 for the small-angle model).")


class SeedBlock(_Model):
    """Consecutive seeds ``start, start + 1, ..., start + count - 1``."""

    start: int = Field(ge=0, le=MAX_SEED, description="First seed [-].")
    count: int = Field(ge=1, le=100_000, description="Number of seeds [-].")

    def seeds(self) -> tuple[int, ...]:
        """The seeds."""
        return tuple(range(self.start, self.start + self.count))


class Tune(_Model):
    """``dobc tune``: optuna searches the parameters, each trial flying the scenario over
    ``seeds`` realisations (with the ``uncertainty`` draws); the best trial and the untuned
    baselines are flown again on ``validation_seeds``."""

    controller: ControllerName = Field("dobc", description="The controller whose parameters "
                                       "are tuned (each trial flies it alone).")
    parameters: tuple[TuneParameter, ...] = Field(min_length=1, description="The tuned "
                                                  "values, one entry per path.")
    objective: TuneObjective = Field(default_factory=TuneObjective)
    second_objective: TuneObjective | None = Field(
        None, description="Optional second objective (e.g. mean rms_u_T): a Pareto front, "
        "NSGA-II by default.")
    constraints: TuneConstraints = Field(default_factory=TuneConstraints)
    trials: int = Field(50, ge=1, le=100_000, description="Trials (finished ones count; "
                        "--trials overrides) [-].")
    seeds: int | tuple[int, ...] = Field(20, description="Realisations per trial: a count "
                                         "(seeds disturbance.seed + 0..n-1) or a list [-].")
    validation_seeds: SeedBlock | tuple[int, ...] | None = Field(
        None, description="Unseen seeds on which the best trial and each controller's "
        "untuned baseline are flown again ({start, count} or a list); disjoint from seeds.")
    sampler: Literal["tpe", "cmaes", "nsga2", "random"] | None = Field(
        None, description="optuna sampler (default: tpe, nsga2 with two objectives).")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="Seed of the sampler [-].")
    batch: int = Field(10, ge=1, le=100_000, description="Seeds flown between two checks of "
                       "the divergence cap (a trial that can no longer meet it stops) [-].")

    @field_validator("seeds", "validation_seeds")
    @classmethod
    def _seed_list(cls, v: Any) -> Any:
        return check_seeds(v)

    @model_validator(mode="after")
    def _consistent(self) -> Tune:
        paths = [p.path for p in self.parameters]
        dup = next((p for p in paths if paths.count(p) > 1), None)
        if dup is not None:
            raise ValueError(f"@parameters: '{dup}' is tuned twice")
        sampler = self.sampler_name
        if self.second_objective is not None and sampler == "cmaes":
            raise ValueError("@sampler: cmaes optimises one objective; use nsga2 or tpe with "
                             "a second objective (got cmaes)")
        if sampler == "cmaes" and any(p.choices is not None for p in self.parameters):
            raise ValueError("@sampler: cmaes samples ranges only; use tpe with choices "
                             "(got cmaes)")
        n = self.seeds if isinstance(self.seeds, int) else len(self.seeds)
        floor = wilson_high_at_zero(n)
        cap = self.constraints.divergence_rate
        if cap < floor:
            need = math.ceil(1.959963984540054 ** 2 * (1 / cap - 1)) if cap > 0 else None
            more = f"at least {need} seeds or " if need else ""
            raise ValueError(f"@constraints.divergence_rate: over {n} seeds the Wilson upper "
                             f"bound is at least {floor:.3g} even with no divergence, so the "
                             f"cap cannot be met; give {more}a cap >= {floor:.3g} (got {cap:g})")
        return self

    @property
    def sampler_name(self) -> str:
        """The sampler in force."""
        if self.sampler is not None:
            return self.sampler
        return "nsga2" if self.second_objective is not None else "tpe"

    def seed_list(self, base: int) -> tuple[int, ...]:
        """Seeds of a trial's realisations."""
        return tuple(base + k for k in range(self.seeds)) if isinstance(self.seeds, int) \
            else self.seeds

    def validation_list(self) -> tuple[int, ...]:
        """The validation seeds (empty when none)."""
        v = self.validation_seeds
        if v is None:
            return ()
        return v.seeds() if isinstance(v, SeedBlock) else v


class Output(_Model):
    """Where results go."""

    directory: str | None = Field(
        None, min_length=1, description="Output directory (default: results/<name>/ under the "
        "working dir)."
    )

    @field_validator("directory")
    @classmethod
    def _path(cls, v: str | None) -> str | None:
        if v is not None:
            from ..outpaths import path_problem

            problem = path_problem(v)
            if problem:
                raise ValueError(problem)
        return v

    # --- output.representative (the realisation whose series a multi-seed run keeps) ---
    representative: str = Field(
        "median", pattern=r"^(median|worst|seed (0|[1-9][0-9]{0,18}))$",
        description="Which realisation of a multi-seed run keeps its time series (the same "
        "seed for every controller): 'median' (the median of the primary metric of the first "
        "controller over all realisations, diverged ones ranked worst), 'worst', or 'seed N' "
        "(N one of the run's seeds).")


# --------------------------------------------------------------------------------------------
# Numeric ranges (reliability round three)
# --------------------------------------------------------------------------------------------

#: Finite ranges of the physical values, effective (a scale times the design value included):
#: outside them the hover linearisation, its ZOH or the reference overflow or turn singular.
NUMERIC_RANGES = {
    "mass": (1e-6, 1e6),        # [kg]
    "inertia": (1e-9, 1e6),     # [kg m^2]
    "g": (1e-3, 1e3),           # [m/s^2]
    "drag": (0.0, 1e6),         # [N s/m]
    "trajectory": (0.0, 1e6),   # |any number| of trajectory, initial state, disturbance,
                                # wind, sensors [m, s, m/s, rad/s, rad, N, N m]
}
#: Most waypoints a spline may join: the spline is one dense linear solve of 6 (jerk) or 8
#: (snap) unknowns a segment, O(n^3): 500 points of minimum snap (3,992 unknowns) take ~1 s.
MAX_WAYPOINTS = 500


def _out_of(name: str, v: float) -> bool:
    lo, hi = NUMERIC_RANGES[name]
    return not lo <= abs(v) <= hi


def numeric_range_problem(sc: Scenario) -> str:
    """The first value of ``sc`` outside :data:`NUMERIC_RANGES` as ``@path: problem``, or ''."""
    m, p = sc.design.model, sc.plant
    lo_hi = "[{:g}, {:g}]".format
    for label, vehicle in (("design.model", m),):
        if _out_of("mass", vehicle.mass):
            return (f"@{label}.mass: {vehicle.mass:g} kg is outside "
                    f"{lo_hi(*NUMERIC_RANGES['mass'])} kg")
        for k, i in enumerate(vehicle.inertia):
            if _out_of("inertia", i):
                return (f"@{label}.inertia.{k}: {i:g} kg m^2 is outside "
                        f"{lo_hi(*NUMERIC_RANGES['inertia'])} kg m^2")
        if _out_of("g", vehicle.g):
            return f"@{label}.g: {vehicle.g:g} m/s^2 is outside {lo_hi(*NUMERIC_RANGES['g'])}"
        for k, c in enumerate(vehicle.drag):
            if _out_of("drag", c):
                return (f"@{label}.drag.{k}: {c:g} N s/m is outside "
                        f"{lo_hi(*NUMERIC_RANGES['drag'])}")
    mass = p.mass if p.mass is not None else p.mass_scale * m.mass
    if _out_of("mass", mass):
        key = "mass" if p.mass is not None else "mass_scale"
        return (f"@plant.{key}: gives a true mass of {mass:g} kg, outside "
                f"{lo_hi(*NUMERIC_RANGES['mass'])} kg")
    inertia = p.inertia if p.inertia is not None else tuple(p.inertia_scale * i
                                                            for i in m.inertia)
    for k, i in enumerate(inertia):
        if _out_of("inertia", i):
            key = f"inertia.{k}" if p.inertia is not None else "inertia_scale"
            return (f"@plant.{key}: gives a true inertia of {i:g} kg m^2, outside "
                    f"{lo_hi(*NUMERIC_RANGES['inertia'])} kg m^2")
    drag = p.drag if p.drag is not None else tuple(p.drag_scale * c for c in m.drag)
    for k, c in enumerate(drag):
        if _out_of("drag", c):
            key = f"drag.{k}" if p.drag is not None else "drag_scale"
            return f"@plant.{key}: gives a true drag of {c:g} N s/m, outside [0, 1e6]"
    if p.g is not None and _out_of("g", p.g):
        return f"@plant.g: {p.g:g} m/s^2 is outside {lo_hi(*NUMERIC_RANGES['g'])}"
    hi = NUMERIC_RANGES["trajectory"][1]
    for prefix, section in (("trajectory", sc.trajectory),
                            ("plant.initial_state", p.initial_state),
                            ("disturbance", sc.disturbance), ("wind", sc.wind),
                            ("sensors", sc.sensors)):
        found = _beyond(section, hi, prefix)
        if found:
            return found
    return ""


def _beyond(node: object, hi: float, where: str) -> str:
    """``@where.key: ...`` for the first float under ``node`` with abs value beyond ``hi``
    (a plain walk over the models' ``__dict__``: every validation, sweep points too, runs it)."""
    bad = _first_beyond(node, hi)
    return "" if bad is None else f"@{where}{bad[0]}: {bad[1]:g} is outside [-{hi:g}, {hi:g}]"


def _first_beyond(x: object, hi: float) -> tuple[str, float] | None:
    if type(x) is float:
        return None if -hi <= x <= hi else ("", x)
    if isinstance(x, tuple):
        items = enumerate(x)
    elif isinstance(x, BaseModel):
        items = x.__dict__.items()
    else:
        return None
    for k, v in items:
        if type(v) is float:
            if not -hi <= v <= hi:
                return (f".{k}", v)
        elif isinstance(v, (tuple, BaseModel)):
            found = _first_beyond(v, hi)
            if found is not None:
                return (f".{k}{found[0]}", found[1])
    return None


# --- Controller plug-ins (docs/plugins.md) -------------------------------------------------
# A scenario's `controllers` may name user controllers beside dobc, pid and lqr:
#   controllers: [dobc, {plugin: "my_law.py:MyLaw", name: mine, params: {kp: 2.0}}]
# The entries move, at validation, into `plugins: {mine: {plugin: ..., params: ...}}` (the
# resolved form, which a file may also give), `controllers` keeps the names, and bounds under
# `expect.<plugin name>` move into the entry's `expect`.

#: A plug-in controller's name: letters, digits and _ (it keys tables and result groups).
PLUGIN_NAME = r"^[A-Za-z][A-Za-z0-9_]{0,39}$"
#: The forms of a plug-in string: a file's class, a module's class, an entry point's name.
PLUGIN_FILE = re.compile(r"^(?P<path>.+\.py):(?P<cls>[A-Za-z_][A-Za-z0-9_]*)$")
PLUGIN_MODULE = re.compile(r"^(?P<mod>[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*)"
                           r":(?P<cls>[A-Za-z_][A-Za-z0-9_]*)$")
PLUGIN_ENTRY = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")


def plugin_spec_problem(spec: str) -> str:
    """Why ``spec`` is not a plug-in string ("" when it is one)."""
    if PLUGIN_FILE.match(spec) or PLUGIN_MODULE.match(spec) or PLUGIN_ENTRY.match(spec):
        return ""
    return ("a plug-in is 'file.py:Class', 'package.module:Class' or the name of an entry "
            "point in the group dobc.controllers")


class PluginController(_Model):
    """A user controller flown through the plug-in interface (docs/plugins.md)."""

    plugin: str = Field(description="'file.py:Class' (relative to the scenario file), "
                        "'package.module:Class', or an entry point of the group "
                        "dobc.controllers (e.g. se3, dobc's SE(3) controller).")
    params: dict[str, Any] = Field(default_factory=dict, description="Keyword arguments of "
                                   "the class's __init__ (sweep and tune paths: "
                                   "plugins.<name>.params.<key>).")
    expect: dict[str, Bound] = Field(default_factory=dict, description="Bounds for this "
                                     "controller, read by `dobc check` (as expect.dobc).",
                                     json_schema_extra=_metric_keys)

    @field_validator("plugin")
    @classmethod
    def _spec(cls, v: str) -> str:
        problem = plugin_spec_problem(v)
        if problem:
            raise ValueError(problem)
        return v

    @field_validator("expect")
    @classmethod
    def _bound_names(cls, v: dict[str, Bound]) -> dict[str, Bound]:
        check_bound_names(v)
        for k in v:
            if "rmse_vhat_" in k:  # NaN for a plug-in: a bound could only fail
                raise ValueError(f"@{k}: a plug-in has no disturbance estimate (rmse_vhat_* "
                                 "is not applicable to it)")
        return v


def _controllers_schema(schema: dict[str, Any]) -> None:
    """JSON Schema of ``controllers``: the built-in names, or a plug-in entry."""
    schema["uniqueItems"] = True
    schema["items"] = {"anyOf": [
        {"enum": list(CONTROLLERS), "type": "string"},
        {"type": "string", "pattern": PLUGIN_NAME},
        {"type": "object", "required": ["plugin"], "additionalProperties": False,
         "properties": {"plugin": {"type": "string"},
                        "name": {"type": "string", "pattern": PLUGIN_NAME},
                        "params": {"type": "object"},
                        "expect": {"type": "object"}}}]}


def _default_plugin_name(spec: str) -> str:
    tail = spec.rsplit(":", 1)[-1]
    return re.sub(r"[^A-Za-z0-9_]", "_", tail).lower()


class _PluginControllers(_Model):
    """The plug-in checks of :class:`Scenario` (a mixin: the fields are Scenario's)."""

    @model_validator(mode="before")
    @classmethod
    def _plugin_entries(cls, data: Any) -> Any:
        if not isinstance(data, dict) or not isinstance(data.get("controllers"), list):
            return data
        entries = data["controllers"]
        if not any(isinstance(e, dict) for e in entries):
            return data
        plugins = dict(data.get("plugins") or {})
        names = []
        for k, e in enumerate(entries):
            if not isinstance(e, dict):
                names.append(e)
                continue
            e = dict(e)
            if not isinstance(e.get("plugin"), str):
                raise ValueError(f"@controllers.{k}: a controller entry is a name (dobc, pid, "
                                 "lqr) or {plugin: 'file.py:Class', name: ..., params: {...}} "
                                 f"(got {fmt_value(e)})")
            name = e.pop("name", None) or _default_plugin_name(e["plugin"])
            if name in names:
                raise ValueError(f"@controllers.{k}.name: each controller at most once "
                                 f"(got {name!r} twice)")
            given = plugins.get(name)
            if isinstance(given, dict):
                # An override (--set plugins.<name>.params.kp=...) of a list entry: merged.
                params = {**(e.get("params") or {}), **(given.get("params") or {})}
                e = {**e, **given, "params": params}
            plugins[name] = e
            names.append(name)
        data = {**data, "controllers": names, "plugins": plugins}
        exp = data.get("expect")
        if isinstance(exp, dict) and any(n in exp for n in plugins):
            for n in [n for n in plugins if n in exp]:
                if isinstance(plugins[n], dict) and "expect" not in plugins[n]:
                    plugins[n] = {**plugins[n], "expect": exp[n]}
            data["expect"] = {k: v for k, v in exp.items() if k not in plugins}
        return data

    @model_validator(mode="after")
    def _plugin_names(self) -> Any:
        ctrls, plugins = self.controllers, self.plugins  # type: ignore[attr-defined]
        for k, c in enumerate(ctrls):
            if c in CONTROLLERS:
                if c in plugins:
                    raise ValueError(f"@plugins.{c}: {c} is a built-in controller; give the "
                                     "plug-in another name")
                continue
            if c not in plugins:
                close = difflib.get_close_matches(c, [*CONTROLLERS, *plugins], n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise ValueError(f"@controllers.{k}: none of {', '.join(CONTROLLERS)}, and no "
                                 "plug-in entry {plugin: 'file.py:Class', name: ...} of that name"
                                 f"{hint} (got {c!r})")
            if not re.match(PLUGIN_NAME, c):
                raise ValueError(f"@controllers.{k}: a plug-in name is letters, digits and _, "
                                 f"starting with a letter, at most 40 (got {c!r})")
        unused = sorted(set(plugins) - set(ctrls))
        if unused:
            raise ValueError(f"@plugins.{unused[0]}: not in controllers {list(ctrls)} (list "
                             "it there to fly it)")
        return self

    def plugin_bounds(self) -> dict[str, dict[str, Bound]]:
        """``expect`` bounds of the plug-in controllers that have some, keyed by name."""
        return {n: p.expect for n, p in self.plugins.items() if p.expect}  # type: ignore

# --- end of controller plug-ins ------------------------------------------------------------


class Scenario(_PluginControllers):
    """A complete, validated scenario: the one object the rest of dobc reads."""

    name: str = Field("scenario", min_length=1, max_length=100,
                      pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$",
                      description="Scenario name (file stem by default): letters, digits, _ . -, "
                      "not starting with . or - (it names the output directory).")
    description: str = Field("", description="Free text.")
    plant: Plant = Field(default_factory=Plant)
    design: DesignSpec = Field(default_factory=DesignSpec)
    controller: Controller = Field(default_factory=Controller)
    controllers: tuple[ControllerName | str, ...] = Field(
        ("dobc",), min_length=1, json_schema_extra=_controllers_schema,
        description="Controllers run on the identical disturbance and "
        "wind realisation: any of dobc, pid, lqr, lqi, or a plug-in {plugin: 'file.py:Class', "
        "name: ..., params: {...}} (docs/plugins.md; the first is the primary one).")
    pid: PIDGains = Field(default_factory=PIDGains, description="Gains of the PID baseline.")
    lqi: LQISpec = Field(default_factory=LQISpec, description="Weights of the LQI baseline "
                         "(LQR with integral action).")
    trajectory: Trajectory = Field(default_factory=lambda: Conic(type="conic"),
                                   description="The reference r(t); 'type' selects its kind.")
    disturbance: Disturbance = Field(default_factory=Disturbance)
    wind: Wind = Field(default_factory=Wind)
    sensors: Sensors = Field(default_factory=Sensors, description="Measurement noise, rate "
                             "and latency (off by default: perfect measurements).")
    metrics: MetricsSpec = Field(default_factory=MetricsSpec)
    expect: Expect = Field(default_factory=Expect)
    plugins: dict[str, PluginController] = Field(
        default_factory=dict, description="The plug-in controllers by name (the resolved "
        "form of the plug-in entries of controllers).")
    output: Output = Field(default_factory=Output)
    seeds: int | tuple[int, ...] | None = Field(
        None, description="Monte Carlo realisations of `dobc run` and `dobc check`: a count N "
        "(seeds disturbance.seed + 0..N-1) or an explicit list of distinct seeds; each "
        "realisation is the single run with that disturbance.seed (default: one run).")
    sweep: Sweep | None = Field(None, description="Parameter sweep for `dobc sweep`.")
    uncertainty: Uncertainty | None = Field(
        None, description="Per-realisation draws of the true plant, wind and sensors from "
        "stated ranges (each seed of a multi-seed run flies its own draw).")
    tune: Tune | None = Field(None, description="Tuning study for `dobc tune`.")

    @model_validator(mode="before")
    @classmethod
    def _omega_per_sample(cls, data: Any) -> Any:
        # controller.omega_d_rad_s [rad/s] resolves to omega_d [rad/sample] at design.Ts, so
        # the resolved scenario holds omega_d alone (and reproduces the run).
        ctl = data.get("controller") if isinstance(data, dict) else None
        if not isinstance(ctl, dict) or ctl.get("omega_d_rad_s") is None \
                or ctl.get("omega_d") is not None:
            return data
        dsg = data.get("design")
        ts = dsg.get("Ts", 0.02) if isinstance(dsg, dict) else 0.02
        w = ctl["omega_d_rad_s"]
        if isinstance(w, (int, float)) and not isinstance(w, bool) and w > 0 and \
                isinstance(ts, (int, float)) and not isinstance(ts, bool) and ts > 0:
            if not w * ts < math.pi:
                raise ValueError(f"@controller.omega_d_rad_s: omega_d_rad_s * design.Ts must "
                                 f"be below pi rad/sample (Nyquist), got {w} * {ts} = "
                                 f"{w * ts:.4g}")
            data = {**data, "controller": {**{k: v for k, v in ctl.items()
                                               if k != "omega_d_rad_s"}, "omega_d": w * ts}}
        return data

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: int | tuple[int, ...] | None) -> int | tuple[int, ...] | None:
        return check_seeds(v)

    # ---- Numeric ranges (reliability): where a value would overflow or make a matrix
    # singular, the documented finite range (docs/reliability.md, NUMERIC_RANGES) is enforced
    # here, once for the file, --set, with_values and every sweep point.
    @model_validator(mode="after")
    def _numeric_ranges(self) -> Scenario:
        problem = numeric_range_problem(self)
        if problem:
            raise ValueError(problem)
        return self

    @model_validator(mode="after")
    def _seeds_or_sweep(self) -> Scenario:
        if self.seeds is not None and self.sweep is not None:
            raise ValueError("@seeds: a sweep repeats its points with sweep.seeds; give the "
                             "seeds there")
        return self

    @model_validator(mode="after")
    def _uncertainty_fits(self) -> Scenario:
        unc = self.uncertainty
        if unc is None:
            return self
        if self.sweep is not None:
            raise ValueError("@uncertainty: dobc sweep does not draw it; sweep the values "
                             "instead, or use dobc run --seeds / dobc tune (got a sweep "
                             "section too)")
        if (unc.wind_w20 is not None or unc.wind_mean_speed is not None) \
                and not self.wind.enabled:
            raise ValueError("@uncertainty: wind draws need wind.enabled: true (got "
                             "wind.enabled false)")
        if unc.wind_w20 is not None and (self.wind.intensities is not None
                                         or self.wind.altitude is None):
            raise ValueError("@uncertainty.wind_w20: W20 sets the intensities only through "
                             "wind.altitude with no explicit wind.intensities (got "
                             f"intensities {self.wind.intensities}, altitude "
                             f"{self.wind.altitude})")
        return self

    @model_validator(mode="after")
    def _tune_fits(self) -> Scenario:
        tn = self.tune
        if tn is None:
            return self
        if self.sweep is not None:
            raise ValueError("@tune: give a sweep or a tune section, not both")
        if self.seeds is not None:
            raise ValueError(f"@seeds: tune.seeds gives each trial's realisations; remove "
                             f"the top-level seeds (got {self.seeds})")
        train = set(tn.seed_list(self.disturbance.seed))
        if isinstance(tn.seeds, int) and self.disturbance.seed + tn.seeds - 1 > MAX_SEED:
            raise ValueError("@tune.seeds: disturbance.seed + the seed count passes 2^63 - 1")
        both = sorted(train.intersection(tn.validation_list()))
        if both:
            shown = ", ".join(str(s) for s in both[:5]) + (", ..." if len(both) > 5 else "")
            lo, hi = min(train), max(train)
            raise ValueError(f"@tune.validation_seeds: {len(both)} of them are tuning seeds "
                             f"too ({shown}); validation must be on seeds the search never "
                             f"saw (tuning seeds: {lo}..{hi} from disturbance.seed)")
        return self

    def drawn(self) -> Scenario:
        """This scenario with its ``uncertainty`` draws applied (:meth:`Uncertainty.realise`,
        a function of ``disturbance.seed``); itself when there is no uncertainty section."""
        return self if self.uncertainty is None else self.uncertainty.realise(self)

    def seed_list(self) -> tuple[int, ...]:
        """Disturbance seeds of the realisations (one, ``disturbance.seed``, by default)."""
        base = self.disturbance.seed
        if self.seeds is None:
            return (base,)
        if isinstance(self.seeds, int):
            return tuple(base + k for k in range(self.seeds))
        return self.seeds

    @field_validator("controllers")
    @classmethod
    def _unique(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(v)) != len(v):
            raise ValueError(f"each controller at most once, got {list(v)}")
        return v

    @model_validator(mode="after")
    def _expect_controllers(self) -> Scenario:
        named = set(self.expect.controllers()) | set(self.expect.status)
        extra = sorted(named - set(self.controllers))
        if extra:
            raise ValueError(f"@expect.{extra[0]}: bounds for {', '.join(extra)}, which "
                             f"controllers {list(self.controllers)} does not run")
        return self

    @model_validator(mode="after")
    def _seed_range(self) -> Scenario:
        for key, count in (("sweep.seeds", self.sweep.seeds if self.sweep else None),
                           ("seeds", self.seeds)):
            if isinstance(count, int) and self.disturbance.seed + count - 1 > MAX_SEED:
                raise ValueError(f"@{key}: disturbance.seed {self.disturbance.seed} + {count} "
                                 f"seeds passes the largest seed 2^63 - 1 (got {count})")
        return self

    @model_validator(mode="after")
    def _tail(self) -> Scenario:
        ts = self.metrics.tail_start
        dur = self.duration
        if ts is not None and ts >= dur:
            raise ValueError(f"@metrics.tail_start: must be before the end of the flight "
                             f"({dur:g} s) (got {ts:g})")
        return self

    @model_validator(mode="after")
    def _heading_needs_rotation(self) -> Scenario:
        if self.controller.frame == "heading" and self.plant.model == "linear":
            raise ValueError("@controller.frame: 'heading' needs plant.model: nonlinear (the "
                             "linear plant is linearised at psi = 0 and does not turn with the "
                             "yaw, so the world frame is its exact frame) (got heading)")
        return self

    @model_validator(mode="after")
    def _file_long_enough(self) -> Scenario:
        tr = self.trajectory
        if isinstance(tr, FileTrajectory) and tr.end_time() < self.duration - 1e-9:
            raise ValueError(f"@trajectory.path: the file ends at t = {tr.end_time():g} s, "
                             f"before the end of the flight ({self.duration:g} s) (got "
                             f"{tr.path})")
        return self

    @property
    def duration(self) -> float:
        """Flight duration N Ts [s]."""
        return self.design.n_steps * self.design.Ts

    def true_vehicle(self) -> Vehicle:
        """The true plant's parameters."""
        return self.plant.true_vehicle(self.design.model)

    def output_dir(self) -> Path:
        """Resolved output directory."""
        d = self.output.directory
        return Path(d) if d is not None else Path("results") / self.name

    def to_yaml(self) -> str:
        """The resolved scenario as YAML (what is stored with the results)."""
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)

    def with_values(self, values: Mapping[str, Any]) -> Scenario:
        """A new scenario with values set by dotted path, validated again as a whole.

        The way to vary a scenario from Python: unlike pydantic's ``model_copy(update=...)``,
        every field and cross-field check runs again, so a bad value is refused exactly as it
        would be in a file or in ``--set``.

        Parameters
        ----------
        values : mapping of str to Any
            ``{"plant.mass": 0.6, "trajectory.radius": 0.3}``: raw values as a YAML file would
            hold them (lists for vectors), applied in order.

        Returns
        -------
        Scenario
            The new, frozen scenario (this one is unchanged).

        Raises
        ------
        ConfigError
            One line naming the path and the problem, e.g. ``design.Ts: Input should be
            greater than 0 (got -1)``.
        """
        from pydantic import ValidationError

        from ..argcheck import need_mapping
        from ..errors import ConfigError
        from .messages import format_validation_error
        from .paths import set_path

        need_mapping("with_values", "values", values)
        data = self.model_dump(mode="json", exclude_unset=False)
        for path, value in values.items():
            set_path(data, tuple(path.split(".")), value)
        # No file lines: every problem is reported as "with_values: path: message".
        try:
            return type(self).model_validate(data)
        except ValidationError as e:
            raise ConfigError(format_validation_error(e, data, model=type(self),
                                                      source="with_values")) from None

    # Effective values: each fact derived from several fields is derived here, once.

    def tilt_limit(self) -> float:
        """The tilt limit in force [rad] (inf: none); see :class:`Limits`."""
        return self.plant.limits.tilt_limit(self.plant.model)

    def disturbance_generator(self) -> tuple[DSpec, float]:
        """``(D spec, omega_d [rad/sample])`` that generate the input disturbance v.

        The disturbance's own model and frequency where given (the Fig. 4 mismatch), else the
        controller's.
        """
        dist, ctl = self.disturbance, self.controller
        return (dist.model if dist.model is not None else ctl.disturbance_model,
                dist.omega_d if dist.omega_d is not None else ctl.omega_d)

    def gust_seed(self) -> int | tuple[int, int]:
        """Entropy of the Dryden gusts' generator: ``wind.seed`` when it pins the gusts, else
        ``(disturbance.seed, 0x57494E44)``, so that a new disturbance seed redraws the gusts."""
        if self.wind.seed is not None:
            return self.wind.seed
        return (self.disturbance.seed, 0x57494E44)

    def sensor_seed(self) -> int | tuple[int, int]:
        """Entropy of the measurement noise: ``sensors.seed`` when it pins the noise, else
        ``(disturbance.seed, 0x53454E53)`` ("SENS"), i.e. ``numpy.random.SeedSequence(
        [disturbance.seed, 0x53454E53])``: a new disturbance seed (a new Monte Carlo
        realisation) redraws the noise, independent of the gusts and of v."""
        if self.sensors.seed is not None:
            return self.sensors.seed
        return (self.disturbance.seed, 0x53454E53)
