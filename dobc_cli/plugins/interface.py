"""The controller plug-in interface: what a plug-in is given and what it returns.

A plug-in is any class with ``__init__(self, **params)``, ``reset(self, ctx)`` and
``step(self, obs) -> 4 floats`` (:class:`ControllerPlugin`). dobc builds it once per flight
with the scenario's ``params``, calls ``reset`` with the flight's :class:`Context`, then
``step`` once per sample with an :class:`Observation`; the returned wrench goes through the
same rotor mixing, limits and motor lag as the built-in controllers' (docs/plugins.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Context:
    """What a plug-in knows about the flight before it starts (``reset(ctx)``).

    Attributes
    ----------
    Ts : float
        Sampling period [s]; ``step`` is called every Ts.
    n_steps : int
        Number of samples N (``step`` is called for k = 0 .. N-1).
    mass : float
        Design model's mass m [kg] (not the true plant's: a plug-in knows what DOBC knows).
    inertia : tuple of 3 float
        Design model's (Ix, Iy, Iz) [kg m^2].
    g : float
        Gravity [m/s^2].
    drag : tuple of 3 float
        Design model's linear drag (kx, ky, kz) [N s/m].
    rotor_limits : tuple of 2 float or None
        ``(T_min, T_max)``: the total thrust [N] of every rotor at omega_min and at omega_max
        when ``plant.rotors.enabled``; None without rotor limits.
    name : str
        The controller's name in the scenario.
    """

    Ts: float
    n_steps: int
    mass: float
    inertia: tuple[float, float, float]
    g: float
    drag: tuple[float, float, float]
    rotor_limits: tuple[float, float] | None
    name: str


class Observation:
    """What a plug-in sees at sample k (``step(obs)``). Arrays are read-only views.

    Attributes
    ----------
    t : float
        Time k Ts [s].
    k : int
        Sample index.
    y : (4,) ndarray
        Measured x, y, z [m], psi [rad]: the sensors' noise, bias, rate divider and delay
        applied (what DOBC's observer reads).
    r, r_dot, r_ddot : (4,) ndarray
        Reference (x, y, z [m], psi [rad]) and its first and second time derivatives
        (central differences of the planned reference, [m/s], [m/s^2], [rad/s], [rad/s^2]).
    state : (12,) ndarray
        The onboard estimate of the 12 states in dobc's order (x, y, z, vx, vy, vz, phi,
        theta, psi, p, q, r), as the PID reads it: x, y, z, psi are ``y``; the others are the
        true states of this sample plus the sensors' velocity, attitude and rate noise.
    """

    __slots__ = ("t", "k", "y", "r", "r_dot", "r_ddot", "state")

    def __init__(self, t: float, k: int, y: np.ndarray, r: np.ndarray, r_dot: np.ndarray,
                 r_ddot: np.ndarray, state: np.ndarray) -> None:
        self.t, self.k, self.y, self.r = t, k, y, r
        self.r_dot, self.r_ddot, self.state = r_dot, r_ddot, state

    def __repr__(self) -> str:
        return f"Observation(t={self.t:g}, k={self.k}, y={self.y.tolist()})"


@runtime_checkable
class ControllerPlugin(Protocol):
    """A controller dobc flies beside its own (docs/plugins.md).

    ``__init__(self, **params)`` receives the scenario's ``params``; ``reset(ctx)`` is called
    once before each flight (dobc flies a class without it too); ``step(obs)`` once per sample
    returns the wrench
    ``(T [N], tau_phi, tau_theta, tau_psi [N m])`` -- absolute, not a deviation from hover.
    """

    def reset(self, ctx: Context) -> None:
        """Prepare for a flight (clear integrators, precompute gains)."""

    def step(self, obs: Observation):  # -> 4 floats (tuple, list or (4,) array)
        """The wrench to apply over ``[obs.t, obs.t + Ts]``."""
