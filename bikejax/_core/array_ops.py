"""The array backend of the vector ops: 3-vectors and 3x3 matrices as (3,) and (3, 3) arrays.

The same names and signatures as `tuple_ops` (see there and `docs/equations_of_motion.md`).
Every op broadcasts over leading axes, so a collection is a stacked array and `each` applies
its function once to the stacks (the four bodies are one operation). Each op is element-wise
products and a sum (no `dot_general` on (3,) arrays, each a kernel of its own); the cross
product is its six products written out, and the small solves are Cramer's rule
(`tuple_ops.solve`: the rows are scalars in both backends, no LAPACK call). A graph written
with these has a few times fewer operations than with tuples and XLA compiles its reverse
pass in seconds; `docs/equations_of_motion.md` gives the measured choices. Constants are
NumPy arrays (no device allocation at import).
"""

from __future__ import annotations

import functools
import operator
from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .rotations import axis_rotation as axis_rotation
from .rotations import rot_x as rot_x
from .rotations import rot_y as rot_y
from .rotations import rot_z as rot_z
from .tuple_ops import solve as solve  # rows of scalars in both backends: Cramer's rule

ZERO = np.zeros(3)
EZ = np.array([0.0, 0.0, 1.0])


def vec(array: ArrayLike) -> Array:
    """A vector from a (3,) array (the identity, for the interface of `tuple_ops.vec`)."""
    return jnp.asarray(array)


def mat(array: ArrayLike) -> Array:
    """A matrix from a (3, 3) array (the identity, for the interface of `tuple_ops.mat`)."""
    return jnp.asarray(array)


def add(*vectors: Array) -> Array:
    return functools.reduce(operator.add, vectors)


def sub(a: Array, b: Array) -> Array:
    return a - b


def scale(s: Array, a: Array) -> Array:
    """`s a`; a collection of scalars scales a collection of vectors item by item."""
    return s * a if np.ndim(s) == 0 else jnp.expand_dims(s, -1) * a


def dot(a: Array, b: Array) -> Array:
    return jnp.sum(a * b, axis=-1)


def cross(a: ArrayLike, b: ArrayLike) -> Array:
    """`a x b`, its six products written out (a Levi-Civita contraction ran twice as slowly
    under `vmap`: `docs/equations_of_motion.md`)."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return jnp.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def column(m: Array, j: int) -> Array:
    return m[..., :, j]


def transpose(m: Array) -> Array:
    return jnp.swapaxes(m, -1, -2)


def matvec(m: Array, v: Array) -> Array:
    return jnp.sum(m * v[..., None, :], axis=-1)


def matmul(a: Array, b: Array) -> Array:
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def congruence(r: Array, j: Array) -> Array:
    """`r j r^T` (an inertia tensor rotated by r)."""
    return matmul(matmul(r, j), transpose(r))


def weighted_sum(weights: tuple[ArrayLike, ...], vectors: list[ArrayLike]) -> Array:
    """sum w v over the weights and vectors (or collections of vectors), one contraction."""
    stacked = jnp.stack(vectors)
    w = jnp.stack(jnp.broadcast_arrays(*weights)).reshape((-1,) + (1,) * (stacked.ndim - 1))
    return jnp.sum(w * stacked, axis=0)


def collect(items: Any) -> Array:
    """A collection (here an (n, 3) or (n, 3, 3) array) of vectors or matrices, indexed as
    `collection[i]`."""
    return jnp.stack(list(items))


def scalars(array: ArrayLike) -> Array:
    """A collection of scalars from a (n,) array (the identity)."""
    return jnp.asarray(array)


def mats(array: ArrayLike) -> Array:
    """A collection of matrices from a (n, 3, 3) array (the identity)."""
    return jnp.asarray(array)


def each(f: Any, *collections: Array) -> Any:
    """`f` item by item over collections of the same length: `f` itself, applied to the
    stacked arrays once (every op here broadcasts over leading axes)."""
    return f(*collections)


def total(collection: Array) -> Array:
    """The sum of a collection of scalars."""
    return jnp.sum(collection, axis=0)


combine = weighted_sum  # weighted sums of collections: the same contraction
