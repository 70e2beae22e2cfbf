"""Disturbance polynomials D(z^-1), their companion form (eqs. 16-18) and the input disturbance.

``D(z^-1) = 1 + d1 z^-1 + ... + d_gamma z^-gamma`` is stored as the coefficient vector
``[1, d1, ..., d_gamma]``. The input disturbance obeys eq. 15,
``v(i+1) = -d1 v(i) - ... - d_gamma v(i-gamma+1) + eps(i)``, i.e. ``v = z^-1 eps / D`` (eq. 13),
with zero history before i = 0.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _recursion(d, eps):  # pragma: no cover - jitted
    """Eq. 15 literally: ``v(i+1) = -d1 v(i) - ... - d_gamma v(i-gamma+1) + eps(i)``, v(0) = 0.

    (A compiled loop instead of ``scipy.signal.lfilter``: importing scipy.signal alone costs
    ~0.6 s of every ``dobc run``.)
    """
    n, m = eps.shape
    g = d.size - 1
    v = np.zeros((n, m))
    for i in range(n - 1):
        for c in range(m):
            acc = eps[i, c]
            for k in range(1, g + 1):
                if i - k + 1 >= 0:
                    acc -= d[k] * v[i - k + 1, c]
            v[i + 1, c] = acc
    return v


def d_coefficients(spec: str | tuple, omega_d: float) -> np.ndarray:
    """Coefficients ``[1, d1, ..., d_gamma]`` of a named or explicit D(z^-1).

    Parameters
    ----------
    spec : str or tuple of float
        ``integrator``, ``sinusoidal``, ``integrator_sinusoidal``, ``double_integrator`` or the
        coefficients themselves.
    omega_d : float
        Frequency of the sinusoidal factor [rad/sample].
    """
    integ = np.array([1.0, -1.0])
    sinus = np.array([1.0, -2.0 * math.cos(omega_d), 1.0])
    if isinstance(spec, str):
        table = {
            "integrator": integ,
            "sinusoidal": sinus,
            "integrator_sinusoidal": np.convolve(integ, sinus),
            "double_integrator": np.convolve(integ, integ),
        }
        if spec not in table:
            raise ValueError(f"unknown D kind {spec!r}; one of {', '.join(table)}")
        return table[spec]
    d = np.asarray(spec, dtype=float)
    if d.ndim != 1 or d.size < 2 or d[0] != 1.0:
        raise ValueError(f"D coefficients must be [1, d1, ..., d_gamma], got {spec!r}")
    return d


def companion(d: np.ndarray, n: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Block companion form of eq. 17 for ``n`` channels.

    Returns
    -------
    Adis : (n gamma, n gamma) ndarray
        First block row ``[-d1 I, ..., -d_gamma I]``, identity blocks below the diagonal.
    Beps : (n gamma, n) ndarray
        Identity in the first block.
    Ceps : (n, n gamma) ndarray
        Identity in the first block (``v(i) = Ceps h(i)``).
    """
    gamma = d.size - 1
    Adis = np.zeros((n * gamma, n * gamma))
    eye = np.eye(n)
    for j in range(gamma):
        Adis[:n, j * n:(j + 1) * n] = -d[j + 1] * eye
    for j in range(1, gamma):
        Adis[j * n:(j + 1) * n, (j - 1) * n:j * n] = eye
    Beps = np.zeros((n * gamma, n))
    Beps[:n] = eye
    return Adis, Beps, Beps.T.copy()


def input_disturbance(d: np.ndarray, intensity: np.ndarray, constant: np.ndarray,
                      n_steps: int, Ts: float, rng: np.random.Generator,
                      step_time: float | None = None, step_value: np.ndarray | None = None,
                      ) -> np.ndarray:
    """Generate the input disturbance v(i), i = 0..N-1, per eq. 15 plus optional offsets.

    Parameters
    ----------
    d : (gamma+1,) ndarray
        Generating polynomial D(z^-1).
    intensity : (4,) ndarray
        Standard deviation of eps per channel [N, N m].
    constant : (4,) ndarray
        Constant component [N, N m].
    n_steps : int
        N.
    Ts : float
        Sampling period [s] (for the step time).
    rng : numpy.random.Generator
        Seeded generator; eps is drawn as one (N, 4) standard-normal block.
    step_time : float, optional
        Time [s] from which ``step_value`` is added.
    step_value : (4,) ndarray, optional

    Returns
    -------
    (N, 4) ndarray
    """
    eps = rng.standard_normal((n_steps, 4)) * np.asarray(intensity, dtype=float)
    v = _recursion(np.ascontiguousarray(d, dtype=float), eps)
    v += np.asarray(constant, dtype=float)
    if step_time is not None and step_value is not None:
        t = np.arange(n_steps) * Ts
        v[t >= step_time - 1e-12] += np.asarray(step_value, dtype=float)
    return np.ascontiguousarray(v)
