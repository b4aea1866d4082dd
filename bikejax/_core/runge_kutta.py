"""Explicit Runge-Kutta steps: the stages, the propagated solution, the embedded error norm,
the dense output, and a fixed-step scan that saves every k-th step (method:
`docs/integrator.md`). One stepping code for every integrator of the package: the
multibody runs (`bikejax/_simulate/`) and the linear model's (`bikejax/_linear/simulate.py`).

Everything here acts on a state array `y` (n,) and a right-hand side `f(t, y) -> (n,)`,
and runs under `jit`, `vmap` and forward-mode differentiation. The stages are one
`lax.scan` over the rows of the tableau, so the right-hand side is traced (and compiled)
once per method, whatever its number of stages.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .tableaus import Tableau

__all__ = ["RHS", "error_norm", "fixed_scan", "interpolate", "rk_stages", "step_end"]

RHS = Callable[[Array, Array], Array]


def _combine(weights: Array, k: Array) -> Array:
    """sum_i weights_i k_i, as a fused multiply-add (a tiny `dot` is slow under vmap on the CPU)."""
    return jnp.sum(weights[:, None] * k, axis=0)


def rk_stages(rhs: RHS, tableau: Tableau, t: Array, y: Array, h: Array) -> Array:
    """The stage derivatives k (s, n) of one step of size h from (t, y)."""
    a, c = jnp.asarray(tableau.a), jnp.asarray(tableau.c)

    def stage(k, row):
        i, a_i, c_i = row
        k_i = rhs(t + c_i * h, y + h * _combine(a_i, k))
        return k.at[i].set(k_i), None

    k0 = jnp.zeros((len(tableau.c), y.shape[0]), y.dtype)
    k, _ = jax.lax.scan(stage, k0, (jnp.arange(len(tableau.c)), a, c))
    return k


def step_end(tableau: Tableau, y: Array, h: Array, k: Array) -> Array:
    """The propagated solution y0 + h sum b_i k_i."""
    return y + h * _combine(jnp.asarray(tableau.b), k)


def error_norm(tableau: Tableau, y0: Array, y1: Array, h: Array, k: Array, rtol: Array, atol: Array) -> Array:
    """The scaled local error (accept the step when <= 1): the RMS norm of the error
    estimate over `atol + rtol max(|y0|, |y1|)` (Hairer et al., *Solving ODEs I*, II.4);
    for DOP853 Hairer's blend of its fifth- and third-order estimates (II.10). NaN or inf
    anywhere gives inf (a rejected step)."""
    scale = atol + rtol * jnp.maximum(jnp.abs(y0), jnp.abs(y1))
    err = h * _combine(jnp.asarray(tableau.e), k) / scale
    if tableau.e3 is None:
        norm = jnp.sqrt(jnp.mean(err**2))
    else:
        err3 = h * _combine(jnp.asarray(tableau.e3), k) / scale
        e5, e3 = jnp.sum(err**2), jnp.sum(err3**2)
        denominator = e5 + 0.01 * e3
        safe = jnp.where(denominator > 0, denominator, 1.0)
        norm = jnp.where(denominator > 0, e5 / jnp.sqrt(safe * y0.shape[0]), 0.0)
    finite = jnp.isfinite(norm) & jnp.all(jnp.isfinite(y1))
    return jnp.where(finite, norm, jnp.inf)


def interpolate(tableau: Tableau, y0: Array, h: Array, k: Array, theta: Array) -> Array:
    """The dense output y(t0 + theta h), 0 <= theta <= 1, of a step (`Tableau.p`): the
    polynomial's coefficients (degree, n) by one contraction of the stages (independent
    of theta: under `vmap` over save times it is done once), then Horner's rule in theta."""
    d = jnp.tensordot(jnp.asarray(tableau.p).T, k, axes=1)
    acc = d[-1]
    for d_j in d[-2::-1]:
        acc = d_j + theta * acc
    return y0 + h * theta * acc


def fixed_scan(
    step: Callable[[Any], Any],
    init: Any,
    n_save: int,
    save_every: int,
    unroll: int = 1,
    emit: Callable[[Any], Any] = lambda carry: carry,
) -> tuple[Any, Any]:
    """`n_save * save_every` applications of `step(carry) -> carry` in `lax.scan`, keeping
    `emit(carry)` after every `save_every`-th: (final carry, the kept values stacked
    (n_save, ...)). With `save_every` 1 the steps go in chunks of gcd(n_save, 10): a scan
    emitting every step is slower."""

    def one(carry: Any, _: Any) -> tuple[Any, None]:
        return step(carry), None

    def kept(carry: Any, _: Any) -> tuple[Any, Any]:
        carry = step(carry)
        return carry, emit(carry)

    def save(carry: Any, _: Any) -> tuple[Any, Any]:
        carry, _ = jax.lax.scan(one, carry, None, length=save_every, unroll=unroll)
        return carry, emit(carry)

    if save_every == 1:
        chunk = math.gcd(n_save, 10)

        def save_each(carry: Any, _: Any) -> tuple[Any, Any]:
            return jax.lax.scan(kept, carry, None, length=chunk, unroll=unroll)

        final, saved = jax.lax.scan(save_each, init, None, length=n_save // chunk)
        return final, jax.tree.map(lambda x: x.reshape(n_save, *x.shape[2:]), saved)
    return jax.lax.scan(save, init, None, length=n_save)
