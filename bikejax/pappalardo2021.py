"""The published data of Pappalardo, Lettieri, Guida (2021), "A general multibody
approach for the linear and nonlinear stability analysis of bicycle systems. Part II".

Named after the paper, as BicycleParameters names its parameter sets after their
publications. Its parameter tables (Tables 8 and 9, Meijaard et al. 2007 and Kooijman
2008) are `bikejax.benchmark()` and `bikejax.riderless()`; its Table 4 is
`bikejax.to_multibody(bikejax.benchmark())` (with the paper's fork-offset typo corrected,
see `docs/multibody.md`).

- `TABLE7`: the stability influence index of 28 parameters (Multibody names), Table 7.
- `TABLE7_CLASSES`: the class Table 7 ticks for each parameter.
- `FIGURE_STUDIES`: the six high-influence parameters (Eq. 56) and their three values in
  Figures 10-15.
- `KAPPA`: the scale factors of `bikejax.influence_index` (0.5 ... 1.5 in steps of 0.01;
  the paper does not state its range).
- `classify(index)`: the paper's classes (Section 3.4).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["FIGURE_STUDIES", "KAPPA", "TABLE7", "TABLE7_CLASSES", "classify"]

TABLE7: dict[str, float] = {
    "R_r": 0.1327, "R_f": 0.9424, "W_b": 0.4979, "H_f": 0.7659, "beta": 0.2167, "epsilon": 0.8712,
    "x_G2": 0.7527, "z_G2": 0.3320, "x_G3": 0.2644, "z_G3": 0.2657,
    "m_1": 0.0281, "m_2": 0.5039, "m_3": 0.2536, "m_4": 0.3224,
    "I_xx1": 0.0056, "I_yy1": 0.0056, "I_zz1": 0.2150,
    "I_xx2": 0.3627, "I_yy2": 0.3439, "I_zz2": 0.0, "I_xy2": 0.4056,
    "I_xx3": 0.0225, "I_yy3": 0.0056, "I_zz3": 0.0, "I_xy3": 0.0112,
    "I_xx4": 0.3568, "I_yy4": 0.3568, "I_zz4": 0.7117,
}  # fmt: skip
"""Pappalardo et al. 2021, Table 7: the stability influence index of 28 parameters."""

FIGURE_STUDIES: dict[str, tuple[float, float, float]] = {
    "R_f": (0.30, 0.35, 0.45),
    "epsilon": (0.157, 0.314, 0.628),
    "H_f": (0.0160, 0.0321, 0.0641),
    "x_G2": (0.15, 0.30, 0.45),
    "I_zz4": (0.224, 0.28, 0.42),
    "m_2": (75.0, 85.0, 95.0),
}
"""The six high-influence parameters (Pappalardo et al. 2021, Eq. 56, in its order) and
the three values of each in its Figures 10-15 (SI units; the middle value is the
benchmark's)."""

KAPPA: np.ndarray = np.linspace(0.5, 1.5, 101)
"""The default scale factors of `influence_index`: 0.5 ... 1.5 in steps of 0.01."""
KAPPA.setflags(write=False)


def classify(index: ArrayLike) -> tuple[str, ...]:
    """Influence classes of Pappalardo et al. 2021, Section 3.4: "low" (s_e <= 0.3),
    "medium" (0.3 < s_e < 0.5), "high" (s_e >= 0.5); "n/a" where the index is NaN."""
    values = np.atleast_1d(np.asarray(index, dtype=float))
    return tuple(
        "n/a" if not np.isfinite(s) else "low" if s <= 0.3 else "medium" if s < 0.5 else "high" for s in values
    )


TABLE7_CLASSES: dict[str, str] = dict(zip(TABLE7, classify(list(TABLE7.values())))) | {"m_3": "medium"}
"""The class Table 7 ticks for each parameter: its thresholds, except m_3, ticked
"medium" at s_e = 0.2536 (low by the thresholds)."""
