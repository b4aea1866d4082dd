"""Real polynomials of fixed degree bound, batched: their coefficients from values on a circle
(the discrete Fourier transform, exact up to rounding and perfectly conditioned) and all their
roots at once (Aberth-Ehrlich iteration, plain XLA, no LAPACK call). Coefficients are held
lowest power first. Method: `docs/linear_stability.md`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex, Float

__all__ = ["circle", "evaluate", "from_circle", "roots"]

_NEGLIGIBLE = 1e-12  # a leading coefficient below this fraction of the largest is zero (the degree drops)
_TOLERANCE = 1e-14  # Aberth stops when every correction is below this fraction of its root (or of 1)
_ITERATIONS = 200  # at most; from the enclosing circle the roots converge in 10 to 30 steps


def circle(degree: int) -> np.ndarray:
    """The degree + 1 roots of unity, the nodes of `from_circle`."""
    return np.exp(2j * np.pi * np.arange(degree + 1) / (degree + 1))


def from_circle(values: Complex[Array, "*batch m"]) -> Float[Array, "*batch m"]:
    """The real coefficients (lowest power first) of the polynomial of degree below m that
    takes `values` at the m nodes `circle(m - 1)` (the inverse discrete Fourier transform)."""
    m = values.shape[-1]
    inverse = np.exp(-2j * np.pi * np.outer(np.arange(m), np.arange(m)) / m) / m
    return jnp.real(values @ inverse.T)


def evaluate(coefficients: Array, x: Array) -> Array:
    """sum_k coefficients[..., k] x^k (Horner; `x` broadcasts against the leading axes)."""
    value = jnp.zeros_like(x * coefficients[..., -1])
    for k in range(coefficients.shape[-1] - 1, -1, -1):
        value = value * x + coefficients[..., k]
    return value


def roots(coefficients: Float[Array, " d1"]) -> Complex[Array, " d"]:
    """All the roots of one real polynomial of degree at most d (d + 1 coefficients, lowest
    first), in d slots: a polynomial of lower degree k (its leading coefficients zero, or
    below 1e-12 of the largest) fills k slots and leaves the others NaN. Not differentiable
    (held constant); a root's derivative is the implicit function theorem's, taken by the
    caller. Aberth-Ehrlich from a circle: each slot takes the Newton step of p divided by
    the others' repulsion, until every step is at rounding.
    """
    c = jax.lax.stop_gradient(coefficients)
    d = c.shape[-1] - 1
    k = jnp.arange(d + 1)
    large = jnp.abs(c) > _NEGLIGIBLE * jnp.max(jnp.abs(c))
    degree = jnp.max(jnp.where(large, k, 0))
    c = jnp.where(k <= degree, c, 0.0) / jnp.where(large, c, 1.0)[degree]  # monic
    active = jnp.arange(d) < degree
    slope = c[1:] * k[1:]
    # start on a circle enclosing every root (|z| <= 2 max_k |c_k|^(1 / (degree - k)), Fujiwara), off the real axis
    lower = k < degree
    bound = jnp.max(jnp.where(lower, jnp.abs(c) ** (1.0 / jnp.where(lower, degree - k, 1)), 0.0))
    radius = jnp.where(bound > 0, bound, 1.0)
    start = radius * jnp.exp(1j * (2 * np.pi * np.arange(d) / d + 0.4))
    others = ~np.eye(d, dtype=bool)

    def step(state: tuple[Array, Array, Array]) -> tuple[Array, Array, Array]:
        z, _, count = state
        ratio = evaluate(c, z) / evaluate(slope, z)
        gaps = z[:, None] - z[None, :]
        pair = others & active[None, :]
        repulsion = jnp.sum(jnp.where(pair, 1.0 / jnp.where(pair, gaps, 1.0), 0.0), axis=1)
        correction = ratio / (1.0 - ratio * repulsion)
        correction = jnp.where(active & jnp.isfinite(correction), correction, 0.0)
        done = jnp.all(jnp.abs(correction) <= _TOLERANCE * jnp.maximum(jnp.abs(z), 1.0))
        return z - correction, done, count + 1

    def going(state: tuple[Array, Array, Array]) -> Array:
        return ~state[1] & (state[2] < _ITERATIONS)

    z, _, _ = jax.lax.while_loop(going, step, (start, jnp.array(False), jnp.array(0)))
    return jnp.where(active, z, jnp.nan)
