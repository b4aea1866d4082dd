"""Plots with matplotlib: the stability map of Pappalardo et al. 2021, Figures 3 and 4, and
the handling plots (`hqm_curve`, `peak_hqm_curve`, `bicycle_side_view`), the control plots
(`closed_loop_eigenvalues`, `controllability_map`).

fig, ax = bikejax.plot.stability_map(bikejax.benchmark())
fig.savefig("map.png")
"""

from __future__ import annotations

from typing import Any

import numpy as np
from jaxtyping import ArrayLike

from .._linear.stability import critical_speeds, eigenvalues
from ._layout import figure_axes
from .animate import Frames, animate, animation_frames, mode_run, save_animation
from .control import closed_loop_eigenvalues, controllability_map, rider_manoeuvre
from .handling import bicycle_side_view, hqm_curve, peak_hqm_curve
from .recovery import recovery_map
from .simulate import ground_track, roll_steer_history
from .sweep import critical_speed_curves, influence_bars, trajectory_panels
from .turns import turn_eigenvalue_curves, turn_region_map, turn_torque_map

__all__ = [
    "MODE_COLORS", "Frames", "animate", "animation_frames", "bicycle_side_view", "closed_loop_eigenvalues",
    "controllability_map", "critical_speed_curves",
    "ground_track", "hqm_curve", "influence_bars", "mode_run", "peak_hqm_curve", "recovery_map", "rider_manoeuvre",
    "roll_steer_history", "save_animation", "stability_map", "trajectory_panels", "turn_eigenvalue_curves",
    "turn_region_map", "turn_torque_map",
]  # fmt: skip

MODE_COLORS = {"weave": "tab:blue", "capsize": "tab:red", "castor": "tab:green"}


def _draw_modes(ax, speeds, eigs, *, marker=None, label_suffix="", linewidth=1.8, markevery=None) -> None:
    style: dict[str, Any] = {"lw": linewidth, "marker": marker, "markevery": markevery, "ms": 4, "mfc": "none"}
    for mode, columns in (("weave", (0, 1)), ("capsize", (2,)), ("castor", (3,))):
        color = MODE_COLORS[mode]
        for k, column in enumerate(columns):
            label = f"{mode}{label_suffix}" if k == 0 else None
            ax.plot(speeds, eigs[:, column].real, "-", color=color, label=label, **style)
        ax.plot(speeds, np.abs(eigs[:, columns[0]].imag), "--", color=color, **style)
    if eigs.shape[0] and np.any(eigs[:, 2].imag != 0):  # a capsize-castor pair (light bicycles)
        ax.plot(speeds, np.abs(eigs[:, 2].imag), "--", color=MODE_COLORS["castor"], **style)


def stability_map(
    bike: Any,
    speeds: ArrayLike | None = None,
    *,
    compare: Any | None = None,
    labels: tuple[str, str] = ("", "compared"),
    ax: Any | None = None,
    title: str | None = None,
) -> tuple[Any, Any]:
    """Real (solid) and imaginary (dashed) parts of the eigenvalues [1/s] against speed [m/s].

    Modes are coloured (weave blue, capsize red, castor green), the self-stable band
    between the weave and capsize speeds is shaded and both speeds are marked. A second
    bicycle or model `compare` (e.g. the multibody linearization) is overlaid with square
    markers, as in Pappalardo et al. 2021, Figures 3 and 4. Accepts whatever `bikejax.eigenvalues`
    accepts. Returns `(figure, axes)`.
    """
    speeds = np.linspace(0.0, 10.0, 201) if speeds is None else np.asarray(speeds, dtype=float)
    fig, ax = figure_axes(ax, (7.5, 5.0))
    suffix = f" ({labels[0]})" if labels[0] else ""
    _draw_modes(ax, speeds, np.asarray(eigenvalues(bike, speeds)), label_suffix=suffix)
    if compare is not None:
        _draw_modes(
            ax, speeds, np.asarray(eigenvalues(compare, speeds)), marker="s", linewidth=0,
            label_suffix=f" ({labels[1]})", markevery=max(1, len(speeds) // 25),
        )  # fmt: skip
    weave, capsize = (float(x) for x in critical_speeds(bike))
    lo, hi = speeds.min(), speeds.max()
    if np.isfinite(weave):
        upper = capsize if np.isfinite(capsize) else hi
        ax.axvspan(weave, min(upper, hi), color="0.9", zorder=0, label="self-stable")
        for value, name, offset in ((weave, "$v_w$", -11), (capsize, "$v_c$", 3)):
            if np.isfinite(value) and lo <= value <= hi:
                ax.axvline(value, color="0.3", ls=":", lw=1.2)
                ax.annotate(
                    f"{name} = {value:.3f} m/s",
                    (value, 1.0),
                    xycoords=("data", "axes fraction"),
                    xytext=(offset, -6),
                    textcoords="offset points",
                    fontsize=8,
                    rotation=90,
                    va="top",
                )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlim(lo, hi)
    ax.set_xlabel("speed $v$ [m/s]")
    ax.set_ylabel("eigenvalue [1/s]: real (solid), imaginary (dashed)")
    ax.set_ylim(max(-12.0, ax.get_ylim()[0]), min(12.0, ax.get_ylim()[1]))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8, ncol=2)
    if title:
        ax.set_title(title)
    return fig, ax
