"""Handling under a rider model: the gains of Hess, Moore and Hubbard (2012) and the handling
quality metric of Moore, Hubbard and Hess (2016).

The same names are in `bikejax` itself. Method: `docs/handling.md`.
"""

from ._handling.quality import (
    LEVELS,
    HandlingQuality,
    handling_bounds,
    handling_level,
    handling_quality,
    peak_hqm,
    worst_peak_hqm,
)
from ._handling.rider import RiderGains, closed_loop_matrix, rider_gains

__all__ = [
    "LEVELS", "HandlingQuality", "RiderGains", "closed_loop_matrix", "handling_bounds", "handling_level",
    "handling_quality", "peak_hqm", "rider_gains", "worst_peak_hqm",
]  # fmt: skip
