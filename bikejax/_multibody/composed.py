"""The nonlinear model of a composed bicycle: the base's rig with the parts' terms.

A part acts on the nonlinear model through the hook `steer_terms() -> (inertia,
stiffness, damping)` about the steer axis (`docs/composition.md`): the inertia
[kg m^2] is added to the steer rate's generalized mass (`reduced.Rig.steer_inertia`), and
the torque `-stiffness steer - damping steer_rate` [N m] (Meijaard's signs) to the applied
steer torque; the energy gains `inertia steer_rate^2 / 2 + stiffness steer^2 / 2`.
The tyres part (`Tyres`, slot "tyres") replaces the lateral no-slip conditions: its laws
go into the rig (`reduced.Rig.tyres`, `docs/tyres.md`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
from jaxtyping import Array

from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle
from .._parameters.multibody import Multibody, as_multibody
from . import reduced as reduced

__all__ = ["SteerTerms", "composed_rig", "nonlinear_base", "steer_terms"]


class SteerTerms(NamedTuple):
    """The parts' inertia [kg m^2], stiffness [N m/rad] and damping [N m s/rad] about the
    steer axis, summed over the parts (module docstring)."""

    inertia: Array
    stiffness: Array
    damping: Array

    def torque(self, steer: Array, steer_rate: Array) -> Array:
        """The parts' steer torque [N m]: -stiffness steer - damping steer_rate."""
        return -self.stiffness * steer - self.damping * steer_rate

    def energy(self, steer: Array, steer_rate: Array) -> Array:
        """Their kinetic and potential energy [J]."""
        return 0.5 * self.inertia * steer_rate**2 + 0.5 * self.stiffness * steer**2


def nonlinear_base(caller: str, model: Benchmark | Multibody | Bicycle, *, slip: bool = False) -> Multibody:
    """The base of a model as a `Multibody`; NotImplementedError naming a part that has no
    nonlinear hook (a controller is the integrator's: `_simulate/integrate.py::controller_of`;
    the tyres part is the rig's, `composed_rig`, accepted where the caller runs it: `slip`)."""
    if isinstance(model, Bicycle):
        for slot, part in model.parts().items():
            held = slot == "controller" or (slip and slot == "tyres")
            if not held and not hasattr(part, "steer_terms"):
                raise NotImplementedError(
                    f"{caller}: the {part.slot} part {type(part).__name__} does not support the nonlinear model yet"
                )
        return as_multibody(model.base)
    return as_multibody(model)


def steer_terms(model: Any) -> SteerTerms | None:
    """The parts' `SteerTerms` (None for a bare base or a `Bicycle` without such parts)."""
    if not isinstance(model, Bicycle):
        return None
    parts = [part for part in model.parts().values() if hasattr(part, "steer_terms")]
    terms = [SteerTerms(*(jnp.asarray(x, jnp.float64) for x in part.steer_terms())) for part in parts]
    if not terms:
        return None
    return SteerTerms(*(sum(column[1:], column[0]) for column in zip(*terms)))


def composed_rig(model: Any) -> reduced.Rig:
    """The `reduced.Rig` of a model whose base is a `Multibody`, with the parts' steer
    inertia and its tyres part's laws."""
    base = model.base if isinstance(model, Bicycle) else model
    if not isinstance(base, Multibody):
        raise TypeError(f"composed_rig: the base must be a Multibody (nonlinear_base), got {type(base).__name__}")
    r = reduced.rig(base)
    tyres = model.tyres if isinstance(model, Bicycle) else None
    r = r if tyres is None else r._replace(tyres=tyres)
    terms = steer_terms(model)
    return r if terms is None else r._replace(steer_inertia=terms.inertia)
