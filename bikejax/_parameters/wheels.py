"""Wheels with toroidal crowns: the part for the `wheels` slot of a `Bicycle` (`docs/tyres.md`).

A toroidal tyre's surface is a tube of radius t (the crown radius) about a circle in the
wheel plane. The wheel radii `R_r`, `R_f` (`rR`, `rF` of a `Benchmark`) stay the distance from
the wheel centre to the contact point when the wheel is upright, so the crown circle's radius
is R - t, and t = 0 is the knife-edge wheel exactly. The contact point lies on the ground
below the crown circle's centre (`bodies.disc_contact_point`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._core.checks import is_traced
from .benchmark import Benchmark, benchmark
from .composed import Bicycle, base_of
from .multibody import Multibody, to_benchmark
from .parameter_set import ParameterSet, Value, parameter_set
from .validity import Validity

__all__ = ["OBD_CROWNS", "ToroidalWheels", "static_loads", "toroidal_benchmark"]


def static_loads(model: Benchmark | Multibody | Bicycle) -> Array:
    """Normal loads (rear, front) [N] of upright straight running: the total weight split
    by the mass centre's position along the wheelbase (the rigid contacts' vertical forces)."""
    base = base_of(model)
    bench = to_benchmark(base) if isinstance(base, Multibody) else base
    masses = (bench.mR, bench.mB, bench.mH, bench.mF)
    front = bench.g * (bench.mB * bench.xB + bench.mH * bench.xH + bench.mF * bench.w) / bench.w
    return jnp.stack([bench.g * sum(masses) - front, front]).astype(jnp.float64)


def _wheel_radii(base: Benchmark | Multibody) -> tuple[Any, Any]:
    """(rear, front) wheel radii [m] of a base."""
    return (base.R_r, base.R_f) if isinstance(base, Multibody) else (base.rR, base.rF)


@parameter_set
class ToroidalWheels(ParameterSet):
    """Toroidal crowns on both wheels (slot `wheels`): `rear` t_R and `front` t_F, the crown
    (transverse) radii [m], >= 0 and smaller than the wheel radii (module docstring).

        bike = bikejax.Bicycle(bikejax.to_multibody(bikejax.benchmark()), wheels=bikejax.ToroidalWheels(0.0115, 0.0125))
        bikejax.linearize(bike)  # the linear model with crowns (M, C1, K0, K2)
    """

    rear: Value
    front: Value

    slot = "wheels"
    units = {"rear": "m", "front": "m"}
    descriptions = {"rear": "rear crown radius t_R", "front": "front crown radius t_F"}
    validity = Validity(positive=(), intervals={}, inertias={}, nonnegative=("rear", "front"))

    def fits(self, base: Benchmark | Multibody) -> Array:
        """Whether each crown radius is smaller than its wheel's radius (traceable; `Bicycle.valid`)."""
        radii = _wheel_radii(base)
        return (jnp.asarray(self.rear) < radii[0]) & (jnp.asarray(self.front) < radii[1])

    def misfit(self, base: Benchmark | Multibody) -> str | None:
        """Why the crowns do not fit the concrete `base` (a crown radius not below its wheel's
        radius), or None; checked when a `Bicycle` is made, skipped for traced values."""
        radii = _wheel_radii(base)
        for name, crown, radius in (("rear", self.rear, radii[0]), ("front", self.front, radii[1])):
            if not is_traced((crown, radius)) and np.any(np.asarray(crown) >= np.asarray(radius)):
                return f"the {name} crown radius must be smaller than its wheel's radius {radius}, got {crown}"
        return None

    def crowns(self) -> Array:
        """(t_R, t_F) [m]: the hook of the nonlinear models (`bikejax/_multibody/composed.py`)."""
        return jnp.stack([jnp.asarray(self.rear, jnp.float64), jnp.asarray(self.front, jnp.float64)])

    def linear_terms(self, system: Any, bicycle: Bicycle) -> Any:
        """The crowns in the linear model, exact (`docs/tyres.md`): each contact point moves
        sideways by t gamma as its wheel cambers by gamma, so its normal load F_z adds the
        potential F_z t gamma^2 / 2, with the cambers gamma_R = roll and gamma_F = roll +
        sin(lam) steer; that is all that changes (M, C1 and K2 stay):

            K0 += (F_zR / g) t_R [[1, 0], [0, 0]] + (F_zF / g) t_F [[1, s], [s, s^2]],  s = sin(lam).
        """
        n = system.coordinates
        K0 = system.K0 + jnp.zeros((n, n)).at[:2, :2].set(_crown_stiffness(base_of(bicycle), self))
        return system._replace(K0=K0)


@jax.jit
def _crown_stiffness(base: Benchmark | Multibody, wheels: ToroidalWheels) -> Array:
    """The crowns' 2 x 2 addition to K0 (`ToroidalWheels.linear_terms`)."""
    lam = base.epsilon if isinstance(base, Multibody) else base.lam
    loads = static_loads(base) / base.g
    s = jnp.sin(jnp.asarray(lam, jnp.float64))
    rear = loads[0] * wheels.rear
    front = loads[1] * wheels.front
    return jnp.stack([jnp.stack([rear + front, front * s]), jnp.stack([front * s, front * s * s])])


OBD_CROWNS: tuple[float, float] = (0.0115, 0.0125)
"""Crown radii (rear, front) [m] of hazelnusse/OBD's toroidal benchmark bicycle."""


def toroidal_benchmark() -> tuple[Benchmark, ToroidalWheels]:
    """The benchmark bicycle (Meijaard et al. 2007) and the crowns of hazelnusse/OBD's toroidal
    benchmark, t_R = 0.0115 m and t_F = 0.0125 m. OBD reads its wheel radii 0.3 and 0.35 m as
    the crown circles' radii; here they stay the outer radii (`docs/tyres.md`)."""
    return benchmark(), ToroidalWheels(rear=OBD_CROWNS[0], front=OBD_CROWNS[1])
