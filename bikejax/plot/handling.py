"""Plots of handling under the rider model: the HQM against frequency, its peak against speed,
and bicycles drawn to scale side by side (Moore, Hubbard, Hess 2016)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from jaxtyping import ArrayLike

from .._handling.quality import LEVELS, handling_quality, peak_hqm
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import as_benchmark
from ._layout import figure_axes

__all__ = ["bicycle_side_view", "hqm_curve", "peak_hqm_curve"]

_LEVEL_COLORS = ("#e8f5e9", "#fff8e1", "#ffebee")


def _levels(ax: Any) -> None:
    """Shade the three handling levels below, between and above the lines HQM = 5 and 8."""
    top = max(ax.get_ylim()[1], 1.5 * LEVELS[1])
    bounds = (ax.get_ylim()[0], *LEVELS, top)
    for k, color in enumerate(_LEVEL_COLORS):
        ax.axhspan(bounds[k], bounds[k + 1], color=color, zorder=0)
    for value in LEVELS:
        ax.axhline(value, color="0.4", lw=0.9, ls="--", zorder=1)
    ax.text(0.995, LEVELS[0] * 0.93, "level 1", transform=ax.get_yaxis_transform(), ha="right", va="top", fontsize=8)
    ax.text(0.995, LEVELS[1] * 0.97, "level 2", transform=ax.get_yaxis_transform(), ha="right", va="top", fontsize=8)
    ax.text(0.995, LEVELS[1] * 1.05, "level 3", transform=ax.get_yaxis_transform(), ha="right", va="bottom", fontsize=8)
    ax.set_ylim(bounds[0], top)


def _named(bikes: Any) -> Mapping[str, Any]:
    return bikes if isinstance(bikes, Mapping) else {"bicycle": bikes}


def hqm_curve(
    bikes: Any,
    speed: float = 5.0,
    omega: ArrayLike | None = None,
    *,
    reference: tuple[ArrayLike, ArrayLike] | None = None,
    ax: Any | None = None,
    title: str | None = None,
) -> tuple[Any, Any]:
    """|HQM(j omega)| against omega [rad/s] (log-log) at `speed` [m/s] for a bicycle or a
    {label: bicycle} mapping, with each continuous peak marked and the level lines 5 and 8;
    `reference` = (omega, hqm) overlays published points. Returns (figure, axes)."""
    fig, ax = figure_axes(ax, (7.0, 4.5))
    w = np.geomspace(0.1, 100.0, 600) if omega is None else np.asarray(omega, float)
    for label, bike in _named(bikes).items():
        q = handling_quality(bike, speed, w)
        (line,) = ax.plot(w, np.asarray(q.hqm), lw=1.8, label=f"{label}: peak {float(q.peak):.3g}")
        ax.plot(float(q.peak_frequency), float(q.peak), "o", color=line.get_color(), ms=5)
    if reference is not None:
        ax.plot(*(np.asarray(x) for x in reference), "k.", ms=4, label="published (Moore et al. 2016)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(w.min(), w.max())
    low = ax.get_ylim()[0]
    _levels(ax)
    ax.set_ylim(low, None)
    ax.set_xlabel(r"frequency $\omega$ [rad/s]")
    ax.set_ylabel("handling quality metric |HQM| [-]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(title or f"Handling quality metric at {speed:g} m/s")
    return fig, ax


def peak_hqm_curve(
    bikes: Any, speeds: ArrayLike | None = None, *, ax: Any | None = None, title: str | None = None
) -> tuple[Any, Any]:
    """The peak HQM against speed [m/s] for a bicycle or a {label: bicycle} mapping (gaps where
    no rider gains are admissible), with the level lines. Returns (figure, axes)."""
    fig, ax = figure_axes(ax, (7.0, 4.5))
    v = np.linspace(2.0, 10.0, 33) if speeds is None else np.asarray(speeds, float)
    for label, bike in _named(bikes).items():
        peaks = np.asarray(peak_hqm(bike, v))
        ax.plot(v, np.where(np.isfinite(peaks), peaks, np.nan), lw=1.8, marker=".", label=label)
    ax.set_yscale("log")
    low = ax.get_ylim()[0]
    _levels(ax)
    ax.set_ylim(low, None)
    ax.set_xlim(v.min(), v.max())
    ax.set_xlabel("speed $v$ [m/s]")
    ax.set_ylabel("peak |HQM| [-]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(title or "Peak handling quality metric against speed")
    return fig, ax


def _draw_bicycle(ax: Any, b: Benchmark, color: str, label: str) -> None:
    """Side view in a plane x forward, z up [m]: wheels, rear frame, steer axis, fork, mass centres."""
    from matplotlib.patches import Circle

    f = lambda name: float(np.asarray(getattr(b, name)))  # noqa: E731
    w, c, lam, rR, rF = f("w"), f("c"), f("lam"), f("rR"), f("rF")
    axis_ground = np.array([w + c, 0.0])  # the steer axis meets the ground c ahead of the front contact
    up = np.array([-np.sin(lam), np.cos(lam)])  # along the steer axis, upwards
    front_axle = np.array([w, rF])
    # the point of the steer axis nearest the front axle (the fork's offset), and the axis' top
    base = axis_ground + np.dot(front_axle - axis_ground, up) * up
    head = axis_ground + max(np.dot(np.array([f("xH"), -f("zH")]) - axis_ground, up) + 0.15, 0.4) * up
    rear_axle = np.array([0.0, rR])
    seat = np.array([f("xB"), -f("zB")])
    for centre, radius in ((rear_axle, rR), (front_axle, rF)):
        ax.add_patch(Circle(tuple(centre), radius, fill=False, ec=color, lw=1.6))
    axis_line = np.stack([axis_ground - 0.1 * up, head + 0.05 * up])
    ax.plot(*axis_line.T, color=color, ls="-.", lw=0.9)
    frame = np.stack([rear_axle, seat, head, base, rear_axle])
    ax.plot(*frame.T, color=color, lw=2.0, label=label)
    ax.plot(*np.stack([base, front_axle]).T, color=color, lw=2.0)  # fork offset
    ax.plot(f("xB"), -f("zB"), "o", color=color, ms=6, mfc="white")
    ax.plot(f("xH"), -f("zH"), "s", color=color, ms=4, mfc="white")
    ax.plot([0.0, w], [0.0, 0.0], "v", color=color, ms=5)


def bicycle_side_view(bikes: Any, *, axes: Any | None = None, title: str | None = None) -> tuple[Any, Any]:
    """Bicycles drawn to scale side by side (one panel each, same scale): wheels, the rear frame
    from the rear axle to its mass centre (circle, with rider) and the head, the steer axis
    (dash-dot) meeting the ground a trail c ahead of the front contact, the fork to the front
    axle, and the front frame's mass centre (square). Accepts a bicycle or {label: bicycle}
    (`Benchmark` or `Multibody`). Returns (figure, axes)."""
    import matplotlib.pyplot as plt

    named = {k: as_benchmark(v) for k, v in _named(bikes).items()}
    fig, axes = figure_axes(axes, (3.6 * len(named), 3.2), (1, len(named)), squeeze=False)
    axes = np.ravel(axes)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    extent = max(float(np.asarray(b.w) + np.asarray(b.rF)) + max(0.0, float(np.asarray(b.c))) for b in named.values())
    height = max(max(-float(np.asarray(b.zB)), 2 * float(np.asarray(b.rR))) for b in named.values())
    for k, (ax, (label, b)) in enumerate(zip(axes, named.items())):
        _draw_bicycle(ax, b, colors[k % len(colors)], label)
        ax.axhline(0.0, color="0.3", lw=1.0)
        ax.set_xlim(-0.5, extent + 0.3)
        ax.set_ylim(-0.1, height + 0.35)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.grid(alpha=0.25)
        lam = float(np.asarray(b.lam))
        ax.set_title(
            f"{label}\nw {float(np.asarray(b.w)):.3f} m, c {float(np.asarray(b.c)):.3f} m, "
            f"$\\lambda$ {np.degrees(lam):.1f}°, $r_F$ {float(np.asarray(b.rF)):.3f} m",
            fontsize=8,
        )
    axes[0].set_ylabel("height [m]")
    if title:
        fig.suptitle(title)
    return fig, axes
