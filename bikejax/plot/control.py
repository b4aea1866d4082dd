"""Plots of control: closed-loop eigenvalues against speed, the controllability map (the
Kalman margin against speed with the speeds of lost controllability marked), and a
command of the rider model on the nonlinear bicycle beside its linear closed loop."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import jax.scipy.linalg
import numpy as np
from jaxtyping import Array, ArrayLike

from .._control.controllability import controllability
from .._control.controllers import RiderController, SmoothStep, sampled_state
from .._handling.rider import rider_gains
from .._linear.system import state_space
from .._parameters.composed import Bicycle
from .._simulate.integrate import simulate
from ._layout import figure_axes

__all__ = ["closed_loop_eigenvalues", "controllability_map", "rider_manoeuvre"]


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


def _linear_response(A: Array, b: Array, times: np.ndarray, command: np.ndarray) -> np.ndarray:
    """x(t) of x' = A x + b r(t) from x(0) = 0 at evenly spaced `times`, exact for `command`
    r linear between the samples (the first-order hold by one matrix exponential)."""
    n, dt = A.shape[0], times[1] - times[0]
    M = jnp.zeros((n + 2, n + 2)).at[:n, :n].set(A).at[:n, n].set(b).at[n, n + 1].set(1.0 / dt)
    E = jax.scipy.linalg.expm(M * dt)
    Phi, G0, G1 = E[:n, :n], E[:n, n], E[:n, n + 1]

    def step(x: Array, r: Array) -> tuple[Array, Array]:
        x = Phi @ x + G0 * r[0] + G1 * (r[1] - r[0])
        return x, x

    r = jnp.asarray(command, jnp.float64)
    _, xs = jax.lax.scan(step, jnp.zeros(n), jnp.stack([r[:-1], r[1:]], -1))
    return np.concatenate([np.zeros((1, n)), np.asarray(xs)])


def rider_manoeuvre(
    bike: Any,
    speed: float = 5.0,
    *,
    lane: Any = None,
    heading: Any = None,
    t_final: float = 8.0,
    samples: int = 201,
    axes: Any | None = None,
) -> tuple[Any, Any]:
    """The rider model (`RiderController(rider_gains(bike, speed))`) on the nonlinear bicycle
    (`simulate`, solid) beside its linear closed loop (dashed) for a `lane` command y_c(t)
    [m] (default `SmoothStep(1.0)`) or a `heading` command psi_c(t) [rad], both positive to
    the right: the lateral position of the front contact (or the heading), the roll angle
    and the rider's steer torque against time [s]. Returns (figure, axes (3,))."""
    if lane is None and heading is None:
        lane = SmoothStep(1.0)
    fig, axes = figure_axes(axes, (12.0, 3.8), (1, 3))
    rider = RiderController(rider_gains(bike, speed), reference=lane, heading=heading)
    loop = Bicycle(bike, controller=rider)
    run = simulate(loop, speed, t_final, saveat=samples)
    times = np.asarray(run.t)
    command = lane if heading is None else heading
    target = np.asarray(command(times))
    A, _ = state_space(loop, speed)
    linear = _linear_response(A, rider.command_input(bike, speed), times, target)
    if heading is None:
        law = rider.bind(bike, jnp.asarray(speed, jnp.float64))
        tracked = np.asarray(jax.vmap(law.lateral)(sampled_state(run, speed)))
        tracked_linear, name = linear[:, 7], "lateral position of the front contact [m]"
    else:
        tracked, tracked_linear, name = np.asarray(run.heading), linear[:, 6], "heading [rad]"
    assert run.controller_state is not None
    panels = (
        (name, tracked, tracked_linear),
        ("roll [deg]", np.degrees(np.asarray(run.roll)), np.degrees(linear[:, 0])),
        ("rider's steer torque [N m]", np.asarray(run.controller_state[:, 0]), linear[:, 4]),
    )
    for ax, (label, nonlinear, linearized) in zip(np.ravel(axes), panels):
        ax.plot(times, nonlinear, "-", color="tab:blue", lw=1.5, label="nonlinear")
        ax.plot(times, linearized, "--", color="tab:orange", lw=1.5, label="linear")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
    first = np.ravel(axes)[0]
    first.plot(times, target, ":", color="0.3", lw=1.0, label="command")
    first.legend(loc="best", fontsize=8)
    first.set_title(f"{'lane change' if heading is None else 'heading change'} at {speed:g} m/s ({run.message})")
    return fig, axes
