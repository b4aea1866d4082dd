"""Plots of parametric studies: Table 7 as bars, Pappalardo et al. 2021, Figure 9 and Figures 10-15."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._studies.influence import InfluenceIndex
from ..pappalardo2021 import FIGURE_STUDIES, TABLE7
from ._layout import figure_axes

__all__ = ["critical_speed_curves", "influence_bars", "trajectory_panels"]

_LABELS = {
    "R_r": "$R_r$", "R_f": "$R_f$", "W_b": "$W_b$", "H_f": "$H_f$", "beta": r"$\beta$", "epsilon": r"$\varepsilon$",
}  # fmt: skip
_UNITS = {"R_f": "m", "epsilon": "rad", "H_f": "m", "x_G2": "m", "I_zz4": "kg m$^2$", "m_2": "kg"}


def _label(name: str) -> str:
    """TeX label of a Multibody field: x_G2 -> $x_{G2}$, I_zz4 -> $I_{zz,4}$, m_2 -> $m_2$."""
    if name in _LABELS:
        return _LABELS[name]
    if name.startswith("I_"):
        return f"$I_{{{name[2:4]},{name[4:]}}}$"
    if "_G" in name:
        return f"${name[0]}_{{G{name[-1]}}}$"
    return f"${name}$"


def influence_bars(
    result: InfluenceIndex, *, published: Mapping[str, float] | None = TABLE7, ax: Any | None = None
) -> tuple[Any, Any]:
    """Stability influence index per parameter (bars), Pappalardo et al. 2021, Table 7 beside it, and
    the class thresholds 0.3 and 0.5 (dotted). Returns `(figure, axes)`."""
    fig, ax = figure_axes(ax, (11.0, 4.2))
    x = np.arange(len(result.names))
    width = 0.4 if published else 0.8
    ax.bar(x - (width / 2 if published else 0), result.index, width, color="tab:blue", label="bikejax")
    if published:
        ax.bar(
            x + width / 2,
            [published.get(n, np.nan) for n in result.names],
            width,
            color="0.6",
            label="Pappalardo et al. 2021, Table 7",
        )
    for level in (0.3, 0.5):
        ax.axhline(level, color="0.3", ls=":", lw=1)
    ax.set_xticks(x, [_label(n) for n in result.names], rotation=90)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("stability influence index $s_e$")
    ax.set_title(f"Influence on the self-stable band, $\\kappa$ = {result.kappa[0]:g} ... {result.kappa[-1]:g}")
    ax.legend(loc="upper right", fontsize=8)
    return fig, ax


def critical_speed_curves(
    result: InfluenceIndex, names: Sequence[str] = tuple(FIGURE_STUDIES), *, axes: Any | None = None
) -> tuple[Any, Any]:
    """Pappalardo et al. 2021, Figure 9: weave (solid) and capsize (dashed) speeds against kappa, one panel per
    parameter, with the base bicycle's speeds marked (circle, square) at kappa = 1.
    Returns `(figure, axes)`."""
    rows = -(-len(names) // 3)
    fig, axes = figure_axes(axes, (11.0, 3.2 * rows), (rows, 3), squeeze=False)
    base = int(np.argmin(np.abs(result.kappa - 1.0)))
    for ax, name in zip(np.ravel(axes), names):
        h = result.names.index(name)
        ax.plot(result.kappa, result.weave[h], "-", color="tab:blue", label="weave $v_{w}$")
        ax.plot(result.kappa, result.capsize[h], "--", color="tab:red", label="capsize $v_{c}$")
        ax.plot(result.kappa[base], result.weave[h, base], "o", color="tab:blue", mfc="none")
        ax.plot(result.kappa[base], result.capsize[h, base], "s", color="tab:red", mfc="none")
        ax.set_title(f"{_label(name)}: $s_e$ = {result.index[h]:.3f}", fontsize=10)
        ax.set_xlabel(r"$\kappa$")
        ax.set_ylabel("critical speed [m/s]")
        ax.grid(alpha=0.3)
    np.ravel(axes)[0].legend(fontsize=8)
    return fig, axes


def trajectory_panels(
    trajectory: Any, values: Sequence[float], name: str, *, axes: Any | None = None
) -> tuple[Any, Any]:
    """Pappalardo et al. 2021, Figures 10-15: roll (left) and steer (right) [rad] against time [s] for each
    value of `name`, from a batched trajectory with fields `t`, `roll`, `steer` (leading
    axis: the values, as `simulate_sweep` returns). The middle value is drawn solid with
    squares (the benchmark), the first dotted with circles, the last dashed with diamonds.
    Returns `(figure, axes)`."""
    fig, axes = figure_axes(axes, (11.0, 3.6), (1, 2))
    t = np.asarray(trajectory.t)
    styles = [(":", "o"), ("-", "s"), ("--", "D")] if len(values) == 3 else [("-", None)] * len(values)
    unit = _UNITS.get(name, "")
    for i, value in enumerate(values):
        ls, marker = styles[i]
        times = t[i] if t.ndim == 2 else t
        every = max(1, times.size // 12)
        label = f"{_label(name)} = {value:g} {unit}".strip()
        for ax, field in zip(axes, ("roll", "steer")):
            y = np.asarray(getattr(trajectory, field))[i]
            ax.plot(times, y, ls=ls, marker=marker, markevery=every, mfc="none", ms=5, label=label)
    for ax, field in zip(axes, ("roll", "steer")):
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{field} angle [rad]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig, axes
