"""Explicit Runge-Kutta steps, their error norms and dense output, and the PI step-size
controller (method: `docs/integrator.md`).

Everything here acts on a state array `y` (n,) and a right-hand side `f(t, y) -> (n,)`,
and runs under `jit`, `vmap` and forward-mode differentiation. The stages are one
`lax.scan` over the rows of the tableau, so the right-hand side is traced (and compiled)
once per method, whatever its number of stages.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .tableaus import Tableau

__all__ = ["PIController", "error_norm", "interpolate", "propose_step", "rk_stages"]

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
    """The dense output y(t0 + theta h), 0 <= theta <= 1, of a step (`Tableau.p`)."""
    p = jnp.asarray(tableau.p)
    powers = theta ** jnp.arange(1, p.shape[1] + 1)
    return y0 + h * _combine(jnp.sum(p * powers, axis=1), k)


class PIController(NamedTuple):
    """A PI step-size controller (Gustafsson; Hairer and Wanner, *Solving ODEs II*, IV.2):
    after a step with scaled error `err`, the next step is `h * safety * err^(-(pcoeff +
    icoeff) / k) * err_prev^(pcoeff / k)`, the factor clipped to [factor_min, factor_max]
    (at most 1 after a rejection), k the tableau's `order`. Fields may be traced."""

    rtol: Array
    atol: Array
    pcoeff: float = 0.4
    icoeff: float = 0.3
    safety: float = 0.9
    factor_min: float = 0.2
    factor_max: float = 10.0


def propose_step(controller: PIController, tableau: Tableau, h: Array, err: Array, err_prev: Array) -> Array:
    """The next step size after a step of size h with scaled error err (accepted when
    err <= 1); `err_prev` the error of the last accepted step (1 at the start)."""
    k = tableau.order
    safe = jnp.maximum(err, 1e-10)  # a zero error would ask for an infinite step
    factor = controller.safety * safe ** (-(controller.pcoeff + controller.icoeff) / k)
    factor = factor * jnp.maximum(err_prev, 1e-10) ** (controller.pcoeff / k)
    factor = jnp.clip(factor, controller.factor_min, controller.factor_max)
    factor = jnp.where(err <= 1.0, factor, jnp.minimum(factor, 1.0))
    factor = jnp.where(jnp.isfinite(err), factor, controller.factor_min)
    return h * factor
