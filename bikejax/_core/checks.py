"""Argument checks at the public entry points: one wording for every caller.

Every message reads `"<caller>: <name> must be <rule>, got <value>"`, so that a user sees
which function and which argument refused the value. Traced values (under `jit`, `vmap`
or `grad`) cannot be checked: they pass through, and batched results flag bad members
instead (each analysis says how).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .precision import as_float64

__all__ = [
    "DRIVE_MODES",
    "Mode",
    "check_mode",
    "fixed_steps",
    "is_traced",
    "positive_integer",
    "real_array",
    "real_scalar",
]

Mode = Literal["driven", "coast"]
"""How the rear wheel turns: "driven" (its spin rate relative to the rear frame held
constant) or "coast" (free, an extra degree of freedom)."""

DRIVE_MODES: tuple[str, ...] = ("driven", "coast")


def is_traced(value: Any) -> bool:
    """Whether any leaf of `value` is a JAX tracer (under `jit`, `vmap`, `grad`)."""
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(value))


def check_mode(caller: str, mode: Any) -> Mode:
    """`mode` if it is "driven" or "coast", else ValueError naming the caller."""
    if not isinstance(mode, str) or mode not in DRIVE_MODES:
        raise ValueError(f"{caller}: mode must be 'driven' or 'coast', got {mode!r}")
    return mode  # type: ignore[return-value]


def _refuse_non_numbers(caller: str, name: str, value: Any) -> None:
    if isinstance(value, (str, bytes, bool, np.bool_, complex)) or value is None:
        raise ValueError(f"{caller}: {name} must be a real number, got {value!r}")


def _check_values(
    caller: str,
    name: str,
    value: Any,
    array: np.ndarray,
    *,
    positive: bool,
    nonnegative: bool,
    below: float | None,
) -> None:
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{caller}: {name} must be finite, got {value!r}")
    if positive and not np.all(array > 0):
        raise ValueError(f"{caller}: {name} must be > 0, got {value!r}")
    if nonnegative and not np.all(array >= 0):
        raise ValueError(f"{caller}: {name} must be >= 0, got {value!r}")
    if below is not None and not np.all(np.abs(array) < below):
        raise ValueError(f"{caller}: {name} must satisfy |{name}| < {below:.6g}, got {value!r}")


def _concrete(caller: str, name: str, value: Any, what: str) -> tuple[Any, np.ndarray | None]:
    """(the value promoted to float64, its NumPy array or None when traced), refusing
    non-numbers and non-real dtypes (ValueError: "<caller>: <name> must be <what>")."""
    _refuse_non_numbers(caller, name, value)
    value = as_float64(value, f"{caller}: {name}", stacklevel=5)
    if is_traced(value):
        return value, None
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{caller}: {name} must be {what}, got {value!r}") from None
    if array.dtype == np.bool_ or not (
        np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)
    ):
        raise ValueError(f"{caller}: {name} must be {what}, got {value!r} (dtype {array.dtype})")
    return value, array


def real_scalar(
    caller: str,
    name: str,
    value: Any,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    below: float | None = None,
) -> Array:
    """A float64 0-d array from a real number or 0-d array.

    A concrete value must be a real scalar (not a bool, string, complex or None), finite,
    and if asked `> 0`, `>= 0` or `|value| < below`; narrower floats are promoted with a
    `Float32InputWarning`. Traced values pass unchecked.
    """
    value, array = _concrete(caller, name, value, "a real number")
    if array is not None:
        if array.ndim:
            raise ValueError(f"{caller}: {name} must be a scalar, got shape {array.shape}")
        _check_values(caller, name, value, array, positive=positive, nonnegative=nonnegative, below=below)
    return jnp.asarray(value, jnp.float64)


def real_array(
    caller: str,
    name: str,
    value: Any,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    below: float | None = None,
    check_values: bool = True,
) -> Array:
    """A float64 array of any shape from real numbers (the rules of `real_scalar`, applied
    to every element when `check_values`; a batch that flags bad members passes False and
    keeps only the type check)."""
    value, array = _concrete(caller, name, value, "a number or an array of real numbers")
    if array is not None and check_values:
        _check_values(caller, name, value, array, positive=positive, nonnegative=nonnegative, below=below)
    return jnp.asarray(value, jnp.float64)


def positive_integer(caller: str, name: str, value: Any, *, maximum: int | None = None) -> int:
    """`value` as a Python int >= 1 (and <= `maximum`); bools and non-integral numbers are refused."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{caller}: {name} must be a positive integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{caller}: {name} must be a positive integer, got {value!r}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{caller}: {name} must be at most {maximum}, got {value!r}")
    return int(value)


def fixed_steps(caller: str, t_final: Any, dt: Any, save_every: Any, max_steps: int) -> tuple[int, int]:
    """(number of saved intervals, steps per save) of a fixed-step run: `t_final` and `dt`
    concrete numbers (they set the static step count), `t_final` a whole multiple of `dt`
    of at most `max_steps` steps, `save_every` a positive integer dividing them."""
    for name, value in (("t_final", t_final), ("dt", dt)):
        if is_traced(value) or np.ndim(value) != 0 or isinstance(value, (str, bytes, bool, np.bool_)):
            raise ValueError(
                f"{caller}: {name} must be a Python number with fixed steps (it sets the number of steps), "
                f"got {value!r}"
            )
        if not math.isfinite(float(value)):
            raise ValueError(f"{caller}: {name} must be finite, got {value!r}")
    t, h = float(t_final), float(dt)
    if h <= 0:
        raise ValueError(f"{caller}: dt must be > 0, got {dt!r}")
    if t <= 0:
        raise ValueError(f"{caller}: t_final must be > 0, got {t_final!r}")
    n = round(t / h)
    if n > max_steps:
        raise ValueError(
            f"{caller}: t_final / dt = {t / h:.4g} steps exceeds max_steps = {max_steps}: "
            "raise max_steps, take a larger dt, or integrate adaptively"
        )
    if n < 1 or abs(n * h - t) > 1e-9 * max(t, 1.0):
        raise ValueError(f"{caller}: t_final must be a multiple of dt, got t_final={t_final!r}, dt={dt!r}")
    every = positive_integer(caller, "save_every", save_every)
    if n % every:
        raise ValueError(f"{caller}: save_every must divide the number of steps t_final / dt = {n}, got {every}")
    return n // every, every
