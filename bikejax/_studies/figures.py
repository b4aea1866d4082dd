"""Nonlinear runs of parameter variants (Pappalardo et al. 2021, Figures 10-15)."""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._parameters.multibody import Multibody
from .._simulate.integrate import simulate
from .variants import unchecked, variant_rows


def simulate_sweep(
    mb: Multibody,
    name: str,
    values: ArrayLike,
    *,
    speed: float = 5.5,
    roll_rate: float = 0.5,
    t_final: float = 5.0,
    dt: float = 1e-3,
) -> Any:
    """Nonlinear runs of variants of `mb` with `name` set to each of `values` [SI], as one
    vmapped `bikejax.simulate` (Pappalardo et al. 2021, Figures 10-15: forward speed 5.5 m/s, initial roll
    rate 0.5 rad/s, Meijaard's signs). Returns the batched trajectory (leading axis: the
    variants); compiles once per number of variants, `t_final` [s] and `dt` [s]."""
    rows, _ = variant_rows(mb, {name: values})
    return _simulate_rows(jnp.asarray(rows), speed, roll_rate, t_final, dt)


@functools.partial(jax.jit, static_argnames=("t_final", "dt"))
def _simulate_rows(rows: Array, speed: ArrayLike, roll_rate: ArrayLike, t_final: float, dt: float) -> Any:
    def one(row):
        return simulate(unchecked(Multibody, list(row)), speed, t_final, dt, roll_rate=roll_rate)

    return jax.vmap(one)(rows)
