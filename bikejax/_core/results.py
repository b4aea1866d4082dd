"""The status of a run or an optimization: one enumeration, with messages (in the style
of diffrax's `RESULTS`).

`simulate` stores a member's integer value in `Trajectory.status` (an int32 array, one
per run under `jax.vmap`); `optimize` returns the member itself. A member also compares
equal to its name (`RESULTS.converged == "converged"`), so code written against the
former string statuses keeps working.
"""

from __future__ import annotations

import enum
from typing import Any

import jax.numpy as jnp

__all__ = ["RESULTS"]

_MESSAGES = {
    "ok": "the run reached t_final",
    "projection_failed": "the pitch projection did not reach the front contact condition (|h| above tolerance)",
    "fallen": "the bicycle fell: |roll| reached fall_angle",
    "max_steps": "the maximum number of steps was reached before the end (raise max_steps)",
    "event": "a user event occurred and ended the run",
    "non_finite": (
        "a value became NaN or infinite (a run: the state, its derivative, a torque or an event condition; an "
        "optimization: the objective or its gradient)"
    ),
    "step_too_small": "the adaptive step size fell below its minimum (the motion is too violent or singular)",
    "converged": "the gradient norm fell below gtol",
    "stalled": "no step of 2^-30 the proposed one stayed physically valid",
    "invalid_input": "an argument of this run was not finite or out of range (simulate_batch did not run it)",
}


class RESULTS(enum.IntEnum):
    """Status codes; `RESULTS.<name>.message` says what happened.

    Runs (`simulate`): `ok`, `projection_failed`, `fallen`, `max_steps`, `event`,
    `non_finite`, `step_too_small`; `invalid_input` a member of `simulate_batch` with a bad
    argument (not run). Optimizations (`optimize`): `converged`, `max_steps`,
    `stalled`, `non_finite`. `ok` and `converged` are the successful ends.
    """

    ok = 0
    projection_failed = 1
    fallen = 2
    max_steps = 3
    event = 4
    non_finite = 5
    step_too_small = 6
    converged = 7
    stalled = 8
    invalid_input = 9

    @property
    def message(self) -> str:
        return _MESSAGES[self.name]

    @classmethod
    def where(cls, pred: Any, result: RESULTS | Any, otherwise: RESULTS | Any) -> Any:
        """`result` where `pred` holds, else `otherwise` (members or int32 status arrays),
        as an int32 array: traceable, element-wise under `vmap` (diffrax's `RESULTS.where`)."""
        return jnp.where(pred, jnp.int32(int(result)) if isinstance(result, int) else result, otherwise).astype(
            jnp.int32
        )

    @property
    def failed(self) -> bool:
        """True for the ends that are errors (`throw=True` raises on them); `ok`,
        `converged`, `fallen` and a user `event` are answers."""
        return self not in (RESULTS.ok, RESULTS.converged, RESULTS.fallen, RESULTS.event)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, str):
            return self.name == other
        return int.__eq__(self, other)

    def __ne__(self, other: object) -> bool:
        return not self == other

    __hash__ = enum.IntEnum.__hash__

    def __str__(self) -> str:
        return self.name
