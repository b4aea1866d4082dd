"""Nonlinear runs of parameter variants (Pappalardo et al. 2021, Figures 10-15)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._core.precision import require_float64
from .._core.trajectory import Trajectory
from .._parameters.multibody import Multibody
from .._simulate.batch import simulate_batch
from .._simulate.solvers import RK4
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
) -> Trajectory:
    """Nonlinear runs of variants of `mb` with `name` set to each of `values` [SI], by
    `simulate_batch` with `RK4(dt=dt)` (Pappalardo et al. 2021, Figures 10-15: forward
    speed 5.5 m/s, initial roll rate 0.5 rad/s, Meijaard's signs). Returns the batched
    trajectory on the host (leading axis: the variants; a variant with a non-finite
    parameter is flagged `RESULTS.invalid_input`)."""
    require_float64("simulate_sweep")
    rows, _ = variant_rows(mb, {name: values})
    bikes = _variants(jnp.asarray(rows))  # one bicycle per row: array leaves
    return simulate_batch(bikes, speed, t_final, roll_rate=roll_rate, solver=RK4(dt=dt))


@jax.jit
def _variants(rows: Array) -> Multibody:
    """The variants as one batched Multibody, as the paper sets them (traced: no validity
    check, as in the sweeps; simulate_batch flags non-finite members)."""
    return jax.vmap(lambda row: unchecked(Multibody, list(row)))(rows)  # type: ignore[return-value]
