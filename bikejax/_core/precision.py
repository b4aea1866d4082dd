"""Float64 at the public entry points: x64 must be on, and low-precision inputs are promoted.

Importing bikejax turns on `jax_enable_x64`; code that turns it off afterwards would get
float32 results silently (weave speed off by ~1e-7 relative, spurious projection failures
in `simulate`). Every public entry point therefore calls `as_float64(tree, what)` (or
`require_float64(what)` where it takes no arrays), which

* raises `Float64Error` with the one-line fix if x64 is off (bikejax never computes in
  float32: the closed-form roots and the constraint projection need float64);
* promotes floating leaves narrower than float64 (float32, float16, bfloat16: NumPy or JAX
  arrays, also traced ones) to float64, with one `Float32InputWarning` naming them. The
  promotion cannot restore the digits lost when the input was rounded (~1e-7 relative for
  float32); the warning says so, instead of a float64 result hiding it.

Python numbers, integers, booleans and float64/complex128 leaves pass through unchanged,
so the check costs a few microseconds and nothing under `jit`.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Float32InputWarning", "Float64Error", "as_float64", "require_float64"]

T = TypeVar("T")

FIX = 'jax.config.update("jax_enable_x64", True)'


class Float64Error(RuntimeError):
    """bikejax was called with JAX's 64-bit mode (`jax_enable_x64`) turned off."""


class Float32InputWarning(UserWarning):
    """An input array narrower than float64 was promoted to float64."""


def require_float64(what: str) -> None:
    """Raise `Float64Error` (naming `what`, the entry point) unless `jax_enable_x64` is on."""
    if not jax.config.read("jax_enable_x64"):
        raise Float64Error(
            f"{what}: bikejax computes in float64, but jax_enable_x64 is off (turned off after "
            f"`import bikejax`?); turn it back on with {FIX}"
        )


_NARROW = frozenset(np.dtype(t) for t in (np.float16, np.float32, jnp.bfloat16))  # floating, < 64 bits


def _narrow(leaf: Any) -> bool:
    return getattr(leaf, "dtype", None) in _NARROW


def _any_narrow(tree: Any) -> bool:
    """Whether a leaf of `tree` is narrow: a quick walk of numbers, arrays, containers and
    dataclasses (the parameter sets), `jax.tree.leaves` for anything else."""
    stack = [tree]
    while stack:
        x = stack.pop()
        if type(x) in (float, int, bool) or x is None:
            continue
        dtype = getattr(x, "dtype", None)
        if dtype is not None:
            if dtype in _NARROW:
                return True
        elif isinstance(x, (tuple, list)):
            stack.extend(x)
        elif isinstance(x, dict):
            stack.extend(x.values())
        elif dataclasses.is_dataclass(x):
            stack.extend(vars(x).values())
        else:
            leaves = jax.tree.leaves(x)
            if leaves != [x]:
                stack.extend(leaves)
    return False


def as_float64(tree: T, what: str, *, stacklevel: int = 3) -> T:
    """`tree` (any pytree of inputs) with floating leaves narrower than float64 promoted.

    Raises `Float64Error` if x64 is off; warns `Float32InputWarning` naming `what` (the
    argument, e.g. "critical_speeds: bike") once per call if any leaf was promoted.
    """
    require_float64(what)
    if not _any_narrow(tree):
        return tree
    leaves, treedef = jax.tree.flatten(tree)
    narrow = [i for i, leaf in enumerate(leaves) if _narrow(leaf)]
    if not narrow:
        return tree
    names = sorted({str(leaves[i].dtype) for i in narrow})
    warnings.warn(
        f"{what}: {len(narrow)} input(s) of dtype {', '.join(names)} promoted to float64; they carry only "
        "about 7 significant digits (float32), so results are no more accurate than that: pass float64 inputs",
        Float32InputWarning,
        stacklevel=stacklevel,
    )
    for i in narrow:
        leaves[i] = leaves[i].astype(np.float64)
    return jax.tree.unflatten(treedef, leaves)
