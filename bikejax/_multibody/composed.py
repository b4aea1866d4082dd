"""The nonlinear model of a composed bicycle: the base's rig with the parts' terms.

A part acts on the nonlinear model through the hook `steer_terms() -> (inertia,
stiffness, damping)` about the steer axis (`docs/composition.md`): the inertia
[kg m^2] is added to the steer rate's generalized mass (`reduced.Rig.steer_inertia`), and
the torque `-stiffness steer - damping steer_rate` [N m] (Meijaard's signs) to the applied
steer torque; the energy gains `inertia steer_rate^2 / 2 + stiffness steer^2 / 2`. A wheels
part acts through the hook `crowns() -> (t_R, t_F)`, the toroidal crown radii [m]
(`reduced.Rig.crowns`: the contact geometry).

A `LeaningRider` in the rider slot is a body of the equations themselves: its upper body
(`reduced.Upper`, `upper_body`) is the fifth body of the fast core, on its lean joint, with
the lean and its rate appended to the state (`docs/rider.md`).
The tyres part (`Tyres`, slot "tyres") replaces the lateral no-slip conditions: its laws
go into the rig (`reduced.Rig.tyres`, `docs/tyres.md`), beside any of the other parts.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle
from .._parameters.leaning_rider import LeaningRider
from .._parameters.multibody import Multibody, as_multibody, joint_points
from . import reduced as reduced

__all__ = [
    "NONLINEAR_HOOKS",
    "SteerTerms",
    "composed_rig",
    "crowns_of",
    "leaning_rider",
    "nonlinear_base",
    "steer_terms",
    "upper_body",
]

NONLINEAR_HOOKS = ("steer_terms", "crowns")  # a part with one of these acts on the nonlinear model
_FLIP = np.diag([1.0, -1.0, -1.0])  # Meijaard's axes to the multibody's global axes and back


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
            if (
                not held
                and not any(hasattr(part, hook) for hook in NONLINEAR_HOOKS)
                and not isinstance(part, LeaningRider)
            ):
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


def crowns_of(model: Any) -> Array | None:
    """The crown radii (t_R, t_F) [m] of a model's wheels part (None: knife edges)."""
    wheels = model.wheels if isinstance(model, Bicycle) else None
    return None if wheels is None else jnp.asarray(wheels.crowns(), jnp.float64)


def leaning_rider(model: Any) -> LeaningRider | None:
    """The model's `LeaningRider` (None for a bare base or another rider)."""
    rider = model.rider if isinstance(model, Bicycle) else None
    return rider if isinstance(rider, LeaningRider) else None


def upper_body(mb: Multibody, rider: LeaningRider) -> reduced.Upper:
    """A `LeaningRider` on the base `mb` as the fast core's fifth body: its inertia in the
    global axes (Meijaard's y and z flipped), the hinge (0, 0, -axis_z) from the rear axle
    and its mass centre (x, 0, -z) from the hinge, at the reference configuration."""
    f64 = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    xx, yy, zz, xz = (f64(a) for a in (rider.Ixx, rider.Iyy, rider.Izz, rider.Ixz))
    zero = jnp.zeros_like(xx + yy + zz + xz)
    meijaard = jnp.stack([jnp.stack([xx, zero, xz]), jnp.stack([zero, yy, zero]), jnp.stack([xz, zero, zz])])
    hinge = jnp.stack([0.0, 0.0, -f64(rider.axis_z)])
    return reduced.Upper(
        mass=f64(rider.mass),
        inertia=jnp.asarray(_FLIP) @ meijaard @ jnp.asarray(_FLIP),
        axle_to_hinge=hinge - joint_points(mb)[0],
        hinge_to_centre=jnp.stack([f64(rider.x), 0.0, -f64(rider.z)]) - hinge,
        stiffness=f64(rider.stiffness),
        damping=f64(rider.damping),
    )


def composed_rig(model: Any) -> reduced.Rig:
    """The `reduced.Rig` of a model whose base is a `Multibody`, with the parts' steer
    inertia, the wheels' crowns, a leaning rider's upper body and its tyres part's laws."""
    base = model.base if isinstance(model, Bicycle) else model
    if not isinstance(base, Multibody):
        raise TypeError(f"composed_rig: the base must be a Multibody (nonlinear_base), got {type(base).__name__}")
    r = reduced.rig(base, crowns_of(model))
    tyres = model.tyres if isinstance(model, Bicycle) else None
    r = r if tyres is None else r._replace(tyres=tyres)
    terms = steer_terms(model)
    r = r if terms is None else r._replace(steer_inertia=terms.inertia)
    rider = leaning_rider(model)
    return r if rider is None else r._replace(upper=upper_body(base, rider))
