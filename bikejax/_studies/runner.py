"""Critical speeds of a batch of variants: one jitted vmap, in chunks of one shape, sharded."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec, Sharding
from jaxtyping import Array, ArrayLike

from .._linear.stability import critical_speeds, eigenvalues
from .._parameters.multibody import as_benchmark
from .variants import is_valid, unchecked


def evaluate_variant(kind: type, row: Array, speeds: Array | None) -> dict[str, Array]:
    """Critical speeds (and eigenvalues at `speeds`) of one variant, with its flags."""
    bike = unchecked(kind, list(row))
    bench = as_benchmark(bike)
    valid = is_valid(bike)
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
def evaluate_rows(kind: type, rows: Array, speeds: Array | None) -> dict[str, Array]:
    return jax.vmap(lambda row: evaluate_variant(kind, row, speeds))(rows)


def batch_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """A sharding of the variant batch over `devices` (default: all devices, over every
    host under `jax.distributed`): `Mesh(devices, ("batch",))`, `PartitionSpec("batch")`."""
    mesh = Mesh(np.asarray(jax.devices() if devices is None else devices), ("batch",))
    return NamedSharding(mesh, PartitionSpec("batch"))


def as_sharding(sharding: Sharding | Mesh | None) -> Sharding | None:
    if isinstance(sharding, Mesh):
        return NamedSharding(sharding, PartitionSpec(sharding.axis_names[0]))
    return sharding


def to_host(x: Array) -> np.ndarray:
    if getattr(x, "is_fully_addressable", True):
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def run_variants(
    kind: type,
    rows: np.ndarray,
    speeds: ArrayLike | None,
    sharding: Sharding | Mesh | None,
    chunk_size: int | None,
    progress: Callable[[int, int], None] | None,
) -> dict[str, np.ndarray]:
    """Evaluate every row in chunks of one shape (one compilation), padded with copies of
    the first row to a multiple of the device count, placed with `sharding`."""
    sharding = as_sharding(sharding)
    n = rows.shape[0]
    if n == 0:
        raise ValueError("nothing to evaluate: no variants (empty values)")
    if chunk_size is not None and (isinstance(chunk_size, bool) or int(chunk_size) != chunk_size or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive integer or None, got {chunk_size!r}")
    multiple = 1 if sharding is None else sharding.num_devices
    size = n if chunk_size is None else min(n, int(chunk_size))
    size = -(-size // multiple) * multiple
    n_chunks = -(-n // size)
    padded = np.concatenate([rows, np.repeat(rows[:1], n_chunks * size - n, axis=0)])
    grid_speeds = None if speeds is None else jnp.atleast_1d(jnp.asarray(speeds, dtype=jnp.float64))
    parts = []
    for k in range(n_chunks):
        chunk = padded[k * size : (k + 1) * size]
        if sharding is None:
            placed = jnp.asarray(chunk)
        else:
            placed = jax.make_array_from_callback(chunk.shape, sharding, lambda index, c=chunk: c[index])
        parts.append({key: to_host(v) for key, v in evaluate_rows(kind, placed, grid_speeds).items()})
        if progress is not None:
            progress(min((k + 1) * size, n), n)
    return {key: np.concatenate([p[key] for p in parts])[:n] for key in parts[0]}
