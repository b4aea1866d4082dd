"""Passive arms: the rider's arms on the handlebar as a torsional spring, damper and inertia
about the steer axis, acting between the rear frame and the handlebar (a part for the
`arms` slot of a `Bicycle`).

The arms apply the steer torque `-k steer - c steer_rate` [N m] (Meijaard's conventions:
steer positive to the right) and add the inertia I_a to the steer rate's generalized mass.
Linear model: `I_a s^2 + c s + k` on the steer row (`linear_terms`). Measured values:
`PassiveArms.literature(name)` and `docs/arms.md`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import jax.numpy as jnp

from .parameter_set import ParameterSet, Value, parameter_set
from .validity import InvalidParameterError, Validity

__all__ = ["LITERATURE_ARMS", "PassiveArms"]

LITERATURE_ARMS: Mapping[str, tuple[float, float, float]] = {
    "pick_cole_relaxed": (3.2, 0.72, 0.0),
    "bulsink": (5.0, 0.9, 0.0),
    "pick_cole_tense": (59.4, 1.81, 0.0),
}
"""Measured passive arm properties (stiffness [N m/rad], damping [N m s/rad], inertia
[kg m^2]) by source: Pick and Cole's relaxed and tense riders, and Bulsink's; none gives an
inertia, so it is 0 (`docs/arms.md`)."""


@parameter_set
class PassiveArms(ParameterSet):
    """The rider's passive arms (module docstring): `PassiveArms(stiffness=k, damping=c,
    inertia=I_a)`, each finite and >= 0; zero everywhere is the rigid rider without arms."""

    slot: ClassVar[str] = "arms"
    stiffness: Value
    damping: Value
    inertia: Value

    units: ClassVar[Mapping[str, str]] = {"stiffness": "N m/rad", "damping": "N m s/rad", "inertia": "kg m^2"}
    descriptions: ClassVar[Mapping[str, str]] = {
        "stiffness": "torsional stiffness of the arms about the steer axis",
        "damping": "torsional damping of the arms about the steer axis",
        "inertia": "the arms' moment of inertia about the steer axis, added to the front frame's",
    }
    validity: ClassVar[Validity] = Validity(
        positive=(), intervals={}, inertias={}, nonnegative=("stiffness", "damping", "inertia")
    )

    @classmethod
    def literature(cls, name: str) -> PassiveArms:
        """The arms measured by a source: one of `LITERATURE_ARMS` ("pick_cole_relaxed",
        "bulsink", "pick_cole_tense")."""
        if name not in LITERATURE_ARMS:
            raise InvalidParameterError(
                f"PassiveArms.literature: name must be one of {', '.join(LITERATURE_ARMS)}, got {name!r}"
            )
        k, c, inertia = LITERATURE_ARMS[name]
        return cls(stiffness=k, damping=c, inertia=inertia)

    def linear_terms(self, system: Any, bicycle: Any) -> Any:
        """`system` (a `LinearSystem`) with I_a, c and k added to M, C0 and K on the steer
        row and column (index 1)."""
        steer = jnp.zeros(system.M.shape[-2:], jnp.float64).at[1, 1].set(1.0)

        def add(matrix: Any, value: Value) -> Any:
            return matrix + jnp.asarray(value, jnp.float64)[..., None, None] * steer

        return system._replace(
            M=add(system.M, self.inertia), C0=add(system.C0, self.damping), K=add(system.K, self.stiffness)
        )

    def steer_terms(self) -> tuple[Value, Value, Value]:
        """(inertia, stiffness, damping) about the steer axis, for the nonlinear models
        (`bikejax/_multibody/composed.py`)."""
        return self.inertia, self.stiffness, self.damping
