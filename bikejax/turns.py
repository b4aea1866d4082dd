"""Steady turns of the nonlinear bicycle, their stability, and the region of stable turns.

The same names are in `bikejax` itself. Conventions, method and tests: `docs/steady_turns.md`.
"""

from ._turns.eigen import turn_eigenvalues
from ._turns.region import (
    BoundaryCurve,
    TurnComponent,
    TurnCurve,
    TurnMap,
    TurnRegion,
    overall_largest_roll,
    turn_region,
)
from ._turns.steady import SteadyTurn, hands_free_turns, steady_turn, steady_turn_at_speed

__all__ = [
    "BoundaryCurve", "SteadyTurn", "TurnComponent", "TurnCurve", "TurnMap", "TurnRegion", "hands_free_turns",
    "overall_largest_roll", "steady_turn", "steady_turn_at_speed", "turn_eigenvalues", "turn_region",
]  # fmt: skip
