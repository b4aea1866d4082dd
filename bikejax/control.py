"""Control of the bicycle: the linear-quadratic regulator, lost controllability and
observability, controllers as parts of a composed bicycle (`Bicycle(bike,
controller=...)`): full-state feedback, balance assist, LQR and the rider model.

The same names are in `bikejax` itself. Method: `docs/control.md`.
"""

from ._control.controllability import SENSORS, Controllability, controllability, observability
from ._control.controllers import GAIN_NAMES, LQR, BalanceAssist, RiderController, SmoothStep, StateFeedback
from ._control.design import closed_loop_cost
from ._control.riccati import INPUTS, LQRResult, lqr

__all__ = [
    "GAIN_NAMES", "INPUTS", "LQR", "SENSORS", "BalanceAssist", "Controllability", "LQRResult", "RiderController",
    "SmoothStep", "StateFeedback",
    "closed_loop_cost", "controllability", "lqr", "observability",
]  # fmt: skip
