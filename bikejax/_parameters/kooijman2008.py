"""The published data of Kooijman, Schwab and Meijaard (2008), "Experimental validation of a
model of an uncontrolled bicycle", Multibody System Dynamics 19, 115-132.

The riderless city bicycle of that experiment (its Table 1, BicycleParameters' "Silver") is
`kooijman2008()`; the matrices the paper prints for it (its Eq. 5), its critical speeds and the
one measured weave eigenvalue it states in numbers are `KOOIJMAN2008`. The 76 measured runs
themselves are only in the paper's Figure 7 (a plot, not a table).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .benchmark import Benchmark, riderless

__all__ = ["KOOIJMAN2008", "Kooijman2008", "kooijman2008"]


class Kooijman2008(NamedTuple):
    """Numbers printed in Kooijman et al. (2008) for their bicycle (SI units).

    - `M`, `C1`, `K0`, `K2`: its Eq. 5, the matrices of M q'' + v C1 q' + (K0 + v^2 K2) q = 0
      with q = (roll, steer) in Meijaard's convention; gravity is inside this K0 (it is
      `g K0` of `canonical`, g = 9.81 m/s^2). Five decimals, as printed.
    - `weave_speed`, `capsize_speed` [m/s]: "about 4.0" and "about 7.9" in the text.
    - `run52_speeds` [m/s]: the forward speed of its run 52 fell from 5.4 to 4.8;
      `run52_weave` [1/s]: the weave eigenvalue fitted to that run, -1.16 + 5.44i (and its conjugate).
    """

    M: np.ndarray
    C1: np.ndarray
    K0: np.ndarray
    K2: np.ndarray
    weave_speed: float
    capsize_speed: float
    run52_speeds: tuple[float, float]
    run52_weave: complex


def _frozen(rows: list[list[float]]) -> np.ndarray:
    array = np.array(rows, dtype=np.float64)
    array.setflags(write=False)
    return array


KOOIJMAN2008 = Kooijman2008(
    M=_frozen([[7.98981, 0.89569], [0.89569, 0.29857]]),
    C1=_frozen([[0.0, 7.17025], [-0.59389, 1.32610]]),
    K0=_frozen([[-109.91168, -13.45745], [-13.45745, -4.82272]]),
    K2=_frozen([[0.0, 11.19798], [0.0, 1.42200]]),
    weave_speed=4.0,
    capsize_speed=7.9,
    run52_speeds=(5.4, 4.8),
    run52_weave=complex(-1.16, 5.44),
)
"""Kooijman et al. (2008): Eq. 5, the critical speeds and run 52 (`Kooijman2008`)."""


def kooijman2008() -> Benchmark:
    """The riderless bicycle of Kooijman, Schwab and Meijaard (2008), Table 1 (BicycleParameters' "Silver").

    The same bicycle as `riderless()` (Pappalardo et al. 2021, Table 9, which reprints it):
    wheelbase 1.010 m, trail 0.190 m, head angle 69 degrees (lam = 21 degrees exactly), g = 9.81.
    Its `canonical` matrices reproduce the paper's Eq. 5 (`KOOIJMAN2008`) to the printed five
    decimals; weave speed 3.986 m/s and capsize 7.896 m/s (the paper: about 4.0 and 7.9).
    """
    return riderless()
