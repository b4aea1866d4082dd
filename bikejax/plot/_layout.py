"""The figure and axes every plot draws on: the caller's, or a new figure."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["figure_axes"]


def figure_axes(axes: Any, figsize: tuple[float, float], shape: tuple[int, int] | None = None, **options) -> tuple:
    """(figure, axes): the given `axes` (one, or an array or sequence) and their figure, or,
    where `axes` is None, a new constrained-layout figure of `figsize` [in] with one axes
    or a `shape` (rows, columns) grid (`options` go to `plt.subplots`)."""
    if axes is not None:
        first = np.ravel(axes)[0] if isinstance(axes, (list, tuple, np.ndarray)) else axes
        return first.figure, axes
    import matplotlib.pyplot as plt

    return plt.subplots(*(shape or ()), figsize=figsize, layout="constrained", **options)
