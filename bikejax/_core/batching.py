"""Batches: chunks of one shape, placement on devices, results on the host, and
broadcast-flatten-vmap-reshape.

Used by every batched entry point (`sweep`, `influence_index`, `simulate_batch`, the
steady turns, the rider model): a batch runs in chunks of `chunk_size` members, the last
one padded with copies of the first member, so that memory stays bounded and every chunk
reuses one compiled program; each chunk is placed with a `sharding` (split over its first
mesh axis) and gathered back to NumPy on the host.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec, Sharding

__all__ = [
    "as_sharding",
    "batch_sharding",
    "broadcast_vmap",
    "check_chunk_size",
    "leading_size",
    "map_chunks",
    "place",
    "to_host",
    "tree_batch_shape",
    "vmap_leading",
]


def batch_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """A sharding of a batch over `devices` (default: all devices, over every host under
    `jax.distributed`): `Mesh(devices, ("batch",))`, `PartitionSpec("batch")`."""
    mesh = Mesh(np.asarray(jax.devices() if devices is None else devices), ("batch",))
    return NamedSharding(mesh, PartitionSpec("batch"))


def as_sharding(sharding: Sharding | Mesh | None) -> Sharding | None:
    """A `Sharding` from a `Sharding`, a `Mesh` (split over its first axis) or None."""
    if isinstance(sharding, Mesh):
        return NamedSharding(sharding, PartitionSpec(sharding.axis_names[0]))
    if sharding is not None and not isinstance(sharding, Sharding):
        raise ValueError(f"sharding must be a jax Sharding, a Mesh or None, got {type(sharding).__name__}")
    return sharding


def check_chunk_size(caller: str, chunk_size: Any) -> int | None:
    """`chunk_size` as a positive int, or None (one chunk); bools, fractions and values
    below 1 raise ValueError naming the caller."""
    if chunk_size is None:
        return None
    if isinstance(chunk_size, (bool, np.bool_)) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"{caller}: chunk_size must be a positive integer or None, got {chunk_size!r}")
    return int(chunk_size)


def to_host(x: Any) -> Any:
    """A (possibly multi-host) array as NumPy on this host; None stays None."""
    if x is None:
        return None
    if getattr(x, "is_fully_addressable", True):
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def place(tree: Any, sharding: Sharding | None) -> Any:
    """Every leaf of `tree` on the devices: `jnp.asarray`, or split over `sharding`."""
    if sharding is None:
        return jax.tree.map(jnp.asarray, tree)

    def split(x: np.ndarray) -> jax.Array:
        return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])

    return jax.tree.map(split, tree)


def leading_size(caller: str, tree: Any) -> int:
    """The common length of the leading axis of every leaf (ValueError naming the caller
    if they disagree or there are none)."""
    sizes = {np.shape(leaf)[0] for leaf in jax.tree.leaves(tree) if np.ndim(leaf)}
    if len(sizes) != 1:
        raise ValueError(f"{caller}: the batched arguments must share one leading length, got {sorted(sizes)}")
    return sizes.pop()


def map_chunks(
    caller: str,
    fn: Callable[[Any], Any],
    tree: Any,
    *,
    chunk_size: int | None,
    sharding: Sharding | Mesh | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """`fn` (a compiled batch function of one pytree whose leaves share a leading axis)
    over `tree` in chunks of one shape; the outputs gathered to NumPy and trimmed to the
    batch. An empty batch raises ValueError naming the caller."""
    chunk_size = check_chunk_size(caller, chunk_size)
    sharding = as_sharding(sharding)
    n = leading_size(caller, tree)
    if n == 0:
        raise ValueError(f"{caller}: the batch is empty (nothing to evaluate)")
    multiple = 1 if sharding is None else sharding.num_devices
    size = n if chunk_size is None else min(n, chunk_size)
    size = -(-size // multiple) * multiple
    n_chunks = -(-n // size)
    pad = lambda x: np.concatenate([x, np.repeat(x[:1], n_chunks * size - n, axis=0)])  # noqa: E731
    padded = jax.tree.map(lambda x: pad(np.asarray(x)), tree)
    parts = []
    for k in range(n_chunks):
        chunk = jax.tree.map(lambda x, k=k: x[k * size : (k + 1) * size], padded)
        parts.append(jax.tree.map(to_host, fn(place(chunk, sharding))))
        if progress is not None:
            progress(min((k + 1) * size, n), n)
    return jax.tree.map(lambda *x: np.concatenate(x)[:n], *parts)


def tree_batch_shape(tree: Any) -> tuple[int, ...]:
    """The broadcast of the shapes of every leaf of `tree` (a batched parameter set's
    batch shape; () for scalars)."""
    return tuple(np.broadcast_shapes(*(np.shape(leaf) for leaf in jax.tree.leaves(tree))))


def vmap_leading(fn: Callable[..., Any], shape: tuple[int, ...], *trees: Any) -> Any:
    """`fn` applied member by member over the leading `shape` axes, which every leaf of
    `trees` has in front of its own, as one `vmap` over a flattened axis; every output leaf
    gets `shape` in front of its own; with `shape` () (one member) fn is applied directly,
    since a `vmap` of one costs a whole batching pass over the traced program. (Traceable:
    call it inside `jit`.)"""
    shape = tuple(shape)
    if not shape:
        return fn(*trees)
    size = int(np.prod(shape, dtype=np.int64))

    def flat(x: Any) -> Any:
        x = jnp.asarray(x)
        return x.reshape(size, *x.shape[len(shape) :])

    out = jax.vmap(fn)(*(jax.tree.map(flat, t) for t in trees))
    return jax.tree.map(lambda x: x.reshape(*shape, *x.shape[1:]), out)


def broadcast_vmap(fn: Callable[..., Any], *trees: Any) -> Any:
    """`fn` applied member by member over the broadcast batch shape of every leaf of
    `trees`, as one `vmap` over a flattened axis (`vmap_leading`); every output leaf gets
    that shape in front of its own. (Traceable: call it inside `jit`.)"""
    shape = tuple(np.broadcast_shapes(*(tree_batch_shape(t) for t in trees)))
    spread = [jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), shape), t) for t in trees]
    return vmap_leading(fn, shape, *spread)
