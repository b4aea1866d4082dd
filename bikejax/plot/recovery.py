"""The basin of recovery against speed beside the linear self-stable band."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._linear.stability import critical_speeds
from ._layout import figure_axes

__all__ = ["recovery_map"]

_KICK_LABELS = {0: "roll {}", 1: "steer {}", 2: "roll-rate {}", 3: "steer-rate {}"}
_UNITS = ("[rad]", "[rad]", "[rad/s]", "[rad/s]")


def _kick_label(direction: np.ndarray) -> str:
    nonzero = np.flatnonzero(direction)
    if nonzero.size == 1 and direction[nonzero[0]] == 1.0:
        return "largest " + _KICK_LABELS[int(nonzero[0])].format("kick") + " " + _UNITS[nonzero[0]]
    parts = ", ".join(f"{x:g}" for x in direction)
    return f"largest kick k, initial state k ({parts})"


def recovery_map(bike: Any, result: Any, *, ax: Any | None = None, title: str | None = None) -> tuple[Any, Any]:
    """The boundary of a `Recovery` (the largest kick that recovers) against speed [m/s],
    its bracket [lower, upper] as a band, speeds where even the smallest kick failed
    (down triangles) or the largest recovered (up triangles, the boundary lies above),
    and the linear self-stable band of `bike` (weave to capsize speed, `critical_speeds`)
    shaded. Returns `(figure, axes)`."""
    fig, ax = figure_axes(ax, (7.5, 4.5))
    speed, boundary, lower = (np.asarray(x, dtype=float) for x in (result.speed, result.boundary, result.lower))
    upper = np.asarray(result.upper, dtype=float)
    none, full = np.asarray(result.none_recover), np.asarray(result.all_recover)
    weave, capsize = (float(x) for x in critical_speeds(bike))
    lo, hi = float(speed.min()), float(speed.max())
    if np.isfinite(weave):
        right = capsize if np.isfinite(capsize) else hi
        ax.axvspan(weave, min(right, hi), color="0.9", zorder=0, label="linear self-stable band")
    top = np.where(np.isfinite(upper), upper, lower)
    ax.fill_between(speed, lower, top, color="tab:blue", alpha=0.25, lw=0, label="bracket [lower, upper]")
    ax.plot(speed, boundary, "-o", color="tab:blue", ms=4, label="recovery boundary")
    for flags, marker, color, label in (
        (none, "v", "tab:red", "smallest kick did not recover"),
        (full, "^", "tab:green", "largest kick recovered"),
    ):
        if flags.any():
            ax.plot(speed[flags], boundary[flags], marker, color=color, ms=7, clip_on=False, label=label)
    ax.set_xlim(lo, hi)
    ax.set_ylim(0.0, 1.35 * max(float(np.max(top)), 1e-12))  # room for the legend
    ax.set_xlabel("speed $v$ [m/s]")
    ax.set_ylabel(_kick_label(np.asarray(result.direction, dtype=float)))
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title)
    return fig, ax
