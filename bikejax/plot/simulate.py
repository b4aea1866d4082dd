"""Plots of simulated runs: roll and steer against time, nonlinear against linear
(Pappalardo et al. 2021, Figures 5-8), and the ground track of the contact points."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._layout import figure_axes

__all__ = ["ground_track", "roll_steer_history"]


def _markevery(n: int) -> int:
    return max(1, n // 25)


def roll_steer_history(
    run: Any,
    linear: Any | None = None,
    *,
    labels: tuple[str, str] = ("nonlinear multibody", "linear benchmark"),
    axes: Any | None = None,
    title: str | None = None,
) -> tuple[Any, Any]:
    """Roll and steer angles [rad] against time [s] of a `Trajectory` `run`, and of a second
    one `linear` (e.g. `simulate_linear`) overlaid dashed with square markers, as in Pappalardo et al. 2021,
    Figures 5-8 (solid with circles: the nonlinear model). Returns `(figure, (ax_roll,
    ax_steer))`."""
    fig, axes = figure_axes(axes, (7.5, 5.5), (2, 1), sharex=True)
    t = np.asarray(run.t)
    every = _markevery(len(t))
    for ax, name, symbol in zip(axes, ("roll", "steer"), (r"$\phi$", r"$\delta$")):
        ax.plot(t, np.asarray(getattr(run, name)), "-o", ms=4, mfc="none", markevery=every, label=labels[0])
        if linear is not None:
            tl = np.asarray(linear.t)
            ax.plot(
                tl, np.asarray(getattr(linear, name)), "--s", ms=4, mfc="none", markevery=_markevery(len(tl)),
                label=labels[1],
            )  # fmt: skip
        ax.set_ylabel(f"{name} {symbol} [rad]")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time $t$ [s]")
    axes[0].legend(loc="upper right", fontsize=8)
    status = int(np.asarray(run.status).reshape(-1)[0])
    if status:
        axes[0].axvline(float(np.asarray(run.event_time)), color="tab:red", ls=":", label="stopped")
    if title:
        axes[0].set_title(title)
    return fig, axes


def ground_track(
    *runs: Any, labels: tuple[str, ...] | None = None, ax: Any | None = None, title: str | None = None
) -> tuple[Any, Any]:
    """Top view of the rear (solid) and front (thin) contact paths [m] of one or more
    `Trajectory`s, in the global X (forward), Y (left) axes, equal scales (the front path
    only where the run has it: `simulate(..., diagnostics=True)`, the default with `RK4`).
    Returns `(figure, axes)`."""
    fig, ax = figure_axes(ax, (6.5, 5.5))
    labels = labels or tuple(f"run {i + 1}" for i in range(len(runs)))
    for run, label in zip(runs, labels):
        rear = np.asarray(run.rear_contact)
        (line,) = ax.plot(rear[:, 0], rear[:, 1], "-", lw=1.8, label=f"{label}: rear contact")
        if run.front_contact is not None:
            front = np.asarray(run.front_contact)
            ax.plot(front[:, 0], front[:, 1], "-", lw=0.8, color=line.get_color(), alpha=0.7, label=f"{label}: front")
        ax.plot(rear[0, 0], rear[0, 1], "o", color=line.get_color())
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (forward) [m]")
    ax.set_ylabel("Y (left) [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig, ax
