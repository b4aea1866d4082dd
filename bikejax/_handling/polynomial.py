"""Real polynomials as ascending coefficient arrays (p[k] multiplies s^k): products, sums,
values with derivatives by Horner's scheme, the positive real roots, and Routh's test.
Fixed sizes throughout, so everything runs under `jit` and `vmap`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array

__all__ = ["add", "hurwitz", "implicit_root", "multiply", "positive_real_roots", "value", "value3"]

ROOT_TOL = 1e-6  # |Im| / |z| below which a companion eigenvalue is a real root


def multiply(a: Array, b: Array) -> Array:
    """The product a b."""
    terms: list[list[Array]] = [[] for _ in range(a.shape[-1] + b.shape[-1] - 1)]
    for i in range(a.shape[-1]):
        for j in range(b.shape[-1]):
            terms[i + j].append(a[i] * b[j])
    return jnp.stack([sum(t[1:], t[0]) for t in terms])


def add(a: Array, b: Array) -> Array:
    """The sum a + b (of any two degrees)."""
    n = max(a.shape[-1], b.shape[-1])
    return jnp.pad(a, (0, n - a.shape[-1])) + jnp.pad(b, (0, n - b.shape[-1]))


def value(p: Array, s: Array) -> Array:
    """p(s) by Horner's scheme (s real or complex, any shape)."""
    out = jnp.zeros_like(s) + p[-1]
    for k in range(p.shape[-1] - 2, -1, -1):
        out = out * s + p[k]
    return out


def value3(p: Array, s: Array) -> tuple[Array, Array, Array]:
    """p(s), p'(s), p''(s) by Horner's scheme."""
    val, first, second = jnp.zeros_like(s) + p[-1], jnp.zeros_like(s), jnp.zeros_like(s)
    for k in range(p.shape[-1] - 2, -1, -1):
        second = second * s + 2 * first
        first = first * s + val
        val = val * s + p[k]
    return val, first, second


def positive_real_roots(h: Array) -> tuple[Array, Array]:
    """(x, valid): the positive real roots of the polynomial h (ascending, exact degree), polished."""
    h = jax.lax.stop_gradient(h)
    n = h.shape[-1] - 1
    monic = h[:-1] / h[-1]
    companion = jnp.zeros((n, n)).at[1:, :-1].set(jnp.eye(n - 1)).at[:, -1].set(-monic)
    z = jnp.linalg.eigvals(companion)
    x = jnp.real(z)
    valid = (jnp.abs(jnp.imag(z)) <= ROOT_TOL * jnp.abs(z)) & (x > 0) & jnp.isfinite(x)
    x = jnp.where(valid, x, 1.0)
    for _ in range(3):
        residual, slope, _ = value3(h, x)
        x = x - jnp.where(slope != 0, residual / jnp.where(slope != 0, slope, 1.0), 0.0)
    residual, slope, _ = value3(h, x)
    scale = value(jnp.abs(h), jnp.abs(x))
    valid &= (jnp.abs(residual) <= 1e-8 * scale) & (slope != 0) & (x > 0)
    return jnp.where(valid, x, 1.0), valid


def implicit_root(h: Array, x0: Array) -> Array:
    """x0 (a root of h, constant) plus one Newton step with h' held: equal to x0 in value, and
    with the tangent -dh / h' of the implicit function theorem."""
    residual, slope, _ = value3(h, x0)
    return x0 - residual / jax.lax.stop_gradient(slope)


def hurwitz(p: Array) -> Array:
    """Whether every root of p (ascending coefficients) has a negative real part (Routh's test)."""
    p = jax.lax.stop_gradient(p)
    a = p[::-1]  # descending
    n = a.shape[-1] - 1
    rows = [a[0::2], a[1::2]]
    width = rows[0].shape[-1]
    rows[1] = jnp.pad(rows[1], (0, width - rows[1].shape[-1]))
    first = [rows[0][0], rows[1][0]]
    for _ in range(n - 1):
        upper, lower = rows[-2], rows[-1]
        pivot = jnp.where(lower[0] != 0, lower[0], 1.0)
        shifted = lambda r: jnp.pad(r[1:], (0, 1))  # noqa: E731
        rows.append((lower[0] * shifted(upper) - upper[0] * shifted(lower)) / pivot)
        first.append(rows[-1][0])
    column = jnp.stack(first) * jnp.sign(a[0])
    return jnp.all(column > 0)
