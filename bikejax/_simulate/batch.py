"""Many runs at once: `simulate` vmapped in chunks of one shape (one compile, bounded
memory), placed on devices with the same `sharding=` as the sweeps, results on the host."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec, Sharding

from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_multibody
from .integrate import CPU_COMPILER_OPTIONS, Trajectory, simulate

__all__ = ["simulate_batch"]

# keyword arguments of `simulate` that may vary within a batch (traced, one value per run)
BATCHED = (
    "speed", "t_final", "roll", "steer", "roll_rate", "steer_rate", "rtol", "atol", "dt0", "max_steps",
    "fall_angle", "roll_torque", "steer_torque",
)  # fmt: skip


def _run_chunk(mb: Multibody, values: dict[str, Any], times: Any, static: tuple) -> Trajectory:
    """The vmapped runs; `times` the traced save times, or None where `static` holds the
    number of samples as "saveat" (it sets the output shape)."""
    options = dict(static)
    saveat = options.pop("saveat", times)

    def one(mb, values):
        values = dict(values)
        return simulate(mb, values.pop("speed"), values.pop("t_final"), saveat=saveat, **values, **options)

    return jax.vmap(one)(mb, values)


@functools.cache
def _compiled() -> Any:
    options = CPU_COMPILER_OPTIONS if jax.default_backend() == "cpu" else None
    return jax.jit(_run_chunk, static_argnames=("static",), compiler_options=options)


def _place(tree: Any, sharding: Sharding | None) -> Any:
    if sharding is None:
        return jax.tree.map(jnp.asarray, tree)
    return jax.tree.map(lambda x: jax.make_array_from_callback(x.shape, sharding, lambda index, x=x: x[index]), tree)


def _to_host(x: Any) -> Any:
    if x is None:
        return None
    if getattr(x, "is_fully_addressable", True):
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def simulate_batch(
    mb: Multibody | Benchmark,
    speed: Any,
    t_final: Any,
    *,
    chunk_size: int | None = 1024,
    sharding: Sharding | Mesh | None = None,
    progress: Callable[[int, int], None] | None = None,
    **kwargs: Any,
) -> Trajectory:
    """Adaptive `simulate` runs of a batch: every number among `speed`, `t_final`, `roll`,
    `steer`, `roll_rate`, `steer_rate`, `rtol`, `atol`, `dt0`, `max_steps`, `fall_angle`
    and numeric `roll_torque`, `steer_torque` may be an array with one value per run, and
    `mb` may have array leaves (a batch of bicycles); scalars are shared. The other keyword
    arguments of `simulate` (mode, method, saveat, events, torque functions, diagnostics)
    are common to the batch.

    The runs go in chunks of `chunk_size` (the last one padded with copies of the first
    run), so that memory stays bounded and every chunk uses one compiled program; each
    chunk is placed with `sharding` (a `Sharding`, e.g. `batch_sharding()`, or a `Mesh`:
    the batch is split over its first axis; padded to a multiple of its devices).
    `progress(done, total)` is called after each chunk. Returns a `Trajectory` of NumPy
    arrays on the host with a leading batch axis; every run has its own status.
    """
    if kwargs.get("dt") is not None:
        raise ValueError("simulate_batch runs the adaptive integrator: leave dt out (or vmap simulate with dt=)")
    if kwargs.get("throw"):
        raise ValueError("simulate_batch: throw=True is not supported; check the statuses")
    if isinstance(sharding, Mesh):
        sharding = NamedSharding(sharding, PartitionSpec(sharding.axis_names[0]))
    mb = jax.tree.map(lambda x: np.asarray(x, dtype=np.float64), as_multibody(mb))
    batched = {"speed": speed, "t_final": t_final}
    batched |= {k: kwargs.pop(k) for k in BATCHED if k in kwargs and not callable(kwargs[k]) and kwargs[k] is not None}
    batched = {k: np.asarray(v, dtype=np.float64 if k != "max_steps" else np.int64) for k, v in batched.items()}
    saveat = kwargs.pop("saveat", None)
    if isinstance(saveat, (int, np.integer)):  # a number of samples sets the output shape: static
        kwargs["saveat"], saveat = int(saveat), None
    elif saveat is not None:  # save times are traced
        saveat = np.asarray(saveat, dtype=np.float64)
    sizes = {k: v.shape[0] for k, v in batched.items() if v.ndim}
    sizes |= {f"mb.{k}": np.shape(v)[0] for k, v in zip(mb.names(), jax.tree.leaves(mb)) if np.ndim(v)}
    if any(np.ndim(v) > 1 for v in batched.values()):
        raise ValueError("simulate_batch: batched arguments must be 1-d, one value per run")
    if len(set(sizes.values())) > 1:
        raise ValueError(f"simulate_batch: batched arguments disagree in length: {sizes}")
    n = next(iter(sizes.values()), 1)
    batched = {k: np.broadcast_to(v, (n,)) for k, v in batched.items()}
    mb = jax.tree.map(lambda x: np.broadcast_to(x, (n,)), mb)
    multiple = 1 if sharding is None else sharding.num_devices
    size = n if chunk_size is None else min(n, int(chunk_size))
    if size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    size = -(-size // multiple) * multiple
    n_chunks = -(-n // size)
    pad = lambda x: np.concatenate([x, np.repeat(x[:1], n_chunks * size - n, axis=0)])  # noqa: E731
    batched, mb = jax.tree.map(pad, batched), jax.tree.map(pad, mb)
    static = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in kwargs.items()))
    parts = []
    for k in range(n_chunks):
        chunk = slice(k * size, (k + 1) * size)
        values = _place({key: v[chunk] for key, v in batched.items()}, sharding)
        bikes = _place(jax.tree.map(lambda x, chunk=chunk: x[chunk], mb), sharding)
        run = _compiled()(bikes, values, saveat, static=static)
        parts.append(jax.tree.map(_to_host, run))
        if progress is not None:
            progress(min((k + 1) * size, n), n)
    return jax.tree.map(lambda *x: np.concatenate(x)[:n], *parts)
