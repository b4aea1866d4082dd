"""Plots of steady turns: the steer torque map with the hands-free curve, eigenvalues
against speed at fixed rolls, and the region of stable turns."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from jaxtyping import ArrayLike

from .._core.checks import Mode
from .._turns.atlas import BRANCHES, MAX_SPEED, SIDES
from .._turns.eigen import turn_eigenvalues
from .._turns.region import TurnRegion, turn_region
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


_STYLES = {"hopf": "-", "fold": "--", "edge": ":", "upright": "-", "domain": ":"}  # boundary kinds


def turn_region_map(
    bikes: Any,
    labels: Sequence[str] | None = None,
    *,
    mode: Mode = "coast",
    branch: str | None = None,
    ax: Any | None = None,
    title: str | None = None,
) -> tuple[Any, Any]:
    """The region of stable steady turns at constant steer torque (`turn_region`) in the
    plane of speed [m/s] and roll [degrees], one panel per steer branch (`branch`: "normal"
    or "reversed" for one; default both): every stable component shaded, its boundary drawn
    by kind (weave Hopf solid, capsize fold dashed, turns ceasing or the map's edge dotted),
    the tips (stars) and each component's largest roll (circles); the tongue is outlined
    thicker. For one bicycle the map's turns are coloured below by their largest real
    eigenvalue part [1/s] (blue stable, red unstable, clipped at +-1; where the speed of
    the turns of one roll folds over the steer, two turns share a (speed, roll) and an
    unstable one may sit inside a stable component: another turn, at another steer).
    `bikes`: one bicycle or a sequence (one colour each), each a bicycle or its
    `TurnRegion` (`turn_region(bike, mode)`, reused), `labels` their names. Returns
    `(figure, axes)` (an array of axes for both branches)."""
    import matplotlib.pyplot as plt

    bikes = list(bikes) if isinstance(bikes, (list, tuple)) and not isinstance(bikes, TurnRegion) else [bikes]
    labels = list(labels) if labels is not None else [f"bicycle {i + 1}" for i in range(len(bikes))]
    branches = BRANCHES if branch is None else (branch,)
    if branch is not None and branch not in BRANCHES:
        raise ValueError(f"turn_region_map: branch must be one of {BRANCHES} or None, got {branch!r}")
    fig, axes = figure_axes(ax, (6.0 * len(branches) + 1.0, 4.8), (1, len(branches)), squeeze=False, sharey=True)
    panels = np.ravel(axes)
    colors = plt.cm.tab10(np.arange(len(bikes)))
    for bike, label, color in zip(bikes, labels, colors):
        region = bike if isinstance(bike, TurnRegion) else turn_region(bike, mode)
        for panel, name in zip(panels, branches):
            if len(bikes) == 1 and region.map is not None:
                _colour_by_margin(fig, panel, region.map, name, last=name == branches[-1])
            for component in (c for c in region.components or () if c.branch == name):
                _draw_component(panel, component, color, label)
    for panel, name in zip(panels, branches):
        panel.set_xlabel("speed of the rear contact [m/s]")
        panel.set_xlim(0.0, MAX_SPEED)
        panel.set_ylim(0.0, 90.0)
        panel.grid(alpha=0.3)
        panel.set_title(f"{name} branch ({'|steer| < 90 deg' if name == 'normal' else 'handlebar turned round'})")
        handles = [
            plt.Line2D([], [], color="k", ls=_STYLES[k], label=text)
            for k, text in (("hopf", "weave Hopf"), ("fold", "capsize fold"), ("edge", "turns cease / map edge"))
        ]
        handles += [plt.Line2D([], [], color=c, lw=6, alpha=0.4, label=t) for c, t in zip(colors, labels)]
        panel.legend(handles=handles, fontsize=7, loc="upper left")
    panels[0].set_ylabel("roll [deg]")
    fig.suptitle(title or f"stable steady turns at constant steer torque ({mode})")
    return fig, panels if len(branches) > 1 else panels[0]


def _colour_by_margin(fig: Any, ax: Any, grid: Any, branch: str, *, last: bool) -> None:
    """The map's evaluated turns of a branch (right turns, both steer signs) as dots
    coloured by their largest real eigenvalue part."""
    sides = [k for k, (name, _) in enumerate(SIDES) if name == branch]
    roll = np.broadcast_to(grid.roll[:, None], grid.speed.shape[1:])
    ok = [grid.evaluated[k] & np.isfinite(grid.speed[k]) & (grid.speed[k] <= MAX_SPEED) for k in sides]
    speed = np.concatenate([grid.speed[k][m] for k, m in zip(sides, ok)])
    rolls = np.concatenate([roll[m] for m in ok])
    margin = np.concatenate([grid.margin[k][m] for k, m in zip(sides, ok)])
    dots = ax.scatter(speed, np.degrees(rolls), c=np.clip(margin, -1, 1), s=3, cmap="RdBu_r", vmin=-1, vmax=1,
                      linewidths=0, rasterized=True)  # fmt: skip
    if last:
        fig.colorbar(dots, ax=ax, label="largest real part of the eigenvalues [1/s]")


def _draw_component(ax: Any, component: Any, color: Any, label: str) -> None:
    """One component: shaded, its boundary by kind, its tips and its largest roll."""
    loops: dict[int, list] = {}
    for curve in component.boundary:
        loops.setdefault(curve.loop, []).append(curve)
    for curves in loops.values():
        speed = np.concatenate([c.speed for c in curves])
        roll = np.degrees(np.concatenate([c.roll for c in curves]))
        ax.fill(speed, roll, color=color, alpha=0.25, lw=0)
    width = 2.2 if component.tongue else 1.3
    for curve in component.boundary:
        ax.plot(curve.speed, np.degrees(curve.roll), ls=_STYLES[curve.kind], color=color, lw=width)
    if len(component.tips):
        ax.plot(component.tips[:, 0], np.degrees(component.tips[:, 1]), "*", color=color, ms=10, mec="k")
    ax.plot(component.largest_roll_speed, np.degrees(component.largest_roll), "o", color=color, mfc="none", ms=8)
