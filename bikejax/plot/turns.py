"""Plots of steady turns: the steer torque map with the hands-free curve, eigenvalues
against speed at fixed rolls, and the region of stable turns."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from jaxtyping import ArrayLike

from .._core.checks import Mode
from .._turns.eigen import turn_eigenvalues
from .._turns.region import turn_region
from .._turns.steady import steady_turn_at_speed
from ._layout import figure_axes

__all__ = ["turn_eigenvalue_curves", "turn_region_map", "turn_torque_map"]


def turn_torque_map(
    bike: Any,
    speeds: ArrayLike | None = None,
    rolls: ArrayLike | None = None,
    *,
    ax: Any | None = None,
    title: str | None = None,
) -> tuple[Any, Any]:
    """The steer torque [N m] of steady right turns over speed [m/s] and lateral
    acceleration [g], filled contours, with the hands-free turns (zero torque) drawn black.

    The turns are `steady_turn_at_speed` on the grid `speeds` x `rolls` [rad] (defaults
    2-10 m/s, 0-25 degrees: at lower speeds and larger rolls the turns need large steer
    angles and the branch through upright running folds). Returns `(figure, axes)`."""
    speeds = np.linspace(2.0, 10.0, 40) if speeds is None else np.asarray(speeds, float)
    rolls = np.linspace(0.0, np.radians(25.0), 24) if rolls is None else np.asarray(rolls, float)
    grid_v, grid_roll = np.meshgrid(speeds, rolls, indexing="ij")
    turn = steady_turn_at_speed(bike, grid_v, grid_roll)
    torque, lateral = np.asarray(turn.steer_torque), np.asarray(turn.lateral_acceleration)
    fig, ax = figure_axes(ax, (7.0, 4.8))
    ok = np.isfinite(torque) & np.isfinite(lateral)  # scattered: the turns' lateral accelerations
    v, lateral, torque = grid_v[ok], lateral[ok], torque[ok]
    limit = np.percentile(np.abs(torque), 95) if torque.size else 1.0
    levels = np.linspace(-limit, limit, 21)
    filled = ax.tricontourf(v, lateral, np.clip(torque, -limit, limit), levels=levels, cmap="RdBu_r", extend="both")
    fig.colorbar(filled, ax=ax, label="steer torque [N m] (positive: handlebar turned right)")
    ax.tricontour(v, lateral, torque, levels=[0.0], colors="k", linewidths=1.8)
    ax.plot([], [], "k-", lw=1.8, label="hands-free (zero torque)")
    ax.set_xlabel("speed of the rear contact [m/s]")
    ax.set_ylabel("lateral acceleration [g]")
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title)
    return fig, ax


def turn_eigenvalue_curves(
    bike: Any,
    rolls: Sequence[float] = (0.0, 0.0873, 0.1745, 0.2618),
    speeds: ArrayLike | None = None,
    *,
    mode: Mode = "coast",
    ax: Any | None = None,
    title: str | None = None,
) -> tuple[Any, Any]:
    """Real parts (solid) and imaginary parts (dashed) of the turn eigenvalues [1/s] against
    speed [m/s] at several fixed rolls [rad], one colour per roll (`turn_eigenvalues` of
    `steady_turn_at_speed`). Returns `(figure, axes)`."""
    import matplotlib.pyplot as plt

    speeds = np.linspace(2.0, 10.0, 96) if speeds is None else np.asarray(speeds, float)
    rolls = np.asarray(rolls, float)  # type: ignore[assignment]
    grid_v, grid_roll = np.meshgrid(speeds, rolls, indexing="ij")
    values = np.asarray(turn_eigenvalues(bike, steady_turn_at_speed(bike, grid_v, grid_roll), mode))
    fig, ax = figure_axes(ax, (7.0, 4.8))
    colors = plt.cm.viridis(np.linspace(0.0, 0.85, len(rolls)))
    for j, (roll, color) in enumerate(zip(rolls, colors)):
        for k in range(4):
            label = f"roll {np.degrees(roll):.0f} deg" if k == 0 else None
            ax.plot(speeds, values[:, j, k].real, "-", color=color, lw=1.5, label=label)
        ax.plot(speeds, np.abs(values[:, j, 0].imag), "--", color=color, lw=1.0)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylim(-10.0, 10.0)
    ax.set_xlabel("speed of the rear contact [m/s]")
    ax.set_ylabel("eigenvalue [1/s]: real (solid), imaginary (dashed)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(title or f"steady turns, {mode}")
    return fig, ax


def turn_region_map(
    bikes: Any,
    labels: Sequence[str] | None = None,
    *,
    mode: Mode = "coast",
    ax: Any | None = None,
    title: str | None = None,
) -> tuple[Any, Any]:
    """The region of stable steady turns at constant steer torque (`turn_region`) in the
    plane of speed [m/s] and roll [degrees]: the weave Hopf curve (solid), the capsize
    fold curve (dashed), the stable region shaded (when closed), the Bogdanov-Takens point
    (star) and the largest stable roll (circle). `bikes`: one bicycle or a sequence (one colour each),
    `labels` their names. Returns `(figure, axes)`."""
    import matplotlib.pyplot as plt

    bikes = list(bikes) if isinstance(bikes, (list, tuple)) else [bikes]
    labels = list(labels) if labels is not None else [f"bicycle {i + 1}" for i in range(len(bikes))]
    fig, ax = figure_axes(ax, (7.0, 4.8))
    colors = plt.cm.tab10(np.arange(len(bikes)))
    for bike, label, color in zip(bikes, labels, colors):
        region = turn_region(bike, mode)
        hopf = [np.asarray(x) for x in (region.hopf.speed, region.hopf.roll)]
        fold = [np.asarray(x) for x in (region.fold.speed, region.fold.roll)]
        tip = (float(region.tip.speed), float(region.tip.roll))
        ends = [np.isfinite(c[1]) for c in (hopf, fold)]
        boundary_v = np.concatenate([hopf[0][ends[0]], [tip[0]], fold[0][ends[1]][::-1]])
        boundary_roll = np.concatenate([hopf[1][ends[0]], [tip[1]], fold[1][ends[1]][::-1]])
        ok = np.isfinite(boundary_v) & np.isfinite(boundary_roll)
        if bool(region.closed):  # an open region (a curve cut by the step budget) is not shaded
            ax.fill(boundary_v[ok], np.degrees(boundary_roll[ok]), color=color, alpha=0.15)
        ax.plot(hopf[0], np.degrees(hopf[1]), "-", color=color, lw=1.8, label=f"{label}: weave Hopf")
        ax.plot(fold[0], np.degrees(fold[1]), "--", color=color, lw=1.8, label=f"{label}: capsize fold")
        ax.plot(tip[0], np.degrees(tip[1]), "*", color=color, ms=12, mec="k", label=f"{label}: Bogdanov-Takens")
        ax.plot(
            float(region.largest_roll_speed), np.degrees(float(region.largest_roll)), "o", color=color, mfc="none",
            ms=9,
        )  # fmt: skip
    ax.set_xlabel("speed of the rear contact [m/s]")
    ax.set_ylabel("roll [deg]")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or f"stable steady turns at constant steer torque ({mode})")
    return fig, ax
