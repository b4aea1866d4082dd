"""Plots of control: closed-loop eigenvalues against speed, and the controllability map
(the Kalman margin against speed with the speeds of lost controllability marked)."""

from __future__ import annotations

from typing import Any

import numpy as np
from jaxtyping import ArrayLike

from .._control.controllability import controllability
from .._linear.system import state_space
from ._layout import figure_axes

__all__ = ["closed_loop_eigenvalues", "controllability_map"]


def closed_loop_eigenvalues(
    model: Any, speeds: ArrayLike | None = None, *, ax: Any | None = None, title: str | None = None
) -> tuple[Any, Any]:
    """Real parts (solid) and |imaginary parts| (dots) of the eigenvalues [1/s] of
    `state_space(model, v)` against speed v [m/s] (0.1 to 10 m/s by default): any composed
    bicycle, e.g. `Bicycle(bike, controller=LQR())`. Returns (figure, axes)."""
    fig, ax = figure_axes(ax, (7.0, 4.5))
    v = np.linspace(0.1, 10.0, 200) if speeds is None else np.asarray(speeds, float)
    A, _ = state_space(model, v)
    eig = np.sort_complex(np.linalg.eigvals(np.asarray(A)))
    ax.plot(v, eig.real, "-", color="tab:blue", lw=1.5)
    ax.plot(v, np.abs(eig.imag), ".", color="tab:orange", ms=2)
    ax.plot([], [], "-", color="tab:blue", label="real part")
    ax.plot([], [], ".", color="tab:orange", label="|imaginary part|")
    ax.axhline(0.0, color="0.3", lw=0.8)
    stable = np.all(eig.real < 0, axis=-1)
    if stable.any():
        ax.fill_between(v, 0, 1, where=stable, color="0.9", transform=ax.get_xaxis_transform(), zorder=0)
    ax.set_xlabel("speed v [m/s]")
    ax.set_ylabel("eigenvalue [1/s]")
    ax.set_title(title or "closed-loop eigenvalues (shaded: stable)")
    ax.legend(loc="best", fontsize=8)
    return fig, ax


def controllability_map(
    bike: Any, speeds: ArrayLike | None = None, *, inputs: Any = "steer", ax: Any | None = None
) -> tuple[Any, Any]:
    """The smallest singular value of the column-normalized Kalman matrix against speed [m/s]
    (log scale), with each speed of lost controllability from `inputs` marked (filled: the
    lost mode is stable, open: unstable). Returns (figure, axes)."""
    fig, ax = figure_axes(ax, (7.0, 4.0))
    v = np.linspace(0.0, 10.0, 1001) if speeds is None else np.asarray(speeds, float)
    result = controllability(bike, v, inputs=inputs)
    ax.semilogy(v, np.asarray(result.margin), color="tab:blue", lw=1.5)
    for speed, lam, stable in zip(np.asarray(result.speeds), np.asarray(result.eigenvalues), np.asarray(result.stable)):
        ax.axvline(speed, color="tab:red", lw=0.8, ls="--")
        label = f"{speed:.4g} m/s: mode {lam.real:.3g}{lam.imag:+.3g}j lost ({'stable' if stable else 'unstable'})"
        ax.plot([], [], "o", mfc="tab:red" if stable else "none", color="tab:red", label=label)
    ax.set_xlabel("speed v [m/s]")
    ax.set_ylabel("Kalman margin (smallest singular value)")
    ax.set_title("controllability from " + (inputs if isinstance(inputs, str) else " and ".join(inputs)) + " torque")
    ax.legend(loc="best", fontsize=8)
    return fig, ax
