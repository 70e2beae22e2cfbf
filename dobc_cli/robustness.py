"""Robust-stability map: spectral radius of the full loop with a perturbed true plant.

The controller K and observer K_ob are designed on the nominal model; the true plant is
linearised at *its* hover and discretised at Ts. When the two differ the separation principle no
longer holds, so the loop is assembled in full (reference and disturbances are inputs and do not
affect stability)::

    x(i+1)  = At x + Bt u,               u = -F x_hat,  F = [K, Ceps]
    xh(i+1) = A xh + B u + K_ob (Cn x - C xh)

    M = [[At, -Bt F], [K_ob Cn, A - B F - K_ob C]]

The loop is asymptotically stable iff the spectral radius rho(M) < 1. The constant hover-thrust
mismatch (m_n - m) g is an input, not a loop gain, so it does not enter M.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from .design import Design, design_for
from .dynamics import linearise_hover, zoh
from .scenario import Scenario, Vehicle


def loop_matrix(design: Design, true: Vehicle) -> np.ndarray:
    """Closed-loop matrix M (12 + nx square) of the true plant with the nominal design."""
    Ac, Bc, Cc, _ = linearise_hover(true.mass, true.g, true.inertia, true.drag)
    At, Bt = zoh(Ac, Bc, design.Ts)
    nx = design.nx
    F = np.hstack([design.K, np.eye(4), np.zeros((4, nx - 16))])
    M = np.zeros((12 + nx, 12 + nx))
    M[:12, :12] = At
    M[:12, 12:] = -Bt @ F
    M[12:, :12] = design.Kob @ Cc
    M[12:, 12:] = design.A - design.B @ F - design.Kob @ design.C
    return M


def spectral_radius(design: Design, true: Vehicle) -> float:
    """rho(M) [-] of :func:`loop_matrix`."""
    return float(np.max(np.abs(np.linalg.eigvals(loop_matrix(design, true)))))


@dataclass(frozen=True)
class RobustnessMap:
    """Spectral radius over a grid of scenario parameters.

    Attributes
    ----------
    paths : tuple of str
        Dotted scenario paths of the grid axes.
    axes : tuple of ndarray
        Values along each axis.
    rho : ndarray
        Spectral radius, shape ``tuple(len(a) for a in axes)``.
    """

    paths: tuple[str, ...]
    axes: tuple[np.ndarray, ...]
    rho: np.ndarray

    @property
    def stable_fraction(self) -> float:
        """Share of grid points with rho < 1."""
        return float(np.mean(self.rho < 1.0))


def robustness_map(base: Scenario, axes: dict[str, tuple[float, ...]]) -> RobustnessMap:
    """Compute rho over the cartesian grid of ``axes`` (dotted path -> values).

    Every grid point is a validated scenario (so a bad value is a ConfigError naming it); the
    design is the base scenario's unless a point changes the design model (cached per model).
    """
    paths = tuple(axes)
    vals = tuple(np.asarray(axes[p], dtype=float) for p in paths)
    rho = np.empty(tuple(v.size for v in vals))
    for idx in product(*(range(v.size) for v in vals)):
        # The sweep section (if any) is not this map's business: drop it, do not re-check it.
        sc = base.with_values({"sweep": None,
                               **{p: float(vals[k][idx[k]]) for k, p in enumerate(paths)}})
        rho[idx] = spectral_radius(design_for(sc), sc.true_vehicle())
    return RobustnessMap(paths=paths, axes=vals, rho=rho)


def write_map(path, rmap: RobustnessMap, config_yaml: str) -> None:
    """Write the map to HDF5 atomically: ``/rho`` and one ``/axes/<path>`` per axis."""
    from . import __version__
    from .results import atomic_write, h5_in_memory
    from .units import parameter_unit

    def write(tmp) -> None:
        with h5_in_memory(tmp) as f:
            f.attrs["dobc_version"] = __version__
            f.attrs["config_yaml"] = config_yaml
            f.attrs["paths"] = ", ".join(rmap.paths)
            d = f.create_dataset("rho", data=rmap.rho)
            d.attrs["units"] = "-"
            d.attrs["description"] = "spectral radius of the full closed loop; stable iff < 1"
            g = f.create_group("axes")
            for p, v in zip(rmap.paths, rmap.axes, strict=True):
                g.create_dataset(p, data=v).attrs["units"] = parameter_unit(p)

    atomic_write(path, write)


def read_map(path) -> tuple[RobustnessMap, str]:
    """Read a map written by :func:`write_map`; returns it and the scenario YAML."""
    import h5py

    with h5py.File(path, "r") as f:
        paths = tuple(p.strip() for p in str(f.attrs["paths"]).split(","))
        axes = tuple(np.asarray(f["axes"][p][()], dtype=float) for p in paths)
        return (RobustnessMap(paths=paths, axes=axes, rho=np.asarray(f["rho"][()])),
                str(f.attrs["config_yaml"]))


def plot_map(path, rmap: RobustnessMap, title: str) -> None:
    """Heatmap of rho (2-D) or a line (1-D), with the stability boundary rho = 1."""
    from .plots import _plt, _save
    from .units import parameter_label

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    if rmap.rho.ndim == 1:
        ax.plot(rmap.axes[0], rmap.rho, marker="o", ms=3)
        ax.axhline(1.0, color="k", ls="--", lw=1, label="stability boundary")
        ax.set_xlabel(parameter_label(rmap.paths[0]))
        ax.set_ylabel("spectral radius [-]")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    else:
        x, y = rmap.axes[1], rmap.axes[0]
        im = ax.pcolormesh(x, y, rmap.rho, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label="spectral radius of the closed loop [-]")
        if rmap.rho.min() < 1.0 < rmap.rho.max():
            ax.contour(x, y, rmap.rho, levels=[1.0], colors="r", linewidths=1.5)
        unstable = rmap.rho >= 1.0
        if unstable.any():
            yy, xx = np.meshgrid(y, x, indexing="ij")
            ax.scatter(xx[unstable], yy[unstable], marker="x", color="r", s=12,
                       label="unstable (rho >= 1)")
            # Below the axes, outside the map.
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize=8,
                      frameon=False)
        ax.set_xlabel(parameter_label(rmap.paths[1]))
        ax.set_ylabel(parameter_label(rmap.paths[0]))
    ax.set_title(f"{title}: nominal design on perturbed plants", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def parse_axis(spec: str) -> tuple[str, tuple[float, ...]]:
    """Parse ``path=start:stop:num`` or ``path=v1,v2,...`` into (path, values).

    Raises
    ------
    ConfigError
        With an example of the expected form.
    """
    from .errors import ConfigError

    path, sep, rhs = spec.partition("=")
    example = "e.g. --axis plant.mass=0.35:1.5:24 or --axis plant.inertia_scale=0.85,1,1.15"
    try:
        if not sep or not path:
            raise ValueError
        if ":" in rhs:
            a, b, n = rhs.split(":")
            n_i = int(n)
            if n_i < 1 or n_i > 10_000:
                raise ValueError
            vals = tuple(float(v) for v in np.linspace(float(a), float(b), n_i))
        else:
            vals = tuple(float(v) for v in rhs.split(","))
    except ValueError:
        raise ConfigError(f"--axis {spec!r}: expected PATH=START:STOP:NUM (NUM 1..10000) or "
                          f"PATH=V1,V2,...; {example}") from None
    if not all(np.isfinite(vals)):
        raise ConfigError(f"--axis {spec!r}: values must be finite")
    return path.strip(), vals
