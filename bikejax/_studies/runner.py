"""Critical speeds of a batch of variants: one jitted vmap, in chunks of one shape, sharded."""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, Sharding
from jaxtyping import Array, ArrayLike

from .._core.batching import map_chunks
from .._linear.general import stable_range
from .._linear.stability import critical_speeds, eigenvalues
from .._parameters.composed import Bicycle, as_linear
from .variants import Kind, is_valid, unchecked


def evaluate_variant(kind: Kind, row: Array, speeds: Array | None) -> dict[str, Array]:
    """Critical speeds (and eigenvalues at `speeds`) of one variant, with its flags."""
    bike = unchecked(kind, list(row))
    bench = as_linear(bike)
    valid = is_valid(bike)
    if isinstance(bench, Bicycle) and bench.parts():
        weave, capsize, _, _, open_band = stable_range(bench)
    else:
        weave, capsize = critical_speeds(bench)
        # no capsize speed above the weave speed: the band is open (capsize = inf) if the
        # bicycle is stable just above the weave speed, else there is none
        above = jnp.where(jnp.isfinite(weave), weave, 1.0) * (1 + 1e-6)
        stable_above = jnp.all(eigenvalues(bench, above[None]).real < 0)
        open_band = jnp.isfinite(weave) & jnp.isnan(capsize) & stable_above
    capsize = jnp.where(open_band, jnp.inf, capsize)
    stable = valid & jnp.isfinite(weave) & (capsize > weave)
    out = {
        "weave": jnp.where(valid, weave, jnp.nan),
        "capsize": jnp.where(valid, capsize, jnp.nan),
        "valid": valid,
        "stable": stable,
    }
    if speeds is not None:
        out["eigenvalues"] = jnp.where(valid, eigenvalues(bench, speeds), jnp.nan)
    return out


@functools.partial(jax.jit, static_argnums=0)
def evaluate_rows(kind: Kind, rows: Array, speeds: Array | None) -> dict[str, Array]:
    return jax.vmap(lambda row: evaluate_variant(kind, row, speeds))(rows)


def run_variants(
    kind: Kind,
    rows: np.ndarray,
    speeds: ArrayLike | None,
    sharding: Sharding | Mesh | None,
    chunk_size: int | None,
    progress: Callable[[int, int], None] | None,
    *,
    caller: str = "sweep",
) -> dict[str, np.ndarray]:
    """Evaluate every row in chunks of one shape (one compilation), padded with copies of
    the first row to a multiple of the device count, placed with `sharding`
    (`bikejax/_core/batching.py`)."""
    grid_speeds = None if speeds is None else jnp.atleast_1d(jnp.asarray(speeds, dtype=jnp.float64))
    return map_chunks(
        caller, lambda chunk: evaluate_rows(kind, chunk, grid_speeds), rows, chunk_size=chunk_size,
        sharding=sharding, progress=progress,
    )  # fmt: skip
