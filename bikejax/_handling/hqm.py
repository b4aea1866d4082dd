"""The handling quality metric's frequency response and its peak over frequency (Moore,
Hubbard, Hess 2016; method: docs/handling.md).

With the rider's roll loop closed, |HQM(j omega)| = |F(j omega)| |gain U(j omega) / P(j omega)|,
F = 400 / (s^2 + 40 s + 400) the metric's filter, U and P the loop's numerator and
characteristic polynomials (ascending coefficients, `polynomial`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .polynomial import value, value3

__all__ = ["HQM_FILTER", "hqm_log", "hqm_response", "peak_frequency"]

HQM_FILTER = 20.0  # [rad/s]: the 400 / (s^2 + 40 s + 400) filter of the metric (a double pole at 20)
GRID = np.concatenate([np.zeros(1), np.geomspace(1e-2, 2e2, 127)])  # seeds of the peak search [rad/s]
PEAK_STEPS = 24  # safeguarded Newton steps of the peak search
PEAKS = 3  # local maxima of the grid refined


def hqm_log(U: Array, P: Array, w: Array) -> tuple[Array, Array, Array]:
    """log|U / (F P)|^2 (F the metric's filter) at j w and its first two derivatives in w."""
    F = jnp.array([HQM_FILTER**2, 2 * HQM_FILTER, 1.0])
    s = 1j * w
    value, first, second = jnp.zeros_like(w), jnp.zeros_like(w), jnp.zeros_like(w)
    for poly, sign in ((U, 1.0), (F, -1.0), (P, -1.0)):
        p0, p1, p2 = value3(poly.astype(jnp.complex128), s)
        r1 = p1 / p0
        value += sign * 2 * jnp.log(jnp.abs(p0))
        first += sign * 2 * jnp.real(1j * r1)
        second += sign * 2 * jnp.real(r1 * r1 - p2 / p0)
    return value, first, second


def hqm_response(gain: Array, U: Array, P: Array, omega: Array) -> Array:
    """|HQM(j omega)| = |400 / ((j w)^2 + 40 j w + 400)| |gain U(j w) / P(j w)| at the
    frequencies `omega` [rad/s] (the rider model's gain is k_delta w_nm^2, reference file)."""
    s = 1j * omega
    filt = HQM_FILTER**2 / (s * s + 2 * HQM_FILTER * s + HQM_FILTER**2)
    return jnp.abs(filt * gain * value(U.astype(jnp.complex128), s) / value(P.astype(jnp.complex128), s))


def peak_frequency(U: Array, P: Array) -> Array:
    """The frequency [rad/s] of the largest |HQM| over omega >= 0: the `PEAKS` best local maxima
    of `GRID` (an optimum often has peaks of nearly equal height) each refined by safeguarded
    Newton on the derivative of log|HQM|^2 inside the bracket of its grid neighbours (bisection
    where a Newton step leaves the bracket or the curvature is not negative); the best of them."""
    U, P = jax.lax.stop_gradient(U), jax.lax.stop_gradient(P)
    seeds = jnp.asarray(GRID)  # a NumPy constant at import (no backend started), indexed by traced values here
    values, _, _ = hqm_log(U, P, seeds)
    values = jnp.where(jnp.isfinite(values), values, -jnp.inf)
    padded = jnp.concatenate([values[1:2], values, jnp.full(1, -jnp.inf)])  # |HQM| is even in omega
    local = (values >= padded[:-2]) & (values >= padded[2:])
    _, index = jax.lax.top_k(jnp.where(local, values, -jnp.inf), PEAKS)
    last = GRID.shape[0] - 1

    def refine(i):
        lo, hi = seeds[jnp.maximum(i - 1, 0)], seeds[jnp.minimum(i + 1, last)]

        def step(_, bracket):
            lo, hi, x = bracket
            _, first, second = hqm_log(U, P, x)
            lo, hi = jnp.where(first > 0, x, lo), jnp.where(first > 0, hi, x)
            newton = x - first / jnp.where(second < 0, second, -1.0)
            inside = (second < 0) & (newton > lo) & (newton < hi)
            return lo, hi, jnp.where(inside, newton, 0.5 * (lo + hi))

        return jax.lax.fori_loop(0, PEAK_STEPS, step, (lo, hi, seeds[i]))[2]

    x = jax.vmap(refine)(index)
    refined, _, _ = hqm_log(U, P, x)
    return x[jnp.argmax(jnp.where(jnp.isfinite(refined), refined, -jnp.inf))]
