"""Small dense linear solves in plain XLA operations, with no LAPACK custom call.

On CPU, jaxlib 0.10.2's batched LAPACK calls (the getrf and trsm behind `jnp.linalg.solve`
and `lu_solve`) block a worker of XLA's thread pool while their chunks run on that pool,
and deadlock when as many run at once as the pool has threads: `jax.jit(jax.vmap(
linearize))` hung in 3 of 8 runs at batch 4096 (docs/xla_notes.md). Gauss-Jordan
elimination in `jnp` operations never waits on the pool, at any batch size.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["inverse", "solve"]


def solve(a: Float[Array, "n n"], b: Float[Array, "n k"]) -> Float[Array, "n k"]:
    """x with a x = b (k right-hand sides), by Gauss-Jordan elimination with partial
    pivoting (row swaps). Batch with `jax.vmap`. A singular `a` gives inf or NaN entries, as
    LAPACK does. Cost n^2 (n + k) multiply-adds (an LU solve takes n^3 / 3 + n^2 k; the
    price in `linearize` is measured in docs/xla_notes.md).
    """
    n = a.shape[-1]
    rows = jnp.arange(n)

    def eliminate(k, m):
        # the largest remaining entry of column k becomes the pivot (rows k and p swap)
        p = jnp.argmax(jnp.where(rows >= k, jnp.abs(m[:, k]), -1.0))
        m = m[jnp.where(rows == k, p, jnp.where(rows == p, k, rows))]
        pivot_row = m[k] / m[k, k]
        m = m - jnp.outer(m[:, k], pivot_row)  # clears column k in every row, row k too
        return m.at[k].set(pivot_row)

    return jax.lax.fori_loop(0, n, eliminate, jnp.concatenate([a, b], axis=1))[:, n:]


def inverse(a: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """The inverse of a square matrix (`solve` with the identity)."""
    return solve(a, jnp.eye(a.shape[-1], dtype=a.dtype))
