"""The linear model of any composed bicycle, in second-order and state-space form.

Second order, about steady straight running at speed v [m/s]:

    M q'' + (C0 + v C1) q' + (K + g K0 + v^2 K2) q = F u,

with q = (roll, steer[, rider lean, ...]) [rad] (Meijaard 2007 conventions: positive
right) and the inputs u = (roll torque, steer torque[, lean torque]) [N m]. For the
Whipple bicycle C0 = K = 0 and F = I (Pappalardo et al. 2021, Eq. 79; Meijaard 2007,
Eq. 2). Parts add their terms through `linear_terms` (passive arms add I_a, c and k to
the steer row; a leaning rider adds a coordinate and an input), in `SLOTS` order.

State space: x = (q, q') and `x' = A x + B u`; a part may change it further through
`state_space_terms` (added states such as relaxed tyre forces, or a controller closing
the loop: `docs/composition.md`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._core.precision import as_float64
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, as_bicycle
from .._parameters.multibody import Multibody, to_benchmark
from .canonical import canonical

__all__ = ["LinearSystem", "linear_system", "state_space"]

Model = Benchmark | Multibody | Bicycle


class LinearSystem(NamedTuple):
    """The matrices of `M q'' + (C0 + v C1) q' + (K + g K0 + v^2 K2) q = F u` (module
    docstring): n x n each, F n x m; g [m/s^2]. Leading batch axes broadcast."""

    M: Float[Array, "*batch n n"]
    C0: Float[Array, "*batch n n"]
    C1: Float[Array, "*batch n n"]
    K: Float[Array, "*batch n n"]
    K0: Float[Array, "*batch n n"]
    K2: Float[Array, "*batch n n"]
    F: Float[Array, "*batch n m"]
    g: Float[Array, "*batch"]

    @property
    def coordinates(self) -> int:
        return self.M.shape[-1]

    @property
    def inputs(self) -> int:
        return self.F.shape[-1]


def _whipple(base: Benchmark | Multibody) -> LinearSystem:
    bench = to_benchmark(base) if isinstance(base, Multibody) else base
    M, C1, K0, K2 = canonical(bench)
    zero = jnp.zeros_like(M)
    eye = jnp.broadcast_to(jnp.eye(2), M.shape)
    return LinearSystem(M, zero, C1, zero, K0, K2, eye, jnp.asarray(bench.g, jnp.float64))


def _unsupported(part: Any, what: str) -> NotImplementedError:
    name = type(part).__name__
    return NotImplementedError(f"{what}: the {part.slot} part {name} does not support the linear model yet")


def linear_system(model: Model) -> LinearSystem:
    """The second-order linear model of a bicycle and its parts (module docstring).

    The base's matrices are the closed form (`canonical`; a `Multibody` through its exact
    conversion); each part in `SLOTS` order adds its `linear_terms(system, bicycle)` (the
    bicycle for the base's geometry a part's terms depend on). Parts that act only
    on the first-order form (`state_space_terms`) are skipped here.
    """
    model = as_float64(model, "linear_system: model")
    bike = as_bicycle(model)
    system = _whipple(bike.base)
    for part in bike.parts().values():
        if hasattr(part, "linear_terms"):
            system = part.linear_terms(system, bike)
        elif not hasattr(part, "state_space_terms"):
            raise _unsupported(part, "linear_system")
    return system


def state_space(model: Model, speed: ArrayLike) -> tuple[Float[Array, "*batch N N"], Float[Array, "*batch N m"]]:
    """(A, B) of `x' = A x + B u` at `speed` [m/s], x = (q, q') and then any states a part
    adds, u = (roll torque, steer torque[, lean torque]) [N m] (module docstring)."""
    model, speed = as_float64((model, speed), "state_space: model, speed")
    bike = as_bicycle(model)
    system = linear_system(bike)
    v = jnp.asarray(speed, jnp.float64)
    n = system.coordinates
    w = v[..., None, None]
    stiffness = system.K + system.g[..., None, None] * system.K0 + w * w * system.K2
    damping = system.C0 + w * system.C1
    M = jnp.broadcast_to(system.M, jnp.broadcast_shapes(system.M.shape, stiffness.shape))
    Minv_K = jnp.linalg.solve(M, jnp.broadcast_to(stiffness, M.shape))
    Minv_C = jnp.linalg.solve(M, jnp.broadcast_to(damping, M.shape))
    F = jnp.broadcast_to(system.F, (*M.shape[:-1], system.inputs))
    Minv_F = jnp.linalg.solve(M, F)
    zero, eye = jnp.zeros_like(M), jnp.broadcast_to(jnp.eye(n), M.shape)
    A = jnp.concatenate([jnp.concatenate([zero, eye], -1), jnp.concatenate([-Minv_K, -Minv_C], -1)], -2)
    B = jnp.concatenate([jnp.zeros_like(F), Minv_F], -2)
    for part in bike.parts().values():
        if hasattr(part, "state_space_terms"):
            A, B = part.state_space_terms(bike, v, A, B)
    return A, B
